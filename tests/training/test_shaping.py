"""Potential-based shaping on the real runner env: each step pays gamma Phi(s') - Phi(s), so the terms of an
episode add up (with gamma = 1) to Phi(end) - Phi(start) = scale (d_start - d_end)."""
import gymnasium as gym
import numpy as np
import pytest

from pb_pursuit.policies import load
from pb_pursuit.training.shaping import DistanceShaping


def fly(env, policy, seed):
    obs, info = env.reset(seed=seed)
    start = np.linalg.norm(info["target"] - info["pos"])
    total, shaping, done = 0.0, [], False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy.act(obs[None])[0])
        shaping.append(info["shaping"])
        total += reward
        done = terminated or truncated
    return start, np.linalg.norm(info["target"] - info["pos"]), np.array(shaping), info, terminated


def test_the_shaping_terms_telescope_to_the_distance_gained():
    env = DistanceShaping(gym.make("pb_pursuit/RunnerNav-v0", max_steps=300), scale=100.0, gamma=1.0)
    try:
        start, end, shaping, info, _ = fly(env, load("straight", role="runner", n_chasers=0), seed=3)
        assert info["outcome"] == "reached"
        assert shaping.sum() == pytest.approx(100.0 * (start - end), rel=1e-9)
        assert shaping.sum() > 50  # it flew a real distance towards the target
    finally:
        env.close()


def test_terminal_zero_pays_the_potential_back_at_the_end():
    env = DistanceShaping(gym.make("pb_pursuit/RunnerNav-v0", max_steps=300), scale=100.0, gamma=1.0,
                          terminal="zero")
    try:
        start, _, shaping, _, terminated = fly(env, load("straight", role="runner", n_chasers=0), seed=3)
        assert terminated
        assert shaping.sum() == pytest.approx(100.0 * start, rel=1e-9)
    finally:
        env.close()


@pytest.mark.parametrize("kwargs, named", [({"scale": -1.0}, "scale"), ({"gamma": 0.0}, "gamma"),
                                           ({"terminal": "drop"}, "terminal"), ({"scale": True}, "scale")])
def test_bad_shaping_settings_are_refused(kwargs, named):
    env = gym.make("pb_pursuit/RunnerNav-v0")
    try:
        with pytest.raises(ValueError, match=named):
            DistanceShaping(env, **kwargs)
    finally:
        env.close()
