"""Flight days against the twin over real loopback sockets: the command, and every fault a flight floor has;
each case ends with every drone hovering then landed, a log line saying what happened, and a complete log."""
import csv
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from pb_pursuit.cli import main
from pb_pursuit.sim2real.flight_day import FlightDay, load_flight_day, open_flight_day

CONFIG = Path(__file__).resolve().parents[2] / "sim2real" / "configs" / "flightday.yaml"


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def config_file(tmp_path):
    text = CONFIG.read_text().replace("state_port: 8890", f"state_port: {free_port()}")
    text = text.replace("log_dir: runs/flightday", f"log_dir: {tmp_path / 'logs'}")
    text = text.replace("angle: null", "angle: 30")
    path = tmp_path / "flightday.yaml"
    path.write_text(text)
    return path


def read_log(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_fly_twin_runs_a_flight_day_end_to_end(config_file, tmp_path, capsys):
    out = tmp_path / "day.json"
    code = main(["fly", "--config", str(config_file), "--twin", "--runner", "apf", "--chasers", "pid",
                 "--episodes", "1", "--json", str(out)])
    assert code == 0
    result = json.loads(out.read_text())
    assert result["episodes"] == 1 and sum(result["counts"].values()) == 1 and result["aborted"] == 0
    assert 0.0 <= result["success_rate"] <= 1.0 and len(result["success_interval"]) == 2
    latency = result["loop_latency_ms"]
    assert 0 < latency["p50"] <= latency["p99"] <= latency["max"] and latency["ticks"] > 20
    for row in result["per_episode"]:
        assert row["landed"] and row["outcome"] in result["counts"]
        ticks = read_log(row["log"])
        assert len(ticks) > 20
        assert {"runner_x", "chaser_1_d", "runner_obs", "chaser_0_action", "latency_ms"} <= set(ticks[0])
        played = [t for t in ticks if t["runner_obs"]]  # the ticks of the policies (not the approach)
        assert played and len(played[-1]["runner_obs"].split()) == 9
        assert len(played[-1]["chaser_1_action"].split()) == 4
        assert max(float(t["runner_z"]) for t in ticks) > 0.7  # it flew
        # to the starts and home each in a layer of its own, 0.5 m apart: no two paths cross
        assert max(float(t["chaser_1_z"]) for t in ticks) > 1.8 > max(float(t["chaser_0_z"]) for t in ticks) > 1.3
    results = (tmp_path / "logs" / "results.jsonl").read_text().splitlines()
    assert json.loads(results[-1])["per_episode"] == result["per_episode"]
    report = tmp_path / "report.json"  # the flight day's table, as the paper's real-flight table
    assert main(["report", str(tmp_path / "logs" / "results.jsonl"), "--out", str(tmp_path / "report"),
                 "--json", str(report)]) == 0
    assert json.loads(report.read_text())["per_angle"][0]["angle [deg]"] == 30


def fly(config_file, runner="apf", chasers="pid", before=None, settle_s=0.0, episodes=1, **twin_options):
    """A flight day of ``episodes`` on the twin; ``before(day)`` may plant a fault first. Returns (the first
    episode's row, the twin's modes, read once the drones are all landing or ``settle_s`` has passed)."""
    config = load_flight_day(config_file)
    with open_flight_day(config, runner, chasers, twin=True, **twin_options) as day:
        if before is not None:
            before(day)
        result = day.run(episodes, seed=0)
        fly.episodes_flown = len(result["per_episode"])
        deadline = time.monotonic() + settle_s
        while True:  # a drone left to itself takes its time to land
            time.sleep(0.1)
            modes = day.twin.modes()
            if time.monotonic() > deadline or all(mode in ("landing", "landed") for mode in modes):
                break
    return result["per_episode"][0], modes


def test_a_fifth_of_the_datagrams_lost(config_file):
    row, modes = fly(config_file, loss=0.2, seed=5)
    assert row["outcome"] != "aborted" and row["landed"] and modes == ["landed"] * 3


def when_playing(day, action):
    """Run ``action(day)`` in a thread once the policies have started flying."""
    original = day.runner.reset

    def reset():
        original()
        threading.Thread(target=action, args=(day,), daemon=True).start()

    day.runner.reset = reset


class Hiding:
    """A mocap that loses ``body`` for ``seconds`` from the first call after `start`."""

    def __init__(self, mocap, body, seconds):
        self.mocap, self.body, self.seconds, self.since = mocap, body, seconds, None

    def start(self, day=None):
        self.since = time.monotonic()

    def poses(self):
        poses = self.mocap.poses()
        if self.since is not None and time.monotonic() - self.since < self.seconds:
            pose = poses[self.body]
            poses[self.body] = type(pose)(pose.position, pose.quaternion, pose.t, False)
        return poses

    def velocity(self, name):
        return self.mocap.velocity(name)


@pytest.mark.parametrize("seconds, aborted", [(0.2, False), (2.0, True)])
def test_a_rigid_body_lost(config_file, caplog, seconds, aborted):
    def plant(day):
        day.mocap = Hiding(day.mocap, "chaser_0", seconds)
        when_playing(day, day.mocap.start)

    row, modes = fly(config_file, runner="straight", chasers="random", before=plant)
    assert (row["outcome"] == "aborted") is aborted
    if aborted:
        assert "mocap lost chaser_0" in row["reason"] and "mocap lost chaser_0" in caplog.text
    assert row["landed"] and modes == ["landed"] * 3
    # the straight runner flies into the box it reaches: it gets clear of it (or lies where it fell) on the way home
    assert "not all drones got home" not in caplog.text


def test_a_drone_that_stops_answering_mid_flight(config_file, caplog):
    # a shorter silence limit than the floor's, so that the fault is seen long before any capture could end the
    # episode first, however slowly a loaded machine runs the loop
    config_file.write_text(config_file.read_text().replace("silent_s: 1.5", "silent_s: 0.5"))

    def plant(day):
        when_playing(day, lambda d: d.twin.silence(1))

    row, modes = fly(config_file, runner="straight", chasers="random", before=plant, settle_s=6.0,
                     auto_land_s=4.0, episodes=2)
    assert row["outcome"] == "aborted" and "chaser_0 stopped answering" in row["reason"]
    assert not row["landed"] and "chaser_0 did not confirm its landing" in caplog.text
    assert "the flight day ends here" in caplog.text and fly.episodes_flown == 1  # the second never flew
    assert modes[0] == modes[2] == "landed"
    assert modes[1] in ("landing", "landed")  # it lands itself, as a Tello does after hearing nothing


class NaNPolicy:
    role, n_chasers, act_dim, frame = "chaser", 2, 4, "yaw"

    def act(self, obs):
        return np.full((len(obs), 4), np.nan, np.float32)


def test_a_policy_that_returns_nan(config_file, caplog):
    def plant(day):
        day.chasers.policy = NaNPolicy()

    row, modes = fly(config_file, before=plant)
    assert row["outcome"] == "aborted" and "non-finite" in row["reason"] and "nothing was sent" in caplog.text
    assert row["landed"] and modes == ["landed"] * 3


class BrokenPolicy:
    role, n_chasers, act_dim, frame = "chaser", 2, 4, "yaw"

    def act(self, obs):
        raise RuntimeError("the policy broke")


def test_an_unforeseen_error_lands_every_drone_then_goes_on_up(config_file):
    config = load_flight_day(config_file)
    with open_flight_day(config, "apf", "pid", twin=True) as day:
        day.chasers.policy = BrokenPolicy()
        with pytest.raises(RuntimeError, match="the policy broke"):
            day.run(2, seed=0)
        time.sleep(0.1)
        assert day.twin.modes() == ["landed"] * 3 and not any(link.flying for link in day.links.values())
    summary = json.loads((Path(config.log_dir) / "results.jsonl").read_text().splitlines()[-1])
    (row,) = summary["per_episode"]
    assert row["reason"] == "error: RuntimeError: the policy broke" and row["landed"]


def signal_on(link, method, count=1):
    """SIGINT to this process as ``link.method`` is called (its first ``count`` calls), then the call."""
    original, calls = getattr(link, method), []

    def interrupted(*args, **kwargs):
        if len(calls) < count:
            calls.append(method)
            os.kill(os.getpid(), signal.SIGINT)
        return original(*args, **kwargs)

    setattr(link, method, interrupted)
    return calls


@pytest.mark.parametrize("when", ["during the takeoff", "playing, then again during the landing"])
def test_no_signal_leaves_a_drone_flying(config_file, when):
    config = load_flight_day(config_file)
    with open_flight_day(config, "straight", "random", twin=True) as day:
        if when == "during the takeoff":
            signals = signal_on(day.links["chaser_1"], "takeoff")
        else:
            when_playing(day, lambda d: (time.sleep(0.3), os.kill(os.getpid(), signal.SIGINT)))
            signals = signal_on(day.links["runner"], "land", count=2)  # the landing's own, and a second Ctrl-C
        with pytest.raises(KeyboardInterrupt):
            day.run(2, seed=0)
        assert signals
        time.sleep(0.1)
        assert day.twin.modes() == ["landed"] * 3 and not any(link.flying for link in day.links.values())
        assert [d.commands["takeoff"] for d in day.twin.drones] == [1, 1, 1]  # every takeoff finished, then landed
        assert all(d.commands["land"] >= 1 for d in day.twin.drones)
    summary = json.loads((Path(config.log_dir) / "results.jsonl").read_text().splitlines()[-1])
    assert len(summary["per_episode"]) == 1 and summary["per_episode"][0]["landed"]


def test_nothing_takes_off_after_an_emergency_or_without_a_drones_state(config_file):
    config = load_flight_day(config_file)
    with open_flight_day(config, "apf", "pid", twin=True) as day:
        preflight = day._preflight
        day._preflight = lambda: (day.emergency("emergency key"), preflight())  # pressed during the preflight
        result = day.run(1, seed=0)
        assert result["per_episode"][0]["reason"] == "emergency key"
        assert [d.commands["takeoff"] for d in day.twin.drones] == [0, 0, 0]
    with open_flight_day(config, "apf", "pid", twin=True) as day:
        link = day.links["chaser_0"]
        receiver = link._receiver
        link._receiver = type("NoState", (), {"state_of": staticmethod(lambda ip: {})})()  # a wrong state port
        try:
            result = day.run(1, seed=0)
        finally:
            link._receiver = receiver
        assert result["per_episode"][0]["reason"].startswith("preflight: no state from chaser_0")
        assert [d.commands["takeoff"] for d in day.twin.drones] == [0, 0, 0]


def test_sigint_in_the_middle_of_an_episode(config_file):
    config = load_flight_day(config_file)
    with open_flight_day(config, "straight", "random", twin=True) as day:
        when_playing(day, lambda d: (time.sleep(0.3), os.kill(os.getpid(), signal.SIGINT)))
        with pytest.raises(KeyboardInterrupt):
            day.run(3, seed=0)
        time.sleep(0.1)
        assert day.twin.modes() == ["landed"] * 3
    logs = sorted((Path(config.log_dir)).glob("*.csv"))
    assert len(logs) == 1 and len(read_log(logs[0])) > 5  # complete: every row parses
    summary = json.loads((Path(config.log_dir) / "results.jsonl").read_text().splitlines()[-1])
    assert summary["per_episode"][0]["reason"].startswith("interrupted")


@pytest.mark.parametrize("old, new, message", [
    ("rate_hz: 50", "rate_hz: 50\nrate: 10", "unknown key(s) ['rate']"),
    (", home: [0.0, 2.5]", "", "home must be given for every drone or for none; ['chaser_0'] have none"),
    ("home: [0.0, 2.5]", "home: [0.0, 9.5]", "chaser_0's home [0.0, 9.5] must lie inside the flight room"),
    ("home: [0.0, 2.5]", "home: [0.0, 2.5, 1.0]", "home must be given as [x, y] for every drone"),
    ("home: [0.0, 2.5]", "home: 2.5", "chaser_0's home must be a list of numbers [x, y]"),
    ("body: chaser_1", "body: chaser_0", "need a mocap body of their own"),
    ("up_axis: y", "up_axis: Z", "mocap.up_axis must be one of ['y', 'z'], got 'Z'"),
    ("stale_s: 0.1", "stale_s: 0.1\n  rate: 100", "mocap: unknown key(s) ['rate']"),
    ("watchdog_s: 0.3", "watchdog: 0.3", "link: unknown key(s) ['watchdog']"),
    ("watchdog_s: 0.3", "watchdog_s: fast", "link: watchdog_s must be a finite number > 0, got 'fast'"),
    ("ip: 192.168.10.13", "ip: 192.168.10.12", "every drone needs an address of its own"),
    ("ip: 192.168.10.13", "ip: 192.168.10", "chaser_1: ip must be a dotted IPv4 address"),
    ("stale_s: 0.1", "stale_s: true", "mocap.stale_s must be a finite number > 0, got True"),
    ("stale_s: 0.1", "stale_s: fast", "mocap.stale_s must be a finite number > 0, got 'fast'"),
    ("log_dir: runs/flightday", "log_dir: null", "log_dir must be the path of a folder, got None"),
    ("body: chaser_1", "body: null", "chaser_1's body must be the name of its mocap rigid body, got None"),
    ("home: [0.0, 2.5]", "home: [0.0, a]", "chaser_0's home must be a list of numbers [x, y] [m], got [0.0, 'a']"),
    ("geofence_margin: 0.3", "geofence_margin: 5", "geofence_margin must be below 1.0 m"),
])
def test_a_bad_flight_day_file_is_refused(tmp_path, capsys, old, new, message):
    bad = tmp_path / "bad.yaml"
    assert old in CONFIG.read_text()
    bad.write_text(CONFIG.read_text().replace(old, new, 1))
    assert main(["fly", "--config", str(bad), "--twin"]) == 2
    assert message in " ".join(capsys.readouterr().err.split())


def test_the_emergency_stop_ends_the_day_with_every_motor_off(config_file, caplog):
    def plant(day):
        when_playing(day, lambda d: (time.sleep(0.2), d.emergency("emergency key")))

    config = load_flight_day(config_file)
    with open_flight_day(config, "straight", "random", twin=True) as day:
        plant(day)
        result = day.run(3, seed=0)
        time.sleep(0.1)
        assert day.twin.modes() == ["stopped"] * 3  # motors off by the emergency
        deadline = time.monotonic() + 3.0
        while (day.twin.sim.state.pos[:, 2] >= 0.2).any() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (day.twin.sim.state.pos[:, 2] < 0.2).all()  # fallen to the floor
        assert all(d.commands["emergency"] >= 1 for d in day.twin.drones)
    assert len(result["per_episode"]) == 1 and result["per_episode"][0]["reason"] == "emergency key"
    assert "EMERGENCY" in caplog.text


def test_a_flight_day_flies_a_twin_served_by_another_process(config_file, tmp_path):
    """`pb-pursuit twin` in its own process, the flight day connecting to it as to real drones (their addresses,
    the state port, the mocap stream): nothing in the flight day knows it is a simulator."""
    state_port, pose_port = free_port(), free_port()
    text = config_file.read_text()
    for k, ip in enumerate(("192.168.10.11", "192.168.10.12", "192.168.10.13")):
        text = text.replace(ip, f"127.0.0.{2 + k}")
    text = text.replace("system: vrpn", "system: stream").replace("{hostname: 192.168.10.2}", f"{{port: {pose_port}}}")
    text = text.replace("state_port: ", f"state_port: {state_port}  # ").replace("angle: 30", "angle: 60")
    config_file.write_text(text)
    server = subprocess.Popen([sys.executable, "-m", "pb_pursuit.cli", "twin", "--drones", "3", "--state-port",
                               str(state_port), "--pose-port", str(pose_port), "--seconds", "240"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        printed = []
        while not printed or "Ctrl-C" not in printed[-1] and len(printed) < 30:  # the drones, then the mocap
            printed.append(server.stdout.readline())
        printed = " ".join("".join(printed).split())
        assert "127.0.0.2:8889" in printed and "body runner" in printed and f"127.0.0.1:{pose_port}" in printed
        config = load_flight_day(config_file)
        with open_flight_day(config, "apf", "pid") as day:
            result = day.run(1, seed=2)
        row = result["per_episode"][0]
        assert row["outcome"] != "aborted", row["reason"]
        assert row["landed"] and len(read_log(row["log"])) > 20
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)


def test_the_loop_warms_its_policies_just_before_the_next_frame_is_due():
    from pb_pursuit.sim2real.flight_day import WARM_LEAD_S, _Ticker

    ticker = _Ticker(50.0)
    waits = []
    for _ in range(3):  # frames 30 ms apart: slower than the 50 Hz loop, so their spacing sets when to warm
        arrived = time.perf_counter()
        calls = []
        ticker.wait(arrived, lambda calls=calls: calls.append(time.perf_counter()))
        assert len(calls) == 1
        waits.append(calls[0] - arrived)
        time.sleep(max(0.0, 0.03 - (time.perf_counter() - arrived)))
    assert min(waits) >= ticker.period - WARM_LEAD_S  # never long before the frame (sleep does not end early)
    assert 0.02 < ticker.spacing < 0.03  # following the frames' 30 ms


def test_the_flight_day_runs_its_compiled_kernels_once_before_anything_flies(config_file):
    """In a fresh process no kernel has run; once the flight day is made (no drone connected yet), the referee's
    and the observations' have, so the first tick in the air does not wait for them to load."""
    script = f"""
from pb_pursuit.game import kernels as compiled
from pb_pursuit.sim2real.flight_day import FlightDay, load_flight_day
kernels = (compiled.charge_too_close, compiled.write_frames)
print([bool(k.signatures) for k in kernels])
FlightDay(load_flight_day({str(config_file)!r}), "apf", "pid", links={{}}, mocap=None)
print([bool(k.signatures) for k in kernels])
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split("\n")[:2] == ["[False, False]", "[True, True]"]


class _LandingLink:
    """A link as the landing sees it: ``silent`` (no state for 10 s), a land that fails to go (``land_fails``)
    or goes and is never confirmed (``never_down``)."""

    def __init__(self, silent=False, land_fails=False, never_down=False):
        self.flying, self.ip, self.lands = True, "192.168.10.99", 0
        self.silent, self.land_fails, self.never_down = silent, land_fails, never_down

    @property
    def state(self):
        return {"received": time.monotonic() - (10.0 if self.silent else 0.0)}

    def send_velocity(self, *sticks):
        return (0, 0, 0, 0)

    def land(self, wait=True):
        self.asked = getattr(self, "asked", []) + [wait]
        if self.land_fails:
            raise OSError(101, "Network is unreachable")
        self.lands += 1
        self.flying = self.never_down


@pytest.mark.parametrize("runner", [
    dict(silent=True, land_fails=True),  # the runner's land cannot go: the chasers still land
    dict(never_down=True),  # a land that returns and leaves the drone flying is no confirmed landing
])
def test_a_landing_is_confirmed_only_when_no_drone_still_flies(config_file, caplog, runner):
    config = load_flight_day(config_file)
    day = FlightDay(config, "apf", "pid", links={}, mocap=None)
    day.links = {"runner": _LandingLink(**runner), "chaser_0": _LandingLink(), "chaser_1": _LandingLink()}
    assert day._land_all() is False
    assert all(day.links[role].lands == 1 and not day.links[role].flying for role in ("chaser_0", "chaser_1"))
    assert "runner did not confirm its landing" in caplog.text
    if runner.get("silent"):  # asked once, unconfirmed: never again with a wait that would hold the others up
        assert day.links["runner"].asked == [False]


def test_a_signal_while_the_flight_day_closes_is_held_until_everything_is_closed(config_file, monkeypatch):
    config = load_flight_day(config_file)
    closed = []
    with pytest.raises(KeyboardInterrupt, match="signal 2 while the flight day closed"):
        with open_flight_day(config, "straight", "random", twin=True) as day:
            links, twin = dict(day.links), day.twin
            for role, link in links.items():
                def close(link=link, role=role):
                    if not closed:
                        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C as the first link closes
                    type(link).close(link)
                    closed.append(role)
                monkeypatch.setattr(link, "close", close)
    assert closed == list(config.roles) and all(link._socket is None for link in links.values())
    assert twin.sim is None  # the twin closed after the links
