"""Policies with one interface for the simulator, evaluation and hardware: ``act(obs_batch) -> actions``.

    from pb_pursuit.policies import load
    pi = load("pid", role="chaser")                        # a built-in baseline
    pi = load("runs/x/runner.onnx", role="runner")         # our ONNX export (contract in its metadata)
    pi = load("runs/x/runner.zip", role="runner")          # a stable-baselines3 model, deterministic
    pi = load(".../ams-drl-released/runner.onnx", role="runner")  # the authors' released ML-Agents policy
    actions = pi.act(obs_batch)                            # (batch, obs_dim) -> (batch, act_dim) in [-1, 1]

Observations are the game's (see `pb_pursuit.pursuit_evasion_v0`), actions normalised to [-1, 1] with the
velocity part first. Every policy has a ``frame`` ("world" or "yaw"): the frame its observations must be in,
which the environments honour when they drive a policy themselves. The scripted baselines of the paper read
relative positions in each drone's yaw frame and command no yaw rate. Built in: "random", "pid" (chaser),
"apf" (runner), "straight" (runner). Files: `pb_pursuit.policy_files` (ONNX exports and SB3 .zip models,
and the metadata contract) and `pb_pursuit.ams_drl_released` (the released policies' adapter).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pb_pursuit import policy_files
from pb_pursuit.ams_drl_released import ReleasedPolicy, is_ml_agents
from pb_pursuit.game import ROLES


class Policy:
    """Base: ``act`` maps (batch, obs_dim) observations to (batch, act_dim) actions in [-1, 1]."""

    frame = "world"

    def __init__(self, role: str, n_chasers: int, act_dim: int = 4, vmax: float = 1.0, seed=None):
        self.role, self.n_chasers, self.act_dim, self.vmax = role, n_chasers, act_dim, vmax
        self.rng = np.random.default_rng(seed)

    def act(self, obs_batch) -> np.ndarray:
        obs = np.atleast_2d(np.asarray(obs_batch, dtype=float))
        velocity = np.clip(self.velocity(obs) / self.vmax, -1.0, 1.0)
        return np.concatenate([velocity, np.zeros((len(obs), self.act_dim - 3))], axis=1).astype(np.float32)

    def velocity(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class RandomPolicy(Policy):
    """Paper baseline (1): moves randomly at up to vmax; a fresh uniform action every call."""

    def act(self, obs_batch):
        n = len(np.atleast_2d(obs_batch))
        return self.rng.uniform(-1.0, 1.0, size=(n, self.act_dim)).astype(np.float32)


class PIDChaser(Policy):
    """Paper baseline (2): a = kp p_cr, kp = 2, towards the runner (the last vector of the observation)."""

    frame = "yaw"
    kp = 2.0

    def velocity(self, obs):
        return self.kp * obs[:, 3 * (self.n_chasers - 1):3 * self.n_chasers]


class StraightRunner(Policy):
    """Flies straight at the target at vmax, ignoring the chasers (the CPC-TP training opponent)."""

    frame = "yaw"

    def velocity(self, obs):
        to_target = obs[:, :3]
        return self.vmax * to_target / np.maximum(np.linalg.norm(to_target, axis=1, keepdims=True), 1e-9)


class APFRunner(Policy):
    """Paper baseline (APF): attraction to the target (xi = 2, conic beyond d*_g = 0.5 m) and repulsion
    from the nearest chaser within D* = 0.5 m (zeta = 2); the velocity is F = -grad U."""

    frame = "yaw"
    xi, zeta, d_goal, d_safe = 2.0, 2.0, 0.5, 0.5

    def velocity(self, obs):
        to_target = obs[:, :3]
        d = np.linalg.norm(to_target, axis=1, keepdims=True)
        force = np.where(d <= self.d_goal, self.xi * to_target, self.d_goal * self.xi * to_target / np.maximum(d, 1e-9))
        if self.n_chasers:
            chasers = obs[:, 3:3 * (self.n_chasers + 1)].reshape(len(obs), self.n_chasers, 3)
            dist = np.linalg.norm(chasers, axis=2)
            nearest = np.argmin(dist, axis=1)
            rows = np.arange(len(obs))
            big_d = np.maximum(dist[rows, nearest], 1e-6)[:, None]
            away = -chasers[rows, nearest] / big_d  # grad D points from the chaser to the runner
            push = self.zeta * (1.0 / big_d - 1.0 / self.d_safe) / big_d**2 * away
            force = force + np.where(big_d <= self.d_safe, push, 0.0)
        return force


BUILT_IN = {"random": RandomPolicy, "pid": PIDChaser, "apf": APFRunner, "straight": StraightRunner}
BUILT_IN_ROLES = {"pid": ("chaser",), "apf": ("runner",), "straight": ("runner",), "random": ("runner", "chaser")}


FILE_SUFFIXES = (".onnx", ".zip")
# keyword options each kind of file policy accepts through `load`
FILE_OPTIONS = {"onnx": ("intra_op_threads",), "zip": ("frame", "velocities", "history"),
                "released": ("axes", "stick_scale", "deterministic", "intra_op_threads")}


def load(spec, role: str, n_chasers: int = 2, act_dim: int = 4, vmax: float = 1.0, seed=None, **options):
    """A policy for ``role`` ("runner" or "chaser") in a game with ``n_chasers`` chasers and ``act_dim``
    (3 or 4) actions.

    ``spec`` is a built-in name ("random", "pid", "apf", "straight"; ``vmax`` [m/s] scales their velocity,
    ``seed`` seeds "random"), or a path:
    - ``*.onnx`` exported by this project: run by onnxruntime (one intra-op thread unless
      ``intra_op_threads`` says otherwise); its metadata (`pb_pursuit.policy_files`) must match role,
      n_chasers and act_dim, and gives the frame.
    - ``*.onnx`` exported by Unity ML-Agents (input obs_0, output continuous_actions), i.e. the AMS-DRL
      authors' released policies: wrapped by `pb_pursuit.ams_drl_released.ReleasedPolicy` (options ``axes``,
      ``stick_scale``, ``deterministic``; ``seed`` seeds its action noise); n_chasers must be 2.
    - ``*.zip`` saved by stable-baselines3: acts deterministically on the CPU; its spaces must match role,
      n_chasers and act_dim; options ``frame`` ("world" default, or "yaw"), ``velocities`` (False) and
      ``history`` (1) are the observation options it was trained with.
    File policies return normalised actions whatever ``vmax``. ValueError for an unknown name or suffix, a
    role a policy does not play, a contract mismatch or an option the kind does not take; FileNotFoundError
    for a missing file.
    """
    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}, got {role!r}")
    if isinstance(spec, str) and spec in BUILT_IN:
        if options:
            raise ValueError(f"built-in policy {spec!r} takes no options, got {sorted(options)}")
        if role not in BUILT_IN_ROLES[spec]:
            raise ValueError(f"policy {spec!r} plays {BUILT_IN_ROLES[spec]}, not {role!r}")
        return BUILT_IN[spec](role, n_chasers, act_dim=act_dim, vmax=vmax, seed=seed)
    if not isinstance(spec, (str, os.PathLike)) or Path(spec).suffix.lower() not in FILE_SUFFIXES:
        raise ValueError(f"unknown policy {spec!r}; built in: {sorted(BUILT_IN)}, or a path to a "
                         f"{' or '.join(FILE_SUFFIXES)} file")
    path = Path(spec)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {path} does not exist")
    return _load_file(path, role, n_chasers, act_dim, seed, options)


def _load_file(path: Path, role: str, n_chasers: int, act_dim: int, seed, options: dict):
    if path.suffix.lower() == ".zip":
        kind, model = "zip", None
    else:
        import onnx
        from google.protobuf.message import DecodeError

        try:
            model = onnx.load(path)
        except DecodeError as exc:
            raise ValueError(f"{path} is not a readable ONNX model: {exc}") from exc
        kind = "released" if is_ml_agents(model) else "onnx"
    unknown = sorted(set(options) - set(FILE_OPTIONS[kind]))
    if unknown:
        raise ValueError(f"option(s) {unknown} do not apply to {path.name} ({kind} policy); accepted: "
                         f"{list(FILE_OPTIONS[kind])}")
    if kind == "zip":
        return policy_files.SB3Policy(path, role, n_chasers, act_dim, **options)
    if kind == "released":
        return ReleasedPolicy(path, role, n_chasers, act_dim, seed=seed, model=model, **options)
    return policy_files.OnnxPolicy(path, model, role, n_chasers, act_dim, **options)
