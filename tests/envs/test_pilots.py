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


def test_warming_a_pilot_runs_its_policy_but_changes_nothing_it_flies_by():
    from pb_pursuit.envs.pilots import Pilot
    from pb_pursuit.policies import load

    env = pursuit_evasion_v0.parallel_env(n_chasers=2)
    try:
        env.reset(seed=1)
        pilots = [Pilot(load("random", role="chaser", seed=5), env, "chaser") for _ in range(2)]
        warmed = [0]
        original = pilots[1].policy.act

        def counted(obs):
            warmed[0] += 1
            return original(obs)

        pilots[1].policy.act = counted
        pilots[1].warm()  # nothing shown yet: nothing to run
        assert warmed[0] == 0
        first = [pilot.actions(["chaser_0", "chaser_1"]) for pilot in pilots]
        pilots[1].warm()
        assert warmed[0] == 2  # the policy ran on its last observations ...
        second = [pilot.actions(["chaser_0", "chaser_1"]) for pilot in pilots]
        for a, b in ((first[0], first[1]), (second[0], second[1])):  # ... but its random stream did not move
            for agent in a:
                np.testing.assert_array_equal(a[agent], b[agent])
        assert not np.array_equal(first[0]["chaser_0"], second[0]["chaser_0"])
    finally:
        env.close()


class NoisyRecorder(Recorder):
    """A `Recorder` whose actions are drawn from its random stream."""

    def __init__(self):
        super().__init__()
        self.rng = np.random.default_rng(5)

    def act(self, obs):
        super().act(obs)
        return self.rng.uniform(-1, 1, (len(obs), 4)).astype(np.float32)


def test_a_primed_pilot_flies_as_one_that_was_not():
    from pb_pursuit.envs.pilots import Pilot

    env = pursuit_evasion_v0.parallel_env(n_chasers=2)
    try:
        env.reset(seed=1)
        primed, fresh = (Pilot(NoisyRecorder(), env, "chaser") for _ in range(2))
        for pilot in (primed, fresh):  # seeded first, as the eval harness and the flight day seed theirs
            pilot.seed(7)
        far = np.array([[2.0, 2.0, 2.5], [-2.0, -2.0, 0.5], [1.0, -1.0, 1.0]])
        primed.prime(["chaser_0", "chaser_1"], np.zeros(3), far, np.ones((3, 3)), np.full(3, 0.7))
        assert len(primed.policy.seen) == 1 and primed.last_observations.size == 0
        primed.warm()  # nothing left to warm: the primed observation is forgotten
        assert len(primed.policy.seen) == 1
        agents = ["chaser_0", "chaser_1"]
        for _ in range(3):
            a, b = primed.actions(agents), fresh.actions(agents)
            for agent in agents:
                np.testing.assert_array_equal(a[agent], b[agent])  # the same random stream
            env.step({agent: np.array([0.3, 0.0, 0.0, 0.0], dtype=np.float32) for agent in env.agents})
        for seen, want in zip(primed.policy.seen[1:], fresh.policy.seen):  # a fresh history: no trace of `far`
            np.testing.assert_array_equal(seen, want)
    finally:
        env.close()
