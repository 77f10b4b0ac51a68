"""How fast training runs, measured the way `pb-pursuit bench --training` reports it: the raw rate of a team's
vectorised env (random actions, no learning) and the rate of PPO learning in an env of the same settings, in
one run, so that their ratio says what the learning loop (rollout inference, the update, the IPC) costs; and
the latency of one ONNX policy call, the figure that matters on the flight laptop."""
from __future__ import annotations

import contextlib
import dataclasses
import time

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from pb_pursuit.training import ppo, team_envs
from pb_pursuit.training.recipe import Recipe


def _venv(recipe: Recipe, team: str, seed: int):
    n_chasers = int(recipe.game_settings.get("n_chasers", 2))
    if team == "runner":
        return team_envs.runner_venv(recipe, "pid", n_chasers, seed)
    return team_envs.chaser_venv(recipe, "straight", n_chasers, seed)


class _RolloutClock(BaseCallback):
    """Seconds PPO spends collecting rollouts (the env's steps and the learner's inference); the rest of
    ``learn`` is the update."""

    def __init__(self):
        super().__init__()
        self.seconds, self._start = 0.0, 0.0

    def _on_rollout_start(self) -> None:
        self._start = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.seconds += time.perf_counter() - self._start

    def _on_step(self) -> bool:
        return True


def _random_steps(venv, rng: np.random.Generator, rounds: int) -> float:
    """Seconds ``rounds`` steps of ``venv`` under uniformly random actions take."""
    shape = (venv.num_envs,) + venv.action_space.shape
    start = time.perf_counter()
    for _ in range(rounds):
        venv.step(rng.uniform(-1, 1, shape).astype(np.float32))
    return time.perf_counter() - start


def training_throughput(recipe: Recipe, team: str = "runner", rounds: int = 4, seed: int = 0) -> dict:
    """Raw env and learning rates of ``team`` with ``recipe``'s envs and network, in alternation: each of
    ``rounds`` rounds steps one env through a rollout's worth of random actions, then lets PPO collect a
    rollout in a second env of the same settings and update on it. A shared machine's speed drifts within
    seconds, so each round's pair of rates is measured as close together as it can be; the ratio is the
    median of the rounds' ratios, the rates are totals over all of them. The learning rounds are split into
    their rollouts (the env's steps and the learner's inference) and the update."""
    settings = recipe.ppo_for(team)
    with contextlib.ExitStack() as envs:
        raw_venv = team_envs.normalized(_venv(recipe, team, seed), recipe)
        envs.callback(raw_venv.close)
        venv = team_envs.normalized(_venv(recipe, team, seed), recipe)
        envs.callback(venv.close)
        model = ppo.build_model(settings, venv, seed, game=recipe.game_settings)
        threads = ppo.StageThreads(settings)  # as the phases train
        steps = venv.num_envs * settings.n_steps
        model.learn(steps, callback=threads)  # the first rollout of each env warms it up
        raw_venv.reset()
        rng = np.random.default_rng(seed)
        _random_steps(raw_venv, rng, settings.n_steps)
        raw_s, learn_s, rollout_s = np.empty(rounds), np.empty(rounds), np.empty(rounds)
        for k in range(rounds):
            raw_s[k] = _random_steps(raw_venv, rng, settings.n_steps)
            clock = _RolloutClock()
            start = time.perf_counter()
            model.learn(steps, callback=[threads, clock], reset_num_timesteps=False)
            learn_s[k], rollout_s[k] = time.perf_counter() - start, clock.seconds
    return {"team": team, "n_envs": recipe.ppo.n_envs, "net_arch": list(settings.net_arch), "rounds": rounds,
            "update_precision": settings.update_precision,
            "raw_env_steps_per_s": round(rounds * steps / raw_s.sum()),
            "training_steps_per_s": round(rounds * steps / learn_s.sum()),
            "training_vs_raw": round(float(np.median(raw_s / learn_s)), 3),
            "rollouts_vs_raw": round(float(np.median(raw_s / rollout_s)), 3),
            "update_share": round(float(np.median(1.0 - rollout_s / learn_s)), 3),
            "round_ratios": [round(float(r), 3) for r in raw_s / learn_s]}


def smaller_rollouts(recipe: Recipe, rollout: int) -> Recipe:
    """``recipe`` with rollouts of about ``rollout`` agent steps over all its envs, for a quick measurement (the
    batch shrunk to fit); the update's cost per step stays that of the recipe (epochs x steps)."""
    n_steps = max(1, rollout // recipe.ppo.n_envs)
    batch = min(recipe.ppo.batch_size, recipe.ppo.n_envs * n_steps)
    return dataclasses.replace(recipe, ppo=dataclasses.replace(recipe.ppo, n_steps=n_steps, batch_size=batch))


def onnx_latency_ms(policy, calls: int = 2000) -> float:
    """Median milliseconds of one ``policy.act`` on one observation (after a warm-up)."""
    from pb_pursuit.common.vocabulary import observation_width

    width = getattr(policy, "obs_dim", None) or observation_width(
        policy.role, policy.n_chasers, bool(getattr(policy, "velocities", False)), int(getattr(policy, "history", 1)))
    obs = np.zeros((1, width), np.float32)
    for _ in range(50):
        policy.act(obs)
    times = np.empty(calls)
    for k in range(calls):
        start = time.perf_counter()
        policy.act(obs)
        times[k] = time.perf_counter() - start
    return float(np.median(times) * 1e3)
