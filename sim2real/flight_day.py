"""The flight day: policies flying real Tellos (or the twin) over motion capture, episode by episode, safely.

    pb-pursuit fly --config sim2real/configs/flightday.yaml --runner released --chasers released --episodes 5

When the flight day is made, before any drone takes off, one tick's computation runs and its answers are
dropped (`FlightDay._prime`), so that the first tick in the air does not wait for compiled kernels to load.
Each episode: preflight (every drone answers, battery at least ``min_battery`` %, every rigid body tracked),
takeoff, fly to the start poses of the flight-geometry scenario (the paper's chasers mirrored about the
runner-target line at the episode's angle), then run the policies at ``rate_hz`` on the mocap poses and
headings (velocities estimated from mocap), judged by the simulator's referee with its distance rule (capture
within 0.35 m, arrival within 0.20 m), plus a geofence: a runner that leaves the room less ``geofence_margin``
crashes, a chaser that does hovers out of the game. At the end every drone hovers, flies back over its home
(``home`` in the YAML, when given: so that none lands on another; clear of the box first, and a drone that came
down is left where it lies) and lands.

Safety, whatever goes wrong: a body the mocap has lost (older than its ``stale_s``) hovers its drone until it
is seen again, and one lost for longer than ``lost_abort_s`` ends the episode; a drone whose state stops coming for
``silent_s`` ends it (and one whose state has not come for that long never takes off); a policy that returns
NaN or inf ends it (nothing is sent from it); Ctrl-C or SIGTERM ends the flight day, and so does any other
error (after the landing, the error goes on up); `emergency` (the command line's emergency key) stops every
motor at once and ends the day, and no drone takes off after it. Ending means: every drone is sent hover, then
land; the episode's row says why (``aborted``), each drone's landing is confirmed or reported, and the logs
are complete. A drone whose landing is not confirmed ends the day: the operator lands it by hand before
anything flies again. While every drone is sent a takeoff or a landing, Ctrl-C and SIGTERM are held until each
has answered (or given up), then acted on: a second Ctrl-C never cuts a landing short, and a drone whose
takeoff was under way when the first came is landed with the others.

Logs (``log_dir``): one CSV per episode, a row per tick (time; each drone's position, yaw and the sticks sent,
and while the policies fly the observation each was shown and the action it returned; the loop latency from
the mocap frame to the last stick command), flushed every second, so a crash of the
laptop loses at most the last second; and ``results.jsonl``, one JSON line per flight day, the same summary
`fly` writes with ``--json``: the eval harness's format (`success_rate` with its Wilson interval, ``counts``,
``per_episode`` rows) plus per episode ``landed`` and ``log``.

Nothing here imports PyBullet: the twin (`pb_pursuit.sim2real.twin`) does, when ``--twin`` asks for it.
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import inspect
import json
import logging
import math
import os
import signal
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from pb_pursuit.common.checks import check_choice, check_count, check_keys, check_positive, is_number
from pb_pursuit.common.yaml_files import read_yaml
from pb_pursuit.envs.pilots import Pilot, resolve_policy
from pb_pursuit.eval.results import start_positions, summarise
from pb_pursuit.eval.specs import policy_spec
from pb_pursuit.game import FLIGHT_ARENA, FlightGeometry, GameConfig, Referee
from pb_pursuit.sim2real.mocap import SYSTEMS, UP_AXES
from pb_pursuit.sim2real.tello_link import TelloError, TelloLink

log = logging.getLogger(__name__)
ROLES_IN_ORDER = ("runner", "chaser_0", "chaser_1")
FLIGHT_HOMES = ((1.0, 1.3), (0.0, 2.5), (0.0, 0.1))  # the twin's default parking spots [m], near the starts
HOME_HEIGHT = 1.0  # m: the lowest layer of the flights to the starts and home
LAYER_SPACING = 0.5  # m between the layers: drone k crosses the room at HOME_HEIGHT + k * LAYER_SPACING
BOX_CLEARANCE = 0.4  # m: the layers pass this far above the target box, and a drone climbs this far beside it
DOWN_HEIGHT = 0.2  # m: a drone lower than this after an episode has come down (a capture is a collision)
SETTLE_S = 1.0  # s: every drone hovers this long after an episode before it flies home
MOCAP_KEYS = ("system", "params", "up_axis", "stale_s")
LINK_KEYS = tuple(name for name in inspect.signature(TelloLink).parameters if name != "ip")
WARM_LEAD_S = 0.0015  # s: how long before a frame is due the policies are run once to have their weights in cache


class FlightAbort(RuntimeError):
    """An episode ended for safety; the message says why."""


@dataclasses.dataclass(frozen=True)
class FlightDayConfig:
    """A flight day's settings (``sim2real/configs/flightday.yaml`` documents each)."""

    drones: tuple  # ((role, ip), ...) runner first
    homes: tuple = ()  # ((x, y), ...) where each drone stands before takeoff (the twin parks them there)
    bodies: tuple = ()  # ((role, mocap body name), ...); default: the role's name
    target_body: str | None = None  # the box's rigid body, or None to use the scenario's target position
    mocap: tuple = (("system", "vrpn"), ("params", ()), ("up_axis", "y"), ("stale_s", 0.1))
    link: tuple = ()  # TelloLink keyword arguments
    rate_hz: float = 50.0
    angle: float | None = None
    point: int | None = None
    min_battery: int = 30
    geofence_margin: float = 0.3
    max_episode_s: float = 30.0
    start_tolerance: float = 0.15
    start_timeout_s: float = 20.0
    approach_speed: float = 0.5
    lost_abort_s: float = 1.0
    silent_s: float = 1.5
    log_dir: str = "runs/flightday"

    def __post_init__(self):
        if [role for role, _ in self.drones] != list(ROLES_IN_ORDER):
            raise ValueError(f"drones must name {list(ROLES_IN_ORDER)} in that order (the flights' runner and two "
                             f"chasers), got {[r for r, _ in self.drones]}")
        ips = [ip for _, ip in self.drones]
        if len(set(ips)) != len(ips):
            raise ValueError(f"every drone needs an address of its own, got {dict(self.drones)}")
        self._check_homes()
        for role, name in self.bodies:
            if not isinstance(name, str) or not name:
                raise ValueError(f"{role}'s body must be the name of its mocap rigid body, got {name!r}"
                                 + (" (quote it: body: '1')" if isinstance(name, int) else ""))
        names = [self.body(role) for role in self.roles] + ([self.target_body] if self.target_body else [])
        if len(set(names)) != len(names):
            raise ValueError(f"every drone and the target need a mocap body of their own, got {names}")
        check_keys("mocap", dict(self.mocap), MOCAP_KEYS)
        mocap = dict(self.mocap)
        check_choice("mocap.system", mocap.get("system", "vrpn"), SYSTEMS)
        check_choice("mocap.up_axis", mocap.get("up_axis", "y"), UP_AXES)
        check_positive("mocap.stale_s", mocap.get("stale_s", 0.1))
        check_keys("link", dict(self.link), LINK_KEYS)
        for role, ip in self.drones:  # a link checks its address and settings when made (it opens nothing then)
            try:
                TelloLink(ip, **dict(self.link))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{role}: {exc}" if str(exc).startswith("ip") else f"link: {exc}") from None
        check_positive("rate_hz", self.rate_hz)
        check_count("min_battery [%]", self.min_battery, maximum=100)
        for name in ("max_episode_s", "start_tolerance", "start_timeout_s", "approach_speed",
                     "lost_abort_s", "silent_s", "geofence_margin"):
            check_positive(name, getattr(self, name))
        if self.geofence_margin >= HOME_HEIGHT:
            raise ValueError(f"geofence_margin must be below {HOME_HEIGHT} m, the height of the lowest layer the "
                             f"drones fly in (it must lie inside the geofence), got {self.geofence_margin}")
        if not isinstance(self.log_dir, str) or not self.log_dir:
            raise ValueError(f"log_dir must be the path of a folder, got {self.log_dir!r}")
        FlightGeometry(angle=self.angle, point=self.point)  # checks both

    def _check_homes(self) -> None:
        """Homes: none, or one (x, y) inside the flight room for every drone."""
        if not self.homes:
            return
        if len(self.homes) != len(self.drones) or any(len(home) != 2 for home in self.homes):
            raise ValueError(f"home must be given as [x, y] for every drone or for none, got {list(self.homes)}")
        (x0, y0, _), (x1, y1, _) = FLIGHT_ARENA.bounds()
        for role, (x, y) in zip(self.roles, self.homes):
            if not (math.isfinite(x) and math.isfinite(y) and x0 < x < x1 and y0 < y < y1):
                raise ValueError(f"{role}'s home {[x, y]} must lie inside the flight room, x in ({x0}, {x1}) and "
                                 f"y in ({y0}, {y1}) m")

    @property
    def roles(self) -> list[str]:
        return [role for role, _ in self.drones]

    def body(self, role: str) -> str:
        return dict(self.bodies).get(role, role)


def load_flight_day(path) -> FlightDayConfig:
    """The flight-day YAML at ``path``, checked: unknown keys and bad values raise ValueError naming them."""
    data = check_keys(f"flight-day file {path}", read_yaml(path, "flight-day"),
                      [f.name for f in dataclasses.fields(FlightDayConfig)])
    try:
        drones = data.get("drones")
        if not isinstance(drones, dict) or not all(isinstance(v, dict) and "ip" in v for v in drones.values()):
            raise ValueError("drones must map each role to {ip: ADDRESS, body: NAME, home: [x, y]}")
        values = dict(data)
        values["drones"] = tuple((role, str(d["ip"])) for role, d in drones.items())
        values["bodies"] = tuple((role, d.get("body", role)) for role, d in drones.items())
        homeless = [role for role, d in drones.items() if "home" not in d]
        if homeless and len(homeless) < len(drones):
            raise ValueError(f"home must be given for every drone or for none; {homeless} have none")
        values["homes"] = tuple(_home(role, d["home"]) for role, d in drones.items() if "home" in d)
        mocap = dict(_mapping("mocap", data.get("mocap")))
        mocap["params"] = tuple(sorted(_mapping("mocap.params", mocap.get("params")).items()))
        values["mocap"] = tuple(sorted(mocap.items()))
        values["link"] = tuple(sorted(_mapping("link", data.get("link")).items()))
        return FlightDayConfig(**values)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"flight-day file {path}: {exc}") from None


def _home(role: str, value) -> tuple:
    """A drone's home [x, y] [m] as floats; ValueError naming the drone unless it is a list of numbers."""
    if not isinstance(value, list) or not all(is_number(c) for c in value):
        raise ValueError(f"{role}'s home must be a list of numbers [x, y] [m], got {value!r}")
    return tuple(float(c) for c in value)


def _mapping(name: str, value) -> dict:
    """A section of the file: a mapping, or nothing (null) for its defaults."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f"{name} must be a mapping, got {type(value).__name__}")
    return value


def yaw_of(quaternion) -> float:
    x, y, z, w = quaternion
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def world_to_body(velocity, yaw: float) -> tuple[float, float, float]:
    """A world-frame velocity in the body yaw frame (FLU)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * velocity[0] + s * velocity[1], -s * velocity[0] + c * velocity[1], float(velocity[2])


class FlightDay:
    """Episodes of ``runner`` against ``chasers`` (policy specs as for `pb-pursuit eval`) with one connected
    `TelloLink` per role in ``links`` and a `pb_pursuit.sim2real.mocap.MocapAdapter` ``mocap``."""

    def __init__(self, config: FlightDayConfig, runner: str, chasers: str, links: dict, mocap):
        self.config, self.links, self.mocap = config, links, mocap
        self.game = GameConfig(n_chasers=2, arena=FLIGHT_ARENA, judge="distance", max_steps=max(
            1, round(config.max_episode_s * config.rate_hz)))
        self.geometry = FlightGeometry(angle=config.angle, point=config.point)
        self.geometry.check(self.game)
        view = SimpleNamespace(config=self.game, possible_agents=config.roles)
        self.runner = Pilot(resolve_policy(policy_spec(runner, "runner"), self.game, "runner"), view, "runner")
        self.chasers = Pilot(resolve_policy(policy_spec(chasers, "chaser"), self.game, "chaser"), view, "chaser")
        self.specs = (runner, chasers)
        self.twin = None  # the TelloTwin flown, when `open_flight_day` was asked for one
        self.latencies_ms: list[float] = []  # every tick's loop latency this flight day
        self.emergency_reason: str | None = None  # set by `emergency`: the flight day stops
        self.interrupted = False  # a Ctrl-C or SIGTERM came while it was held (`_signals_held`)
        self.homes = config.homes
        self.log_dir = Path(config.log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._prime()

    def _prime(self) -> None:
        """One tick's computation on a start of the scenario, before any drone flies, its answers dropped: a
        process's first call of each compiled kernel loads it from numba's cache (the referee's took about
        0.2 s), which on the first tick of the day would leave the drones on their last sticks that long."""
        spawn = self.geometry.spawn(np.random.default_rng(0), self.game)
        pos, still = np.vstack([spawn.runner, spawn.chasers]), np.zeros((3, 3))
        referee = Referee(self.game)
        referee.start(pos[0], spawn.target)
        referee.judge([], pos, 1)
        self.runner.prime(["runner"], spawn.target, pos, still, np.zeros(3))
        self.chasers.prime(list(self.config.roles[1:]), spawn.target, pos, still, np.zeros(3))

    # ------------------------------------------------------------------ the day
    def run(self, episodes: int, seed: int = 0) -> dict:
        """Fly ``episodes`` episodes (episode e seeded with seed + e); returns the summary (module docstring)."""
        check_count("episodes", episodes, minimum=1)
        self.interrupted = False
        rows = []
        stamp = time.strftime("%Y%m%d-%H%M%S")
        # Ctrl-C and SIGTERM must land the drones, even where SIGINT was inherited ignored (a background job)
        previous = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)} \
            if _main_thread() else {}
        try:
            for e in range(episodes):
                if self.emergency_reason is not None:
                    break
                row = self.episode(seed + e, self.log_dir / f"{stamp}-episode{e:03d}.csv", rows)
                if self.interrupted:
                    raise KeyboardInterrupt("a signal came while the drones were landing")
                if not row["landed"]:
                    log.critical("a landing was not confirmed: the flight day ends here; land the drone by hand "
                                 "and check it before flying again")
                    break
        except KeyboardInterrupt:
            log.warning("flight day interrupted: every drone sent to land, %d episode(s) logged", len(rows))
            raise
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            if rows:
                self._append_results(rows, seed)
        return self.summary(rows, seed)

    def summary(self, rows: list[dict], seed: int) -> dict:
        done = [r for r in rows if r["outcome"] != "aborted"]
        result = {"runner": self.specs[0], "chasers": self.specs[1], "n_chasers": 2, "scenario": "flight-geometry",
                  "angle": self.config.angle, "seed": seed, "aborted": len(rows) - len(done),
                  "loop_latency_ms": _percentiles(self.latencies_ms)}
        if done:
            result.update(summarise(done))
            result["per_episode"] = sorted(rows, key=lambda r: r["seed"])
        else:
            result.update(episodes=0, success_rate=None, success_interval=None, counts={}, per_episode=rows)
        return result

    def _append_results(self, rows, seed) -> None:
        line = json.dumps(self.summary(rows, seed))
        with open(self.log_dir / "results.jsonl", "a", encoding="utf-8") as handle:
            handle.write(line + "\n")
            handle.flush()
            os.fsync(handle.fileno())

    # ------------------------------------------------------------------ one episode
    def episode(self, seed: int, log_path: Path, rows: list) -> dict:
        """Fly episode ``seed``, logging to ``log_path``; its row is appended to ``rows`` at once and completed
        as it goes, so that an interrupted episode is reported too."""
        rng = np.random.default_rng(seed)
        spawn = self.geometry.spawn(rng, self.game)
        starts = np.vstack([spawn.runner, spawn.chasers])
        row = {"seed": int(seed), "outcome": "aborted", "steps": 0, "min_chaser_distance": None, "reason": "",
               "landed": False, "log": str(log_path),
               "starts": start_positions(spawn.target, spawn.runner, spawn.chasers)}
        rows.append(row)
        with open(log_path, "w", newline="", encoding="utf-8") as handle:
            writer = _TickLog(handle, self.config.roles, self.latencies_ms)
            try:
                self._preflight()
                self._together("takeoff")
                if self.interrupted:  # held while the takeoffs were answered
                    raise KeyboardInterrupt("a signal came during the takeoff")
                self._fly_layered(starts, spawn.target, writer)
                row.update(self._play(spawn.target, writer))
                self._go_home(spawn.target, writer)
            except (FlightAbort, TelloError) as exc:
                row["reason"] = str(exc)
                log.error("episode %d aborted: %s", seed, exc)
            except KeyboardInterrupt:  # the landing first: until it holds the signals, another one could stop it
                row["landed"] = self._land_all()
                row["reason"] = "interrupted (Ctrl-C or SIGTERM)"
                log.error("episode %d interrupted: every drone hovered and landed", seed)
                writer.close()
                raise
            except Exception as exc:  # a fault of the code or the machine: land, then let it go on up
                row["landed"] = self._land_all()
                row["reason"] = f"error: {type(exc).__name__}: {exc}"
                log.exception("episode %d failed: every drone hovered and landed", seed)
                writer.close()
                raise
            row["landed"] = self._land_all()
            writer.close()
        return row

    def _preflight(self) -> None:
        """FlightAbort, and nothing takes off, unless no emergency was called, every drone reports its battery
        at ``min_battery`` or more and its state comes (within ``silent_s``: without it, a drone that stops
        answering in the air could not be told apart from one that flies on), and the mocap tracks every
        drone."""
        if self.emergency_reason is not None:
            raise FlightAbort(self.emergency_reason)
        deadline = time.monotonic() + self.config.silent_s
        for role, link in self.links.items():
            while not time.monotonic() - link.state.get("received", -math.inf) <= self.config.silent_s:
                if time.monotonic() > deadline:
                    raise FlightAbort(f"preflight: no state from {role} in the last {self.config.silent_s} s (it "
                                      f"is sent to state_port {link.state_port} of this machine: a firewall, or "
                                      f"another port configured?)")
                time.sleep(0.05)
            try:
                battery = int(link.query("battery?"))
            except (TelloError, ValueError) as exc:
                raise FlightAbort(f"preflight: {role} does not report its battery ({exc})") from None
            if battery < self.config.min_battery:
                raise FlightAbort(f"preflight: {role}'s battery is {battery}%, below {self.config.min_battery}%")
        poses = self.mocap.poses()
        lost = [role for role in self.config.roles if not poses[self.config.body(role)].valid]
        if lost:
            raise FlightAbort(f"preflight: mocap does not track {lost}")

    def _measure(self):
        """Positions, velocities, yaws (runner first), which bodies are seen, and the frame's arrival time."""
        poses = self.mocap.poses()
        arrived = time.perf_counter()
        bodies = [self.config.body(role) for role in self.config.roles]
        pos = np.array([poses[b].position for b in bodies])
        vel = np.array([self.mocap.velocity(b) for b in bodies])
        yaws = np.array([yaw_of(poses[b].quaternion) for b in bodies])
        seen = np.array([poses[b].valid for b in bodies])
        target = None
        if self.config.target_body is not None:
            box = poses.get(self.config.target_body)
            target = box.position if box is not None and box.valid else None
        return pos, vel, yaws, seen, target, arrived

    def _go_home(self, scenario_target, writer) -> None:
        """After an episode, every drone back over its home before the landing, so that none lands on another
        (where that fails, they land where they are). A drone beside or under the box first flies clear of it
        (`_clear_of_box`); one that came down stays where it lies (``leave_fallen`` of `_fly_to`)."""
        if not self.homes:
            return
        try:
            self._hover(SETTLE_S, writer)
            pos, _, _, _, target, _ = self._measure()
            target = scenario_target if target is None else target
            flying = self._fly_to(self._clear_of_box(pos, target), writer, tolerance=0.25, leave_fallen=True)
            self._fly_layered(np.array([[x, y, HOME_HEIGHT] for x, y in self.homes]), target, writer,
                              tolerance=0.25, land_from_layers=True, moving=flying, leave_fallen=True)
        except FlightAbort as exc:
            log.warning("not all drones got home (%s): landing where they are", exc)

    def _hover(self, seconds: float, writer) -> None:
        """Every drone told to stop where it is, for ``seconds``: one still moving when an episode ends (the runner
        flies into the box it reaches) brakes before it is sent anywhere."""
        end, ticker, lost_since = time.monotonic() + seconds, _Ticker(self.config.rate_hz), {}
        while time.monotonic() < end:
            pos, _, yaws, seen, _, arrived = self._measure()
            self._check_alive(seen, lost_since)
            writer.tick(pos, yaws, [self.links[role].send_velocity(0.0, 0.0, 0.0, 0.0) for role in self.config.roles],
                        arrived, {})
            ticker.wait()

    def _geofence(self) -> np.ndarray:
        """[[x, y, z] lowest, [x, y, z] highest] of the room less ``geofence_margin`` [m]."""
        return self.game.arena.bounds() + np.array([[1.0], [-1.0]]) * self.config.geofence_margin

    def _clear_of_box(self, pos, box_centre) -> np.ndarray:
        """Where each drone can climb without touching the box: a drone closer than ``BOX_CLEARANCE`` to the box's
        footprint and below its top (one that flew into the box, or fell under it) moves straight out from the
        box's centre until it is that far from the footprint, and one under the box also down to that far below
        it (pressed against the box from below, only a descent frees it); the others stay where they are."""
        half = self.game.arena.target_half_extents
        bottom, top = box_centre[2] - half[2], box_centre[2] + half[2]
        outside = np.maximum(np.abs(pos[:, :2] - box_centre[:2]) - half[:2], 0.0)
        near = (np.linalg.norm(outside, axis=1) < BOX_CLEARANCE) & (pos[:, 2] < top + BOX_CLEARANCE)
        away = pos[:, :2] - box_centre[:2]
        length = np.linalg.norm(away, axis=1, keepdims=True)
        away = np.where(length > 1e-6, away / np.maximum(length, 1e-6), [1.0, 0.0])
        clear = pos.copy()
        clear[near, :2] = box_centre[:2] + away[near] * (np.linalg.norm(half[:2]) + BOX_CLEARANCE)
        under = near & (pos[:, 2] < bottom)
        clear[under, 2] = bottom - BOX_CLEARANCE
        lo, hi = self._geofence()
        return np.clip(clear, lo, hi)

    def _fly_layered(self, targets, box_centre, writer, tolerance: float | None = None,
                     land_from_layers: bool = False, moving=None, leave_fallen: bool = False) -> None:
        """Every drone to ``targets`` without crossing another's path: up or down to its own layer where it is,
        across the room in that layer, then (unless it lands from there) to its target's height. Flown straight,
        drones going home after a capture met on the way and one landed on another. ``moving`` and
        ``leave_fallen`` as for `_fly_to`."""
        pos = self._measure()[0]
        layers = self._layers(pos, targets, box_centre)
        moving = self._fly_to(np.column_stack([pos[:, :2], layers]), writer, tolerance, moving, leave_fallen)
        moving = self._fly_to(np.column_stack([targets[:, :2], layers]), writer, tolerance, moving, leave_fallen)
        if not land_from_layers:
            self._fly_to(targets, writer, tolerance, moving, leave_fallen)

    def _layers(self, pos, targets, box_centre) -> np.ndarray:
        """The heights at which the drones cross the room: drone k at ``HOME_HEIGHT + k * LAYER_SPACING``, all
        raised until the lowest passes ``BOX_CLEARANCE`` above the box (centred at ``box_centre``, standing in the
        room at the drones' height) when a drone's way across, in a layer at the box's height, would pass it."""
        layers = HOME_HEIGHT + LAYER_SPACING * np.arange(len(targets))
        half = self.game.arena.target_half_extents
        at_box_height = np.abs(layers - box_centre[2]) < half[2] + BOX_CLEARANCE
        start, way = pos[:, :2] - box_centre[:2], targets[:, :2] - pos[:, :2]
        along = np.clip(-(start * way).sum(axis=1) / np.maximum((way * way).sum(axis=1), 1e-12), 0.0, 1.0)
        closest = np.linalg.norm(start + along[:, None] * way, axis=1)  # of each way to the box's centre
        if np.any(at_box_height & (closest < np.linalg.norm(half[:2]) + BOX_CLEARANCE)):
            layers += max(0.0, box_centre[2] + half[2] + BOX_CLEARANCE - layers[0])
        return layers

    def _toward(self, error) -> np.ndarray:
        """The world velocity that closes a position ``error`` [m]: proportional, at most ``approach_speed``."""
        return np.clip(1.5 * error, -self.config.approach_speed, self.config.approach_speed)

    def _fly_to(self, starts, writer, tolerance: float | None = None, moving=None,
                leave_fallen: bool = False) -> np.ndarray:
        """Every drone in ``moving`` (default: all) to its start with a proportional approach at most
        ``approach_speed``, heading kept; the others hover. With ``leave_fallen`` (the flight home) a drone lower
        than ``DOWN_HEIGHT`` has come down (a capture is a collision) and is left where it lies until the
        landing: flown, it would skid across the floor on its side. Returns ``moving`` less those."""
        tolerance = self.config.start_tolerance if tolerance is None else tolerance
        moving = np.ones(len(starts), bool) if moving is None else np.array(moving, bool)
        deadline = time.monotonic() + self.config.start_timeout_s
        ticker = _Ticker(self.config.rate_hz)
        lost_since = {}
        while True:
            pos, _, yaws, seen, _, arrived = self._measure()
            self._check_alive(seen, lost_since)
            if leave_fallen and np.any(fallen := moving & seen & (pos[:, 2] < DOWN_HEIGHT)):
                log.warning("%s came down: left where it lies until the landing",
                            [role for role, down in zip(self.config.roles, fallen) if down])
                moving &= ~fallen
            error = np.where(moving[:, None], starts - pos, 0.0)
            if np.all(np.linalg.norm(error[seen], axis=1) < tolerance) and seen[moving].all():
                return moving
            if time.monotonic() > deadline:
                raise FlightAbort(f"the drones did not reach their starts in {self.config.start_timeout_s} s")
            sticks = []
            for k, role in enumerate(self.config.roles):
                command = self._toward(error[k])
                body = world_to_body(command, yaws[k]) if seen[k] else (0.0, 0.0, 0.0)
                sticks.append(self.links[role].send_velocity(*body, 0.0))
            writer.tick(pos, yaws, sticks, arrived, {})
            ticker.wait()

    def _play(self, scenario_target, writer) -> dict:
        referee = Referee(self.game)
        pos, _, _, _, target, _ = self._measure()
        target = scenario_target if target is None else target
        referee.start(pos[0], target)
        self.runner.reset()
        self.chasers.reset()
        ticker = _Ticker(self.config.rate_hz)
        lost_since, closest = {}, math.inf
        lo, hi = self._geofence()
        speeds = self.game.speed_limits
        for step in range(1, self.game.max_steps + 1):
            pos, vel, yaws, seen, measured_target, arrived = self._measure()
            target = measured_target if measured_target is not None else target
            self._check_alive(seen, lost_since)
            playing = [r for k, r in enumerate(self.config.roles) if k == 0 or referee.active[k]]
            actions = self.runner.actions_at(["runner"], target, pos, vel, yaws)
            shown = {"runner": self.runner.last_observations[0]}
            chasers = [r for r in playing if r != "runner"]
            actions.update(self.chasers.actions_at(chasers, target, pos, vel, yaws))
            shown.update(zip(chasers, self.chasers.last_observations))
            sticks = []
            for k, role in enumerate(self.config.roles):
                action = actions.get(role)
                if action is None or not seen[k]:
                    # out of the game: hover, or fly back inside the geofence (stopping alone, it drifts on)
                    back = self._toward(np.clip(pos[k], lo, hi) - pos[k]) if seen[k] else np.zeros(3)
                    sticks.append(self.links[role].send_velocity(*world_to_body(back, yaws[k]), 0.0))
                    continue
                action = np.asarray(action, dtype=float)
                if not np.all(np.isfinite(action)):
                    raise FlightAbort(f"the {role} policy returned a non-finite action {action.tolist()}: nothing "
                                      f"was sent from it")
                yaw_rate = float(action[3]) * self.game.omega_max if len(action) > 3 else 0.0
                sticks.append(self.links[role].send_velocity(*(action[:3] * speeds[k]).tolist(), yaw_rate))
            writer.tick(pos, yaws, sticks, arrived, {r: (shown[r], actions[r]) for r in actions})
            closest = min([closest] + [float(np.linalg.norm(pos[k] - pos[0])) for k in range(1, 3)
                                       if referee.active[k] and seen[k]])
            outside = [(k, r) for k, r in enumerate(self.config.roles) if seen[k] and
                       (np.any(pos[k] < lo) or np.any(pos[k] > hi))]
            if any(k == 0 for k, _ in outside):
                return self._ended("runner_crash", step, closest, "the runner left the geofence")
            for k, role in outside:
                if referee.active[k]:
                    referee.active[k] = False
                    log.warning("%s left the geofence: out of the game, it flies back inside and hovers", role)
            outcome = referee.judge([], pos, step).outcome
            if outcome is not None:
                return self._ended(outcome, step, closest, "")
            ticker.wait(arrived, self._warm)
        return self._ended("timeout", self.game.max_steps, closest, "")

    def _warm(self) -> None:
        self.runner.warm()
        self.chasers.warm()

    @staticmethod
    def _ended(outcome, steps, closest, reason) -> dict:
        return {"outcome": outcome, "steps": steps, "reason": reason,
                "min_chaser_distance": None if math.isinf(closest) else round(closest, 6)}

    def emergency(self, reason: str = "emergency stop") -> None:
        """Stop every drone's motors at once (they fall) and end the flight day: from any thread, e.g. the
        command line's emergency key."""
        self.emergency_reason = reason
        for role, link in self.links.items():
            try:
                link.emergency()
            except (OSError, RuntimeError) as exc:  # RuntimeError: the link was closed already
                log.error("emergency to %s failed: %s", role, exc)
        log.critical("EMERGENCY (%s): motors stopped on every drone", reason)

    def _check_alive(self, seen, lost_since) -> None:
        """FlightAbort when a body has been lost for ``lost_abort_s`` or a drone's state stopped coming."""
        if self.emergency_reason is not None:
            raise FlightAbort(self.emergency_reason)
        now = time.monotonic()
        for k, role in enumerate(self.config.roles):
            if seen[k]:
                lost_since.pop(role, None)
            else:
                since = lost_since.setdefault(role, now)
                if now - since > self.config.lost_abort_s:
                    raise FlightAbort(f"mocap lost {role} for more than {self.config.lost_abort_s} s")
            received = self.links[role].state.get("received")
            if received is not None and now - received > self.config.silent_s:
                raise FlightAbort(f"{role} stopped answering (no state for {now - received:.1f} s)")

    def _land_all(self) -> bool:
        """Hover everyone, then land everyone, signals held (`_signals_held`); True when every drone confirmed
        its landing."""
        with self._signals_held():
            return self._hover_then_land()

    def _hover_then_land(self) -> bool:
        for link in self.links.values():
            try:
                link.send_velocity(0.0, 0.0, 0.0, 0.0)
            except OSError as exc:
                log.error("hover to %s failed: %s", link.ip, exc)
        now, failures = time.monotonic(), {}
        for role, link in self.links.items():
            received = link.state.get("received")
            if link.flying and received is not None and now - received > self.config.silent_s:
                failures[role] = f"silent for {now - received:.1f} s, land sent unconfirmed"
                try:
                    link.land(wait=False)  # it cannot confirm: do not hold the others up waiting for it
                except (OSError, RuntimeError) as exc:
                    failures[role] = f"silent for {now - received:.1f} s, and its land could not be sent: {exc}"
        failures.update(self._together("land", only_flying=True, skip=set(failures)))
        failures.update({role: "its landing was not confirmed" for role, link in self.links.items()
                         if link.flying and role not in failures})
        for role, exc in failures.items():
            log.error("%s did not confirm its landing (%s): land it by hand", role, exc)
        return not failures

    def _together(self, command: str, only_flying: bool = False, skip=frozenset()) -> dict:
        """``takeoff`` or ``land`` on every drone at once but those of ``skip`` (each waits for its own "ok"),
        signals held until all have answered; {role: error} of those that failed. A failed takeoff raises the
        first error, after the others have answered."""
        failures = {}

        def one(role, link):
            try:
                getattr(link, command)()
            except (OSError, RuntimeError) as exc:  # TelloError, or RuntimeError: the link was closed
                failures[role] = exc

        threads = [threading.Thread(target=one, args=item, daemon=True) for item in self.links.items()
                   if (not only_flying or item[1].flying) and item[0] not in skip]
        with self._signals_held():
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
        if command == "takeoff" and failures:
            role, exc = next(iter(failures.items()))
            raise FlightAbort(f"{role} did not take off ({exc})")
        return failures

    def _signals_held(self):
        """SIGINT and SIGTERM noted (``interrupted``) instead of raised while every drone is sent a command it must
        finish: a KeyboardInterrupt in the middle would leave a landing cut short, or a drone whose takeoff was
        under way unlanded. The caller acts on it after."""
        def note(signum):
            self.interrupted = True
            log.warning("signal %d: held until every drone has answered its takeoff or landing", signum)

        return _signals_noted(note)


@contextlib.contextmanager
def _signals_noted(note):
    """SIGINT and SIGTERM passed to ``note(signum)`` instead of raised, in the main thread (elsewhere no signal
    arrives); the handlers before it are back after."""
    if not _main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, lambda signum, frame: note(signum)) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def open_flight_day(config: FlightDayConfig, runner: str, chasers: str, twin: bool = False, **twin_options):
    """A connected `FlightDay`: links to the configured drones and their mocap, or with ``twin`` to a
    `pb_pursuit.sim2real.twin.TelloTwin` of the flight room with the drones at their homes; everything is
    closed on the way out (the drones were landed by the episodes)."""
    from pb_pursuit.sim2real.mocap import MocapAdapter
    from pb_pursuit.sim2real.tello_link import TelloLink

    server, links, mocap = None, {}, None
    try:
        link_options = dict(config.link)
        mocap_options = dict(config.mocap)
        if twin:
            from pb_pursuit.sim2real.twin import TelloTwin

            homes = config.homes or tuple((x, y) for x, y in FLIGHT_HOMES)
            server = TelloTwin(n_drones=len(config.roles), positions=[list(h) for h in homes], arena=FLIGHT_ARENA,
                               state_port=link_options.get("state_port", 8890), **twin_options).start()
            addresses = dict(zip(config.roles, server.addresses))
            link_options["local_ip"] = "127.0.0.1"
            names = {ip: config.body(role) for role, ip in addresses.items()}
            mocap = MocapAdapter("twin", {"twin": server, "names": names},
                                 stale_s=float(mocap_options.get("stale_s", 0.1)))
        else:
            addresses = dict(config.drones)
            mocap = MocapAdapter(mocap_options.get("system", "vrpn"), dict(mocap_options.get("params", ())),
                                 bodies=[config.body(r) for r in config.roles] + (
                                     [config.target_body] if config.target_body else []),
                                 up_axis=mocap_options.get("up_axis", "y"),
                                 stale_s=float(mocap_options.get("stale_s", 0.1)))
        for role in config.roles:
            links[role] = TelloLink(addresses[role], **link_options)
            links[role].connect()
        day = FlightDay(config, runner, chasers, links, mocap)
        day.twin = server
        if twin:
            day.homes = homes
        yield day
    finally:
        signals = []  # held while the drones are landed and everything closed: all of it must happen
        with _signals_noted(signals.append):
            for role, link in links.items():
                if link.flying:  # the episodes land every drone; this is for an error outside them
                    log.critical("%s is still flying as the flight day closes: land sent, unconfirmed", role)
                    with contextlib.suppress(OSError, RuntimeError):
                        link.land(wait=False)
            for link in links.values():  # closed only once every land has gone
                link.close()
            if mocap is not None:
                mocap.close()
            if server is not None:
                server.close()
        if signals:
            raise KeyboardInterrupt(f"signal {signals[0]} while the flight day closed")


class _TickLog:
    """The per-tick CSV of an episode, flushed (and synced) every second."""

    def __init__(self, handle, roles, latencies: list):
        self.handle, self.latencies = handle, latencies
        self.writer = csv.writer(handle)
        self.roles = roles
        header = ["t"]
        for role in roles:
            header += [f"{role}_{c}" for c in ("x", "y", "z", "yaw", "a", "b", "c", "d", "obs", "action")]
        self.writer.writerow(header + ["latency_ms"])
        self.start = time.monotonic()
        self.flushed = self.start

    def tick(self, pos, yaws, sticks, arrived, policy_io: dict) -> None:
        """One row: each drone's pose and sticks, and (while the policies fly) the observation it was shown and
        the action it returned, space-separated; the latency is taken first, before any formatting."""
        latency_ms = 1e3 * (time.perf_counter() - arrived)
        self.latencies.append(latency_ms)
        row = [round(time.monotonic() - self.start, 4)]
        for k, values in enumerate(sticks):
            obs, action = policy_io.get(self.roles[k], ((), ()))
            row += [round(float(v), 4) for v in pos[k]] + [round(float(yaws[k]), 4)] + list(values)
            row += [" ".join(f"{float(v):.4g}" for v in obs), " ".join(f"{float(v):.4g}" for v in action)]
        self.writer.writerow(row + [round(latency_ms, 3)])
        if time.monotonic() - self.flushed >= 1.0:
            self.close()
            self.flushed = time.monotonic()

    def close(self) -> None:
        self.handle.flush()
        os.fsync(self.handle.fileno())


class _Ticker:
    """Paces a loop at ``rate_hz`` at most. Given the last frame's arrival and a ``warm`` call, it also runs
    ``warm`` ``WARM_LEAD_S`` before the next frame is due (one loop period after the last, or later when the
    frames come more slowly than the loop: their spacing is followed), so that the policies' weights are in the
    cache when it comes."""

    def __init__(self, rate_hz: float):
        self.period = 1.0 / rate_hz
        self.next = time.perf_counter() + self.period
        self.spacing, self._last_arrival = self.period, None  # of the frames the loop was given

    def wait(self, arrived: float | None = None, warm=None) -> None:
        if warm is not None and arrived is not None:
            if self._last_arrival is not None:
                self.spacing += 0.2 * (arrived - self._last_arrival - self.spacing)
            self._last_arrival = arrived
            _sleep_until(max(self.next, arrived + self.spacing) - WARM_LEAD_S)
            warm()
        _sleep_until(self.next)
        self.next = max(self.next + self.period, time.perf_counter())


def _sleep_until(when: float) -> None:
    delay = when - time.perf_counter()
    if delay > 0:
        time.sleep(delay)


def _percentiles(values) -> dict | None:
    """p50, p99 and max of the loop latencies [ms] (None before any tick)."""
    if not values:
        return None
    p50, p99 = np.percentile(values, [50, 99])
    return {"p50": round(float(p50), 3), "p99": round(float(p99), 3), "max": round(float(max(values)), 3),
            "ticks": len(values)}


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()
