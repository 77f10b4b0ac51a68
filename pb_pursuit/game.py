"""The multi-pursuit-evasion game's rules: spawns, observations, rewards and outcomes, over arrays of positions.

Nothing here talks to PyBullet: the environments hand in positions, yaws and the simulator's contacts. A step's
work over all drones is one compiled call for the observation frames (`ObservationLayout`) and one for the
too-close check (`Referee`), like the physics kernel: a few numpy calls on 3 drones would cost more than both.
Decisions the paper leaves open, taken here and tested in tests/test_game.py:
- The runner reaching the target is a contact of its box collider with the target box. Reaching pays C1.
- A runner-chaser contact is a capture; if the runner touches the target and a chaser in the same step, the
  capture counts (the crash happened). A runner touching a wall, the floor or the ceiling crashes: "the
  chasers capture the runner or push the runner to walls", so that is the chasers' success too and pays
  them C1, like a capture. Every outcome but "reached" is the chasers' success: sr_r + sr_c = 1.
- A chaser touching a wall, floor, ceiling, the target or another chaser crashes: it pays -C2, its motors stop
  and it leaves the game (the episode goes on for the others).
- The too-close penalty -C2 H(d_eps - d_min) is paid when a chaser comes closer than d_eps to a teammate,
  once per approach: again only after it has been at least d_eps away. Paid every step, it would dwarf
  every other term (C2 = 1000 against an existential -10 per step).
- The runner's end-of-episode term C1 (1 - |p_rg,T| / |p_rg,0|) is paid at the timeout.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numba
import numpy as np

from pb_pursuit.arena import ArenaConfig
from pb_pursuit.kernel import PHYSICS_FLAGS

OUTCOMES = ("reached", "captured", "runner_crash", "timeout")
ROLES = ("runner", "chaser")
FRAMES = ("world", "yaw")  # observations in the world frame, or each drone's own yaw frame
ACT_DIMS = (3, 4)  # [vx, vy, vz] or [vx, vy, vz, yaw_rate]
OBSTACLES = ("wall", "floor", "ceiling")


@dataclasses.dataclass(frozen=True)
class Spawn:
    """Where an episode starts: target centre (3,), runner (3,), chasers (N, 3), yaws (N + 1,) runner first."""

    target: np.ndarray
    runner: np.ndarray
    chasers: np.ndarray
    yaws: np.ndarray


@dataclasses.dataclass(frozen=True)
class GameConfig:
    """The paper's game, every constant configurable (see the env docstring for the table)."""

    n_chasers: int = 2
    vmax: float = 1.0
    runner_vmax: float | None = None
    omega_max: float = 20.0
    action_dim: int = 4
    max_steps: int = 1000
    w1: float = 10000.0
    c1: float = 1000.0
    c2: float = 1000.0
    d_eps: float = 0.5
    frame: str = "world"
    velocities: bool = False
    history: int = 1
    spawn_clearance: float = 0.4
    spawn_separation: float = 1.0
    physics: str = "full"
    pyb_hz: int = 240
    ctrl_hz: int = 48
    arena: ArenaConfig = ArenaConfig()

    def __post_init__(self):
        if not isinstance(self.n_chasers, (int, np.integer)) or self.n_chasers < 0:
            raise ValueError(f"n_chasers must be an integer >= 0, got {self.n_chasers!r}")
        for name in ("vmax", "omega_max", "w1", "c1", "c2", "d_eps", "spawn_separation", "spawn_clearance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        if self.runner_vmax is not None and not (np.isfinite(self.runner_vmax) and self.runner_vmax > 0):
            raise ValueError(f"runner_vmax must be > 0 (or None: same as vmax), got {self.runner_vmax!r}")
        if self.action_dim not in ACT_DIMS:
            raise ValueError(f"action_dim must be 3 (no yaw) or 4, got {self.action_dim!r}")
        if not isinstance(self.max_steps, (int, np.integer)) or self.max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {self.max_steps!r}")
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be 'world' or 'yaw', got {self.frame!r}")
        if not isinstance(self.history, (int, np.integer)) or self.history < 1:
            raise ValueError(f"history must be an integer >= 1, got {self.history!r}")
        if self.physics not in PHYSICS_FLAGS:
            raise ValueError(f"physics must be one of {sorted(PHYSICS_FLAGS)}, got {self.physics!r}")

    @property
    def n_drones(self) -> int:
        return self.n_chasers + 1

    @property
    def speed_limits(self) -> np.ndarray:
        """vmax per drone, runner first [m/s]."""
        runner = self.vmax if self.runner_vmax is None else self.runner_vmax
        return np.array([runner] + [self.vmax] * self.n_chasers)

    @property
    def step_penalty(self) -> float:
        return -self.w1 / self.max_steps

    def frame_width(self, role: str) -> int:
        """Length of one observation frame: relative positions (and, with ``velocities``, own velocity)."""
        return frame_width(role, self.n_chasers, self.velocities)


def frame_width(role: str, n_chasers: int, velocities: bool) -> int:
    """Length of one observation frame of ``role``: 3 per relative vector (the runner sees the target and
    every chaser, a chaser its teammates and the runner), +3 for the own velocity with ``velocities``."""
    n_vectors = n_chasers + 1 if role == "runner" else n_chasers
    return 3 * n_vectors + (3 if velocities else 0)


# ------------------------------------------------------------------------------------------ spawning
def random_spawn(rng: np.random.Generator, config: GameConfig) -> Spawn:
    """Target, runner and chasers uniform in the room, ``spawn_clearance`` from every surface and
    ``spawn_separation`` apart (rejection sampling, a bounded number of tries); random yaws."""
    lo, hi = config.arena.bounds()
    lo, hi = lo + config.spawn_clearance, hi - config.spawn_clearance
    n = config.n_chasers + 2
    for _ in range(1000):
        points = rng.uniform(lo, hi, size=(n, 3))
        gaps = np.linalg.norm(points[:, None] - points[None], axis=-1) + np.eye(n) * 1e9
        if gaps.min() >= config.spawn_separation:
            break
    else:
        raise ValueError(f"cannot place {n} objects {config.spawn_separation} m apart in the room; lower "
                         f"spawn_separation or n_chasers")
    return Spawn(points[0], points[1], points[2:], rng.uniform(-np.pi, np.pi, size=config.n_drones))


# The paper's test (target [1.0, 3.5, 0.5], runner [1.0, 0.0, 0.2]) lives in a frame whose origin is not the
# room's centre; shifted by PAPER_TEST_SHIFT it keeps the 3.5 m runner-target geometry inside our 5 x 5 room.
PAPER_TEST_TARGET = np.array([1.0, 3.5, 0.5])
PAPER_TEST_RUNNER = np.array([1.0, 0.0, 0.2])
PAPER_TEST_SHIFT = np.array([-1.0, -1.75, 0.0])
PAPER_TEST_NOISE = 0.2


def paper_test_spawn(rng: np.random.Generator, config: GameConfig) -> Spawn:
    """The paper's fixed test: target and runner fixed (runner plus noise in a 0.2 m ball, kept at least
    spawn_clearance / 2 above the floor), chasers random as in `random_spawn`."""
    direction = rng.normal(size=3)
    noise = direction / np.linalg.norm(direction) * PAPER_TEST_NOISE * rng.uniform() ** (1 / 3)
    runner = PAPER_TEST_RUNNER + PAPER_TEST_SHIFT + noise
    runner[2] = max(runner[2], config.spawn_clearance / 2)
    target = PAPER_TEST_TARGET + PAPER_TEST_SHIFT
    base = random_spawn(rng, config)
    chasers = base.chasers.copy()
    for k in range(len(chasers)):
        for _ in range(1000):
            if min(np.linalg.norm(chasers[k] - runner), np.linalg.norm(chasers[k] - target)) >= config.spawn_separation:
                break
            chasers[k] = random_spawn(rng, dataclasses.replace(config, n_chasers=0)).runner
    return Spawn(target, runner, chasers, base.yaws)


SCENARIOS: dict[str, Callable[[np.random.Generator, GameConfig], Spawn]] = {
    "random": random_spawn,
    "paper-test": paper_test_spawn,
}


def scenario_spawner(scenario) -> Callable[[np.random.Generator, GameConfig], Spawn]:
    """A scenario name from SCENARIOS or a callable (rng, config) -> Spawn (the custom-spawn hook)."""
    if callable(scenario):
        return scenario
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {sorted(SCENARIOS)} or a callable (rng, config) -> Spawn, "
                         f"got {scenario!r}")
    return SCENARIOS[scenario]


# ------------------------------------------------------------------------------------------ observations
class ObservationLayout:
    """Every drone's observation frame from the positions, for one GameConfig, in one compiled call.

    runner: [p_g - p_r, p_c1 - p_r, ..., p_cN - p_r]; chaser i: [p_cj - p_ci for j != i in order, p_r - p_ci];
    then the drone's own velocity if ``velocities``; all in the world frame, or in each drone's yaw frame.
    Frames are padded with zeros to the longest (the runner's) width; `frame_width(role)` is each role's.
    Vector k of drone i is ``point[head[i, k]] - point[tail[i, k]]`` in the table of points [positions (n),
    target, zero, velocities (n)]; the tables are fixed by the config, so a step costs one call whatever the
    number of drones.
    """

    def __init__(self, config: GameConfig):
        n = config.n_drones
        self.config = config
        self.width = config.frame_width("runner")  # the longest frame; the others are padded to it
        target, zero, velocity = n, n + 1, n + 2
        self._head = np.full((n, self.width // 3), zero, dtype=np.int64)
        self._tail = np.full_like(self._head, zero)
        heads = [[target] + list(range(1, n))] + [[j for j in range(1, n) if j != i] + [0] for i in range(1, n)]
        for i, rows in enumerate(heads):
            self._head[i, :len(rows)] = rows
            self._tail[i, :len(rows)] = i
            if config.velocities:
                self._head[i, len(rows)] = velocity + i
        self.rotates = config.frame == "yaw"
        self._no_yaws = np.zeros(n)

    def frames(self, target, pos, vel, yaws=None, out=None) -> np.ndarray:
        """(n, width) frames, runner first, from target (3,), positions and velocities (n, 3) [world frame] and
        yaws (n,) [rad] (needed with ``frame="yaw"`` only), written to ``out`` (n, width) if given, else to a
        fresh float64 array, which is returned."""
        if yaws is None:
            if self.rotates:
                raise ValueError("yaws (n,) [rad] are needed for observations in the yaw frame, got None")
            yaws = self._no_yaws
        if out is None:
            out = np.empty((self.config.n_drones, self.width))
        _write_frames(self._head, self._tail, pos, vel, target, yaws, self.rotates, out)
        return out


@numba.njit(cache=True)
def _write_frames(head, tail, pos, vel, target, yaws, rotate, out):
    n = pos.shape[0]
    points = np.zeros((2 * n + 2, 3))
    points[:n] = pos
    points[n] = target
    points[n + 2:] = vel
    for i in range(n):
        c, s = (math.cos(yaws[i]), math.sin(yaws[i])) if rotate else (1.0, 0.0)
        for k in range(head.shape[1]):
            x = points[head[i, k], 0] - points[tail[i, k], 0]
            y = points[head[i, k], 1] - points[tail[i, k], 1]
            out[i, 3 * k] = c * x + s * y
            out[i, 3 * k + 1] = c * y - s * x
            out[i, 3 * k + 2] = points[head[i, k], 2] - points[tail[i, k], 2]


# ------------------------------------------------------------------------------------------ rules
@dataclasses.dataclass
class StepResult:
    rewards: np.ndarray  # (n,) runner first
    outcome: str | None  # one of OUTCOMES when the episode ends
    crashed: tuple  # drone indices of the chasers that crashed this step (and left the game)


class Referee:
    """The rules applied to one episode step by step: `start` it at reset, then `judge` every step.

    It keeps what the rules remember between steps: which chasers are still in the game (``active``), which
    were within d_eps of a teammate after the previous step, and the runner's start distance to the target.
    """

    def __init__(self, config: GameConfig):
        self.config = config
        n = config.n_drones
        self.active = np.ones(n, dtype=bool)
        self._rewards = np.empty(n)  # what a step pays before any event: the step penalty to those still in
        self._apart = np.ones(n, dtype=bool)  # chasers not within d_eps of a teammate after the last step
        self.target = np.zeros(3)
        self.start_distance = 1.0

    def start(self, runner, target) -> None:
        """A new episode: everyone in, the runner at ``runner`` (3,) and the target at ``target`` (3,) [m]."""
        self.active[:] = True
        self._rewards[:] = self.config.step_penalty
        self._apart[:] = True
        self.target = np.array(target, dtype=float)
        self.start_distance = float(np.linalg.norm(self.target - np.asarray(runner, dtype=float)))

    def judge(self, contacts, pos, step: int) -> StepResult:
        """Rewards and outcome of step ``step`` (counted from 1), from the simulator's contacts (the list of
        `Simulator.contacts`) and the new positions (n, 3); chasers that crashed leave the game."""
        cfg, active = self.config, self.active
        rewards = self._rewards.copy()
        runner_hits, crashed = set(), ()
        if contacts:
            hit = set()
            for a, b in contacts:
                if a == 0:
                    runner_hits.add(b)
                elif active[a]:
                    # contacts hold drone pairs (a, b) with a < b, so b is a surface, the target or a teammate:
                    # every one of them is fatal to a chaser
                    hit.add(a)
                    if isinstance(b, int) and active[b]:
                        hit.add(b)
            crashed = tuple(sorted(hit))
        captured = any(isinstance(b, int) and active[b] for b in runner_hits)
        if crashed:
            out = list(crashed)
            rewards[out] -= cfg.c2
            active[out] = False
            self._rewards[out] = 0.0
        if cfg.n_chasers > 1:
            _charge_too_close(pos, active, self._apart, cfg.d_eps, cfg.c2, rewards)

        outcome = None
        if captured:
            outcome = "captured"
        elif "target" in runner_hits:
            outcome = "reached"
        elif not runner_hits.isdisjoint(OBSTACLES):
            outcome = "runner_crash"
        elif step >= cfg.max_steps:
            outcome = "timeout"
        if outcome == "reached":
            rewards[0] += cfg.c1
        elif outcome in ("captured", "runner_crash"):
            rewards[0] -= cfg.c2
            rewards[1:][active[1:]] += cfg.c1
        elif outcome == "timeout":
            rewards[0] += cfg.c1 * (1.0 - np.linalg.norm(self.target - pos[0]) / self.start_distance)
        return StepResult(rewards, outcome, crashed)


@numba.njit(cache=True)
def _charge_too_close(pos, active, apart, d_eps, c2, rewards):
    """Charge c2 to every chaser in the game now within d_eps of a teammate in the game that was apart from all
    of them after the previous step (``apart``, updated)."""
    n = pos.shape[0]
    for i in range(1, n):
        close = False
        for j in range(1, n):
            if j != i and active[i] and active[j]:
                dx, dy, dz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
                close = close or math.sqrt(dx * dx + dy * dy + dz * dz) < d_eps
        if close and apart[i]:
            rewards[i] -= c2
        apart[i] = not close
