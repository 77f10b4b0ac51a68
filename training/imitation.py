"""Behaviour cloning: a team's first phase starts from a copy of a scripted policy instead of a random network.

Why (recipe key ``schedule.imitate``, e.g. ``{chaser: pid}``): a fresh chaser network meets the runner so rarely
that PPO never sees what a capture pays. Against a runner flying to its target, the chasers of the paper's
schedule learnt to hover, and a chaser's return cannot be predicted from its own observation (it does not see
the target), so the rare capture is lost in the noise of the value estimate (docs/training.md has the
measurements). Cloned from the paper's PID chaser, the first chaser phase captures from its first rollout, and
PPO starts from there; the paper starts from a random network (``imitate: {}``).

`imitate` flies the teacher in the phase's own (normalised) env for ``steps`` vector steps with Gaussian action
noise (so that the clone also sees states a little off the teacher's path), then fits the learner's mean
action to the teacher's noiseless action on every visited observation, and its value to the discounted
returns those rollouts earned, so that PPO's first advantages are not taken against a random critic. The
observation statistics of the env's VecNormalize are the rollouts' own.
"""
from __future__ import annotations

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecNormalize

from pb_pursuit.common.vocabulary import frame_width
from pb_pursuit.policies import BUILT_IN, load

NOISE = 0.3  # std of the action noise flown around the teacher's actions
BATCH = 512
LEARNING_RATE = 1e-3
UNFINISHED = 300  # the last steps of each entry are left out of the value fit: their returns are cut short


def teachers() -> list[str]:
    """The scripted policies a team can be cloned from (they read the yaw frame, each the frames its contract
    names: `teacher_view`; the random policy reads nothing, so there is nothing to clone)."""
    return sorted(name for name in BUILT_IN if name != "random")


def imitate(model, venv, teacher: str, team: str, n_chasers: int, game: dict, steps: int, seed: int,
            gradient_steps: int) -> dict:
    """Clone ``teacher`` (a `teachers` name) into ``model`` (a fresh SB3 PPO of ``venv``, whose observations are
    the ``team``'s with ``n_chasers`` chasers in ``game``) by ``gradient_steps`` of the fit, each on a batch
    drawn from every visited observation; returns the fit's final losses."""
    if teacher not in teachers():
        raise ValueError(f"a team can imitate one of {teachers()}, got {teacher!r}")
    if hasattr(model.policy, "lstm_actor"):
        raise ValueError("a recurrent learner cannot be cloned from a scripted policy (it has no state to clone)")
    policy = load(teacher, role=team, n_chasers=n_chasers, act_dim=int(game.get("action_dim", 4)),
                  vmax=float(game.get("vmax", 1.0)), seed=seed)
    view = teacher_view(policy, team, n_chasers, game)
    rng = np.random.default_rng(seed)
    raw, labels, rewards, dones = [], [], [], []
    obs = venv.reset()
    for _ in range(steps):
        seen = np.array(venv.get_original_obs() if isinstance(venv, VecNormalize) else obs)
        label = policy.act(view(seen))
        raw.append(seen)
        labels.append(label)
        flown = np.clip(label + NOISE * rng.standard_normal(label.shape), -1.0, 1.0).astype(np.float32)
        obs, reward, done, _ = venv.step(flown)
        rewards.append(reward)
        dones.append(done)
    raw, labels = np.array(raw), np.array(labels)
    returns = _discounted(np.array(rewards), np.array(dones), model.gamma)
    return _fit(model, venv, raw, labels, returns, seed, gradient_steps)


def teacher_view(policy, team: str, n_chasers: int, game: dict):
    """A function from the ``team``'s observations in ``game`` to the ones scripted ``policy`` reads: its
    last ``policy.history`` frames, each with or without the own velocity as the policy's contract says;
    ValueError when the game's observations hold less than that."""
    velocities, history = bool(game.get("velocities", False)), int(game.get("history", 1))
    wants_velocities, frames = bool(policy.velocities), int(policy.history)
    if frames > history or (wants_velocities and not velocities):
        raise ValueError(f"the teacher {policy!r} reads {frames} frame(s) with velocities={wants_velocities}, but "
                         f"the game gives history={history} with velocities={velocities}")
    width, kept = frame_width(team, n_chasers, velocities), frame_width(team, n_chasers, wants_velocities)

    def view(seen: np.ndarray) -> np.ndarray:
        return seen.reshape(len(seen), history, width)[:, history - frames:, :kept].reshape(len(seen), -1)

    return view


def _discounted(rewards, dones, gamma: float) -> np.ndarray:
    """(steps, entries) discounted returns, each episode's own (reset at every done)."""
    returns, running = np.zeros_like(rewards, dtype=np.float64), np.zeros(rewards.shape[1])
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running * (1.0 - dones[t])
        returns[t] = running
    return returns


def _fit(model, venv, raw, labels, returns, seed: int, gradient_steps: int) -> dict:
    normalize = venv.normalize_obs if isinstance(venv, VecNormalize) else np.asarray
    width = raw.shape[-1]
    obs = torch.as_tensor(np.asarray(normalize(raw.reshape(-1, width)), dtype=np.float32))
    actions = torch.as_tensor(labels.reshape(-1, labels.shape[-1]), dtype=torch.float32)
    finished = max(1, len(raw) - UNFINISHED)
    valued = torch.as_tensor(np.asarray(normalize(raw[:finished].reshape(-1, width)), dtype=np.float32))
    targets = torch.as_tensor(returns[:finished].reshape(-1), dtype=torch.float32)
    policy = model.policy
    optimizer = torch.optim.Adam(policy.parameters(), lr=LEARNING_RATE)
    generator = torch.Generator().manual_seed(seed)
    action_loss = value_loss = torch.zeros(())
    for _ in range(gradient_steps):
        batch = torch.randint(len(obs), (BATCH,), generator=generator)
        mean = policy.get_distribution(obs[batch]).distribution.mean
        action_loss = ((mean - actions[batch]) ** 2).mean()
        batch = batch[batch < len(valued)]
        value_loss = ((policy.predict_values(valued[batch]).squeeze(-1) - targets[batch]) ** 2).mean()
        optimizer.zero_grad()
        (action_loss + 0.5 * value_loss).backward()
        optimizer.step()
    return {"action_mse": action_loss.item(), "value_mse": value_loss.item(),
            "return_var": float(targets.var()) if len(targets) > 1 else 0.0, "samples": int(len(obs))}
