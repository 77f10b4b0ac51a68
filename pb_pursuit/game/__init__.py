"""The multi-pursuit-evasion game's rules as arrays: settings, scenarios, observations and the referee.

Nothing here talks to PyBullet: the environments (`pb_pursuit.envs`) hand in positions, yaws and the
simulator's contacts. The vocabulary (roles, outcomes, frames, action widths) is `pb_pursuit.common.vocabulary`,
re-exported here.
"""
from pb_pursuit.common.vocabulary import ACT_DIMS, FRAMES, OBSTACLES, OUTCOMES, ROLES, frame_width
from pb_pursuit.game.config import GameConfig
from pb_pursuit.game.kernels import quiet_step
from pb_pursuit.game.observations import FrameHistory, ObservationLayout
from pb_pursuit.game.quiet import QuietStep
from pb_pursuit.game.referee import Referee, StepResult
from pb_pursuit.game.scenarios import (
    FLIGHT_ANGLES,
    FLIGHT_ARENA,
    FLIGHT_POINTS,
    PAPER_TEST_NOISE,
    PAPER_TEST_RUNNER,
    PAPER_TEST_SHIFT,
    PAPER_TEST_TARGET,
    SCENARIOS,
    FlightGeometry,
    Scenario,
    Spawn,
    paper_test_spawn,
    random_spawn,
    resolve_scenario,
)

__all__ = ["ACT_DIMS", "FLIGHT_ANGLES", "FLIGHT_ARENA", "FLIGHT_POINTS", "FRAMES", "OBSTACLES", "OUTCOMES",
           "PAPER_TEST_NOISE", "PAPER_TEST_RUNNER", "PAPER_TEST_SHIFT", "PAPER_TEST_TARGET", "ROLES", "SCENARIOS",
           "FlightGeometry", "FrameHistory", "GameConfig", "ObservationLayout", "QuietStep", "Referee", "Scenario",
           "Spawn", "StepResult", "frame_width", "paper_test_spawn", "quiet_step", "random_spawn",
           "resolve_scenario"]
