"""The words the game, the policies and the command line share, as plain constants: who plays, how an episode
ends, which frame observations are in, how wide actions and observation frames are, which physics models exist.

Kept apart from the game's rules so that loading a policy (which needs only these) imports neither PyBullet
nor numba.
"""
from __future__ import annotations

ROLES = ("runner", "chaser")
OUTCOMES = ("reached", "captured", "runner_crash", "timeout")
FRAMES = ("world", "yaw")  # observations in the world frame, or each drone's own yaw frame
ACT_DIMS = (3, 4)  # [vx, vy, vz] or [vx, vy, vz, yaw_rate]
OBSTACLES = ("wall", "floor", "ceiling")
# The Simulator's physics models: "pyb" is thrust and yaw torque only; "drag", "downwash" and "ground" add
# that one effect; "full" adds all three (`pb_pursuit.core.kernel.PHYSICS_FLAGS` maps them to kernel flags).
PHYSICS = ("pyb", "drag", "downwash", "ground", "full")
# The scenarios a game can start its episodes from (`pb_pursuit.game.scenarios.SCENARIOS`)
SCENARIO_NAMES = ("random", "paper-test", "flight-geometry")
# The drone dynamics a game is played with: "tello" (the Tello-like response, full aerodynamics) or "paper" (the
# paper's Unity drones: near-ideal velocity tracking, 100 g, no aerodynamic effects); see
# `pb_pursuit.core.params.DYNAMICS`.
DYNAMICS = ("tello", "paper")
# the physics model each dynamics preset flies with unless ``physics=`` says otherwise
DYNAMICS_PHYSICS = {"tello": "full", "paper": "pyb"}


def frame_width(role: str, n_chasers: int, velocities: bool) -> int:
    """Length of one observation frame of ``role``: 3 per relative vector (the runner sees the target and
    every chaser, a chaser its teammates and the runner), +3 for the own velocity with ``velocities``."""
    n_vectors = n_chasers + 1 if role == "runner" else n_chasers
    return 3 * n_vectors + (3 if velocities else 0)


def observation_width(role: str, n_chasers: int, velocities: bool, history: int) -> int:
    """The game's observation width for ``role``: ``history`` frames of `frame_width`."""
    return history * frame_width(role, n_chasers, velocities)

UPDATE_PRECISIONS = ("float32", "bfloat16")  # a PPO update's matrix products (bfloat16: torch's CPU autocast)
BACKENDS = ("local", "ray")  # where independent work runs: this machine's processes, or a Ray cluster
