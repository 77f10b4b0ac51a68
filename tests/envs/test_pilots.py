"""Frozen opponents see observations built the way they were trained (frame, velocities, history)."""
import gymnasium as gym
import numpy as np
import pytest

from pb_pursuit import pursuit_evasion_v0


class Recorder:
    """A chaser policy trained with velocities and a history of 2 frames: it records what it is shown."""

    frame, velocities, history = "yaw", True, 2

    def __init__(self):
        self.seen = []

    def act(self, obs):
        self.seen.append(np.array(obs))
        return np.zeros((len(obs), 4), dtype=np.float32)


@pytest.mark.parametrize("history", [1, 2])
def test_an_opponent_sees_what_the_game_would_show_it(history):
    recorder = Recorder()
    recorder.history = history
    env = gym.make("pb_pursuit/Runner-v0", chaser_policy=recorder, n_chasers=2).unwrapped
    reference = pursuit_evasion_v0.parallel_env(n_chasers=2, velocities=True, history=history)
    try:
        expected = []
        for episode in range(2):  # the history restarts with each episode
            env.reset(seed=3 + episode)
            obs, _ = reference.reset(seed=3 + episode)
            for _ in range(4):
                expected.append(np.stack([obs["chaser_0"], obs["chaser_1"]]))
                env.step(np.array([0.5, 0.0, 0.0, 0.0], dtype=np.float32))
                obs, *_ = reference.step({"runner": np.array([0.5, 0.0, 0.0, 0.0], dtype=np.float32),
                                          "chaser_0": np.zeros(4, np.float32), "chaser_1": np.zeros(4, np.float32)})
        assert len(recorder.seen) == len(expected)
        for seen, want in zip(recorder.seen, expected):
            np.testing.assert_allclose(seen, want, atol=1e-6)
        assert recorder.seen[0].shape == (2, history * 9)
    finally:
        env.close()
        reference.close()
