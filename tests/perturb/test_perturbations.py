"""Randomisation and latency reach the physics through every env, and the ground truth stays true."""
import gymnasium as gym
import numpy as np
import pytest
import yaml

from pb_pursuit import TelloParams, pursuit_evasion_v0
from pb_pursuit.core.params import GRAVITY
from pb_pursuit.envs.chaser_vec_env import ChaserVecEnv
from pb_pursuit.envs.wrappers import domain_randomization, latency_injection

NOMINAL = TelloParams.from_urdf()


def _hover_rpm(env, steps=48):
    idle = {agent: np.zeros(4, dtype=np.float32) for agent in env.agents}
    for _ in range(steps):
        env.step(idle)
    return float(env.sim.state.rpm[0].mean())


def test_a_heavier_drone_needs_more_rpm_to_hover(make_game):
    light = make_game(n_chasers=0)
    heavy = make_game(n_chasers=0, randomization={"mass": {"range": [0.11, 0.11]}})
    light.reset(seed=0)
    _, infos = heavy.reset(seed=0)
    assert infos["runner"]["params"]["mass"] == pytest.approx(0.11)
    start = heavy.sim.state.pos[0].copy()
    expected = np.sqrt(0.11 * GRAVITY / (4 * NOMINAL.kf))
    assert _hover_rpm(heavy) == pytest.approx(expected, rel=0.01)
    assert _hover_rpm(light) == pytest.approx(NOMINAL.hover_rpm, rel=0.01)
    assert np.linalg.norm(heavy.sim.state.pos[0] - start) < 0.03  # it still holds its place


def test_a_weaker_propeller_needs_more_rpm_and_every_draw_reaches_the_simulator(make_game):
    env = make_game(n_chasers=1, randomization={"kf": {"range": [8.0e-10, 8.0e-10]}, "motor_tau": {"rel": 0.3},
                                                "drag": {"rel": 0.3}, "vel_tau": {"rel": 0.2}})
    _, infos = env.reset(seed=1)
    assert _hover_rpm(env) == pytest.approx(np.sqrt(NOMINAL.mass * GRAVITY / (4 * 8.0e-10)), rel=0.01)
    for agent, prm in zip(env.possible_agents, env.sim.params):
        for field, value in infos[agent]["params"].items():
            assert getattr(prm, field) == value, field
    rows = env.sim._param_rows  # what the compiled kernel reads
    from pb_pursuit.core.params import COLUMNS
    np.testing.assert_allclose(rows[:, COLUMNS["motor_tau"]], [infos[a]["params"]["motor_tau"] for a in env.agents])


def test_same_seed_same_draws_and_each_drone_its_own(make_game):
    a, b = (make_game(n_chasers=2, randomization="tello") for _ in range(2))
    _, infos_a = a.reset(seed=4)
    _, infos_b = b.reset(seed=4)
    assert [infos_a[k]["params"] for k in a.agents] == [infos_b[k]["params"] for k in b.agents]
    assert infos_a["runner"]["params"]["mass"] != infos_a["chaser_0"]["params"]["mass"]
    assert [prm.mass for prm in a.sim.params] == [infos_a[k]["params"]["mass"] for k in a.agents]
    _, infos_c = a.reset(seed=5)
    assert infos_c["runner"]["params"] != infos_a["runner"]["params"]


def test_noise_and_delay_touch_observations_never_infos(make_game):
    env = make_game(n_chasers=1, randomization={"obs_noise": {"range": [0.01, 0.01]}}, latency={"obs_delay": 0.05},
                    frame="world", yaw_spawn="zero", action_dim=3)
    obs, infos = env.reset(seed=1)
    for _ in range(10):
        obs, _, _, _, infos = env.step({a: np.array([0.5, 0.0, 0.0], dtype=np.float32) for a in env.agents})
    truth = env.sim.state.pos
    np.testing.assert_array_equal(infos["runner"]["pos"], truth[0])
    np.testing.assert_array_equal(infos["chaser_0"]["pos"], truth[1])
    exact = np.concatenate([env.target - truth[0], truth[1] - truth[0]])
    assert 0.005 < np.abs(obs["runner"] - exact).max() < 0.2


def test_a_100ms_observation_delay_makes_observations_lag_the_truth_by_100ms(make_game):
    env = make_game(n_chasers=0, latency={"obs_delay": 0.1}, frame="world", yaw_spawn="zero", action_dim=3)
    env.reset(seed=2)
    seen, truth = [], []
    for _ in range(40):
        obs, _, _, _, infos = env.step({"runner": np.array([1.0, 0.0, 0.0], dtype=np.float32)})
        seen.append(env.target - obs["runner"].astype(float))  # the runner's position as observed
        truth.append(infos["runner"]["pos"])
    seen, truth = np.array(seen), np.array(truth)
    t = np.arange(1, 41) / 48
    # where along its true path was the runner when it was where it is observed to be?
    along = truth[-1] - truth[0]
    along /= np.linalg.norm(along)
    observed_time = np.interp(seen[-10:] @ along, truth @ along, t)
    np.testing.assert_allclose(t[-10:] - observed_time, 0.1, atol=2e-3)


def test_with_every_command_dropped_the_runner_hovers():
    env = gym.make("pb_pursuit/RunnerNav-v0", latency={"drop_prob": 1.0})
    try:
        _, info = env.reset(seed=3)
        start = info["pos"]
        for _ in range(48):
            _, _, _, _, info = env.step(np.array([1.0, 1.0, 1.0, 1.0], dtype=np.float32))
        assert np.linalg.norm(info["pos"] - start) < 0.02
    finally:
        env.close()


def test_an_action_delay_through_the_env_shifts_the_response(make_game):
    def speed_trace(latency):
        env = make_game(n_chasers=0, latency=latency)
        env.reset(seed=0)
        trace = []
        for _ in range(30):
            env.step({"runner": np.array([0.8, 0.0, 0.0, 0.0], dtype=np.float32)})
            trace.append(np.linalg.norm(env.sim.state.vel[0, :2]))
        return np.array(trace)

    prompt, delayed = speed_trace(None), speed_trace({"action_delay": 0.1})
    crossing = [np.interp(0.4, trace, np.arange(1, 31)) for trace in (prompt, delayed)]
    assert crossing[1] - crossing[0] == pytest.approx(4.8, abs=0.3)


def test_action_repeat_flies_k_control_steps_per_env_step(make_game):
    env = make_game(n_chasers=0, max_steps=10, latency={"action_repeat": 2})
    env.reset(seed=0)
    _, rewards, _, truncations, _ = env.step({"runner": np.zeros(4, dtype=np.float32)})
    assert env.sim.state.t == pytest.approx(2 / 48)
    assert rewards["runner"] == pytest.approx(2 * env.config.step_penalty) and env.config.step_penalty < 0
    steps = 1
    while not truncations["runner"]:
        _, rewards, _, truncations, infos = env.step({"runner": np.zeros(4, dtype=np.float32)})
        steps += 1
    assert steps == 5 and infos["runner"]["outcome"] == "timeout"


def test_gusts_push_the_drones(make_game):
    calm = make_game(n_chasers=0)
    gusty = make_game(n_chasers=0, randomization={"gust": {"range": [0.05, 0.05]}})
    paths = []
    for env in (calm, gusty):
        env.reset(seed=6)
        for _ in range(96):
            env.step({"runner": np.zeros(4, dtype=np.float32)})
        paths.append(env.sim.state.pos[0])
    assert np.linalg.norm(paths[1] - paths[0]) > 0.01


def test_the_wrappers_work_on_all_three_kinds_of_env():
    gym_env = domain_randomization(gym.make("pb_pursuit/Runner-v0"), {"mass": {"range": [0.1, 0.1]}})
    gym_env = latency_injection(gym_env, {"action_repeat": 3})
    game = domain_randomization(pursuit_evasion_v0.parallel_env(), {"kf": {"rel": 0.1}})
    venv = latency_injection(ChaserVecEnv(n_arenas=2, n_chasers=1), {"action_repeat": 2})
    try:
        _, info = gym_env.reset(seed=0)
        gym_env.step(gym_env.action_space.sample())
        assert info["params"]["mass"] == 0.1 and gym_env.unwrapped.sim.state.t == pytest.approx(3 / 48)
        _, infos = game.reset(seed=0)
        assert infos["chaser_1"]["params"]["kf"] != NOMINAL.kf
        venv.reset()
        venv.step(np.zeros((2, 4), dtype=np.float32))
        assert [s.t for s in venv.get_attr("sim_state")] == [pytest.approx(2 / 48)] * 2
    finally:
        for env in (gym_env, game, venv):
            env.close()


@pytest.mark.parametrize("kwargs, match", [
    ({"randomization": {"mas": {"rel": 0.2}}}, "unknown randomization"),
    ({"randomization": {"mass": {"range": [0.2, 0.1]}}}, "inverted"),
    ({"latency": {"drop_prob": 2.0}}, "drop_prob"),
    ({"latency": {"action_delay": -1.0}}, "action_delay"),
])
def test_bad_values_raise_when_the_env_is_made(kwargs, match):
    with pytest.raises(ValueError, match=match):
        pursuit_evasion_v0.parallel_env(**kwargs)
    with pytest.raises(ValueError, match=match):
        gym.make("pb_pursuit/Runner-v0", **kwargs)


def _calibration_yaml(tmp_path, vel_tau_xy=0.5, action_delay=0.08):
    path = tmp_path / "tello.yaml"
    path.write_text(yaml.safe_dump({
        "params": {"vel_tau_xy": vel_tau_xy, "vel_gain_xy": 0.9}, "action_delay": action_delay,
        "dead_time": {}, "simulator_lag": {}, "fit": {}, "log": "flight.csv", "drone": "tello-1",
        "date": "2026-12-13"}))
    return path


def test_a_calibration_is_the_centre_of_the_tello_presets(tmp_path, make_game):
    path = _calibration_yaml(tmp_path)
    env = make_game(n_chasers=1, params=path, randomization="tello", latency={"preset": "tello", "calibration": path})
    taus = []
    for seed in range(10):
        _, infos = env.reset(seed=seed)
        taus += [infos[a]["params"]["vel_tau_xy"] for a in env.agents]
    assert 0.5 * 0.8 <= min(taus) and max(taus) <= 0.5 * 1.2 and abs(np.mean(taus) / 0.5 - 1) < 0.08
    assert env.perturbations.latency.action_delay == 0.08
    assert all(prm.vel_gain_xy != NOMINAL.vel_gain_xy for prm in env.sim.params)
    with pytest.raises(ValueError, match="params"):
        pursuit_evasion_v0.parallel_env(params=3.0)


def test_the_chaser_vecenv_reports_the_draws():
    venv = ChaserVecEnv(n_arenas=1, n_chasers=2, randomization={"mass": {"rel": 0.2}}, seed=0)
    try:
        venv.reset()
        _, _, _, infos = venv.step(np.zeros((2, 4), dtype=np.float32))
        masses = [info["params"]["mass"] for info in infos]
        assert masses == [prm.mass for prm in venv.get_attr("sim")[0].params[1:]] and masses[0] != masses[1]
    finally:
        venv.close()


def test_new_settings_wait_for_the_next_reset(make_game):
    env = make_game(n_chasers=0, randomization={"mass": {"range": [0.11, 0.11]}})
    env.reset(seed=0)
    latency_injection(env, {"obs_delay": 0.05, "action_repeat": 2})  # mid-episode: this one keeps its settings
    domain_randomization(env, "none")
    _, _, _, _, infos = env.step({"runner": np.zeros(4, dtype=np.float32)})
    assert env.sim.state.t == pytest.approx(1 / 48) and infos["runner"]["params"]["mass"] == pytest.approx(0.11)
    _, infos = env.reset(seed=0)
    assert "params" not in infos["runner"] and env.sim.params[0].mass == NOMINAL.mass  # back to nominal
    env.step({"runner": np.zeros(4, dtype=np.float32)})
    assert env.sim.state.t == pytest.approx(2 / 48)  # the latency wrapper took effect with the reset too
    assert env.metadata["render_fps"] == 24


def test_the_runner_envs_frame_rate_follows_a_new_action_repeat():
    import gymnasium as gym

    import pb_pursuit  # noqa: F401  (registers the envs)

    env = gym.make("pb_pursuit/RunnerNav-v0")
    try:
        latency_injection(env, {"action_repeat": 4})
        assert env.metadata["render_fps"] == 48  # the episode under way (none yet) keeps its rate
        env.reset(seed=0)
        assert env.metadata["render_fps"] == env.unwrapped.metadata["render_fps"] == 12  # a video plays at 1x
    finally:
        env.close()


def test_a_drawn_vmax_is_the_speed_of_a_full_action(make_game):
    speeds = []
    for vmax in (0.5, 1.5):
        env = make_game(n_chasers=0, randomization={"vmax": {"range": [vmax, vmax]}}, scenario=_runner_at_origin)
        env.reset(seed=0)
        for _ in range(96):
            env.step({"runner": np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32)})
        speeds.append(np.linalg.norm(env.sim.state.vel[0]))
    assert speeds[0] == pytest.approx(0.5 * NOMINAL.vel_gain_xy, rel=0.08)
    assert speeds[1] == pytest.approx(1.5 * NOMINAL.vel_gain_xy, rel=0.08)


def _runner_at_origin(rng, config):
    from pb_pursuit.game import Spawn

    edge = config.arena.size[0] / 2
    return Spawn(target=np.array([edge - 0.3, 2.0, 0.1]), runner=np.array([-edge + 0.4, 0.0, 1.0]),
                 chasers=np.array([[edge - 0.3, 0.0, 1.5], [-1.5, -1.5, 1.5]])[:config.n_chasers],
                 yaws=np.zeros(config.n_drones))


def test_a_chaser_crashing_inside_an_action_repeat_leaves_the_game(make_game):
    env = make_game(n_chasers=2, scenario=_runner_at_origin, latency={"action_repeat": 4})
    env.reset(seed=0)
    into_wall = {"runner": np.zeros(4, dtype=np.float32), "chaser_0": np.array([1.0, 0, 0, 0], dtype=np.float32),
                 "chaser_1": np.zeros(4, dtype=np.float32)}
    for _ in range(20):
        _, rewards, terminations, _, _ = env.step({a: into_wall[a] for a in env.agents})
        if terminations.get("chaser_0"):
            break
    assert terminations["chaser_0"] and not terminations["runner"]
    assert rewards["chaser_0"] <= -env.config.c2 and env.agents == ["runner", "chaser_1"]
    assert env.sim_state.t == pytest.approx(env._steps / 48)


def test_a_rejected_action_draws_nothing(make_game):
    a, b = (make_game(n_chasers=0, randomization={"gust": {"range": [0.05, 0.05]}}) for _ in range(2))
    a.reset(seed=9)
    b.reset(seed=9)
    with pytest.raises(ValueError, match="NaN"):
        a.step({"runner": np.array([np.nan, 0, 0, 0], dtype=np.float32)})
    for env in (a, b):
        for _ in range(30):
            env.step({"runner": np.zeros(4, dtype=np.float32)})
    np.testing.assert_array_equal(a.sim.state.pos, b.sim.state.pos)
