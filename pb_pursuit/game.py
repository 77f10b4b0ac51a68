"""The multi-pursuit-evasion game's rules: spawns, observations, rewards and outcomes, as numpy over positions.

Nothing here talks to PyBullet: the environments hand in positions, yaws and the simulator's contacts.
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
from typing import Callable

import numpy as np

from pb_pursuit.arena import ArenaConfig
from pb_pursuit.kernel import PHYSICS_FLAGS

OUTCOMES = ("reached", "captured", "runner_crash", "timeout")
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
        if self.action_dim not in (3, 4):
            raise ValueError(f"action_dim must be 3 (no yaw) or 4, got {self.action_dim!r}")
        if not isinstance(self.max_steps, (int, np.integer)) or self.max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {self.max_steps!r}")
        if self.frame not in ("world", "yaw"):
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
        n_vectors = self.n_chasers + 1 if role == "runner" else self.n_chasers
        return 3 * n_vectors + (3 if self.velocities else 0)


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
def yaw_rotations(yaws: np.ndarray) -> np.ndarray:
    """(n, 3, 3) world-to-yaw-frame rotations."""
    c, s = np.cos(yaws), np.sin(yaws)
    rot = np.zeros((len(yaws), 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, s, -s, c, 1.0
    return rot


def observation_frames(config: GameConfig, target, pos, vel, yaws) -> np.ndarray:
    """One observation frame per drone (runner first), each padded to the longest width.

    runner: [p_g - p_r, p_c1 - p_r, ..., p_cN - p_r]; chaser i: [p_cj - p_ci for j != i in order, p_r - p_ci];
    then the drone's own velocity if ``velocities``; all in the world frame, or in each drone's yaw frame.
    """
    n = config.n_drones
    rel = pos[None, :, :] - pos[:, None, :]  # rel[i, j] = p_j - p_i
    vectors = np.empty((n, max(n, 2), 3))
    vectors[0, 0] = target - pos[0]
    vectors[0, 1:n] = rel[0, 1:]
    if n > 1:
        others = ~np.eye(n, dtype=bool)[1:, 1:]
        chaser_rel = rel[1:, 1:][others].reshape(n - 1, n - 2, 3)
        vectors[1:, :n - 2] = chaser_rel
        vectors[1:, n - 2] = rel[1:, 0]
    if config.velocities:
        vectors = np.concatenate([vectors, np.zeros((n, 1, 3))], axis=1)
        vectors[0, n] = vel[0]
        vectors[1:, n - 1] = vel[1:]
    if config.frame == "yaw":
        vectors = np.einsum("nab,nkb->nka", yaw_rotations(yaws), vectors)
    return vectors.reshape(n, -1)


# ------------------------------------------------------------------------------------------ rules
@dataclasses.dataclass
class StepResult:
    rewards: np.ndarray  # (n,) runner first
    outcome: str | None  # one of OUTCOMES when the episode ends
    crashed: np.ndarray  # (n,) bool, chasers that crashed this step


def judge(config: GameConfig, contacts, pos, target, active, too_close_before, start_distance, step) -> StepResult:
    """Rewards and outcome of one step, from the simulator's contacts and the new positions.

    ``active`` (n,) marks drones still in the game (chasers crash out); ``too_close_before`` (n,) which chasers
    were within d_eps of a teammate after the previous step (updated in place); ``step`` counts from 1.
    """
    n = config.n_drones
    rewards = np.full(n, config.step_penalty)
    rewards[~active] = 0.0
    crashed = np.zeros(n, dtype=bool)
    runner_hits = {b for a, b in contacts if a == 0}
    for a, b in contacts:
        if a == 0 or not active[a]:
            continue
        if b in OBSTACLES or b == "target" or (isinstance(b, int) and b != 0):
            crashed[a] = True
        if isinstance(b, int) and b != 0 and active[b]:
            crashed[b] = True
    rewards[crashed] -= config.c2

    if n > 2:
        gaps = np.linalg.norm(pos[1:, None] - pos[None, 1:], axis=-1) + np.eye(n - 1) * 1e9
        live = active[1:] & ~crashed[1:]
        gaps[~live, :] = np.inf
        gaps[:, ~live] = np.inf
        close = gaps.min(axis=1) < config.d_eps
        entering = close & ~too_close_before[1:]
        rewards[1:][entering] -= config.c2
        too_close_before[1:] = close

    captured = any(isinstance(b, int) and active[b] for b in runner_hits)
    outcome = None
    if captured:
        outcome = "captured"
    elif "target" in runner_hits:
        outcome = "reached"
    elif runner_hits & set(OBSTACLES):
        outcome = "runner_crash"
    elif step >= config.max_steps:
        outcome = "timeout"
    if outcome == "reached":
        rewards[0] += config.c1
    elif outcome in ("captured", "runner_crash"):
        rewards[0] -= config.c2
        chaser_team = active.copy()
        chaser_team[0] = False
        rewards[chaser_team & ~crashed] += config.c1
    elif outcome == "timeout":
        rewards[0] += config.c1 * (1.0 - np.linalg.norm(target - pos[0]) / start_distance)
    return StepResult(rewards, outcome, crashed)
