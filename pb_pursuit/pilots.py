"""A frozen policy flying some of the game's drones: the opponents of Runner-v0 and of the chaser VecEnv, and
both sides in `pb-pursuit view`.

A pilot observes the game's true state (not the perturbed observations of the learning side) in the frame its
policy asks for (``policy.frame``), with no velocities and no history, and draws any randomness from its own
generator, so that several pilots can share one policy object and still be seeded each on its own.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from pb_pursuit import game


class Pilot:
    """``policy`` (an object with ``act`` and optionally ``frame`` and ``rng``) flying drones of ``role`` in
    ``env`` (a `pb_pursuit.pursuit_evasion_v0.PursuitEvasionEnv`)."""

    def __init__(self, policy, env, role: str):
        config = dataclasses.replace(env.config, frame=getattr(policy, "frame", env.config.frame),
                                     velocities=False, history=1)
        self.policy, self.env = policy, env
        self.rng = getattr(policy, "rng", None)
        self._layout = game.ObservationLayout(config)
        self._width = config.frame_width(role)
        self._rows = {agent: k for k, agent in enumerate(env.possible_agents)}

    def seed(self, seed: int) -> None:
        """Seed this pilot's generator (its own stream: key [seed, 2], apart from the env's)."""
        self.rng = np.random.default_rng([seed, 2])

    def actions(self, agents) -> dict:
        """{agent: action} for ``agents`` from the env's current state."""
        if not agents:
            return {}
        env, state = self.env, self.env.state
        frames = self._layout.frames(env.target, state.pos, state.vel, state.rpy[:, 2])
        if self.rng is not None and hasattr(self.policy, "rng"):
            self.policy.rng = self.rng
        chosen = self.policy.act(frames[[self._rows[a] for a in agents], :self._width])
        return dict(zip(agents, chosen))
