"""Several arenas of the game in one process, their chaser entries flattened in arena-major order: the unit of
work of the chaser VecEnv (`pb_pursuit.envs.chaser_vec_env`), in this process or in a worker."""
from __future__ import annotations

import numpy as np

from pb_pursuit.envs.pilots import Pilot, resolve_policy
from pb_pursuit.envs.pursuit_evasion import PursuitEvasionEnv


class ArenaBatch:
    """Several arenas of the game in one process, their chaser entries flattened in arena-major order."""

    def __init__(self, n_arenas, runner_policy, n_chasers, scenario, game_config):
        self.envs = []
        try:
            for _ in range(n_arenas):
                self.envs.append(PursuitEvasionEnv(n_chasers=n_chasers, scenario=scenario, **game_config))
            self.runner_policy = resolve_policy(runner_policy, self.envs[0].config, "runner")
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
            outcome = step_infos["runner"]["outcome"] if ended else None
            for i, agent in enumerate(self.chasers):
                info = infos[a][i]
                if agent in rew:
                    rewards[a, i] = rew[agent]
                    self._obs[a, i] = obs[agent]
                    if "params" in step_infos[agent]:
                        info["params"] = step_infos[agent]["params"]
                    if terms[agent] and outcome in (None, "timeout"):  # it crashed (a timeout terminates no other)
                        self._alive[a, i] = False
                        if not ended:  # black death from now on
                            self._obs[a, i] = 0.0
                info["alive"] = bool(self._alive[a, i])
                if ended:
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
