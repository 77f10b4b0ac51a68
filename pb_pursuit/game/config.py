"""The game's settings as one frozen, checked dataclass (the table is the env's docstring)."""
from __future__ import annotations

import dataclasses

import numpy as np

from pb_pursuit.common.checks import MAX_CHASERS, check_choice, check_count, check_positive, check_switch
from pb_pursuit.common.vocabulary import ACT_DIMS, DYNAMICS, DYNAMICS_PHYSICS, FRAMES, PHYSICS, frame_width
from pb_pursuit.core.arena import ArenaConfig

YAW_SPAWNS = ("random", "zero")  # drones start with a uniform random heading, or all facing +x
TOO_CLOSE = ("per_step", "per_approach")  # the too-close penalty on every step within d_eps, or once per approach
CRASH_COSTS = ("remaining", "paper")  # a crash also costs what staying in could still have cost, or only -C2
JUDGES = ("contact", "distance")  # outcomes from contacts only, or also from the flights' distances
CHASER_EXISTENTIALS = ("per_step", "at_capture")  # the chasers' -w1/T_max every step, or the same sum at the end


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
    too_close: str = "per_approach"
    crash_cost: str = "remaining"
    chaser_existential: str = "per_step"
    judge: str = "contact"
    capture_distance: float = 0.35
    arrival_distance: float = 0.20
    frame: str = "yaw"
    yaw_spawn: str = "random"
    velocities: bool = False
    history: int = 1
    spawn_clearance: float = 0.4
    spawn_separation: float = 1.0
    dynamics: str = "tello"
    physics: str | None = None  # None: the dynamics preset's ("full" for "tello", "pyb" for "paper")
    pyb_hz: int = 240
    ctrl_hz: int = 48
    arena: ArenaConfig = ArenaConfig()

    def __post_init__(self):
        check_count("n_chasers", self.n_chasers, maximum=MAX_CHASERS)
        for name in ("vmax", "omega_max", "w1", "c1", "c2", "d_eps", "spawn_separation", "spawn_clearance",
                     "capture_distance", "arrival_distance"):
            check_positive(name, getattr(self, name))
        if self.runner_vmax is not None:
            check_positive("runner_vmax (or None: same as vmax)", self.runner_vmax)
        check_choice("action_dim (3: no yaw rate, or 4)", self.action_dim, ACT_DIMS)
        check_count("max_steps", self.max_steps, minimum=1, maximum=10**7)
        check_choice("frame", self.frame, FRAMES)
        check_choice("yaw_spawn", self.yaw_spawn, YAW_SPAWNS)
        check_choice("too_close", self.too_close, TOO_CLOSE)
        check_choice("crash_cost", self.crash_cost, CRASH_COSTS)
        check_choice("chaser_existential", self.chaser_existential, CHASER_EXISTENTIALS)
        check_choice("judge", self.judge, JUDGES)
        if self.frame == "world" and not (self.yaw_spawn == "zero" and self.action_dim == 3):
            raise ValueError(f"frame='world' with yaw_spawn={self.yaw_spawn!r} and action_dim={self.action_dim} "
                             f"hides the heading: the actions move a drone in its own yaw frame, which a world-frame "
                             f"observation does not show. Use frame='yaw' (the default), or frame='world' with "
                             f"yaw_spawn='zero' and action_dim=3 (the drones then never turn)")
        check_switch("velocities", self.velocities)
        check_count("history", self.history, minimum=1, maximum=1000)
        check_count("pyb_hz [Hz]", self.pyb_hz, minimum=1)
        check_count("ctrl_hz [Hz]", self.ctrl_hz, minimum=1)
        check_choice("dynamics", self.dynamics, DYNAMICS)
        if self.physics is None:
            object.__setattr__(self, "physics", DYNAMICS_PHYSICS[self.dynamics])
        check_choice("physics", self.physics, PHYSICS)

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

