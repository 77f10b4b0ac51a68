"""The PPO set-up of a recipe on stable-baselines3: building a learner, warm-starting it from a team's last
policy (widening the input layer when the observation grew), and the observation statistics that go with it.

The paper's Table "Parameters of AMS-PPO" is the ``paper`` recipe's ``ppo`` section. ``recurrent: true`` builds
sb3-contrib's RecurrentPPO with an LSTM (CPC-TP's policy, `training.recurrent`) instead of PPO.
"""
from __future__ import annotations

import functools
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from pb_pursuit.game import GameConfig
from pb_pursuit.policies.frame_differences import FrameDifferences
from pb_pursuit.training.recipe import PPOSettings
from pb_pursuit.training.team_envs import usable_cores

ACTIVATION_MODULES = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "sigmoid": torch.nn.Sigmoid, "silu": torch.nn.SiLU}


def learning_rate(settings: PPOSettings):
    """The recipe's learning rate: constant, or decaying linearly to 0 over the phase (SB3's progress 1 -> 0)."""
    rate = settings.learning_rate
    if settings.lr_schedule == "constant":
        return rate

    def linear(progress_remaining: float) -> float:
        return rate * progress_remaining

    return linear


def use_threads(settings: PPOSettings) -> None:
    """Give the learner's torch ``torch_threads`` intra-op threads. One by default: a rollout's forward passes
    are batches of a few observations, and with the env processes busy on every core, torch's worker threads
    spin against them (docs/training.md, Throughput, has the measurement)."""
    torch.set_num_threads(settings.torch_threads)


@functools.cache
def bfloat16_speedup() -> float:
    """How many times faster this CPU multiplies matrices of the paper network's size (1,024 x 512 by 512 x
    512) in bfloat16 than in float32, on torch's present threads: the best of three products each, after one of
    each to warm up. Above 1 where the CPU has bfloat16 instructions (AVX512-BF16 or AMX on x86); where it has
    none, torch emulates them and bfloat16 is many times slower. Measured once per process."""
    a, b = torch.randn(1024, 512), torch.randn(512, 512)

    def best(dtype) -> float:
        x, y = a.to(dtype), b.to(dtype)
        times = []
        for _ in range(4):
            start = time.perf_counter()
            torch.mm(x, y)
            times.append(time.perf_counter() - start)
        return min(times[1:])

    return best(torch.float32) / best(torch.bfloat16)


def check_update_precision(settings: PPOSettings, at: str = "ppo") -> None:
    """ValueError if ``settings`` ask for a bfloat16 update on a CPU that would emulate it (`bfloat16_speedup`
    below 1): the update would run many times slower than in float32, not faster. Checked on the machine
    that trains, before a run starts or resumes, since a recipe is valid anywhere."""
    if settings.update_precision != "bfloat16":
        return
    speedup = bfloat16_speedup()
    if speedup < 1.0:
        raise ValueError(f"{at}.update_precision: bfloat16 needs a CPU with bfloat16 matrix instructions "
                         f"(AVX512-BF16 or AMX); this one emulates them (a 1024 x 512 x 512 product "
                         f"{1 / speedup:.0f}x slower than in float32), so use float32 here (a run begun elsewhere: "
                         f"pb-pursuit train --resume RUN --amend {at}.update_precision=float32)")


def set_update_precision(model, settings: PPOSettings) -> None:
    """Give an `AutocastPPO` the recipe's update precision, checked on this machine (`check_update_precision`)."""
    check_update_precision(settings)
    model.update_precision = settings.update_precision


class AutocastPPO(PPO):
    """SB3's PPO whose update runs in ``update_precision`` (the recipe's ``ppo.update_precision``, set on every
    model built or loaded here): "bfloat16" runs the update's forward passes under torch's CPU autocast (their
    backward passes follow them), while the weights, the optimizer state, the loss and the rollouts' forward
    passes stay float32. Autocast wraps each forward pass alone, as torch's documentation has it: around the
    whole update, its cache of the weights' bfloat16 copies would outlive the optimizer's steps."""

    update_precision = "float32"

    def train(self) -> None:
        if self.update_precision != "bfloat16":
            super().train()
            return
        self.policy.evaluate_actions = torch.autocast("cpu", dtype=torch.bfloat16)(self.policy.evaluate_actions)
        try:
            super().train()
        finally:
            del self.policy.evaluate_actions  # the class's own again


class StageThreads(BaseCallback):
    """Torch threads by stage of PPO: ``torch_threads`` while a rollout steps the env processes (their cores
    are busy, and idle torch threads would spin against them), ``update_threads`` (0: one per core this
    process may use) while PPO updates the network, when the env processes wait for it."""

    def __init__(self, settings: PPOSettings):
        super().__init__()
        self.rollout, self.update = settings.torch_threads, settings.update_threads or usable_cores()

    def _on_rollout_start(self) -> None:
        torch.set_num_threads(self.rollout)

    def _on_rollout_end(self) -> None:
        torch.set_num_threads(self.update)

    def _on_step(self) -> bool:
        return True


def build_model(settings: PPOSettings, venv, seed: int, tensorboard_log: str | None = None, game: dict | None = None):
    """A fresh PPO (or RecurrentPPO) learner for ``venv`` with the recipe's hyperparameters; ``game`` (the
    recipe's game settings) gives the frames and the control rate of ``frame_differences``."""
    use_threads(settings)
    policy_kwargs = {"net_arch": {"pi": list(settings.net_arch), "vf": list(settings.net_arch)},
                     "activation_fn": ACTIVATION_MODULES[settings.activation],
                     "log_std_init": settings.log_std_init}
    if settings.frame_differences:
        game = game or {}
        policy_kwargs["features_extractor_class"] = FrameDifferences
        policy_kwargs["features_extractor_kwargs"] = {"history": int(game.get("history", 1)),
                                                      "rate": float(game.get("ctrl_hz", GameConfig.ctrl_hz))}
    common = {"n_steps": settings.n_steps, "batch_size": settings.batch_size, "n_epochs": settings.n_epochs,
              "learning_rate": learning_rate(settings), "ent_coef": settings.ent_coef,
              "clip_range": settings.clip_range, "gae_lambda": settings.gae_lambda, "gamma": settings.gamma,
              "use_sde": settings.use_sde, "sde_sample_freq": settings.sde_sample_freq,
              "seed": seed, "device": settings.device, "verbose": 0, "tensorboard_log": tensorboard_log}
    if settings.recurrent:
        from sb3_contrib import RecurrentPPO

        from pb_pursuit.training.recurrent import SegmentedLstmPolicy

        policy_kwargs.update(lstm_hidden_size=settings.lstm_hidden, n_lstm_layers=1, shared_lstm=False,
                             enable_critic_lstm=True)
        return RecurrentPPO(SegmentedLstmPolicy, venv, policy_kwargs=policy_kwargs, **common)
    model = AutocastPPO("MlpPolicy", venv, policy_kwargs=policy_kwargs, **common)
    set_update_precision(model, settings)
    return model


def export_policy(model, path, normalization: dict | None, **contract):
    """The learner's deterministic actor as ONNX (raw observations in): an LSTM one with its state in and out
    (`pb_pursuit.policies.recurrent`), else `pb_pursuit.policies.files.export_sb3`."""
    from pb_pursuit.policies.files import export_sb3
    from pb_pursuit.policies.recurrent import export_recurrent_sb3

    export = export_recurrent_sb3 if hasattr(model.policy, "lstm_actor") else export_sb3
    return export(model, path, normalization=normalization, **contract)


def input_index(old_width: int, new_width: int, history: int, keep: int) -> np.ndarray:
    """Where each input of an observation ``old_width`` wide lands in one ``new_width`` wide, when every one
    of the ``history`` frames grew in the middle: its first ``keep`` entries (the target) stay first, the
    rest (the velocity) move to the end of the frame, the new entries (the chasers) come in between."""
    old_frame, new_frame = old_width // history, new_width // history
    if old_frame * history != old_width or new_frame * history != new_width or new_frame < old_frame:
        raise ValueError(f"cannot widen observations {old_width} -> {new_width} wide over {history} frame(s)")
    index = []
    for f in range(history):
        for j in range(old_frame):
            index.append(f * new_frame + (j if j < keep else j + new_frame - old_frame))
    return np.array(index)


def network_input_index(old_width: int, new_width: int, history: int, frame_differences: bool,
                        keep: int = 3) -> np.ndarray:
    """`input_index` for the network's first layer: its inputs are the observation's ``history`` frames, and
    with ``frame_differences`` then the ``history - 1`` difference frames of the same layout
    (`pb_pursuit.policies.frame_differences.FrameDifferences`), each frame widened alike."""
    frames = 2 * history - 1 if frame_differences else history
    return input_index(old_width // history * frames, new_width // history * frames, frames, keep)


def warm_start(model, state_dict: dict, index: np.ndarray | None) -> None:
    """Load ``state_dict`` (of the team's last policy) into ``model``; with ``index`` (`network_input_index`), the old
    network's input weights go to those columns of the wider first layers and the new columns start at zero,
    so the warm-started policy acts exactly as before until it learns to use the new inputs."""
    own = model.policy.state_dict()
    loaded = {}
    for name, value in state_dict.items():
        target = own[name]
        if value.shape != target.shape:
            if index is None or value.ndim != 2 or value.shape[1] != len(index) or target.shape[0] != value.shape[0]:
                raise ValueError(f"cannot warm-start {name}: shape {tuple(value.shape)} vs {tuple(target.shape)}")
            wider = torch.zeros_like(target)
            wider[:, torch.as_tensor(index)] = value
            value = wider
        loaded[name] = value
    model.policy.load_state_dict(loaded)


def widen_statistics(stats: dict, index: np.ndarray, new_width: int) -> dict:
    """Observation normalisation statistics (mean, var) widened like `warm_start`'s weights: the new
    entries start at mean 0, variance 1 and are then learnt."""
    mean, var = np.zeros(new_width), np.ones(new_width)
    mean[index], var[index] = stats["mean"], stats["var"]
    return dict(stats, mean=mean, var=var)
