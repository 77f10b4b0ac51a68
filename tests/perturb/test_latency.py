"""Latency building blocks: command delay and drops at substep resolution, stale observations, bad settings."""
import numpy as np
import pytest

from pb_pursuit.perturb.latency import CommandLink, Latency, StaleObservations


def test_commands_arrive_after_their_delay_per_drone():
    link = CommandLink(delays=[0, 3], drop_prob=0.0, rng=np.random.default_rng(0), width=1)
    link.send([[1.0], [1.0]], t=0)
    link.send([[2.0], [2.0]], t=2)
    seen = [link.current(t).ravel().tolist() for t in range(7)]
    assert seen == [[1, 0], [1, 0], [2, 0], [2, 1], [2, 1], [2, 2], [2, 2]]


def test_a_lost_command_leaves_the_last_one_in_force():
    link = CommandLink(delays=[1], drop_prob=1.0, rng=np.random.default_rng(0), width=1)
    link.send([[5.0]], t=0)
    assert link.current(10).ravel().tolist() == [0.0]  # nothing ever arrived: hover
    link.drop_prob = 0.0
    link.send([[3.0]], t=10)
    link.drop_prob = 1.0
    link.send([[7.0]], t=11)
    assert [link.current(t)[0, 0] for t in (10, 11, 12, 40)] == [0.0, 3.0, 3.0, 3.0]


def test_drop_rate_matches_the_probability():
    link = CommandLink(delays=np.zeros(2000, dtype=int), drop_prob=0.25, rng=np.random.default_rng(1), width=1)
    link.send(np.ones((2000, 1)), t=0)
    assert abs(np.mean(link.current(0) == 0.0) - 0.25) < 0.03


def test_stale_observations_lag_the_truth_by_the_delay_interpolated():
    stale = StaleObservations(delay=0.1, ctrl_hz=48)
    stale.reset(0.0, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1))
    for k in range(1, 30):
        t = k / 48
        stale.push(t, np.array([[t, 0.0, 0.0]]), np.zeros((1, 3)), np.array([3.1 + t]))
    pos, _, yaw = stale.observe()
    assert pos[0, 0] == pytest.approx(29 / 48 - 0.1, abs=1e-12)
    # yaw crossed +-pi on the way: interpolation follows the short arc and wraps
    expected = (3.1 + 29 / 48 - 0.1 + np.pi) % (2 * np.pi) - np.pi
    assert yaw[0] == pytest.approx(expected, abs=1e-9)


def test_the_delay_is_quantised_to_substeps_with_jitter_per_drone():
    latency = Latency(action_delay=0.1, action_jitter=0.02)
    delays = latency.sample_delays(np.random.default_rng(0), 500, pyb_hz=240)
    assert delays.min() >= round(0.08 * 240) and delays.max() <= round(0.12 * 240)
    assert len(np.unique(delays)) > 5
    assert (Latency(action_delay=0.1).sample_delays(np.random.default_rng(0), 3, 240) == 24).all()


def test_presets_and_specs():
    assert Latency.from_spec(None) == Latency.from_spec("none") == Latency()
    tello = Latency.from_spec("tello")
    assert 0 < tello.action_delay < 0.2 and 0 < tello.drop_prob < 0.1
    assert Latency.from_spec({"preset": "tello", "drop_prob": 0.0}).action_delay == tello.action_delay


@pytest.mark.parametrize("spec, match", [
    ({"action_delay": -0.1}, "action_delay"),
    ({"drop_prob": 1.5}, "drop_prob"),
    ({"action_repeat": 0}, "action_repeat"),
    ({"action_repeat": 1.5}, "action_repeat"),
    ({"action_delay": 0.01, "action_jitter": 0.02}, "action_jitter"),
    ({"obs_dealy": 0.1}, "unknown latency"),
    ({"preset": "wifi"}, "preset"),
    ("fast", "presets"),
])
def test_bad_latency_raises(spec, match):
    with pytest.raises(ValueError, match=match):
        Latency.from_spec(spec)


def _velocity_trace(make_sim, link, steps=48):
    sim = make_sim(1, physics="pyb")
    sim.set_command_link(link)
    sim.reset([[0.0, 0.0, 1.0]])
    trace = []
    for _ in range(steps):
        sim.step([[0.8, 0.0, 0.0, 0.0]])
        trace.append(sim.state.vel[0, 0])
    return np.array(trace)


def _crossing(trace, level, ctrl_hz=48):
    k = int(np.argmax(trace >= level))
    return (k + (level - trace[k - 1]) / (trace[k] - trace[k - 1])) / ctrl_hz  # interpolated, seconds


def test_a_100ms_action_delay_shifts_the_step_response_by_4_8_control_steps(make_sim):
    prompt = _velocity_trace(make_sim, None)
    delayed = _velocity_trace(make_sim, CommandLink([24], 0.0, np.random.default_rng(0)))  # 24 substeps = 0.1 s
    shift = (_crossing(delayed, 0.4) - _crossing(prompt, 0.4)) * 48
    assert shift == pytest.approx(4.8, abs=0.25)


def test_with_every_command_lost_the_drone_hovers(make_sim):
    sim = make_sim(1)
    sim.set_command_link(CommandLink([0], 1.0, np.random.default_rng(0)))
    sim.reset([[0.0, 0.0, 1.0]])
    for _ in range(96):
        sim.step([[1.0, -1.0, 0.5, 1.0]])
    assert np.linalg.norm(sim.state.pos[0] - [0.0, 0.0, 1.0]) < 0.02
    assert abs(sim.state.rpy[0, 2]) < 0.01


@pytest.mark.parametrize("name", ["action_delay", "obs_delay"])
def test_delays_beyond_ten_seconds_are_refused(name):
    with pytest.raises(ValueError, match=f"latency {name} must be at most 10.0 s"):
        Latency.from_spec({name: 10_000.0})
    assert getattr(Latency.from_spec({name: 10.0}), name) == 10.0
