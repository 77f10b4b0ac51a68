"""Potential-based reward shaping for the runner: F = gamma * Phi(s') - Phi(s) with Phi(s) = -scale * |p_g - p_r|.

Why: the paper's runner reward is sparse (C1 on reaching a 20 cm box, -w1/T_max per step), and on a small
budget PPO does not find the box in a 5 x 5 x 3 m room from it alone (see docs/training.md). A potential-based
term tells the runner every step whether it came closer; Ng, Harada and Russell (1999) show that adding
``gamma * Phi(s') - Phi(s)`` keeps the optimal policies of the task. ``terminal="keep"`` (the default) also
keeps Phi at the last state instead of setting it to 0 there: with Phi(terminal) = 0 the final step would pay
back ``scale * d``, so ending far from the target, by a crash, would earn the largest bonus of the episode.
``terminal="zero"`` is the textbook form. ``scale=0`` turns shaping off (the paper's reward).
"""
from __future__ import annotations

import gymnasium
import numpy as np

from pb_pursuit.common.checks import check_choice

TERMINALS = ("keep", "zero")


class DistanceShaping(gymnasium.Wrapper):
    """A runner env (``info["pos"]``, ``info["target"]``) with the shaping term added to its reward.

    ``info["shaping"]`` holds the term of each step, so that the paper's reward is ``reward - info["shaping"]``.
    """

    def __init__(self, env, scale: float = 100.0, gamma: float = 0.99, terminal: str = "keep"):
        super().__init__(env)
        if not isinstance(scale, (int, float)) or isinstance(scale, bool) or not np.isfinite(scale) or scale < 0:
            raise ValueError(f"shaping scale must be a finite number >= 0, got {scale!r}")
        if not isinstance(gamma, (int, float)) or isinstance(gamma, bool) or not 0.0 < gamma <= 1.0:
            raise ValueError(f"shaping gamma must be in (0, 1], got {gamma!r}")
        check_choice("shaping terminal", terminal, TERMINALS)
        self.scale, self.gamma, self.terminal = float(scale), float(gamma), terminal
        self._potential = 0.0

    def _phi(self, info) -> float:
        return -self.scale * float(np.linalg.norm(np.asarray(info["target"]) - np.asarray(info["pos"])))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._potential = self._phi(info)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        potential = self._phi(info)
        after = 0.0 if (terminated and self.terminal == "zero") else potential
        shaping = self.gamma * after - self._potential
        self._potential = potential
        info["shaping"] = shaping
        return obs, float(reward) + shaping, terminated, truncated, info
