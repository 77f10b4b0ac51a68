"""Where episodes start: the scenarios by name ("random", "paper-test", "flight-geometry") and the custom-spawn
hook."""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import cast

import numpy as np

from pb_pursuit.common.checks import check_count
from pb_pursuit.core.arena import ArenaConfig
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
    spawn_clearance / 2 above the floor), chasers random as in `random_spawn`: each redrawn until it is
    ``spawn_separation`` from the runner, the target and every other chaser."""
    direction = rng.normal(size=3)
    noise = direction / np.linalg.norm(direction) * PAPER_TEST_NOISE * rng.uniform() ** (1 / 3)
    runner = PAPER_TEST_RUNNER + PAPER_TEST_SHIFT + noise
    runner[2] = max(runner[2], config.spawn_clearance / 2)
    target = PAPER_TEST_TARGET + PAPER_TEST_SHIFT
    base = random_spawn(rng, config)
    chasers = base.chasers.copy()
    for k in range(len(chasers)):
        for _ in range(1000):
            others = np.vstack([runner, target, np.delete(chasers, k, axis=0)])
            if np.linalg.norm(others - chasers[k], axis=1).min() >= config.spawn_separation:
                break
            chasers[k] = random_spawn(rng, dataclasses.replace(config, n_chasers=0)).runner
        else:
            raise ValueError(f"cannot place chaser {k} {config.spawn_separation} m from the paper test's runner, "
                             f"its target and the other chasers; lower spawn_separation or n_chasers")
    return Spawn(target, runner, chasers, base.yaws)


# The flights of the paper's "Physical Experiments": an 8 x 7 x 4 m enclosure, the 20 x 30 x 20 cm parcel box
# fixed at FLIGHT_TARGET, the runner at FLIGHT_RUNNER with noise, and the two chasers mirrored about the line of
# sight (runner to target) on lines at FLIGHT_ANGLES to it, starting at equally spaced points along each line.
# The paper gives neither the points nor the runner's noise: FLIGHT_POINTS are this project's choice, from
# where two 30 cm colliders no longer overlap on the 10 degree line (2 d sin(10) > 0.5 m) to just short of
# the target, and the runner's noise is a 0.1 m ball.
FLIGHT_ARENA = ArenaConfig(size=(8.0, 7.0, 4.0), target_position=(-2.0, 0.8, 1.0), target_size=(0.2, 0.3, 0.2))
FLIGHT_TARGET = np.array(FLIGHT_ARENA.target_position)
FLIGHT_RUNNER = np.array([0.45, 1.3, 1.0])
FLIGHT_RUNNER_NOISE = 0.1
FLIGHT_ANGLES = (60.0, 40.0, 30.0, 22.5, 15.0, 10.0)  # degrees from the line of sight
FLIGHT_POINTS = (1.5, 1.75, 2.0, 2.25)  # distances [m] from the runner along each line


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A named way to start episodes: ``spawn(rng, config) -> Spawn``, and the game settings it brings
    (``settings``, (name, value) pairs such as its room) unless the game is given them explicitly."""

    name: str
    spawn: Callable[[np.random.Generator, GameConfig], Spawn]
    settings: tuple = ()

    def check(self, config: GameConfig) -> None:
        """ValueError if the scenario cannot start a game of ``config`` (every game, here)."""


@dataclasses.dataclass(frozen=True)
class FlightGeometry:
    """The flights' geometry (the constants above): chasers on the ``angle`` [deg] line at point ``point``
    (an index into FLIGHT_POINTS), each drawn per episode where None; judged by distance as the flights were
    (capture within 0.35 m, arrival within 0.20 m of the box's centre; the authors' flight script used 0.35 m
    for the arrival too)."""

    angle: float | None = None
    point: int | None = None
    name = "flight-geometry"
    settings = (("arena", FLIGHT_ARENA), ("judge", "distance"))

    def __post_init__(self):
        if self.angle is not None and not (isinstance(self.angle, (int, float)) and not isinstance(self.angle, bool)
                                           and 0 < self.angle < 90):
            raise ValueError(f"angle must be in (0, 90) degrees from the line of sight (the flights flew "
                             f"{list(FLIGHT_ANGLES)}), or None to draw one of those; got {self.angle!r}")
        if self.point is not None:
            check_count(f"point (an index into the start points {list(FLIGHT_POINTS)} m)", self.point,
                        maximum=len(FLIGHT_POINTS) - 1)

    def check(self, config: GameConfig) -> None:
        """ValueError unless the game has the flights' two chasers and a room that holds every start this
        scenario can draw (with the runner's noise and a drone's half size to spare)."""
        if config.n_chasers != 2:
            raise ValueError(f"the flight geometry places two chasers mirrored about the line of sight; "
                             f"n_chasers must be 2, got {config.n_chasers}")
        angles = FLIGHT_ANGLES if self.angle is None else (self.angle,)
        points = FLIGHT_POINTS if self.point is None else (FLIGHT_POINTS[self.point],)
        starts = [FLIGHT_TARGET, FLIGHT_RUNNER] + [c for a in angles for d in points
                                                   for c in _mirrored(FLIGHT_RUNNER, a, d)]
        if not config.arena.contains(np.array(starts), margin=FLIGHT_RUNNER_NOISE + 0.15):
            raise ValueError(f"the flight geometry's starts do not fit the room {config.arena.bounds().tolist()}: "
                             f"keep the scenario's own room (8 x 7 x 4 m) or give a larger one")

    def spawn(self, rng: np.random.Generator, config: GameConfig) -> Spawn:
        direction = rng.normal(size=3)
        runner = FLIGHT_RUNNER + direction / np.linalg.norm(direction) * FLIGHT_RUNNER_NOISE * rng.uniform() ** (1 / 3)
        angle = self.angle if self.angle is not None else FLIGHT_ANGLES[rng.integers(len(FLIGHT_ANGLES))]
        distance = FLIGHT_POINTS[self.point if self.point is not None else rng.integers(len(FLIGHT_POINTS))]
        return Spawn(FLIGHT_TARGET.copy(), runner, _mirrored(runner, angle, distance), spawn_yaws(rng, config))


def _mirrored(runner, angle: float, distance: float) -> np.ndarray:
    """The two chaser starts (2, 3): ``distance`` from ``runner`` on the lines ``angle`` [deg] either side of
    the line of sight to the target, at the runner's height."""
    sight = FLIGHT_TARGET[:2] - runner[:2]
    sight = sight / np.linalg.norm(sight)
    chasers = []
    for side in (1.0, -1.0):
        c, s = np.cos(np.radians(side * angle)), np.sin(np.radians(side * angle))
        along = np.array([c * sight[0] - s * sight[1], s * sight[0] + c * sight[1]])
        chasers.append(np.array([*(runner[:2] + distance * along), runner[2]]))
    return np.array(chasers)


SCENARIOS = {
    "random": Scenario("random", random_spawn),
    "paper-test": Scenario("paper-test", paper_test_spawn),
    "flight-geometry": FlightGeometry(),
}


def resolve_scenario(scenario):
    """The scenario ``scenario`` names: a name from SCENARIOS, a `Scenario` or `FlightGeometry`, or a callable
    (rng, config) -> Spawn (the custom-spawn hook, bringing no settings)."""
    if isinstance(scenario, (Scenario, FlightGeometry)):
        return scenario
    if isinstance(scenario, str) and scenario in SCENARIOS:
        return SCENARIOS[scenario]
    if callable(scenario):
        return Scenario("custom", cast(Callable[[np.random.Generator, GameConfig], Spawn], scenario))
    raise ValueError(f"scenario must be one of {sorted(SCENARIOS)}, a Scenario or a callable (rng, config) -> "
                     f"Spawn, got {scenario!r}")
