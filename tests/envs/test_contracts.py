"""Every built-in flies in every env it claims to fit, with the env's defaults; a policy whose contract does not
fit the game it is put in is refused, naming both sides."""
import gymnasium as gym
import numpy as np
import pytest

import pb_pursuit  # noqa: F401  (registers the envs)
from pb_pursuit.common.vocabulary import OUTCOMES
from pb_pursuit.envs.chaser_vec_env import ChaserVecEnv
from pb_pursuit.policies import BUILT_IN_ROLES, load

PAIRS = [(name, role) for name, roles in sorted(BUILT_IN_ROLES.items()) for role in roles]


def _fly(env, policy, steps=40):
    obs, info = env.reset(seed=0)
    for _ in range(steps):
        assert env.observation_space.contains(obs)
        obs, _, terminated, truncated, info = env.step(policy.act(obs[None])[0])
        if terminated or truncated:
            return info["outcome"]
    return None


@pytest.mark.parametrize("name, role", PAIRS)
def test_every_built_in_flies_in_every_env_it_fits_with_the_defaults(name, role):
    if role == "runner":
        for env_id, n_chasers in (("pb_pursuit/RunnerNav-v0", 0), ("pb_pursuit/Runner-v0", 2)):
            env = gym.make(env_id, max_steps=40)
            try:
                assert _fly(env, load(name, role="runner", n_chasers=n_chasers)) in OUTCOMES
            finally:
                env.close()
        venv = ChaserVecEnv(n_arenas=1, runner_policy=name, seed=0, max_steps=40)
        try:
            start = venv.get_attr("sim_state", indices=[0])[0].pos[0]
            venv.reset()
            done = False
            for _ in range(40):
                obs, rewards, dones, infos = venv.step(np.zeros((2, 4), dtype=np.float32))
                assert obs.shape == (2, 6) and np.isfinite(rewards).all()
                done = done or dones.all()
            assert done and infos[0]["outcome"] in OUTCOMES  # the arena ended and started again
            assert not np.allclose(venv.get_attr("sim_state", indices=[0])[0].pos[0], start)
        finally:
            venv.close()
    else:
        env = gym.make("pb_pursuit/Runner-v0", chaser_policy=name, max_steps=40)
        try:
            assert _fly(env, load("straight", role="runner")) in OUTCOMES
        finally:
            env.close()


def test_a_policy_made_for_another_game_is_refused_naming_both_sides():
    with pytest.raises(ValueError, match=r"n_chasers=3.*needs role='chaser', n_chasers=2"):
        gym.make("pb_pursuit/Runner-v0", chaser_policy=load("pid", role="chaser", n_chasers=3))
    with pytest.raises(ValueError, match=r"made for role='runner'.*needs role='chaser'"):
        gym.make("pb_pursuit/Runner-v0", chaser_policy=load("apf", role="runner"))
    with pytest.raises(ValueError, match=r"act_dim=3.*act_dim=4"):
        ChaserVecEnv(n_arenas=1, runner_policy=load("straight", role="runner", act_dim=3))
    with pytest.raises(ValueError, match=r"ctrl_hz=48.*ctrl_hz=24"):  # lead reads velocities from frame differences
        gym.make("pb_pursuit/Runner-v0", chaser_policy=load("lead", role="chaser"), ctrl_hz=24)


@pytest.mark.parametrize("spec", [7, None, object()])
def test_a_chaser_policy_that_is_neither_a_spec_nor_a_policy_is_refused_when_the_env_is_made(spec):
    with pytest.raises(TypeError, match="must be a name or path"):
        gym.make("pb_pursuit/Runner-v0", chaser_policy=spec)


def test_a_chaser_policy_path_is_loaded_when_the_env_is_made(tmp_path):
    from pathlib import Path

    with pytest.raises(FileNotFoundError, match="nope.onnx does not exist"):
        gym.make("pb_pursuit/Runner-v0", chaser_policy=Path(tmp_path / "nope.onnx"))


def test_a_world_frame_policy_cannot_fly_where_the_heading_is_hidden():
    class WorldFrameChaser:
        role, n_chasers, act_dim, frame, velocities, history = "chaser", 2, 4, "world", False, 1

        def act(self, obs):
            return np.zeros((len(obs), 4), np.float32)

    with pytest.raises(ValueError, match="cannot fly the chaser of this game: frame='world'.*hides the heading"):
        gym.make("pb_pursuit/Runner-v0", chaser_policy=WorldFrameChaser())
