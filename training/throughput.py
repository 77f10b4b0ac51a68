"""How fast training runs, measured the way `pb-pursuit bench --training` reports it: the raw rate of a team's
vectorised env (random actions, no learning) and the rate of PPO learning in the very same env, in one run, so
that their ratio says what the learning loop (rollout inference, the update, the IPC) costs; and the latency of
one ONNX policy call, the figure that matters on the flight laptop."""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from pb_pursuit.training import ppo, team_envs
from pb_pursuit.training.recipe import Recipe


def _venv(recipe: Recipe, team: str, seed: int):
    n_chasers = int(recipe.game_settings.get("n_chasers", 2))
    if team == "runner":
        return team_envs.runner_venv(recipe, "pid", n_chasers, seed)
    return team_envs.chaser_venv(recipe, "straight", n_chasers, seed)


def raw_rate(recipe: Recipe, team: str, steps: int, seed: int = 0) -> float:
    """Agent steps per second of the team's vectorised env under random actions."""
    venv = team_envs.normalized(_venv(recipe, team, seed), recipe)
    try:
        venv.reset()
        rng = np.random.default_rng(seed)
        shape = (venv.num_envs,) + venv.action_space.shape
        rounds = max(1, steps // venv.num_envs)
        start = time.perf_counter()
        for _ in range(rounds):
            venv.step(rng.uniform(-1, 1, shape).astype(np.float32))
        return rounds * venv.num_envs / (time.perf_counter() - start)
    finally:
        venv.close()


def learning_rate_steps(recipe: Recipe, team: str, rollouts: int, seed: int = 0) -> float:
    """Agent steps per second of PPO learning (rollouts and updates) in the same env, over ``rollouts``."""
    venv = team_envs.normalized(_venv(recipe, team, seed), recipe)
    settings = recipe.ppo_for(team)
    try:
        model = ppo.build_model(settings, venv, seed, game=recipe.game_settings)
        threads = ppo.StageThreads(settings)  # as the phases train
        model.learn(venv.num_envs * settings.n_steps, callback=threads)  # the first rollout also warms everything
        steps = rollouts * venv.num_envs * settings.n_steps
        start = time.perf_counter()
        model.learn(steps, callback=threads, reset_num_timesteps=False)
        return steps / (time.perf_counter() - start)
    finally:
        venv.close()


def training_throughput(recipe: Recipe, team: str = "runner", rollouts: int = 2, seed: int = 0) -> dict:
    """Raw env and learning rates of ``team`` with ``recipe``'s envs and network, measured one after the other."""
    total = rollouts * recipe.ppo.rollout
    raw = raw_rate(recipe, team, total, seed)
    learning = learning_rate_steps(recipe, team, rollouts, seed)
    return {"team": team, "n_envs": recipe.ppo.n_envs, "net_arch": list(recipe.ppo_for(team).net_arch),
            "raw_env_steps_per_s": round(raw), "training_steps_per_s": round(learning),
            "training_vs_raw": round(learning / raw, 3)}


def smaller_rollouts(recipe: Recipe, n_steps: int) -> Recipe:
    """``recipe`` with ``n_steps`` per env and rollout, for a quick measurement (the batch shrunk to fit)."""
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
