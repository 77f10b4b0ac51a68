"""The game's rules applied step by step: rewards and outcomes from the simulator's contacts and the positions.

The too-close check over all chasers is one compiled call, like the physics kernel: a few numpy calls on 3
drones would cost more. Decisions the paper leaves open, taken here and tested in tests/game/test_referee.py:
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

import numba
import numpy as np

from pb_pursuit.common.vocabulary import OBSTACLES
from pb_pursuit.game.config import GameConfig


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
