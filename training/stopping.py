"""The two stop rules of AMS-PPO (the paper's Algorithm 1), as pure functions of what a run has recorded.

- A phase ends when its mean reward "has not improved significantly": `plateaued` compares the best mean
  return over ``window`` consecutive episodes reached within the last ``window`` episodes with the best one
  reached before them; the phase has plateaued when the recent best is not ``min_delta`` above the earlier
  one. It is applied only after ``min_episodes`` episodes (the paper: its first million episodes, l_sw = 1000).
- The schedule ends when the teams' success rates meet: `converged` is |sr_r - sr_c| <= eta (the paper: 0.1),
  or after k_max phases. `schedule_converged` applies the test from phase ``min_phases`` on (the paper: from
  S1; the paper recipe: from S2, see `pb_pursuit.training.recipe.ScheduleSettings`).
"""
from __future__ import annotations

import numpy as np


def window_means(returns, window: int) -> np.ndarray:
    """Mean of each run of ``window`` consecutive episode returns (empty if there are fewer)."""
    values = np.asarray(returns, dtype=float)
    if len(values) < window:
        return np.empty(0)
    sums = np.cumsum(np.concatenate(([0.0], values)))
    return (sums[window:] - sums[:-window]) / window


def plateaued(returns, window: int, min_episodes: int, min_delta: float) -> bool:
    """Whether a phase whose episodes returned ``returns`` (in order) has stopped improving (module docstring)."""
    if len(returns) < max(min_episodes, 2 * window):
        return False
    means = window_means(returns, window)
    earlier, recent = means[:-window], means[-window:]
    return bool(recent.max() < earlier.max() + min_delta)


def converged(sr_runner: float, sr_chaser: float, eta: float) -> bool:
    """The Nash-equilibrium criterion of the paper: the two success rates within ``eta`` of each other."""
    return abs(sr_runner - sr_chaser) <= eta + 1e-9  # rates are ratios of counts: 0.55 - 0.45 > 0.1 in floats


def schedule_converged(phase: int, sr_runner: float, sr_chaser: float, eta: float, min_phases: int) -> bool:
    """`converged` after phase S``phase`` of the schedule, counted only from phase S``min_phases`` on."""
    return phase >= min_phases and converged(sr_runner, sr_chaser, eta)
