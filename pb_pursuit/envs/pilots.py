"""A frozen policy flying some of the game's drones: the opponents of Runner-v0 and of the chaser VecEnv, and
both sides in `pb-pursuit view`.

A pilot first checks the policy's contract against the game (`check_fits`: role, chaser count and action width
must agree, a ValueError naming both sides otherwise), then shows it the game's true state (not the perturbed
observations of the learning side) built the way the policy was trained: in the policy's ``frame``, with its
``velocities`` and a ``history`` of that many frames (the newest last, the first repeated after `reset`, as the
env does). It draws any randomness from its
own generator, so that several pilots can share one policy object and still be seeded each on its own.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os

import numpy as np

from pb_pursuit import game, policies


def resolve_policy(spec, config, role: str):
    """The policy ``spec`` names for ``role`` in a game of ``config`` (`pb_pursuit.policies.load`, with that
    game's chaser count, action width and the role's vmax), or ``spec`` itself if it is already a policy."""
    if not isinstance(spec, (str, os.PathLike)):
        if not callable(getattr(spec, "act", None)):
            raise TypeError(f"a {role} policy must be a name or path for pb_pursuit.policies.load, or an object "
                            f"with act(obs_batch); got {spec!r}")
        return spec
    vmax = float(config.speed_limits[0]) if role == "runner" else config.vmax
    return policies.load(spec, role=role, n_chasers=config.n_chasers, act_dim=config.action_dim, vmax=vmax)


def check_fits(policy, config, role: str) -> None:
    """ValueError unless ``policy``'s contract (the ``role``, ``n_chasers``, ``act_dim`` and ``ctrl_hz`` it
    declares) fits the ``role`` of a game of ``config``; a policy that does not declare a field is taken to fit
    it."""
    wanted = {"role": role, "n_chasers": config.n_chasers, "act_dim": config.action_dim, "ctrl_hz": config.ctrl_hz}
    declared = {name: getattr(policy, name) for name in wanted if hasattr(policy, name)}
    if any(declared[name] != wanted[name] for name in declared):
        made = ", ".join(f"{k}={v!r}" for k, v in declared.items())
        game = ", ".join(f"{k}={v!r}" for k, v in wanted.items())
        raise ValueError(f"{policy!r} was made for {made}, but it would fly in a game that needs {game}")


class Pilot:
    """``policy`` (an object with ``act``, and optionally ``frame``, ``velocities``, ``history`` and ``rng``)
    flying drones of ``role`` in ``env`` (a `pb_pursuit.envs.pursuit_evasion.PursuitEvasionEnv`; for
    `actions_at`, anything with its ``config`` and ``possible_agents``). Call `reset` after each env reset and
    `actions` (or `actions_at`) once per env step."""

    def __init__(self, policy, env, role: str):
        check_fits(policy, env.config, role)
        try:
            config = dataclasses.replace(env.config, frame=getattr(policy, "frame", env.config.frame),
                                         velocities=bool(getattr(policy, "velocities", False)),
                                         history=int(getattr(policy, "history", 1)))
        except ValueError as exc:
            raise ValueError(f"{policy!r} cannot fly the {role} of this game: {exc}") from None
        self.policy, self.env = policy, env
        self.rng = getattr(policy, "rng", None)
        self._layout = game.ObservationLayout(config)
        self._width = config.frame_width(role)
        self._frame = np.empty((config.n_drones, self._layout.width))  # the newest frames, rewritten each call
        self._history = game.FrameHistory(config.n_drones, config.history, self._layout.width, dtype=float)
        self._rows = {agent: k for k, agent in enumerate(env.possible_agents)}
        # a recurrent policy (`pb_pursuit.policies.recurrent`) keeps a state per drone, zeroed at reset
        self._state = policy.initial_state(config.n_drones) if getattr(policy, "state_size", 0) else None
        self.last_observations = np.empty((0, 0))
        self._last_rows = []

    def seed(self, seed: int, stream: int = 2) -> None:
        """Seed this pilot's generator: key [seed, stream], apart from the env's spawns (key seed) and its
        perturbations ([seed, 1]); two pilots of one env take different streams."""
        self.rng = np.random.default_rng([seed, stream])

    def reset(self) -> None:
        """A new episode: the next observation starts a fresh history (and a recurrent policy a fresh state)."""
        self._history.reset()
        if self._state is not None:
            self._state[:] = 0.0

    def actions(self, agents) -> dict:
        """{agent: action} for ``agents`` from the env's current state."""
        if not agents:
            return {}
        return self._act(agents, self._layout.frames_from_rows(self.env.target, self.env.sim.rows, self._frame))

    def warm(self) -> None:
        """Run the policy once more on the observations it was last shown and forget the answer: its history,
        recurrent state and random stream stay as they were. A flight loop calls this just before a frame is
        due, so that the policy's weights are back in the cache when the frame comes: after the idle part of a
        tick on a shared machine, fetching them again can cost more than the inference itself (docs/sim2real.md,
        Loop latency)."""
        if not self._last_rows:
            return
        with self._random_stream_kept():
            if self._state is not None:
                self.policy.step(self.last_observations, self._state[:, :, self._last_rows].copy())
            else:
                self.policy.act(self.last_observations)

    def prime(self, agents, target, pos, vel, yaws) -> None:
        """`actions_at` once, and then forgotten: the history and any recurrent state start afresh, the random
        stream is where it was and nothing is left for `warm`. A flight loop calls this before its first
        episode: a process's first call of the observation kernel loads it from numba's cache, and a policy's
        first inference sets itself up, which would otherwise stretch the first tick of the day."""
        with self._random_stream_kept():
            self.actions_at(agents, target, pos, vel, yaws)
        self.reset()
        self.last_observations, self._last_rows = np.empty((0, 0)), []

    @contextlib.contextmanager
    def _random_stream_kept(self):
        """The random stream the policy draws from (this pilot's once seeded, else the policy's own) as it was
        before the block."""
        rng = self.rng if self.rng is not None and hasattr(self.policy, "rng") else getattr(self.policy, "rng", None)
        kept = None if rng is None else rng.bit_generator.state
        try:
            yield
        finally:
            if rng is not None:
                rng.bit_generator.state = kept

    def actions_at(self, agents, target, pos, vel, yaws) -> dict:
        """{agent: action} for ``agents`` from a state measured outside the simulator (motion capture on flight
        day): the target (3,), every drone's position and velocity (n, 3) [m, m/s, world frame, runner first]
        and heading (n,) [rad]."""
        if not agents:
            return {}
        return self._act(agents, self._layout.frames(target, pos, vel, yaws, out=self._frame))

    def _act(self, agents, frame) -> dict:
        rows = [self._rows[a] for a in agents]
        if self._history.frames.shape[1] == 1:
            obs = frame[rows, :self._width]
        else:
            self._history.push(frame)
            obs = self._history.frames[rows, :, :self._width].reshape(len(rows), -1)
        self.last_observations = obs  # (len(agents), obs_dim): what the policy was shown, for flight logs
        self._last_rows = rows
        if self.rng is not None and hasattr(self.policy, "rng"):
            self.policy.rng = self.rng
        if self._state is not None:
            actions, self._state[:, :, rows] = self.policy.step(obs, self._state[:, :, rows])
            return dict(zip(agents, actions))
        return dict(zip(agents, self.policy.act(obs)))
