"""The training bench's measurement (`training.throughput`): shorter rollouts that keep the update's cost per
step, and rounds that pair a raw rollout with a learning one (figures are never asserted: they are the bench's)."""
import numpy as np

from pb_pursuit.training.recipe import load_recipe
from pb_pursuit.training.throughput import smaller_rollouts, training_throughput


def test_shorter_rollouts_keep_the_envs_the_epochs_and_the_updates_per_step():
    paper = load_recipe("paper")
    short = smaller_rollouts(paper, 2048)
    assert short.ppo.rollout == 2048 and short.ppo.n_envs == paper.ppo.n_envs
    assert (short.ppo.n_epochs, short.ppo.batch_size, short.ppo.net_arch) == (paper.ppo.n_epochs, 1024,
                                                                           paper.ppo.net_arch)
    per_step = [p.n_epochs * (p.rollout // p.batch_size) / p.rollout for p in (paper.ppo, short.ppo)]
    assert per_step[0] == per_step[1]  # gradient steps per agent step, as the recipe trains
    tiny = smaller_rollouts(paper, 64)  # fewer steps than one minibatch: the batch shrinks to the rollout
    assert tiny.ppo.batch_size == tiny.ppo.rollout == 64


def test_each_round_pairs_a_raw_rollout_with_a_learning_one():
    recipe = smaller_rollouts(load_recipe("smoke"), 128)
    result = training_throughput(recipe, "runner", rounds=3)
    assert result["rounds"] == 3 and len(result["round_ratios"]) == 3
    assert result["training_vs_raw"] == float(np.median(result["round_ratios"]))
    assert result["raw_env_steps_per_s"] > 0 and result["training_steps_per_s"] > 0
    assert 0.0 < result["update_share"] < 1.0  # the learning time split into rollouts and the update
    assert result["rollouts_vs_raw"] > result["training_vs_raw"]
    assert (result["n_envs"], result["net_arch"]) == (recipe.ppo.n_envs, list(recipe.ppo.net_arch))
