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
- The too-close penalty -C2 H(d_eps - d_min): ``too_close="per_approach"`` (the default) pays it once per
  approach (again only after the chaser has been at least d_eps away); ``"per_step"`` pays it on every step a
  chaser is within d_eps of a teammate, as the paper's reward equation reads. Per step, one step near a
  teammate costs as much as a capture earns, and a crash must then be charged every penalty the remaining steps
  could bring (below) for it not to pay: the first chaser phase trained so began with returns near -10^6,
  which swamp a capture's +C1 (docs/training.md has the measurements).
- The runner's end-of-episode term C1 (1 - |p_rg,T| / |p_rg,0|) is paid at the timeout.
- Crashing must not pay (``crash_cost="remaining"``, the default). Taken literally (``crash_cost="paper"``),
  an agent that leaves the game stops paying the existential -w1/T_max, so crashing at step t returns
  -C2 - 10 t against -10,000 for waiting out a timeout: a learner is paid to crash early, and a chaser also
  escapes every too-close penalty it would still have incurred. So a crash also costs what staying in could
  still have cost: the remaining step penalties, and with ``too_close="per_step"`` the most too-close
  penalties the remaining steps allow (per approach, a chaser that stays in pays no more
  unless it comes near a teammate again); the runner's timeout term is held at >= -C2, so that
  a timeout far from the target is never worse than a crash; and when the runner reaches the target, the
  chasers pay their remaining step penalties (their failure must not pay more than a timeout). The hurry to
  reach is kept: reaching at step t still returns C1 - 10 t. No agent's return is then higher for crashing
  than for any ending without a crash (per approach: without a new approach to a teammate);
  tests/game/test_referee.py enumerates them.
- ``chaser_existential="at_capture"`` pays the chasers' existential penalty as one sum at the end instead of
  -w1/T_max every step: nothing per step, and a capture (or a runner driven into a wall) also earns the step
  penalties the episode no longer needs, w1/T_max per remaining step, to the chasers still in the game (one
  that crashed capturing shares the C1, not the saved steps: under the per-step penalty its crash paid for
  them). Every chaser return is then its per-step return plus w1, whatever happens (with
  ``crash_cost="remaining"``; under the literal rule a crash or a reach leaves the per-step return short of
  the penalties it skipped): the same task. Why: per step, a chaser's return also hangs on
  when the runner reaches its target (charged the remaining penalties then, or paid to let it reach early
  under the literal rule), which a chaser cannot see; paid at a capture, that part of the return is gone.
  ``"per_step"`` is the paper's.
- ``judge="distance"`` (the flights' rule, `flight-geometry`): a capture is also a chaser within
  ``capture_distance`` (0.35 m) of the runner, an arrival also the runner within ``arrival_distance`` (0.20 m)
  of the target's centre, beside the contacts (``judge="contact"``, the default).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from pb_pursuit.common.vocabulary import OBSTACLES
from pb_pursuit.game.config import GameConfig
from pb_pursuit.game.kernels import charge_too_close


@dataclasses.dataclass(slots=True)
class StepResult:
    rewards: np.ndarray  # (n,) runner first
    outcome: str | None  # one of OUTCOMES when the episode ends
    crashed: tuple  # drone indices of the chasers that crashed this step (and left the game)


class Referee:
    """The rules applied to one episode step by step: `start` it at reset, then `judge` every step.

    It keeps what the rules remember between steps: which chasers are still in the game (``active``), which
    were apart from every teammate after the previous step (``apart``), what a step pays before any event
    (``step_rewards``: the step penalty to those still in) and the runner's start distance to the target.
    The arrays are views of two, ``memory`` (2, n) bool (``active``, ``apart``) and ``ledger`` (3 + n,)
    (``too_close_rule``: d_eps, C2, whether every step near pays, as `charge_too_close` reads it; then
    ``step_rewards``), which the env's quiet step hands to one compiled call as they are (`game.quiet_step`).
    """

    def __init__(self, config: GameConfig):
        self.config = config
        n = config.n_drones
        self.memory = np.ones((2, n), dtype=bool)
        self.active, self.apart = self.memory
        self.ledger = np.empty(3 + n)
        self.too_close_rule, self.step_rewards = self.ledger[:3], self.ledger[3:]
        self.too_close_rule[:] = config.d_eps, config.c2, config.too_close == "per_step"
        self.target = np.zeros(3)
        self.start_distance = 1.0
        self.too_close_applies = config.n_chasers > 1  # with one chaser there is no teammate to be near
        self._chasers_per_step = config.chaser_existential == "per_step"
        self._by_distance = config.judge == "distance"
        # the last step that is quiet if nothing touched in it (none when the rule is by distance): it pays
        # ``step_rewards`` and the too-close charges and changes nothing else
        self.last_quiet_step = 0 if self._by_distance else config.max_steps - 1

    def start(self, runner, target) -> None:
        """A new episode: everyone in, the runner at ``runner`` (3,) and the target at ``target`` (3,) [m]."""
        self.active[:] = True
        self.step_rewards[:] = self.config.step_penalty
        if not self._chasers_per_step:
            self.step_rewards[1:] = 0.0
        self.apart[:] = True
        self.target = np.array(target, dtype=float)
        self.start_distance = float(np.linalg.norm(self.target - np.asarray(runner, dtype=float)))

    def judge(self, contacts, pos, step: int) -> StepResult:
        """Rewards and outcome of step ``step`` (counted from 1), from the simulator's contacts (the list of
        `Simulator.contacts`) and the new positions (n, 3); chasers that crashed leave the game."""
        cfg, active = self.config, self.active
        rewards = self.step_rewards.copy()
        only_contacts_end_it = step <= self.last_quiet_step
        if not contacts and only_contacts_end_it:  # nothing touched: the common step
            return self._quiet(pos, rewards)
        runner_hits, hit = self._touched(contacts)
        if not runner_hits and not hit and only_contacts_end_it:  # touches that are no event
            return self._quiet(pos, rewards)
        crashed = tuple(sorted(hit))
        # the chasers in the game when the step began: a capture is theirs, even by one that crashed doing it
        in_game = active.copy()
        captured = any(isinstance(b, int) and in_game[b] for b in runner_hits)
        if self._by_distance:
            captured = captured or self._within_capture_distance(pos, in_game)
            if self._within_arrival_distance(pos):
                runner_hits.add("target")
        remaining = cfg.max_steps - step  # steps the episode could still have run
        if crashed:
            out = list(crashed)
            active[out] = False
            rewards[out] -= cfg.c2 + self._chaser_crash_cost(remaining, teammates_left=int(active[1:].sum()))
            self.step_rewards[out] = 0.0
        if self.too_close_applies:
            charge_too_close(pos, active, self.apart, self.too_close_rule, rewards)

        outcome = None
        if captured:
            outcome = "captured"
        elif "target" in runner_hits:
            outcome = "reached"
        elif not runner_hits.isdisjoint(OBSTACLES):
            outcome = "runner_crash"
        elif step >= cfg.max_steps:
            outcome = "timeout"
        charges_remaining = cfg.crash_cost == "remaining"
        if outcome == "reached":
            rewards[0] += cfg.c1
            if charges_remaining and self._chasers_per_step:  # the chasers failed: they pay the step penalties
                rewards[1:][active[1:]] += remaining * cfg.step_penalty  # they would still have paid
        elif outcome in ("captured", "runner_crash"):
            rewards[0] -= cfg.c2 - (remaining * cfg.step_penalty if charges_remaining else 0.0)
            rewards[1:][in_game[1:]] += cfg.c1
            if not self._chasers_per_step:  # the steps saved, to those still in: a crash did not pay for them
                rewards[1:][active[1:]] -= remaining * cfg.step_penalty
        elif outcome == "timeout":
            progress = cfg.c1 * (1.0 - np.linalg.norm(self.target - pos[0]) / self.start_distance)
            rewards[0] += max(progress, -cfg.c2) if charges_remaining else progress
        return StepResult(rewards, outcome, crashed)

    def no_event(self, contacts) -> bool:
        """Whether ``contacts`` (as for `judge`) touch neither the runner nor a chaser in the game: only drones
        that crashed earlier, lying where they fell. A step up to ``last_quiet_step`` with such contacts is
        quiet."""
        runner_hits, hit = self._touched(contacts)
        return not runner_hits and not hit

    def _touched(self, contacts):
        """What touched the runner (a set of drone indices and surface labels), and the chasers in the game
        that touched anything (a set of drone indices)."""
        active = self.active
        runner_hits, hit = set(), set()
        for a, b in contacts:
            if a == 0:
                runner_hits.add(b)
            else:
                # contacts hold drone pairs (a, b) with a < b, so b is a surface, the target or a teammate (in
                # the game or lying where it crashed): every one of them is fatal to a chaser in the game
                if active[a]:
                    hit.add(a)
                if isinstance(b, int) and active[b]:
                    hit.add(b)
        return runner_hits, hit

    def _quiet(self, pos, rewards) -> StepResult:
        """A step in which nothing happened: the step penalties ``rewards`` and the too-close charges."""
        if self.too_close_applies:
            charge_too_close(pos, self.active, self.apart, self.too_close_rule, rewards)
        return StepResult(rewards, None, ())

    def _chaser_crash_cost(self, remaining: int, teammates_left: int) -> float:
        """What a chaser that crashes with ``remaining`` steps to go pays beyond C2 (``crash_cost="remaining"``):
        the step penalties it would still have paid, and per step, while ``teammates_left`` are still in the
        game, the most too-close penalties it could still have incurred (one a step), so that no crash pays
        better than staying in the game whatever happens next."""
        cfg = self.config
        if cfg.crash_cost != "remaining":
            return 0.0
        too_close = cfg.c2 * remaining if teammates_left and cfg.too_close == "per_step" else 0.0
        steps = remaining * -cfg.step_penalty if self._chasers_per_step else 0.0  # else nothing was due per step
        return steps + too_close

    def _within_capture_distance(self, pos, in_game) -> bool:
        """A chaser of ``in_game`` within ``capture_distance`` of the runner (centre to centre)."""
        gaps = np.linalg.norm(pos[1:] - pos[0], axis=1)
        return bool(np.any(gaps[in_game[1:]] < self.config.capture_distance))

    def _within_arrival_distance(self, pos) -> bool:
        """The runner's centre within ``arrival_distance`` of the target box's centre."""
        return bool(np.linalg.norm(pos[0] - self.target) < self.config.arrival_distance)
