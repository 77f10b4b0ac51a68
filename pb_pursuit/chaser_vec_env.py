"""The chaser team as one stable-baselines3 VecEnv with parameter sharing (the paper's shared chaser policy).

    from stable_baselines3 import PPO
    from pb_pursuit.chaser_vec_env import ChaserVecEnv
    venv = ChaserVecEnv(n_arenas=4, n_workers=2, runner_policy="straight", n_chasers=2, seed=0)
    PPO("MlpPolicy", venv).learn(10_000)   # one PPO learns the policy every chaser flies

Each chaser of each arena is one entry of the VecEnv: entry ``a * N + i`` is chaser i of arena a, so
``num_envs = n_arenas * n_chasers``. The runner of every arena is flown by a frozen ``runner_policy`` (a spec
for `pb_pursuit.policies.load`, or an object with ``act`` and ``frame``), which sees its observation in its
own frame. Arenas are split over ``n_workers`` processes (1: all in this process), each arena a
`pb_pursuit.pursuit_evasion_v0.PursuitEvasionEnv` with its own PyBullet client.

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

import multiprocessing

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from pb_pursuit.pilots import Pilot, policy_for
from pb_pursuit.pursuit_evasion_v0 import PursuitEvasionEnv


class ArenaBatch:
    """Several arenas of the game in one process, their chaser entries flattened in arena-major order."""

    def __init__(self, n_arenas, runner_policy, n_chasers, scenario, game_config):
        self.envs = []
        try:
            for _ in range(n_arenas):
                self.envs.append(PursuitEvasionEnv(n_chasers=n_chasers, scenario=scenario, **game_config))
            self.runner_policy = policy_for(runner_policy, self.envs[0].config, "runner")
            # one pilot per arena: one shared policy, but each arena its own random stream
            self.runners = [Pilot(self.runner_policy, env, "runner") for env in self.envs]
        except Exception:
            self.close()
            raise
        self.n_chasers = n_chasers
        self.chasers = [f"chaser_{i}" for i in range(n_chasers)]
        space = self.envs[0].observation_space("chaser_0")
        self._obs = np.zeros((len(self.envs), n_chasers) + space.shape, dtype=np.float32)
        self._alive = np.ones((len(self.envs), n_chasers), dtype=bool)

    def reset(self, seeds):
        for a, seed in enumerate(seeds):
            self._reset_arena(a, seed)
        return self._obs.reshape(-1, self._obs.shape[-1]).copy()

    def _reset_arena(self, a, seed):
        if seed is not None:
            self.runners[a].seed(seed)
        obs, _ = self.envs[a].reset(seed=seed)
        self.runners[a].reset()
        self._alive[a] = True
        for i, agent in enumerate(self.chasers):
            self._obs[a, i] = obs[agent]

    def step(self, actions):
        actions = np.asarray(actions, dtype=np.float32).reshape(len(self.envs), self.n_chasers, -1)
        rewards = np.zeros((len(self.envs), self.n_chasers), dtype=np.float32)
        dones = np.zeros((len(self.envs), self.n_chasers), dtype=bool)
        infos = [[{} for _ in self.chasers] for _ in self.envs]
        for a, env in enumerate(self.envs):
            step_actions = self.runners[a].actions(["runner"])
            for i, agent in enumerate(self.chasers):
                if agent in env.agents:
                    step_actions[agent] = actions[a, i]
            obs, rew, terms, _, step_infos = env.step(step_actions)
            ended = not env.agents
            for i, agent in enumerate(self.chasers):
                info = infos[a][i]
                if agent in rew:
                    rewards[a, i] = rew[agent]
                    self._obs[a, i] = obs[agent]
                    if "params" in step_infos[agent]:
                        info["params"] = step_infos[agent]["params"]
                    if terms[agent] and not ended:  # crashed alone: black death from now on
                        self._alive[a, i] = False
                        self._obs[a, i] = 0.0
                info["alive"] = bool(self._alive[a, i])
                if ended:
                    outcome = step_infos["runner"]["outcome"]
                    info["terminal_observation"] = self._obs[a, i].copy()
                    info["outcome"] = outcome
                    # a chaser that crashed out earlier has no future to bootstrap at a timeout
                    info["TimeLimit.truncated"] = outcome == "timeout" and bool(self._alive[a, i])
            if ended:
                dones[a] = True
                self._reset_arena(a, None)
        flat_infos = [info for arena in infos for info in arena]
        return self._obs.reshape(-1, self._obs.shape[-1]).copy(), rewards.ravel(), dones.ravel(), flat_infos

    def get_attr(self, name, arenas):
        return [getattr(self.envs[a], name) for a in arenas]

    def set_attr(self, name, value, arenas):
        for a in arenas:
            setattr(self.envs[a], name, value)

    def env_method(self, name, args, kwargs, arenas):
        return [getattr(self.envs[a], name)(*args, **kwargs) for a in arenas]

    def close(self):
        for env in self.envs:
            env.close()


def _worker(remote, parent_remote, batch_args):
    parent_remote.close()
    batch = None
    try:
        try:
            batch = ArenaBatch(*batch_args)
        except Exception as exc:
            remote.send(("error", f"{type(exc).__name__}: {exc}"))
            return
        remote.send(("ready", None))
        while True:
            command, payload = remote.recv()
            if command == "close":
                break
            try:
                remote.send(("ok", getattr(batch, command)(*payload)))
            except Exception as exc:  # report it to the parent and keep serving
                remote.send(("error", f"{type(exc).__name__}: {exc}"))
    except EOFError:
        pass
    finally:
        if batch is not None:
            batch.close()
        remote.close()


class _RemoteBatch:
    """An ArenaBatch in a worker process, called through a pipe."""

    def __init__(self, context, batch_args):
        self.remote, worker_remote = context.Pipe()
        self.process = context.Process(target=_worker, args=(worker_remote, self.remote, batch_args), daemon=True)
        self.process.start()
        worker_remote.close()
        try:
            self.receive()
        except BaseException:
            self.close()
            raise

    def send(self, command, *payload):
        self.remote.send((command, payload))

    def receive(self):
        status, value = self.remote.recv()
        if status == "error":
            raise RuntimeError(f"chaser VecEnv worker failed: {value}")
        return value

    def call(self, command, *payload):
        self.send(command, *payload)
        return self.receive()

    def close(self):
        if self.process.is_alive():
            try:
                self.remote.send(("close", ()))
            except (BrokenPipeError, OSError):
                pass
        self.process.join(timeout=10)
        if self.process.is_alive():
            self.process.terminate()
        self.remote.close()


class _LocalBatch:
    """An ArenaBatch in this process, behind the same call interface as `_RemoteBatch`."""

    def __init__(self, batch_args):
        self.batch = ArenaBatch(*batch_args)
        self._result = None

    def send(self, command, *payload):
        self._result = getattr(self.batch, command)(*payload)

    def receive(self):
        result, self._result = self._result, None
        return result

    def call(self, command, *payload):
        return getattr(self.batch, command)(*payload)

    def close(self):
        self.batch.close()


class ChaserVecEnv(VecEnv):
    """See the module docstring. Arguments: ``n_arenas`` (>= 1), ``n_workers`` (1..n_arenas processes),
    ``runner_policy`` ("straight"), ``n_chasers`` (>= 1), ``scenario``, ``seed``, ``start_method`` for the
    worker processes (default "forkserver" where available, else "spawn"), and every game setting."""

    def __init__(self, n_arenas: int = 1, n_workers: int = 1, runner_policy="straight", n_chasers: int = 2,
                 scenario="random", seed: int | None = None, start_method: str | None = None, **game_config):
        if not _is_count(n_arenas) or n_arenas < 1:
            raise ValueError(f"n_arenas must be an integer >= 1, got {n_arenas!r}")
        if not _is_count(n_workers) or not 1 <= n_workers <= n_arenas:
            raise ValueError(f"n_workers must be an integer in [1, n_arenas={n_arenas}], got {n_workers!r}")
        if not _is_count(n_chasers) or n_chasers < 1:
            raise ValueError(f"n_chasers must be an integer >= 1 for a chaser VecEnv, got {n_chasers!r}")
        probe = PursuitEvasionEnv(n_chasers=n_chasers, scenario=scenario, **game_config)  # validates settings
        try:
            policy_for(runner_policy, probe.config, "runner")  # ... and the runner's policy, before any worker
            observation_space, action_space = probe.observation_space("chaser_0"), probe.action_space("chaser_0")
        finally:
            probe.close()
        self.n_arenas, self.n_chasers = int(n_arenas), int(n_chasers)
        self._groups = [list(chunk) for chunk in np.array_split(np.arange(n_arenas), n_workers)]
        args = [(len(group), runner_policy, n_chasers, scenario, game_config) for group in self._groups]
        if n_workers == 1:
            self._batches = [_LocalBatch(args[0])]
        else:
            if start_method is None:
                methods = multiprocessing.get_all_start_methods()
                start_method = "forkserver" if "forkserver" in methods else "spawn"
            context = multiprocessing.get_context(start_method)
            self._batches = []
            try:
                for batch_args in args:
                    self._batches.append(_RemoteBatch(context, batch_args))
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
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        self._seeds = [seed + k // self.n_chasers for k in range(self.num_envs)]
        return self._seeds

    def reset(self):
        arena_seeds = self._seeds[::self.n_chasers]
        for batch, group in zip(self._batches, self._groups):
            batch.send("reset", [arena_seeds[a] for a in group])
        obs = np.concatenate([batch.receive() for batch in self._batches])
        self._reset_seeds()
        return obs

    def step_async(self, actions):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) + self.action_space.shape:
            raise ValueError(f"actions must have shape {(self.num_envs,) + self.action_space.shape}, "
                             f"got {actions.shape}")
        per_arena = actions.reshape(self.n_arenas, self.n_chasers, -1)
        for batch, group in zip(self._batches, self._groups):
            batch.send("step", per_arena[group])

    def step_wait(self):
        results = [batch.receive() for batch in self._batches]
        obs, rewards, dones, infos = zip(*results)
        return (np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones),
                [info for chunk in infos for info in chunk])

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


def _is_count(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


class PerturbedVecEnv(VecEnvWrapper):
    """A chaser VecEnv whose arenas have been given perturbation settings (see `pb_pursuit.wrappers`)."""

    def __init__(self, venv, settings: dict):
        super().__init__(venv)
        venv.env_method("set_perturbations", **settings)

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        return self.venv.step_wait()
