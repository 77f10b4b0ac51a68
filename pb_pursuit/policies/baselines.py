"""The paper's scripted baselines and the simplest policies, behind the one interface ``act(obs_batch)``.

The scripted baselines read relative positions in each drone's yaw frame (``frame = "yaw"``) and command no
yaw rate; their velocity is scaled by ``vmax`` into the game's normalised actions.
"""
from __future__ import annotations

import numpy as np

from pb_pursuit.common.checks import check_observations
from pb_pursuit.common.vocabulary import frame_width


class Policy:
    """Base: ``act`` maps (batch, obs_dim) observations to (batch, act_dim) actions in [-1, 1]."""

    frame = "yaw"
    velocities = False
    history = 1

    def __init__(self, role: str, n_chasers: int, act_dim: int = 4, vmax: float = 1.0, seed=None):
        self.role, self.n_chasers, self.act_dim, self.vmax = role, n_chasers, act_dim, vmax
        self.rng = np.random.default_rng(seed)

    def __repr__(self):
        return f"{type(self).__name__}(role={self.role!r}, n_chasers={self.n_chasers}, act_dim={self.act_dim})"

    @property
    def obs_dim(self) -> int:
        """The width of the observations this policy reads (its role's ``history`` frames, with its chaser count)."""
        return self.history * frame_width(self.role, self.n_chasers, self.velocities)

    def observations(self, obs_batch) -> np.ndarray:
        """``obs_batch`` as a (batch, obs_dim) float array; ValueError for another width or a non-finite
        value (a drone must never be sent NaN)."""
        return check_observations(repr(self), obs_batch, self.obs_dim)

    def act(self, obs_batch) -> np.ndarray:
        obs = self.observations(obs_batch)
        velocity = np.clip(self.velocity(obs) / self.vmax, -1.0, 1.0)
        return np.concatenate([velocity, np.zeros((len(obs), self.act_dim - 3))], axis=1).astype(np.float32)

    def velocity(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class RandomPolicy(Policy):
    """Paper baseline (1): moves randomly at up to vmax; a fresh uniform action every call (it reads nothing,
    so its frame does not matter)."""

    def act(self, obs_batch):
        n = len(self.observations(obs_batch))
        return self.rng.uniform(-1.0, 1.0, size=(n, self.act_dim)).astype(np.float32)


class PIDChaser(Policy):
    """Paper baseline (2): a = kp p_cr, kp = 2, towards the runner (the last vector of the observation)."""

    frame = "yaw"
    kp = 2.0

    def velocity(self, obs):
        return self.kp * obs[:, 3 * (self.n_chasers - 1):3 * self.n_chasers]


class PursuitChaser(PIDChaser):
    """The PID chaser at four times the paper's gain (kp = 8): every axis at full speed until the runner is
    within 1/8 m along it. The paper's kp = 2 slows within 0.5 m of the runner, where the Tello-like response
    lets the runner slip away; at kp = 8 the same law, with nothing learned, captures about as often as the
    authors' released chasers (docs/training.md, docs/evaluation.md). Not a paper baseline: a stronger scripted
    chaser to compare learned chasers with, and the teacher the chaser phases are cloned from."""

    kp = 8.0


class LeadChaser(PursuitChaser):
    """Lead pursuit: the `pursuit` law (each axis at full speed until within 1/8 m along it) aimed at where the
    runner will be rather than where it is, ``p + v tau`` with ``tau = LEAD d / vmax`` (``d`` its distance).

    It reads the last two frames with velocities: the runner's velocity is ``v = (p - p_prev) ctrl_hz + v_own``
    in the chaser's yaw frame, exact while the chaser holds its yaw (it commands no yaw rate). Its contract
    names the control rate, so a game of another ``ctrl_hz`` refuses it. Not a paper baseline (the paper's
    chasers see positions only): the teacher that lets a chaser phase start from a chaser that does not merely
    follow a runner it cannot catch from behind. ``LEAD`` = 0.7 aims short of where a runner flying on would be
    after the time to go: it held runners lower than 1 did (docs/training.md has the measurements).
    """

    velocities, history = True, 2
    ctrl_hz = 48
    LEAD = 0.7

    def velocity(self, obs):
        width, runner = frame_width(self.role, self.n_chasers, True), 3 * self.n_chasers
        previous, newest = obs[:, runner - 3:runner], obs[:, width + runner - 3:width + runner]
        runner_velocity = (newest - previous) * self.ctrl_hz + obs[:, width + runner:width + runner + 3]
        tau = self.LEAD * np.linalg.norm(newest, axis=1, keepdims=True) / self.vmax
        return self.kp * (newest + runner_velocity * tau)


class StraightRunner(Policy):
    """Flies straight at the target at vmax, ignoring the chasers (the CPC-TP training opponent)."""

    frame = "yaw"

    def velocity(self, obs):
        to_target = obs[:, :3]
        return self.vmax * to_target / np.maximum(np.linalg.norm(to_target, axis=1, keepdims=True), 1e-9)


class APFRunner(Policy):
    """Paper baseline (APF): attraction to the target (xi = 2, conic beyond d*_g = 0.5 m) and repulsion
    from the nearest chaser within D* = 0.5 m (zeta = 2); the velocity is F = -grad U."""

    frame = "yaw"
    xi, zeta, d_goal, d_safe = 2.0, 2.0, 0.5, 0.5

    def velocity(self, obs):
        to_target = obs[:, :3]
        d = np.linalg.norm(to_target, axis=1, keepdims=True)
        force = np.where(d <= self.d_goal, self.xi * to_target, self.d_goal * self.xi * to_target / np.maximum(d, 1e-9))
        if self.n_chasers:
            chasers = obs[:, 3:3 * (self.n_chasers + 1)].reshape(len(obs), self.n_chasers, 3)
            dist = np.linalg.norm(chasers, axis=2)
            nearest = np.argmin(dist, axis=1)
            rows = np.arange(len(obs))
            big_d = np.maximum(dist[rows, nearest], 1e-6)[:, None]
            away = -chasers[rows, nearest] / big_d  # grad D points from the chaser to the runner
            push = self.zeta * (1.0 / big_d - 1.0 / self.d_safe) / big_d**2 * away
            force = force + np.where(big_d <= self.d_safe, push, 0.0)
        return force


BUILT_IN = {"random": RandomPolicy, "pid": PIDChaser, "pursuit": PursuitChaser, "lead": LeadChaser,
            "apf": APFRunner, "straight": StraightRunner}
BUILT_IN_ROLES = {"pid": ("chaser",), "pursuit": ("chaser",), "lead": ("chaser",), "apf": ("runner",),
                  "straight": ("runner",), "random": ("runner", "chaser")}
