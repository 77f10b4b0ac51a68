"""The game's rules with scripted placements, the observation layout, the API suites and the baselines."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker
from pettingzoo.test import parallel_api_test, parallel_seed_test

import pb_pursuit  # noqa: F401  (registers the Gymnasium ids)
from pb_pursuit import game, policies, pursuit_evasion_v0
from pb_pursuit.core.camera import Camera
from pb_pursuit.envs import pursuit_evasion
from pb_pursuit.game import Spawn


def placed(target, runner, chasers, yaws=None):
    chasers = np.asarray(chasers, dtype=float).reshape(-1, 3)
    spawn = Spawn(np.asarray(target, float), np.asarray(runner, float), chasers,
                  np.zeros(len(chasers) + 1) if yaws is None else np.asarray(yaws, float))
    return lambda rng, config: spawn


def run(env, actions_for, steps=1000):
    """Step until the episode ends; returns the last step's (rewards, terminations, truncations, infos) and
    the summed rewards."""
    totals = {a: 0.0 for a in env.agents}
    for _ in range(steps):
        _, rewards, terms, truncs, infos = env.step({a: actions_for(a) for a in env.agents})
        for a, r in rewards.items():
            totals[a] += r
        if not env.agents:
            return rewards, terms, truncs, infos, totals
    raise AssertionError("episode did not end")


def test_runner_next_to_the_target_reaches_it(make_game):
    env = make_game(n_chasers=1, scenario=placed([0, 0.6, 1], [0, 0, 1], [[-2, -2, 2]]))
    env.reset(seed=0)
    rewards, terms, _, infos, totals = run(env, lambda a: np.array([0, 1, 0, 0]) if a == "runner" else np.zeros(4))
    assert infos["runner"]["outcome"] == infos["chaser_0"]["outcome"] == "reached"
    assert all(terms.values())
    steps = env._steps
    assert rewards["runner"] == pytest.approx(-10 + 1000) and totals["runner"] == pytest.approx(1000 - 10 * steps)
    assert totals["chaser_0"] == pytest.approx(-10000)  # the chasers failed: their remaining step penalties too


def test_chaser_flown_into_the_runner_captures(make_game):
    env = make_game(n_chasers=2, scenario=placed([2, 2, 2], [0, 0, 1], [[0.8, 0, 1], [-2, -2, 2]]))
    env.reset(seed=0)
    rewards, _, _, infos, totals = run(env, lambda a: np.array([-1, 0, 0, 0]) if a == "chaser_0" else np.zeros(4))
    assert infos["runner"]["outcome"] == "captured"
    assert totals["runner"] == pytest.approx(-10000 - 1000)  # the remaining step penalties with the crash
    assert rewards["chaser_0"] == rewards["chaser_1"] == pytest.approx(-10 + 1000)


def test_runner_into_a_wall_crashes_and_the_chasers_win(make_game):
    env = make_game(n_chasers=1, scenario=placed([-2, -2, 2], [2.0, 0, 1], [[-2, 2, 2]]))
    env.reset(seed=0)
    rewards, _, _, infos, totals = run(env, lambda a: np.array([1, 0, 0, 0]) if a == "runner" else np.zeros(4))
    assert infos["runner"]["outcome"] == "runner_crash"
    assert totals["runner"] == pytest.approx(-11000) and rewards["chaser_0"] == pytest.approx(990)


def test_the_paper_literal_crash_costs_only_c2(make_game):
    env = make_game(n_chasers=1, crash_cost="paper", scenario=placed([-2, -2, 2], [2.0, 0, 1], [[-2, 2, 2]]))
    env.reset(seed=0)
    rewards, _, _, infos, totals = run(env, lambda a: np.array([1, 0, 0, 0]) if a == "runner" else np.zeros(4))
    assert infos["runner"]["outcome"] == "runner_crash"
    assert rewards["runner"] == pytest.approx(-1010) and totals["runner"] == pytest.approx(-1000 - 10 * env._steps)


def test_idle_episode_times_out_with_the_distance_term(make_game):
    env = make_game(n_chasers=1, max_steps=1000, scenario=placed([0, 2, 1], [0, -1, 1], [[2, 0, 2]]))
    env.reset(seed=0)
    rewards, terms, truncs, infos, totals = run(env, lambda a: np.zeros(4))
    assert infos["runner"]["outcome"] == "timeout" and all(truncs.values()) and not any(terms.values())
    d_end = np.linalg.norm(infos["runner"]["target"] - infos["runner"]["pos"])
    assert rewards["runner"] == pytest.approx(-10 + 1000 * (1 - d_end / 3.0))
    assert totals["chaser_0"] == pytest.approx(-10000)


def test_chaser_into_a_wall_pays_and_leaves_the_game(make_game):
    env = make_game(n_chasers=2, scenario=placed([-2, -2, 2], [0, 0, 1], [[2.0, 1.5, 1], [-2, 2, 2]]))
    env.reset(seed=0)
    for _ in range(200):
        _, rewards, terms, _, _ = env.step({a: np.array([1, 0, 0, 0]) if a == "chaser_0" else np.zeros(4)
                                            for a in env.agents})
        if terms.get("chaser_0"):
            break
    remaining = 1000 - env._steps  # the step penalties it would still have paid
    assert rewards["chaser_0"] == pytest.approx(-10 - 1000 - remaining * 10)
    assert rewards["runner"] == pytest.approx(-10)
    assert env.agents == ["runner", "chaser_1"]
    for _ in range(10):  # the motors spin down through their lag
        _, rewards, _, _, _ = env.step({a: np.zeros(4) for a in env.agents})
        assert "chaser_0" not in rewards
    assert np.all(env.sim.state.rpm[1] < 100)  # motors cut


@pytest.mark.parametrize("too_close", ["per_step", "per_approach"])
def test_too_close_penalty_per_step_as_the_paper_or_once_per_approach(make_game, too_close):
    env = make_game(n_chasers=2, too_close=too_close, scenario=placed([-2, -2, 2], [2, 2, 1], [[0, 0, 1], [0.6, 0, 1]]))
    env.reset(seed=0)
    paid = []
    for k in range(48):
        act = {a: np.zeros(4) for a in env.agents}
        act["chaser_1"] = np.array([-0.5 if k < 20 else 0.0, 0, 0, 0])
        _, rewards, _, _, _ = env.step(act)
        paid.append(rewards["chaser_0"])
    gap = np.linalg.norm(env.sim.state.pos[1] - env.sim.state.pos[2])
    assert 0.3 < gap < 0.5
    charged = [k for k, r in enumerate(paid) if r < -500]
    if too_close == "per_approach":
        assert len(charged) == 1 and paid[-1] == pytest.approx(-10)  # came within 0.5 m once, stayed there
    else:  # from the step it came within 0.5 m to the end, every step
        assert charged == list(range(charged[0], 48)) and 10 < len(charged) < 40
        assert paid[-1] == pytest.approx(-1010)


def test_observations_match_true_positions(make_game):
    env = make_game(n_chasers=2, frame="world", yaw_spawn="zero", action_dim=3)
    obs, infos = env.reset(seed=3)
    for _ in range(5):
        obs, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    p = {a: infos[a]["pos"] for a in env.agents}
    target = infos["runner"]["target"]
    expected_runner = np.concatenate([target - p["runner"], p["chaser_0"] - p["runner"], p["chaser_1"] - p["runner"]])
    assert obs["runner"] == pytest.approx(expected_runner, abs=1e-5)
    expected_c1 = np.concatenate([p["chaser_0"] - p["chaser_1"], p["runner"] - p["chaser_1"]])
    assert obs["chaser_1"] == pytest.approx(expected_c1, abs=1e-5)
    assert env.observation_space("runner").shape == (9,) and env.observation_space("chaser_0").shape == (6,)


def test_the_default_frame_is_each_drones_own_and_a_world_frame_must_show_the_heading(make_game):
    env = make_game(n_chasers=1, scenario=placed([0, 2, 1], [0, 0, 1], [[2, 0, 1]], yaws=[np.pi / 2, 0.0]))
    obs, _ = env.reset(seed=0)
    assert env.config.frame == "yaw" and obs["runner"][:3] == pytest.approx([2, 0, 0], abs=1e-4)
    for bad in ({"frame": "world"}, {"frame": "world", "yaw_spawn": "zero"}, {"frame": "world", "action_dim": 3}):
        with pytest.raises(ValueError, match="hides the heading"):
            pursuit_evasion_v0.parallel_env(**bad)
    env = make_game(n_chasers=1, frame="world", yaw_spawn="zero", action_dim=3)
    env.reset(seed=4)
    assert np.abs(env.sim_state.rpy[:, 2]).max() < 1e-9  # every drone starts facing +x: world and yaw frame agree
    with pytest.raises(NotImplementedError):  # PettingZoo's state() is a method this env does not offer, not a
        env.state()                            # SimState to call


def test_yaw_frame_history_and_velocity_options(make_game):
    env = make_game(n_chasers=1, frame="yaw", velocities=True, history=3,
                   scenario=placed([0, 2, 1], [0, 0, 1], [[2, 0, 1]], yaws=[np.pi / 2, 0.0]))
    obs, _ = env.reset(seed=0)
    assert obs["runner"].shape == (3 * 9,)
    newest = obs["runner"][-9:]
    assert newest[:3] == pytest.approx([2, 0, 0], abs=1e-4)  # the target straight ahead of a runner facing +y
    assert newest[3:6] == pytest.approx([0, -2, 0], abs=1e-4)  # the chaser to its right


def test_each_observation_stacks_the_true_frames_of_the_last_steps(make_game):
    env = make_game(n_chasers=2, velocities=True, history=3)
    layout = game.ObservationLayout(env.config)
    obs, _ = env.reset(seed=5)
    rng = np.random.default_rng(0)
    truth, shown = [], []
    for _ in range(6):
        state = env.sim_state
        truth.append(layout.frames(env.target, state.pos, state.vel, state.rpy[:, 2]))
        frames = np.stack(([truth[0]] * 2 + truth)[-3:], axis=1)  # (n, 3 frames, width), the first repeated
        for k, agent in enumerate(env.possible_agents):
            width = env.config.frame_width("runner" if k == 0 else "chaser")
            assert obs[agent] == pytest.approx(frames[k, :, :width].ravel(), abs=1e-5)
        shown.append((obs, {agent: value.copy() for agent, value in obs.items()}))
        obs, *_ = env.step({agent: rng.uniform(-1, 1, 4) for agent in env.agents})
    for returned, copy in shown:  # later steps never write into observations already handed out
        assert all(np.array_equal(returned[agent], copy[agent]) for agent in copy)
    env.close()


@pytest.mark.parametrize("settings", [dict(n_chasers=2), dict(n_chasers=3, too_close="per_step"),
                                      dict(n_chasers=0), dict(n_chasers=2, velocities=True, history=3),
                                      dict(n_chasers=2, chaser_existential="at_capture", max_steps=40),
                                      dict(n_chasers=2, too_close="per_step", max_steps=60,
                                           scenario=placed([-2, -2, 2], [2, 2, 1], [[0, 0, 1], [0.6, 0, 1]]))])
def test_a_quiet_step_in_one_call_returns_what_the_referee_and_the_layout_return(make_game, monkeypatch, settings):
    """The env's one compiled call for a step in which nothing happened (`game.quiet_step`) against the same
    episodes judged and observed call by call: the same observations, rewards, ends, infos and commands, bit for
    bit, and the quiet call made on most steps (so the comparison is not empty)."""
    quick, slow = make_game(**settings), make_game(**settings)
    calls = []
    monkeypatch.setattr(pursuit_evasion, "quiet_step", lambda *args: calls.append(1) or game.quiet_step(*args))
    steps = 0
    for seed in range(3):
        returned = [quick.reset(seed=seed), slow.reset(seed=seed)]
        slow._last_quiet_step = 0  # every step of this one through `Referee.judge` and `ObservationLayout`
        rng = np.random.default_rng(seed)
        while True:
            for a, b in zip(*returned):
                _assert_same(a, b)
            if not quick.agents:
                break
            actions = {agent: rng.uniform(-1.2, 1.2, 4) for agent in quick.agents}
            returned = [quick.step(actions), slow.step(actions)]
            np.testing.assert_array_equal(quick.commands, slow.commands)
            assert quick.agents == slow.agents
            steps += 1
    assert len(calls) > 0.9 * steps


def _assert_same(a, b):
    assert type(a) is type(b)
    if isinstance(a, dict):
        assert list(a) == list(b)
        for key in a:
            _assert_same(a[key], b[key])
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    else:
        assert a == b


def test_parallel_api_and_seed_tests():
    parallel_api_test(pursuit_evasion_v0.parallel_env(n_chasers=2, max_steps=60), num_cycles=80)
    parallel_seed_test(lambda: pursuit_evasion_v0.parallel_env(n_chasers=1, max_steps=30))


def test_gymnasium_check_env():
    small = Camera.overlooking(width=64, height=48)
    for env_id, kwargs in (("pb_pursuit/RunnerNav-v0", {}), ("pb_pursuit/Runner-v0", {"chaser_policy": "pid"})):
        env = gym.make(env_id, max_steps=50, render_mode="rgb_array", camera=small, **kwargs)
        # The full render check would also make the "human" variant from the spec, which needs a display:
        # check this env's own mode instead.
        check_env(env.unwrapped, skip_render_check=True)
        assert env_render_passive_checker(env.unwrapped).shape == (48, 64, 3)
        env.close()


@pytest.mark.parametrize("kwargs, match", [
    ({"n_chasers": -1}, "n_chasers"), ({"vmax": 0.0}, "vmax"), ({"scenario": "moon"}, "scenario"),
    ({"runner_vmax": -1.0}, "runner_vmax"), ({"action_dim": 2}, "action_dim"), ({"warp": 9}, "warp"),
])
def test_bad_settings_raise_at_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        pursuit_evasion_v0.parallel_env(**kwargs)


def straight_runner_outcomes(env_id, episodes=20, **kwargs):
    env = gym.make(env_id, frame="yaw", **kwargs)
    pi = policies.load("straight", role="runner", n_chasers=env.unwrapped.game.config.n_chasers)
    outcomes = []
    for seed in range(episodes):
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(pi.act(obs[None])[0])
            done = term or trunc
        outcomes.append(info["outcome"])
    env.close()
    return outcomes


def test_straight_runner_alone_reaches_the_target():
    assert straight_runner_outcomes("pb_pursuit/RunnerNav-v0").count("reached") >= 19


def test_pid_chasers_catch_a_straight_runner_sometimes():
    outcomes = straight_runner_outcomes("pb_pursuit/Runner-v0", chaser_policy="pid")
    assert 0 < outcomes.count("captured") < 20 and outcomes.count("reached") > 0


def test_apf_runner_turns_away_from_a_close_chaser():
    apf = policies.load("apf", role="runner", n_chasers=1)
    free = apf.act([[3.0, 0, 0, 0, 2.0, 0]])[0]
    near = apf.act([[3.0, 0, 0, 0.3, 0.0, 0]])[0]  # a chaser 0.3 m ahead, between runner and target
    assert free[0] == pytest.approx(1.0) and near[0] < 0
    with pytest.raises(ValueError, match="plays"):
        policies.load("pid", role="runner")


def test_paper_test_geometry_is_inside_the_room():
    cfg = game.GameConfig()
    spawn = game.paper_test_spawn(np.random.default_rng(0), cfg)
    # the paper's fixed test: target [1.0, 3.5, 0.5], runner [1.0, 0.0, 0.2]; only shifted, so 3.5 m apart (in y)
    offset = spawn.target - (game.PAPER_TEST_RUNNER + game.PAPER_TEST_SHIFT)
    assert offset == pytest.approx([0.0, 3.5, 0.3])
    runner = game.PAPER_TEST_RUNNER + game.PAPER_TEST_SHIFT
    assert np.linalg.norm(spawn.runner - runner) <= game.PAPER_TEST_NOISE + 1e-9
    assert cfg.arena.contains(spawn.target, 0.1) and cfg.arena.contains(spawn.runner, 0.1)


@pytest.mark.parametrize("n_chasers", [2, 3, 4])
def test_paper_test_chasers_start_spawn_separation_apart_from_everything(n_chasers):
    """A chaser redrawn away from the runner or the target was not checked against its teammates: with three
    chasers, seed 10707 put two of them 0.08 m apart, and both crashed on the first step."""
    cfg = game.GameConfig(n_chasers=n_chasers)
    closest = np.inf
    for seed in [10707] + list(range(2000)):
        spawn = game.paper_test_spawn(np.random.default_rng(seed), cfg)
        points = np.vstack([spawn.runner, spawn.target, spawn.chasers])
        gaps = np.linalg.norm(points[:, None] - points[None], axis=-1)[2:] + np.eye(len(points))[2:] * 1e9
        closest = min(closest, gaps.min())
    assert closest >= cfg.spawn_separation


def test_bad_actions_name_the_agent_and_change_nothing(make_game):
    env = make_game(n_chasers=2)
    env.reset(seed=0)
    good = {a: np.zeros(4, dtype=np.float32) for a in env.agents}
    for actions, error, match in (
        ({"runner": np.zeros(4), "chaser_0": np.zeros(4)}, ValueError, r"missing \['chaser_1'\]"),
        (dict(good, chaser_0=np.zeros(3)), ValueError, r"chaser_0 must have shape \(4,\)"),
        (dict(good, runner=["fast", 0, 0, 0]), ValueError, "runner must be 4 numbers"),
        (dict(good, chaser_1=np.array([np.nan, 0, 0, 0])), ValueError, r"NaN or inf in the action of \['chaser_1'\]"),
        (dict(good, runner=np.array([np.inf, 0, 0, 0])), ValueError, r"NaN or inf in the action of \['runner'\]"),
        (dict(good, chaser_9=np.zeros(4)), ValueError, r"not in the game: \['chaser_9'\]"),
        (dict(good, runner=np.array([0.5j, 0, 0, 0])), ValueError, "runner must be 4 numbers"),
        ([np.zeros(4)] * 3, TypeError, "actions must be a dict"),
    ):
        with pytest.raises(error, match=match):
            env.step(actions)
        assert env.sim.state.t == 0.0 and env.agents == env.possible_agents
        assert not env.commands.any()  # the commands the last step sent: none, still
    _, rewards, _, _, _ = env.step(dict(good, runner=np.array([5.0, 0, 0, 0])))  # out of range: clipped
    assert env.sim.state.t == pytest.approx(1 / 48) and set(rewards) == set(env.possible_agents)


def test_stepping_outside_an_episode_and_after_close_is_refused(make_game):
    env = make_game(n_chasers=0, max_steps=2)
    with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
        env.step({"runner": np.zeros(4)})
    with pytest.raises(ValueError, match="seed must be an integer >= 0, got -1"):
        env.reset(seed=-1)
    env.reset(seed=0)
    for _ in range(2):
        env.step({"runner": np.zeros(4)})
    t = env.sim.state.t
    with pytest.raises(RuntimeError, match="the episode has ended"):
        env.step({})
    assert env.sim.state.t == t  # nothing was flown
    env.close()
    for call in (lambda: env.step({"runner": np.zeros(4)}), lambda: env.reset(seed=1), env.render):
        with pytest.raises(RuntimeError, match="the env is closed"):
            call()
    env = make_game(n_chasers=2)
    env.reset(seed=0)
    env.close()  # in the middle of an episode
    with pytest.raises(RuntimeError, match="the env is closed"):
        env.step({agent: np.zeros(4) for agent in env.possible_agents})


def test_yaw_frames_need_the_yaws():
    layout = game.ObservationLayout(game.GameConfig(n_chasers=1, frame="yaw"))
    with pytest.raises(ValueError, match="yaws"):
        layout.frames(np.zeros(3), np.ones((2, 3)), np.zeros((2, 3)))


def test_runnernav_refuses_chasers():
    with pytest.raises(ValueError, match="Runner-v0"):
        gym.make("pb_pursuit/RunnerNav-v0", n_chasers=2)
