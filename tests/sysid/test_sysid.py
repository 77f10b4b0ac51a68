"""System identification: the flight-log format, the FOPDT fit, `calibrate` recovering the parameters of logs
flown by the real Simulator with known gains, time constants and command latency, and the calibration fed back
into the simulator (its URDF, its parameters, its latency through an env's CommandLink) reproducing the log."""
import json
import math
import re

import numpy as np
import pytest
import yaml

from pb_pursuit import Simulator, TelloParams, sysid
from pb_pursuit.cli import main
from pb_pursuit.common.assets import urdf_path
from pb_pursuit.perturb.latency import Latency
from pb_pursuit.perturb.perturbations import Perturbations
from pb_pursuit.sysid import flight_log

LOG_HZ, SIM_HZ = 48, 240  # the runner logs and commands at 48 Hz; the simulator takes commands every substep


def fly_log(params, delay_s, axes=(0, 1, 2, 3), seconds_per_axis=6.0, noise=0.003, seed=0):
    """A flight log of the Simulator flying random steps on each axis in turn, logged at LOG_HZ like a runner:
    each row holds the pose read and the command sent at that tick; the drone receives each command delay_s
    later (to the substep), and the logged poses carry mocap noise (noise m, noise rad of yaw)."""
    rng = np.random.default_rng(seed)
    latency = [np.zeros(4)] * int(round(delay_s * SIM_HZ))
    t, cmds, pos, quat = [], [], [], []
    with Simulator(1, pyb_hz=SIM_HZ, ctrl_hz=SIM_HZ, params=params) as sim:
        sim.reset([[0.0, 0.0, 1.5]])
        for axis in axes:
            cmd, hold = np.zeros(4), 0
            for _ in range(int(seconds_per_axis * LOG_HZ)):
                state = sim.state
                if hold == 0:
                    cmd, hold = np.zeros(4), int(rng.integers(int(0.6 * LOG_HZ), int(1.5 * LOG_HZ)))
                    cmd[axis] = rng.uniform(-0.6, 0.6) * (1.5 if axis == 3 else 1.0)
                    offset = state.pos[0, axis] - (0.0, 0.0, 1.5)[axis] if axis < 3 else 0.0
                    if abs(offset) > 0.8:  # head back to the middle of the room
                        cmd[axis] = -math.copysign(abs(cmd[axis]), offset)
                hold -= 1
                t.append(state.t)
                cmds.append(cmd.copy())
                pos.append(state.pos[0])
                quat.append(state.quat[0])
                for _ in range(SIM_HZ // LOG_HZ):
                    latency.append(cmd.copy())
                    sim.step(latency.pop(0)[None])
    yaw_noise = rng.normal(0.0, noise, len(t))
    turn = np.column_stack([np.zeros((len(t), 2)), np.sin(yaw_noise / 2), np.cos(yaw_noise / 2)])
    cmds = np.array(cmds)
    return flight_log.make_log(
        t, flight_log.rc_from_velocity(cmds, params.vmax, params.yaw_rate_max), cmds,
        np.array(pos) + rng.normal(0.0, noise, (len(t), 3)), _quat_multiply(turn, np.array(quat)), drone="tello-1")


def replay_log(flight, params, latency, seed=0):
    """Fly a log's commands again as fly_log flew them (each held for its row, at SIM_HZ, from the same
    hover), through the perturbations a game env applies: the drone receives them through the CommandLink
    with the delays ``latency`` draws. Logged at the log's rows, without mocap noise."""
    perturbations = Perturbations(None, latency, [params], pyb_hz=SIM_HZ, ctrl_hz=SIM_HZ)
    perturbations.seed(seed)
    pos, quat = [], []
    with Simulator(1, pyb_hz=SIM_HZ, ctrl_hz=SIM_HZ, params=params) as sim:
        perturbations.begin(sim)
        sim.reset([[0.0, 0.0, 1.5]])
        for cmd in flight.cmd:
            state = sim.state
            pos.append(state.pos[0])
            quat.append(state.quat[0])
            for _ in range(SIM_HZ // LOG_HZ):
                sim.step(cmd[None])
    return flight_log.make_log(flight.t, flight.rc, flight.cmd, np.array(pos), np.array(quat))


def _quat_multiply(a, b):
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.column_stack([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


@pytest.fixture(scope="module")
def tello():
    return TelloParams.from_urdf()


# ------------------------------------------------------------------------------------------------ the log format
def _small_log(n=10, drone="7"):
    t = np.arange(n) / LOG_HZ + 12.5
    cmd = np.column_stack([np.linspace(-1, 1, n), np.full(n, 0.25), np.zeros(n), np.full(n, -0.5)])
    pos = np.column_stack([np.linspace(0, 1, n), np.zeros(n), np.full(n, 1.2)])
    quat = np.tile([0.0, 0.0, math.sin(0.3), math.cos(0.3)], (n, 1))
    return flight_log.make_log(t, flight_log.rc_from_velocity(cmd, 1.0, 1.75), cmd, pos, quat, drone=drone)


def test_log_round_trip_is_exact_and_atomic(tmp_path):
    original = _small_log()
    path = flight_log.write_log(tmp_path / "logs" / "flight.csv", original)
    assert [p.name for p in path.parent.iterdir()] == ["flight.csv"]
    assert path.read_text().splitlines()[0] == ",".join(flight_log.COLUMNS)
    back = flight_log.read_log(path)
    for name in ("t", "rc", "cmd", "pos", "quat"):
        assert np.array_equal(getattr(back, name), getattr(original, name)), name
    assert back.drones == ["7"] and back.rc.dtype.kind == "i"


def test_extra_columns_and_column_order_do_not_matter(tmp_path):
    path = flight_log.write_log(tmp_path / "flight.csv", _small_log())
    lines = path.read_text().splitlines()
    rows = [line.split(",") for line in lines]
    shuffled = [list(reversed(row)) + ["3.9"] for row in rows]
    shuffled[0][-1] = "battery_v"
    path.write_text("\n".join(",".join(row) for row in shuffled) + "\n")
    assert np.array_equal(flight_log.read_log(path).pos, _small_log().pos)


def test_rc_sticks_follow_the_tello_sdk_signs():
    cmd = [[1.0, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, -0.25, 0], [0, 0, 0, 1.75], [3.0, 0, 0, -9.0]]
    assert flight_log.rc_from_velocity(cmd, vmax=1.0, yaw_rate_max=1.75).tolist() == [
        [0, 100, 0, 0],  # forward is b > 0
        [-50, 0, 0, 0],  # left is a < 0 (a is roll to the right)
        [0, 0, -25, 0],  # down is c < 0
        [0, 0, 0, -100],  # counter-clockwise yaw (Z up) is d < 0 (d is clockwise)
        [0, 100, 0, 100],  # clipped at full stick
    ]
    with pytest.raises(ValueError, match="vmax"):
        flight_log.rc_from_velocity(cmd, vmax=0.0, yaw_rate_max=1.0)


def _rewrite(path, line, column, value):
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[line - 1].split(",")
    cells[header.index(column)] = value
    lines[line - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("line, column, value, match", [
    (5, "x", "nan", r"column 'x', line 5: nan is not a finite number"),
    (4, "qw", "", r"column 'qw', line 4: '' is not a number"),
    (6, "t", "12.5", r"column 't', line 6: time 12.5 is not after .*line 5.* t must increase strictly"),
    (3, "rc_b", "140", r"column 'rc_b', line 3: 140 is outside the Tello rc range"),
    (3, "rc_d", "2.5", r"column 'rc_d', line 3: '2.5' is not an integer"),
    (7, "qz", "0.9", r"line 7: the quaternion .* is not unit length"),
])
def test_bad_rows_are_named_by_column_and_line(tmp_path, line, column, value, match):
    path = flight_log.write_log(tmp_path / "flight.csv", _small_log())
    _rewrite(path, line, column, value)
    with pytest.raises(ValueError, match=match):
        flight_log.read_log(path)


def test_missing_columns_empty_files_and_ambiguous_drones_are_refused(tmp_path):
    path = flight_log.write_log(tmp_path / "flight.csv", _small_log())
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    drop = [header.index("cmd_vz"), header.index("qw")]
    path.write_text("\n".join(",".join(c for i, c in enumerate(l.split(",")) if i not in drop) for l in lines))
    with pytest.raises(ValueError, match=r"lacks the column\(s\) cmd_vz, qw"):
        flight_log.read_log(path)
    for empty in ("", "\n", " ,\n"):
        path.write_text(empty)
        with pytest.raises(ValueError, match="is empty"):
            flight_log.read_log(path)
    with pytest.raises(ValueError, match="does not exist"):
        flight_log.read_log(tmp_path / "nope.csv")
    a, b = _small_log(drone="a"), _small_log(drone="b")
    both = flight_log.FlightLog(**{name: np.concatenate([getattr(a, name), getattr(b, name)])
                                   for name in ("t", "drone", "rc", "cmd", "pos", "quat")})
    assert both.drones == ["a", "b"] and np.array_equal(both.of_drone("b").pos, b.pos)
    with pytest.raises(ValueError, match=r"drone must be given: the log holds drones \['a', 'b'\]"):
        sysid.calibrate(both)
    with pytest.raises(ValueError, match=r"drone 'c' is not in the log"):
        both.of_drone("c")


# ------------------------------------------------------------------------------------------------ the fit
@pytest.mark.parametrize("noise, rel, dead_time_tol", [(0.0, 0.01, 0.002), (0.003, 0.05, 0.5 / LOG_HZ)])
def test_fit_recovers_an_exact_fopdt_response(noise, rel, dead_time_tol):
    """A drone that is exactly FOPDT on every axis, integrated finely (960 Hz) and logged at 48 Hz, with
    ``noise`` m and rad of mocap noise, yawing all the while so that the yaw-frame rotation matters."""
    truth = {"forward": (0.85, 0.4, 0.09), "left": (1.1, 0.25, 0.06), "up": (0.7, 0.5, 0.125),
             "yaw_rate": (0.9, 0.15, 0.03)}  # gain, tau [s], dead time [s]
    rng = np.random.default_rng(1)
    fine_hz, seconds = 20 * LOG_HZ, 24.0
    ticks = np.arange(int(seconds * LOG_HZ))
    cmd = np.repeat(rng.uniform(-0.6, 0.6, (len(ticks) // 40 + 1, 4)), 40, axis=0)[:len(ticks)]
    cmd[:, 3] += 0.4  # keep turning
    t = np.arange(int(seconds * fine_hz)) / fine_hz
    sent = np.repeat(cmd, fine_hz // LOG_HZ, axis=0)
    response = np.zeros((len(t), 4))
    for a, name in enumerate(sysid.AXES):
        gain, tau, delay = truth[name]
        received = np.vstack([np.zeros((round(delay * fine_hz), 4)), sent])[:len(t), a]
        decay = math.exp(-1 / (tau * fine_hz))
        for k in range(1, len(t)):  # exact for a command held over each fine step
            response[k, a] = decay * response[k - 1, a] + (1 - decay) * gain * received[k - 1]

    def integral(rate):
        steps = np.cumsum(rate[1:] + rate[:-1], axis=0) / (2 * fine_hz)  # trapezoids
        return np.concatenate([np.zeros((1,) + rate.shape[1:]), steps])

    yaw = integral(response[:, 3])
    world_v = np.column_stack([np.cos(yaw) * response[:, 0] - np.sin(yaw) * response[:, 1],
                               np.sin(yaw) * response[:, 0] + np.cos(yaw) * response[:, 1], response[:, 2]])
    pos = integral(world_v)
    at = ticks * (fine_hz // LOG_HZ)
    noisy_yaw = yaw[at] + rng.normal(0, noise, len(at))
    quat = np.column_stack([np.zeros((len(at), 2)), np.sin(noisy_yaw / 2), np.cos(noisy_yaw / 2)])
    noisy_pos = pos[at] + rng.normal(0, noise, (len(at), 3))
    flight = flight_log.make_log(t[at], np.zeros((len(at), 4), dtype=int), cmd, noisy_pos, quat)
    fits = sysid.fit_log(sysid.measure_response(flight))
    for name, (gain, tau, delay) in truth.items():
        fit = fits[name]
        assert fit.gain == pytest.approx(gain, rel=rel), name
        assert fit.tau == pytest.approx(tau, rel=rel), name
        assert fit.dead_time == pytest.approx(round(delay * fine_hz) / fine_hz, abs=dead_time_tol), name
        assert fit.r2 > (0.999 if noise == 0 else 0.97), name


# ------------------------------------------------------------------------------------------------ calibrate
KNOWN = {"vel_gain_xy": 0.8, "vel_tau_xy": 0.45, "vel_gain_z": 0.8, "vel_tau_z": 0.45, "vel_gain_yaw": 0.8,
         "vel_tau_yaw": 0.2}


@pytest.fixture(scope="module")
def known_calibration(tello, tmp_path_factory):
    """A log flown with the KNOWN response and 4 control periods (83 ms) of latency, and its calibration."""
    params = tello.replace(**KNOWN)
    flight = fly_log(params, delay_s=4 / LOG_HZ)
    path = flight_log.write_log(tmp_path_factory.mktemp("sysid") / "known.csv", flight)
    return path, sysid.calibrate(flight_log.read_log(path), log_name=path.name)


def test_calibrate_recovers_gain_tau_and_latency_of_a_simulated_tello(known_calibration):
    _, calibration = known_calibration
    assert set(calibration.params) == set(KNOWN)
    for name, value in KNOWN.items():
        assert calibration.params[name] == pytest.approx(value, rel=0.10), name
    assert calibration.action_delay == pytest.approx(4 / LOG_HZ, rel=0.10)
    for axis in sysid.AXES:
        assert calibration.dead_time[axis] == pytest.approx(4 / LOG_HZ, abs=1 / LOG_HZ), axis
        assert calibration.fit[axis]["r2"] > 0.9, axis
    # the simulator's own lag (attitude and motor loops), part of every fitted dead time
    assert 0.06 < calibration.simulator_lag["forward"] < 0.13 and calibration.simulator_lag["up"] < 0.03


def test_calibrate_lands_within_a_control_period_of_a_latency_between_ticks(tello):
    """Other parameters (a drone that overshoots its commands), a dead time of 3.4 control periods."""
    known = {"vel_gain_xy": 1.15, "vel_tau_xy": 0.3, "vel_gain_z": 0.9, "vel_tau_z": 0.35, "vel_gain_yaw": 1.1,
             "vel_tau_yaw": 0.15}
    delay = 3.4 / LOG_HZ
    calibration = sysid.calibrate(fly_log(tello.replace(**known), delay_s=delay, seed=3))
    for name, value in known.items():
        assert calibration.params[name] == pytest.approx(value, rel=0.10), name
    assert calibration.action_delay == pytest.approx(delay, abs=1 / LOG_HZ)
    for axis in sysid.AXES:
        assert calibration.dead_time[axis] == pytest.approx(delay, abs=1 / LOG_HZ), axis


def test_the_calibration_yaml_feeds_params_and_latency(known_calibration, tmp_path, tello):
    _, calibration = known_calibration
    path = sysid.write_calibration(calibration, tmp_path / "tello.yaml")
    assert [p.name for p in tmp_path.iterdir()] == ["tello.yaml"]
    data = yaml.safe_load(path.read_text())
    assert data["log"] == "known.csv" and data["drone"] == "tello-1" and data["date"].startswith("20")
    assert data["urdf"] is None  # calibrated against the shipped URDF
    params = TelloParams.from_calibration(path)
    for name, value in calibration.params.items():
        assert getattr(params, name) == pytest.approx(value, abs=1e-6), name
    assert params.replace(**{name: getattr(tello, name) for name in calibration.params}) == tello
    assert sysid.read_dead_time(path) == pytest.approx(calibration.action_delay, abs=1e-6)
    with Simulator(1, params=params) as sim:  # the simulator now flies at the calibrated gain
        sim.reset([[0.0, 0.0, 1.0]])
        for _ in range(3 * LOG_HZ):
            sim.step([[0.5, 0.0, 0.0, 0.0]])
        assert sim.state.vel[0, 0] == pytest.approx(0.5 * params.vel_gain_xy, rel=0.03)


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.update(extra=1), r"unknown key\(s\) \['extra'\]"),
    (lambda d: d["params"].update(vel_gain=1.0), r"params: unknown key\(s\) \['vel_gain'\]"),
    (lambda d: d["fit"]["up"].pop("tau"), r"fit: up: missing key\(s\) \['tau'\]"),
    (lambda d: d.update(action_delay=-0.1), "action_delay must be a number >= 0"),
    (lambda d: d["params"].update(vel_tau_xy=-0.2), "vel_tau_xy must be > 0"),
    (lambda d: d.update(urdf=3), "urdf must be the path of a URDF, or null for the shipped tello.urdf; got 3"),
])
def test_bad_calibration_files_are_refused(known_calibration, tmp_path, edit, match):
    path = sysid.write_calibration(known_calibration[1], tmp_path / "tello.yaml")
    data = yaml.safe_load(path.read_text())
    edit(data)
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match=match):
        TelloParams.from_calibration(path)


def _urdf_with(path, name, value):
    """A copy of the shipped tello.urdf at ``path`` with its <param name=name> set to ``value``."""
    text, count = re.subn(rf'(<param name="{name}" value=")[^"]*"', rf'\g<1>{value}"',
                          urdf_path("tello.urdf").read_text())
    assert count == 1
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_cli_calibrate_writes_yaml_plot_and_table(tmp_path, capsys, tello, unwrapped):
    """Only forward and up excited, on a URDF of our own: the other axes keep that URDF's values and are not in
    the YAML, which records the URDF, so that from_calibration lays the fit on it again."""
    log_path = flight_log.write_log(tmp_path / "two_axes.csv", fly_log(
        tello.replace(vel_gain_xy=0.9, vel_tau_xy=0.35, vel_tau_z=0.4), delay_s=3 / LOG_HZ, axes=(0, 2), seed=5))
    urdf = _urdf_with(tmp_path / "models" / "my_tello.urdf", "vel_tau_yaw", 0.23)
    out = tmp_path / "cal"
    assert main(["calibrate", str(log_path), "--out", str(out), "--urdf", str(urdf),
                 "--json", str(tmp_path / "cal.json")]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["tello.png", "tello.yaml"]
    png = (out / "tello.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000
    result = json.loads((tmp_path / "cal.json").read_text())
    assert set(result["fit"]) == {"forward", "up"}
    assert set(result["params"]) == {"vel_gain_xy", "vel_tau_xy", "vel_gain_z", "vel_tau_z"}
    assert result["params"]["vel_tau_xy"] == pytest.approx(0.35, rel=0.1)
    assert result["action_delay"] == pytest.approx(3 / LOG_HZ, abs=1 / LOG_HZ)
    assert result["urdf"] == str(urdf.resolve())
    assert yaml.safe_load((out / "tello.yaml").read_text())["urdf"] == str(urdf.resolve())
    calibrated = TelloParams.from_calibration(out / "tello.yaml")
    assert calibrated.vel_tau_yaw == 0.23
    assert calibrated.vel_tau_xy == pytest.approx(result["params"]["vel_tau_xy"], abs=1e-6)
    assert TelloParams.from_calibration(out / "tello.yaml", urdf=urdf_path("tello.urdf")).vel_tau_yaw \
        == tello.vel_tau_yaw  # an explicit urdf= wins
    printed = unwrapped(capsys.readouterr().out)
    assert "forward" in printed and "vel_tau_xy" in printed and "action_delay" in printed and "tello.yaml" in printed
    assert "my_tello.urdf" in printed
    urdf.unlink()
    with pytest.raises(ValueError, match=rf"calibrated against the URDF {re.escape(str(urdf.resolve()))}, which no "
                                         rf"longer exists; pass urdf="):
        TelloParams.from_calibration(out / "tello.yaml")


def test_a_yaml_without_urdf_is_laid_on_the_shipped_one_and_a_relative_urdf_on_its_folder(known_calibration,
                                                                                            tmp_path, tello):
    path = sysid.write_calibration(known_calibration[1], tmp_path / "tello.yaml")
    data = yaml.safe_load(path.read_text())
    del data["urdf"]  # as written before the URDF was recorded
    path.write_text(yaml.safe_dump(data))
    assert sysid.read_calibration(path).urdf is None
    old = TelloParams.from_calibration(path)
    assert old.replace(**{name: getattr(tello, name) for name in known_calibration[1].params}) == tello
    _urdf_with(tmp_path / "tilted.urdf", "max_tilt", 0.3)
    path.write_text(yaml.safe_dump({**data, "urdf": "tilted.urdf"}))
    assert sysid.read_calibration(path).urdf == str((tmp_path / "tilted.urdf").resolve())
    assert TelloParams.from_calibration(path).max_tilt == 0.3


def test_the_calibrated_latency_through_a_command_link_reproduces_the_logged_dead_time(known_calibration,
                                                                                       tmp_path):
    """The loop closed: the log's calibration YAML -> TelloParams and Latency -> the env's CommandLink ->
    the same commands flown again -> fitted like the log, each axis' dead time is the log's."""
    log_path, calibration = known_calibration
    yaml_path = sysid.write_calibration(calibration, tmp_path / "tello.yaml")
    latency = Latency.from_spec({"calibration": str(yaml_path)})
    assert latency.action_delay == pytest.approx(calibration.action_delay, abs=1e-6)
    logged = sysid.read_calibration(yaml_path).fit
    replay = replay_log(flight_log.read_log(log_path), TelloParams.from_calibration(yaml_path), latency)
    replayed = sysid.fit_log(sysid.measure_response(replay))
    for axis in sysid.AXES:
        # the link carries most of the dead time: a replay without it would miss by over three control periods
        assert logged[axis]["dead_time"] - calibration.simulator_lag[axis] > 3 / LOG_HZ, axis
        assert replayed[axis].dead_time == pytest.approx(logged[axis]["dead_time"], abs=1 / LOG_HZ), axis
        assert replayed[axis].gain == pytest.approx(logged[axis]["gain"], rel=0.05), axis
        assert replayed[axis].tau == pytest.approx(logged[axis]["tau"], rel=0.10), axis


def test_cli_calibrate_reports_a_bad_log(tmp_path, capsys):
    path = tmp_path / "bad.csv"
    path.write_text("t,drone\n0,1\n")
    assert main(["calibrate", str(path), "--out", str(tmp_path / "cal")]) == 2
    assert "lacks the column(s)" in " ".join(capsys.readouterr().err.split())
    assert not (tmp_path / "cal").exists()


def test_a_log_whose_motion_does_not_follow_its_commands_is_refused(tmp_path, capsys):
    """Steps forward and back while the drone drifts on at 0.5 m/s: no first-order response explains it."""
    t = np.arange(0, 4, 1 / 48)
    cmd = np.column_stack([0.5 * np.sign(np.sin(t)), np.zeros((len(t), 3))])
    pos = np.column_stack([0.5 * t, np.zeros_like(t), np.ones_like(t)])
    path = tmp_path / "flight.csv"
    flight_log.write_log(path, flight_log.make_log(t, flight_log.rc_from_velocity(cmd, vmax=1.0, yaw_rate_max=1.75),
                                                   cmd, pos, np.tile([0, 0, 0, 1.0], (len(t), 1))))
    assert main(["calibrate", str(path), "--out", str(tmp_path / "cal")]) == 2
    assert "does not follow the logged commands on ['forward']" in " ".join(capsys.readouterr().err.split())
    assert not (tmp_path / "cal").exists()


def test_an_unexcited_log_is_refused(tello):
    still = fly_log(tello, delay_s=0.0, axes=(0,), seconds_per_axis=4.0, noise=0.0)
    quiet = flight_log.make_log(still.t, np.zeros_like(still.rc), np.zeros_like(still.cmd), still.pos, still.quat)
    with pytest.raises(ValueError, match="no axis of the log is excited"):
        sysid.calibrate(quiet)


# ------------------------------------------------------------------------------------------------ the controller
@pytest.mark.parametrize("axis, gain_name", [(0, "vel_gain_xy"), (2, "vel_gain_z"), (3, "vel_gain_yaw")])
def test_static_gain_scales_the_steady_response(make_sim, tello, axis, gain_name):
    sim = make_sim(1, params=tello.replace(**{gain_name: 0.7}))
    sim.reset([[0.0, 0.0, 0.8]])
    cmd = np.zeros((1, 4))
    cmd[0, axis] = 0.5
    for _ in range(int(2.5 * 48)):
        sim.step(cmd)
    achieved = sim.state.vel[0, axis] if axis < 3 else sim.state.ang_vel[0, 2]
    assert achieved == pytest.approx(0.35, rel=0.03)


def test_a_drone_reset_in_motion_keeps_flying_its_command(make_sim):
    sim = make_sim(1)
    sim.reset([[-1.5, 0.0, 1.0]], velocities=[[0.6, 0.0, 0.0]])
    speeds = []
    for _ in range(48):
        sim.step([[0.6, 0.0, 0.0, 0.0]])
        speeds.append(sim.state.vel[0, 0])
    assert np.max(np.abs(np.array(speeds) - 0.6)) < 0.03  # no braking towards a reference started at rest


@pytest.fixture(scope="module")
def forward_log(tello):
    return fly_log(tello, delay_s=0.05, axes=(0,), seconds_per_axis=6.0)


@pytest.mark.parametrize("change, options, message", [
    (lambda f: dict(pos=f.pos * 1000), [], "axis forward: the drone moved .* times its command, outside the 0.2 to "
                                            "5.0 a Tello reaches; check the log's units: positions in metres"),
    (lambda f: dict(cmd=f.cmd * 1000), [], "times its command, outside the 0.2 to 5.0"),
    (lambda f: dict(t=f.t * 1000), [], "ticks are .* s apart; a flight log is timed in seconds"),
    (lambda f: dict(pos=np.tile(f.pos[:1], (len(f.t), 1)) + np.random.default_rng(0).normal(0, 0.003, f.pos.shape)),
     [], "does not follow the logged commands on \\['forward'\\]"),
    (lambda f: {}, ["--smoothing", "1000"], "smoothing_s \\(1000.0 s\\) must be at most a quarter of the log"),
])
def test_a_log_in_the_wrong_units_or_that_no_tello_could_fly_is_refused_and_nothing_written(forward_log, tmp_path,
                                                                                          capsys, change, options,
                                                                                          message):
    fields = dict(t=forward_log.t, rc=forward_log.rc, cmd=forward_log.cmd, pos=forward_log.pos, quat=forward_log.quat)
    fields.update(change(forward_log))
    path = tmp_path / "flight.csv"
    flight_log.write_log(path, flight_log.make_log(**fields))
    assert main(["calibrate", str(path), "--out", str(tmp_path / "cal"), *options]) == 2
    assert re.search(message, " ".join(capsys.readouterr().err.split()))
    assert not (tmp_path / "cal").exists()
