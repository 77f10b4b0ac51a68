"""The learner's set-up: torch threads by stage of PPO, a team's first phase cloned from a scripted policy, and whether
its observation statistics follow the rollouts."""
import gymnasium
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from pb_pursuit.training import ppo
from pb_pursuit.training.recipe import PPOSettings


class ThreadsSeen(gymnasium.Wrapper):
    """Records how many torch threads there are whenever the env is stepped."""

    seen: list = []

    def step(self, action):
        ThreadsSeen.seen.append(torch.get_num_threads())
        return self.env.step(action)


def test_the_update_gets_every_core_and_the_rollout_one_thread():
    before = torch.get_num_threads()
    try:
        venv = DummyVecEnv([lambda: ThreadsSeen(gymnasium.make("CartPole-v1"))])
        model = PPO("MlpPolicy", venv, n_steps=64, batch_size=32, n_epochs=1, seed=0)
        updates = []
        train = model.train

        def spied():
            updates.append(torch.get_num_threads())
            train()

        model.train = spied
        ThreadsSeen.seen = []
        model.learn(192, callback=ppo.StageThreads(PPOSettings(torch_threads=1, update_threads=3)))
        assert updates == [3, 3, 3] and set(ThreadsSeen.seen) == {1} and len(ThreadsSeen.seen) == 192
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("precision", ["float32", "bfloat16"])
def test_the_update_runs_in_the_recipe_s_precision_and_everything_else_in_float32(precision, monkeypatch):
    monkeypatch.setattr(ppo, "bfloat16_speedup", lambda: 2.5)  # as on a CPU with bfloat16 instructions
    venv = DummyVecEnv([lambda: gymnasium.make("CartPole-v1")])
    settings = PPOSettings(n_envs=1, n_steps=64, batch_size=32, n_epochs=2, net_arch=(16, 16),
                           update_precision=precision)
    model = ppo.build_model(settings, venv, seed=0)
    seen = []  # (in the update?, the first layer's output dtype)
    in_update = [False]
    model.policy.mlp_extractor.policy_net[0].register_forward_hook(
        lambda module, args, out: seen.append((in_update[0], out.dtype)))
    train = model.train

    def spied():
        in_update[0] = True
        train()
        in_update[0] = False

    model.train = spied
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(128)
    assert {dtype for updating, dtype in seen if not updating} == {torch.float32}  # the rollouts' forward passes
    assert {dtype for updating, dtype in seen if updating} == {getattr(torch, precision)}
    after = list(model.policy.parameters())
    assert all(p.dtype == torch.float32 for p in after)
    assert any(not torch.equal(a, b) for a, b in zip(after, before))  # it learned


def test_a_clone_of_the_pid_chaser_flies_like_it():
    from stable_baselines3.common.vec_env import VecNormalize

    from pb_pursuit.envs.chaser_vec_env import ChaserVecEnv
    from pb_pursuit.policies import load
    from pb_pursuit.training.imitation import imitate

    game = {"velocities": True, "max_steps": 200}
    venv = VecNormalize(ChaserVecEnv(n_arenas=2, n_workers=1, runner_policy="straight", n_chasers=2, seed=0,
                                     **game))
    try:
        model = ppo.build_model(PPOSettings(net_arch=(64, 64), n_steps=64, batch_size=64), venv, seed=0)
        pid = load("pid", role="chaser", n_chasers=2)
        obs = venv.reset()
        raw = venv.get_original_obs()
        fresh = np.abs(model.predict(obs, deterministic=True)[0] - pid.act(raw[:, :6])).mean()
        fit = imitate(model, venv, "pid", "chaser", 2, game, steps=400, seed=0, gradient_steps=1500)
        assert fit["samples"] == 400 * 4 and fit["action_mse"] < 0.01
        gaps = []
        for _ in range(100):  # on states of its own flight, the clone acts as PID would
            obs, *_ = venv.step(model.predict(obs, deterministic=True)[0])
            gaps.append(np.abs(model.predict(obs, deterministic=True)[0] - pid.act(venv.get_original_obs()[:, :6])))
        assert np.mean(gaps) < 0.1 < fresh
    finally:
        venv.close()


def test_a_teacher_reads_its_own_frames_of_the_game_s_observation():
    from pb_pursuit.policies import load
    from pb_pursuit.training.imitation import teacher_view

    game = {"history": 3, "velocities": True}
    seen = np.arange(2 * 27, dtype=float).reshape(2, 27)  # 3 frames of 9: teammate, runner, own velocity
    lead = teacher_view(load("lead", role="chaser"), "chaser", 2, game)(seen)
    np.testing.assert_array_equal(lead, seen[:, 9:])
    pursuit = teacher_view(load("pursuit", role="chaser"), "chaser", 2, game)(seen)
    np.testing.assert_array_equal(pursuit, seen[:, 18:24])
    with pytest.raises(ValueError, match=r"reads 2 frame\(s\) with velocities=True.*history=1"):
        teacher_view(load("lead", role="chaser"), "chaser", 2, {"velocities": True})


@pytest.mark.parametrize("update", [True, False])
def test_a_clone_s_statistics_follow_the_rollouts_unless_held(tmp_path, update):
    from pb_pursuit.training.phase import Phase, train_phase
    from pb_pursuit.training.recipe import from_dict
    from pb_pursuit.training.run_dir import RunDirectory, load_statistics

    recipe = from_dict({"name": "held", "game": {"n_chasers": 2, "velocities": True, "max_steps": 100},
                        "ppo": {"n_envs": 2, "n_steps": 64, "batch_size": 128, "n_epochs": 1, "net_arch": [16, 16]},
                        "ppo_chaser": {"update_normalization": update},
                        "schedule": {"imitate": {"chaser": "pid"}, "imitation_steps": 20, "checkpoint_steps": 128}})
    run = RunDirectory.create(tmp_path / "run", recipe, {})
    train_phase(run, recipe, Phase("S1", "chaser", "straight", 2, budget=256, stop_rule=False), seed=0)
    statistics = load_statistics(run.phase_dir("S1") / "normalization.npz")
    cloned = 4 + 20 * 4  # the observations of the clone's rollouts: 4 entries at the reset, then 20 steps of 4
    if update:
        assert statistics["count"] > cloned + 256
    else:
        assert statistics["count"] == pytest.approx(cloned, abs=1e-3)
        assert statistics["ret_count"] == pytest.approx(20 * 4, abs=1e-3)
