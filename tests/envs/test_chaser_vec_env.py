"""The SB3 chaser team view: entries are chasers, parameter sharing, auto-reset, seeding across workers."""
import gymnasium as gym
import numpy as np
import pybullet
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env

from pb_pursuit import game
from pb_pursuit.envs.chaser_vec_env import ChaserVecEnv
from pb_pursuit.pursuit_evasion_v0 import PursuitEvasionEnv


@pytest.fixture
def make_venv():
    made = []

    def make(**kwargs):
        venv = ChaserVecEnv(**kwargs)
        made.append(venv)
        return venv

    yield make
    for venv in made:
        venv.close()


def test_entries_are_the_chasers_of_each_arena(make_venv):
    venv = make_venv(n_arenas=2, n_chasers=3, seed=5)
    assert venv.num_envs == 6
    obs = venv.reset()
    assert obs.shape == (6, 9)
    # Entry a*N + i is chaser i of arena a: its observation is that chaser's, from the arena's true positions.
    for a in range(2):
        state, target = venv.get_attr("sim_state", indices=[3 * a])[0], venv.get_attr("target", indices=[3 * a])[0]
        layout = game.ObservationLayout(game.GameConfig(n_chasers=3))
        frames = layout.frames(target, state.pos, np.zeros_like(state.pos), state.rpy[:, 2])
        np.testing.assert_allclose(obs[3 * a:3 * a + 3], frames[1:, :9], atol=1e-5)


def test_rewards_and_the_runner_match_the_game(make_venv):
    """The VecEnv is the game with a frozen runner: replaying its runner and chaser actions in a bare game
    with the same seed gives the same rewards, step for step."""
    venv = make_venv(n_arenas=1, n_chasers=2, runner_policy="straight", seed=3)
    reference = PursuitEvasionEnv(n_chasers=2)
    runner = venv._batches[0].batch.runner_policy
    try:
        obs = venv.reset()
        ref_obs, _ = reference.reset(seed=3)
        np.testing.assert_array_equal(obs, np.stack([ref_obs["chaser_0"], ref_obs["chaser_1"]]))
        rng = np.random.default_rng(0)
        cfg = reference.config.__class__(n_chasers=2, frame="yaw")
        for _ in range(40):
            actions = rng.uniform(-1, 1, size=(2, 4)).astype(np.float32)
            state = reference.sim_state
            frames = game.ObservationLayout(cfg).frames(reference.target, state.pos, state.vel, state.rpy[:, 2])
            ref_actions = {"runner": runner.act(frames[:1, :9])[0], "chaser_0": actions[0], "chaser_1": actions[1]}
            obs, rewards, dones, infos = venv.step(actions)
            ref_obs, ref_rewards, *_ = reference.step(ref_actions)
            np.testing.assert_allclose(rewards, [ref_rewards["chaser_0"], ref_rewards["chaser_1"]], rtol=1e-6)
            np.testing.assert_array_equal(obs, np.stack([ref_obs["chaser_0"], ref_obs["chaser_1"]]))
            assert not dones.any()
    finally:
        reference.close()


def test_arena_end_resets_and_reports_the_outcome(make_venv):
    venv = make_venv(n_arenas=2, n_chasers=1, runner_policy="straight", max_steps=30, seed=0)
    venv.reset()
    for _ in range(30):
        obs, rewards, dones, infos = venv.step(np.zeros((2, 4), dtype=np.float32))
        if dones.all():
            break
    assert dones.all()
    for info, reset_obs in zip(infos, obs):
        assert info["outcome"] in game.OUTCOMES
        assert info["TimeLimit.truncated"] == (info["outcome"] == "timeout")
        assert not np.array_equal(info["terminal_observation"], reset_obs)  # a fresh episode began
    assert venv.get_attr("_steps") == [0, 0]


def _chaser_0_by_the_wall(rng, config):
    """chaser_0 30 cm from the +x wall, facing it; the runner and chaser_1 hover far from it."""
    edge = config.arena.size[0] / 2
    return game.Spawn(target=np.array([-1.5, -1.5, 0.1]), runner=np.array([-1.0, 1.5, 1.0]),
                      chasers=np.array([[edge - 0.3, 0.0, 1.5], [-1.5, 0.0, 1.5]]), yaws=np.zeros(3))


def test_a_crashed_chaser_sees_black_death_until_its_arena_ends(make_venv):
    venv = make_venv(n_arenas=1, n_chasers=2, runner_policy="straight", scenario=_chaser_0_by_the_wall, seed=1)
    venv.reset()
    env = venv._batches[0].batch.envs[0]
    action = np.zeros((2, 4), dtype=np.float32)
    action[0, 0] = 1.0
    crashed_at = None
    for step in range(60):
        obs, rewards, dones, infos = venv.step(action)
        if crashed_at is None and not infos[0]["alive"]:
            crashed_at = step
            assert rewards[0] < -env.config.c2 * 0.9  # the crash penalty
            assert not dones[0]
        elif crashed_at is not None and not dones[0]:
            np.testing.assert_array_equal(obs[0], 0.0)
            assert rewards[0] == 0.0
            assert infos[1]["alive"] and obs[1].any()
    assert crashed_at is not None and crashed_at < 50, "chaser_0 never reached the wall"


def test_at_a_timeout_only_the_chasers_still_flying_are_bootstrapped(make_venv):
    venv = make_venv(n_arenas=1, n_chasers=2, runner_policy="straight", scenario=_chaser_0_by_the_wall, seed=1,
                     max_steps=50)
    venv.reset()
    action = np.zeros((2, 4), dtype=np.float32)
    action[0, 0] = 1.0
    for _ in range(50):
        _, _, dones, infos = venv.step(action)
    assert dones.all() and infos[0]["outcome"] == infos[1]["outcome"] == "timeout"
    assert not infos[0]["alive"] and infos[0]["TimeLimit.truncated"] is False
    assert infos[1]["alive"] and infos[1]["TimeLimit.truncated"] is True
    crash_step = _crash_step(make_venv, action)
    # crashing on the timeout step itself: terminated, not bootstrapped
    venv = make_venv(n_arenas=1, n_chasers=2, runner_policy="straight", scenario=_chaser_0_by_the_wall, seed=1,
                     max_steps=crash_step)
    venv.reset()
    for _ in range(crash_step):
        _, _, dones, infos = venv.step(action)
    assert dones.all() and infos[0]["outcome"] == "timeout"
    assert not infos[0]["alive"] and infos[0]["TimeLimit.truncated"] is False
    assert infos[1]["alive"] and infos[1]["TimeLimit.truncated"] is True


def _crash_step(make_venv, action) -> int:
    """The step on which chaser_0, flown into the wall by ``action``, crashes."""
    venv = make_venv(n_arenas=1, n_chasers=2, runner_policy="straight", scenario=_chaser_0_by_the_wall, seed=1)
    venv.reset()
    for step in range(1, 50):
        if not venv.step(action)[3][0]["alive"]:
            return step
    raise AssertionError("chaser_0 never reached the wall")


def test_same_seed_same_episodes_with_any_number_of_workers(make_venv):
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1, 1, size=(25, 4, 4)).astype(np.float32)
    runs = []
    for workers in (1, 2):
        venv = make_venv(n_arenas=2, n_workers=workers, n_chasers=2, runner_policy="random", seed=11, max_steps=20,
                         randomization="tello", latency="tello")
        trace = [venv.reset()]
        for a in actions:
            obs, rewards, dones, _ = venv.step(a)
            trace += [obs, rewards, dones.astype(float)]
        runs.append(trace)
        venv.close()
    for x, y in zip(*runs):
        np.testing.assert_array_equal(x, y)


def test_a_worker_reports_an_error_and_keeps_serving(make_venv):
    venv = make_venv(n_arenas=2, n_workers=2, n_chasers=1, seed=0)
    venv.reset()
    with pytest.raises(RuntimeError, match="no_such_attribute"):
        venv.get_attr("no_such_attribute", indices=[1])
    obs, *_ = venv.step(np.zeros((2, 4), dtype=np.float32))
    assert obs.shape == (2, 3) and venv.get_attr("_steps") == [1, 1]


@pytest.mark.parametrize("n_workers", [1, 2])
def test_a_refused_step_or_seed_leaves_every_arena_where_it_was_and_the_pipes_in_step(make_venv, n_workers):
    venv = make_venv(n_arenas=2, n_workers=n_workers, n_chasers=1, seed=0)
    venv.reset()
    venv.step(np.zeros((2, 4), dtype=np.float32))
    for bad, message in ((np.array([[0.0] * 4, [np.nan] * 4]), r"NaN or inf in entries \[1\]"),
                         (np.zeros((2, 4), dtype=bool), "must be numbers")):
        with pytest.raises(ValueError, match=message):
            venv.step(bad)
    assert venv.get_attr("_steps") == [1, 1]  # neither arena stepped
    with pytest.raises(ValueError, match="seed must be an integer"):
        venv.seed(-1)
    obs, *_ = venv.step(np.full((2, 4), 1e39))  # finite: clipped to full stick, as the game does
    assert obs.shape == (2, 3) and venv.get_attr("_steps") == [2, 2]


def test_replies_are_all_read_before_a_worker_s_error_is_raised(make_venv):
    venv = make_venv(n_arenas=2, n_workers=2, n_chasers=1, seed=0)
    venv.reset()
    venv._batches[0].send("reset", [-1])  # refused in the worker
    venv._batches[1].send("reset", [7])
    with pytest.raises(RuntimeError, match="chaser VecEnv worker failed"):
        venv._replies()
    obs, *_ = venv.step(np.zeros((2, 4), dtype=np.float32))  # the next reply is the step's, not the reset's
    assert obs.shape == (2, 3) and venv.get_attr("_steps") == [1, 1]


def _connected_clients():
    return sum(pybullet.isConnected(c) for c in range(256))


def test_a_failed_construction_leaves_no_simulator_behind():
    before = _connected_clients()
    for kwargs in ({"runner_policy": "pid"}, {"runner_policy": "pid", "n_workers": 2, "n_arenas": 2}):
        with pytest.raises(ValueError, match="plays"):
            ChaserVecEnv(**kwargs)
    assert _connected_clients() == before


def test_ppo_learns_on_it_across_processes(make_venv):
    venv = make_venv(n_arenas=2, n_workers=2, n_chasers=2, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=64)
    assert model.num_timesteps == 64
    assert any(not np.allclose(b.numpy(), a.detach().numpy()) for b, a in zip(before, model.policy.parameters()))


def test_bad_settings_raise(make_venv):
    for kwargs in ({"n_arenas": 0}, {"n_workers": 3, "n_arenas": 2}, {"n_chasers": 0}, {"vmax": -1.0},
                   {"scenario": "nowhere"}):
        with pytest.raises(ValueError):
            make_venv(**kwargs)
    venv = make_venv(n_arenas=1, n_chasers=2)
    venv.reset()
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 4)))


@pytest.mark.parametrize("env_id", ["pb_pursuit/RunnerNav-v0", "pb_pursuit/Runner-v0"])
def test_runner_envs_pass_sb3_check_env(env_id):
    env = gym.make(env_id).unwrapped
    try:
        check_env(env, warn=True)
    finally:
        env.close()
