"""Where episodes start: the scenarios by name ("random", "paper-test") and the custom-spawn hook."""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import cast

import numpy as np

from pb_pursuit.game.config import GameConfig


@dataclasses.dataclass(frozen=True)
class Spawn:
    """Where an episode starts: target centre (3,), runner (3,), chasers (N, 3), yaws (N + 1,) runner first."""

    target: np.ndarray
    runner: np.ndarray
    chasers: np.ndarray
    yaws: np.ndarray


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
    return Spawn(points[0], points[1], points[2:], spawn_yaws(rng, config))


def spawn_yaws(rng: np.random.Generator, config: GameConfig) -> np.ndarray:
    """Start headings (n_drones,), runner first: uniform in [-pi, pi), or zero with ``yaw_spawn="zero"`` (drawn
    either way, so that the rest of the episode's draws do not depend on it)."""
    yaws = rng.uniform(-np.pi, np.pi, size=config.n_drones)
    return yaws if config.yaw_spawn == "random" else np.zeros_like(yaws)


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
        return cast(Callable[[np.random.Generator, GameConfig], Spawn], scenario)
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {sorted(SCENARIOS)} or a callable (rng, config) -> Spawn, "
                         f"got {scenario!r}")
    return SCENARIOS[scenario]
