"""The chaser team as one stable-baselines3 VecEnv with parameter sharing (the paper's shared chaser policy).

    from stable_baselines3 import PPO
    from pb_pursuit.envs.chaser_vec_env import ChaserVecEnv

    if __name__ == "__main__":  # the worker processes import this script again: keep the work behind the guard
        venv = ChaserVecEnv(n_arenas=4, n_workers=2, runner_policy="straight", n_chasers=2, seed=0)
        PPO("MlpPolicy", venv).learn(10_000)   # one PPO learns the policy every chaser flies

Each chaser of each arena is one entry of the VecEnv: entry ``a * N + i`` is chaser i of arena a, so
``num_envs = n_arenas * n_chasers``. The runner of every arena is flown by a frozen ``runner_policy`` (a spec
for `pb_pursuit.policies.load`, or an object with ``act`` and ``frame``), which sees its observation in its
own frame. Arenas are split over ``n_workers`` processes (1: all in this process; `pb_pursuit.envs.workers`),
each arena a
`pb_pursuit.envs.pursuit_evasion.PursuitEvasionEnv` with its own PyBullet client.

Observation, action and reward of an entry are those of ``chaser_i`` in the game. An arena's entries are
done together when its episode ends (the arena then resets; ``infos[k]["terminal_observation"]`` holds the
last observation and ``infos[k]["outcome"]`` the outcome, ``"TimeLimit.truncated"`` marks a timeout; with
randomisation ``infos[k]["params"]`` holds the chaser's draws). A
chaser that crashes earlier leaves the game: it earns its crash reward on that step and, from then until its
arena ends, its entry sees zero observations, earns 0, has its actions ignored and reports
``infos[k]["alive"] = False`` (the "black death" convention of multi-agent vector envs, so the vector keeps
a fixed width and each entry has one done per episode).

Seeding: ``seed(s)`` (or ``seed=`` here) seeds arena a with ``s + a`` at the next reset, wherever it runs, so
the same seed gives the same episodes bit for bit with any number of workers.
"""
from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from pb_pursuit.common.checks import MAX_SEED, check_count
from pb_pursuit.common.processes import worker_context
from pb_pursuit.envs.pilots import resolve_policy
from pb_pursuit.envs.pursuit_evasion import PursuitEvasionEnv
from pb_pursuit.envs.workers import LocalBatch, RemoteBatch, serve


class ChaserVecEnv(VecEnv):
    """See the module docstring. Arguments: ``n_arenas`` (>= 1), ``n_workers`` (1..n_arenas processes),
    ``runner_policy`` ("straight"), ``n_chasers`` (>= 1), ``scenario``, ``seed``, ``start_method`` for the
    worker processes (default "forkserver" where available, else "spawn"), and every game setting."""

    def __init__(self, n_arenas: int = 1, n_workers: int = 1, runner_policy="straight", n_chasers: int = 2,
                 scenario="random", seed: int | None = None, start_method: str | None = None, **game_config):
        check_count("n_arenas", n_arenas, minimum=1)
        check_count(f"n_workers (n_arenas = {n_arenas})", n_workers, minimum=1, maximum=n_arenas)
        check_count("n_chasers of a chaser VecEnv", n_chasers, minimum=1)
        probe = PursuitEvasionEnv(n_chasers=n_chasers, scenario=scenario, **game_config)  # validates settings
        try:
            resolve_policy(runner_policy, probe.config, "runner")  # ... and the runner's policy, before any worker
            observation_space, action_space = probe.observation_space("chaser_0"), probe.action_space("chaser_0")
        finally:
            probe.close()
        self.n_arenas, self.n_chasers = int(n_arenas), int(n_chasers)
        self._groups = [list(chunk) for chunk in np.array_split(np.arange(n_arenas), n_workers)]
        args = [(len(group), runner_policy, n_chasers, scenario, game_config) for group in self._groups]
        if n_workers == 1:
            self._batches = [LocalBatch(args[0])]
        else:
            context = worker_context(serve.__module__, start_method=start_method)
            self._batches = []
            try:
                for batch_args in args:
                    self._batches.append(RemoteBatch(context, batch_args))
            except BaseException:
                self.close()
                raise
        super().__init__(self.n_arenas * self.n_chasers, observation_space, action_space)
        self._closed = False
        if seed is not None:
            self.seed(seed)

    # --------------------------------------------------------------- VecEnv API
    def seed(self, seed: int | None = None):
        """Seed arena a with ``seed + a`` at the next reset; returns the seed of every entry."""
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0]) % (MAX_SEED - self.n_arenas)
        check_count("seed", seed, maximum=MAX_SEED - self.n_arenas)  # arena a is seeded with seed + a
        self._seeds = [seed + k // self.n_chasers for k in range(self.num_envs)]
        return self._seeds

    def reset(self):
        arena_seeds = self._seeds[::self.n_chasers]
        for batch, group in zip(self._batches, self._groups):
            batch.send("reset", [arena_seeds[a] for a in group])
        obs = np.concatenate(self._replies())
        self._reset_seeds()
        return obs

    def step_async(self, actions):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) + self.action_space.shape:
            raise ValueError(f"actions must have shape {(self.num_envs,) + self.action_space.shape}, "
                             f"got {actions.shape}")
        # checked whole before any arena steps, so that a bad entry leaves every arena where it was
        if actions.dtype.kind not in "fiu":
            raise ValueError(f"actions must be numbers, got an array of {actions.dtype}")
        bad = np.flatnonzero(~np.isfinite(actions).all(axis=1))
        if bad.size:
            raise ValueError(f"actions must be finite numbers (clipped to [-1, 1]); NaN or inf in entries "
                             f"{bad.tolist()}")
        per_arena = np.clip(actions, -1.0, 1.0).reshape(self.n_arenas, self.n_chasers, -1)
        for batch, group in zip(self._batches, self._groups):
            batch.send("step", per_arena[group])

    def step_wait(self):
        obs, rewards, dones, infos = zip(*self._replies())
        return (np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones),
                [info for chunk in infos for info in chunk])

    def _replies(self) -> list:
        """Every batch's reply to the command sent to all of them, each read before the first error is raised: a
        reply left unread in its pipe would be taken for the answer to the next command."""
        replies, error = [], None
        for batch in self._batches:
            try:
                replies.append(batch.receive())
            except RuntimeError as exc:  # the worker's error, sent back whole
                error = error or exc
        if error is not None:
            raise error
        return replies

    def close(self):
        if getattr(self, "_closed", False):
            return
        for batch in getattr(self, "_batches", []):
            batch.close()
        self._closed = True

    def get_attr(self, attr_name, indices=None):
        return self._per_entry("get_attr", indices, attr_name)

    def set_attr(self, attr_name, value, indices=None):
        self._per_entry("set_attr", indices, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return self._per_entry("env_method", indices, method_name, method_args, method_kwargs)

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]

    def _per_entry(self, command, indices, *payload):
        """Run ``command`` on the arena of each entry in ``indices``; one result per entry, in order."""
        entries = list(self._get_indices(indices))
        arenas = [k // self.n_chasers for k in entries]
        results = {}
        for batch, group in zip(self._batches, self._groups):
            wanted = [a for a in dict.fromkeys(arenas) if a in group]
            if wanted:
                local = [group.index(a) for a in wanted]
                values = batch.call(command, *payload, local)
                results.update(zip(wanted, values if values is not None else [None] * len(wanted)))
        return [results[a] for a in arenas]


class PerturbedVecEnv(VecEnvWrapper):
    """A chaser VecEnv whose arenas have been given perturbation settings (see `pb_pursuit.envs.wrappers`)."""

    def __init__(self, venv, settings: dict):
        super().__init__(venv)
        venv.env_method("set_perturbations", **settings)

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        return self.venv.step_wait()
