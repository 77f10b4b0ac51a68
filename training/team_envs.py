"""The vectorised envs a team trains in, one per phase: the runner against frozen chasers (or alone, in S0), or
the shared chaser policy against a frozen runner, with shaping, episode records and observation scaling.

- Runner: ``n_envs`` sub-process copies of `pb_pursuit.envs.runner.RunnerEnv` (`RunnerNavEnv` in S0), each
  with `pb_pursuit.training.shaping.DistanceShaping`, under SB3's VecMonitor.
- Chasers: `pb_pursuit.envs.chaser_vec_env.ChaserVecEnv` with ``n_envs`` arenas on every core, each chaser an
  entry (parameter sharing), with `ChaserShaping` and VecMonitor.
- Both: VecNormalize (observations and returns) when the recipe says ``normalize``; its statistics belong to
  the team's policy and travel with it from phase to phase (`pb_pursuit.training.ppo.widen_statistics`).
"""
from __future__ import annotations

import os
import signal

import numpy as np
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnvWrapper, VecMonitor, VecNormalize, subproc_vec_env

from pb_pursuit.common.processes import worker_context
from pb_pursuit.common.vocabulary import frame_width
from pb_pursuit.envs.chaser_vec_env import ChaserVecEnv
from pb_pursuit.envs.runner import RunnerEnv, RunnerNavEnv
from pb_pursuit.training.recipe import Recipe
from pb_pursuit.training.shaping import DistanceShaping

OUTCOME_KEYS = ("outcome",)


def usable_cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def worker_count(n_envs: int) -> int:
    """Processes for ``n_envs`` envs: one per core this process may use, at most one per env."""
    return max(1, min(n_envs, usable_cores()))


class _RunnerFactory:
    """Builds one shaped runner env in a worker process (a picklable callable, not a closure)."""

    def __init__(self, opponent, n_chasers, game, shaping, gamma, seed):
        self.opponent, self.n_chasers, self.game = opponent, n_chasers, game
        self.shaping, self.gamma, self.seed = shaping, gamma, seed

    def __call__(self):
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group: the trainer stops us
        if self.n_chasers == 0:
            env = RunnerNavEnv(**self.game)
        else:
            env = RunnerEnv(chaser_policy=self.opponent, n_chasers=self.n_chasers, **self.game)
        env.reset(seed=self.seed)
        return DistanceShaping(env, self.shaping.runner, self.gamma, self.shaping.terminal)


class ChaserShaping(VecEnvWrapper):
    """Potential-based shaping for the chaser entries, Phi = -scale * |p_r - p_ci|, read from each entry's own
    observation (the runner's relative position is the last vector of the newest frame before the velocity;
    its length is the same in any frame). An entry out of the game (``alive`` False) gets no shaping."""

    def __init__(self, venv, scale: float, gamma: float, n_chasers: int, velocities: bool, history: int,
                 terminal: str):
        super().__init__(venv)
        width = frame_width("chaser", n_chasers, velocities)
        start = (history - 1) * width + 3 * (n_chasers - 1)
        self._runner = slice(start, start + 3)
        self.scale, self.gamma, self.keep_terminal = scale, gamma, terminal == "keep"
        self._potential = np.zeros(self.num_envs)

    def _phi(self, obs) -> np.ndarray:
        return -self.scale * np.linalg.norm(np.asarray(obs)[:, self._runner], axis=1)

    def reset(self):
        obs = self.venv.reset()
        self._potential = self._phi(obs)
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        after = self._phi(obs)
        alive = np.array([info.get("alive", True) for info in infos])
        for k in np.flatnonzero(dones):
            final = self._phi(infos[k]["terminal_observation"][None])[0]
            after[k] = final if self.keep_terminal else 0.0
        shaping = np.where(alive | dones, self.gamma * after - self._potential, 0.0)
        self._potential = self._phi(obs)
        for k, info in enumerate(infos):
            info["shaping"] = float(shaping[k])
        return obs, rewards + shaping.astype(rewards.dtype), dones, infos


def runner_venv(recipe: Recipe, opponent: str | None, n_chasers: int, seed: int):
    """The runner's training env: against ``opponent`` (a chaser policy spec), or alone with ``n_chasers=0``."""
    game = {k: v for k, v in recipe.game_settings.items() if k != "n_chasers"}
    n = recipe.ppo.n_envs
    factories = [_RunnerFactory(opponent, n_chasers, game, recipe.shaping, recipe.ppo.gamma, seed + i)
                 for i in range(n)]
    context = worker_context(subproc_vec_env.__name__, __name__)  # SB3's worker imports torch: once, in the server
    venv = SubprocVecEnv(factories, start_method=context.get_start_method())
    venv.seed(seed)
    return VecMonitor(venv, info_keywords=OUTCOME_KEYS)


def chaser_venv(recipe: Recipe, opponent: str, n_chasers: int, seed: int):
    """The chasers' training env: ``recipe.ppo.n_envs`` arenas against the frozen runner ``opponent``."""
    game = {k: v for k, v in recipe.game_settings.items() if k != "n_chasers"}
    n = recipe.ppo.n_envs
    venv = ChaserVecEnv(n_arenas=n, n_workers=worker_count(n), runner_policy=opponent, n_chasers=n_chasers,
                        seed=seed, **game)
    settings = recipe.game_settings
    shaped = ChaserShaping(venv, recipe.shaping.chaser, recipe.ppo.gamma, n_chasers,
                           bool(settings.get("velocities", False)), int(settings.get("history", 1)),
                           recipe.shaping.terminal)
    return VecMonitor(shaped, info_keywords=OUTCOME_KEYS)


def normalized(venv, recipe: Recipe, statistics: dict | None = None, training: bool = True):
    """``venv`` under VecNormalize when the recipe normalises (else itself), starting from ``statistics``
    (`statistics_of`) when given."""
    if not recipe.ppo.normalize:
        return venv
    wrapped = VecNormalize(venv, gamma=recipe.ppo.gamma, training=training)
    if statistics is not None:
        wrapped.obs_rms.mean = np.asarray(statistics["mean"], dtype=np.float64)
        wrapped.obs_rms.var = np.asarray(statistics["var"], dtype=np.float64)
        wrapped.obs_rms.count = float(statistics["count"])
        wrapped.ret_rms.mean = float(statistics["ret_mean"])
        wrapped.ret_rms.var = float(statistics["ret_var"])
        wrapped.ret_rms.count = float(statistics["ret_count"])
    return wrapped


def statistics_of(venv) -> dict | None:
    """VecNormalize's running statistics as plain arrays (what a run directory stores, as .npz, not pickle)."""
    if not isinstance(venv, VecNormalize):
        return None
    return {"mean": venv.obs_rms.mean.copy(), "var": venv.obs_rms.var.copy(), "count": float(venv.obs_rms.count),
            "ret_mean": float(np.asarray(venv.ret_rms.mean)), "ret_var": float(np.asarray(venv.ret_rms.var)),
            "ret_count": float(venv.ret_rms.count), "epsilon": float(venv.epsilon), "clip": float(venv.clip_obs)}
