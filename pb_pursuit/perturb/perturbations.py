"""What stands between the true game and a trained policy's world, for one env: randomised physics, gusts,
command latency and drops, stale and noisy observations (see `pb_pursuit.perturb.randomization` and
`pb_pursuit.perturb.latency` for the settings).

The env calls, each episode, `begin` (before `Simulator.reset`) and `started` (after it), and after each control
step `advance_gusts` (where ``gusty``) and `after_step` (where ``keeps_history``); `observe` gives the positions,
velocities and yaws its observations are built from. The ground truth the env reports in ``info`` is never
touched. Draws come from this object's own generator, seeded by the env's ``reset(seed=...)``: same seed, same
draws.
"""
from __future__ import annotations

import math

import numpy as np

from pb_pursuit.perturb.latency import CommandLink, Latency, StaleObservations
from pb_pursuit.perturb.randomization import GUST_TAU, Randomization


class Perturbations:
    """One env's perturbations: ``randomization`` and ``latency`` as accepted by their ``from_spec``."""

    def __init__(self, randomization, latency, nominal_params: list, pyb_hz: int, ctrl_hz: int):
        self.randomization = Randomization.from_spec(randomization, nominal_params[0])
        self.latency = Latency.from_spec(latency)
        self.nominal = list(nominal_params)
        self.pyb_hz, self.ctrl_hz = pyb_hz, ctrl_hz
        n = len(self.nominal)
        self._seed, self._rng = None, None  # `rng` is made from the last seed when first drawn from
        self.reported = [{} for _ in range(n)]  # per drone: the scalars drawn this episode (info["params"])
        self._noise, self._bias, self._gust_std = np.zeros(n), np.zeros((n, 3)), np.zeros(n)
        self._gust, self.gusty = np.zeros((n, 3)), False
        self._gust_decay = math.exp(-1.0 / (ctrl_hz * GUST_TAU))
        latency = self.latency
        self._linked = latency.action_delay > 0 or latency.drop_prob > 0
        self._stale = StaleObservations(latency.obs_delay, ctrl_hz) if latency.obs_delay > 0 else None
        self.keeps_history = self._stale is not None  # after_step needs the state each control step
        self._noisy = False  # this episode's draw has sensor noise or bias
        self.corrupts_observations = self.keeps_history

    @property
    def action_repeat(self) -> int:
        return self.latency.action_repeat

    @property
    def rng(self) -> np.random.Generator:
        """The generator of every draw, made from the last `seed` (fresh entropy before any) when first drawn
        from: without perturbations nothing is drawn, and making a generator costs more than the rest of a
        reset."""
        if self._rng is None:
            self._rng = np.random.default_rng(self._seed)
        return self._rng

    def seed(self, seed: int) -> None:
        self._seed, self._rng = [seed, 1], None

    def continue_stream(self, other: Perturbations) -> None:
        """Draw on from where ``other`` has drawn to (for new settings taking over from ``other``)."""
        self._seed, self._rng = other._seed, other._rng

    def begin(self, sim) -> None:
        """A new episode: draw this episode's parameters and latencies and give them to the simulator."""
        if self.randomization.laws:
            draw = self.randomization.sample(self.rng, self.nominal)
            sim.set_params(draw.params)
            self.reported = draw.reported
            self._noise, self._bias, self._gust_std = draw.obs_noise, draw.obs_bias, draw.gust
            self._noisy = bool(self._noise.any() or self._bias.any())
            self.corrupts_observations = self.keeps_history or self._noisy
        elif sim.params != self.nominal:  # the env was randomised before
            sim.set_params(self.nominal)
        if self._linked:
            delays = self.latency.sample_delays(self.rng, len(self.nominal), self.pyb_hz)
            sim.set_command_link(CommandLink(delays, self.latency.drop_prob, self.rng))
        else:
            sim.set_command_link(None)
        self.gusty = bool(self._gust_std.any())
        self._gust = self.rng.normal(size=self._gust.shape) * self._gust_std[:, None] if self.gusty \
            else np.zeros_like(self._gust)

    def started(self, sim) -> None:
        """The episode has started in ``sim``: the first gust force goes on, the observation history starts
        from its state (read only then: building the state is not free)."""
        if self.gusty:
            sim.set_disturbance(self._gust)
        if self.keeps_history:
            state = sim.state
            self._stale.reset(state.t, state.pos, state.vel, state.rpy[:, 2])

    def advance_gusts(self, sim) -> None:
        """The gust forces for the next control step: Ornstein-Uhlenbeck, stationary std ``gust``, correlation
        time GUST_TAU (called only after a step went through, so a rejected action draws nothing)."""
        if self.gusty:
            a = self._gust_decay
            self._gust = a * self._gust + math.sqrt(1 - a * a) * self._gust_std[:, None] \
                * self.rng.normal(size=self._gust.shape)
            sim.set_disturbance(self._gust)

    def after_step(self, state) -> None:
        """Record the true state of the control step just flown (for stale observations)."""
        if self.keeps_history:
            self._stale.push(state.t, state.pos, state.vel, state.rpy[:, 2])

    def observe(self, state):
        """(pos, vel, yaw) as the agents perceive them: ``obs_delay`` late, biased and noisy."""
        if self.keeps_history:
            pos, vel, yaw = self._stale.observe()
        else:
            pos, vel, yaw = state.pos, state.vel, state.rpy[:, 2]
        if self._noisy:
            pos = pos + self._bias + self._noise[:, None] * self.rng.normal(size=pos.shape)
        return pos, vel, yaw
