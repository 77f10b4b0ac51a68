"""Policies with one interface for the simulator, evaluation and hardware: ``act(obs_batch) -> actions``.

    from pb_pursuit.policies import load
    pi = load("pid", role="chaser")                        # a built-in baseline
    pi = load("runs/x/runner.onnx", role="runner")         # our ONNX export (contract in its metadata)
    pi = load("runs/x/runner.zip", role="runner")          # a stable-baselines3 model, deterministic
    pi = load(".../ams-drl-released/runner.onnx", role="runner")  # the authors' released ML-Agents policy
    actions = pi.act(obs_batch)                            # (batch, obs_dim) -> (batch, act_dim) in [-1, 1]

Observations are the game's (see `pb_pursuit.envs.pursuit_evasion`), actions normalised to [-1, 1] with the
velocity part first. Every policy carries its contract as attributes: ``role``, ``n_chasers``, ``act_dim``,
``frame`` ("yaw" or "world": the frame its observations must be in), ``velocities`` and ``history``. Whatever flies
a policy in an env (`pb_pursuit.envs.pilots.Pilot`) refuses one whose role, chaser count or action width differ
from the env's, and shows it observations built in its own frame, velocities and history. The scripted baselines of
the paper read relative positions in each drone's yaw frame and command no yaw rate. Built in: "random", "pid"
(chaser), "pursuit" (chaser: PID at four times the gain), "apf" (runner), "straight" (runner). Modules:
`baselines`, `files` (ONNX exports and SB3 .zip models, and the metadata contract), `released` (the adapter of
the authors' released ML-Agents models), `recurrent` (LSTM exports) and `frame_differences` (a network input that
trained policies may use; their files hold it).
"""
from __future__ import annotations

import os
from pathlib import Path

from pb_pursuit.common.assets import SHIPPED_POLICIES, shipped_policy_path
from pb_pursuit.common.vocabulary import ROLES
from pb_pursuit.common.yaml_files import excerpt
from pb_pursuit.policies import files as policy_files
from pb_pursuit.policies.baselines import (
    BUILT_IN,
    BUILT_IN_ROLES,
    APFRunner,
    LeadChaser,
    PIDChaser,
    Policy,
    PursuitChaser,
    RandomPolicy,
    StraightRunner,
)
from pb_pursuit.policies.recurrent import RecurrentOnnxPolicy, recurrent_size
from pb_pursuit.policies.released import ReleasedPolicy, is_ml_agents

__all__ = ["BUILT_IN", "BUILT_IN_ROLES", "APFRunner", "LeadChaser", "PIDChaser", "Policy", "PursuitChaser",
           "RandomPolicy", "ReleasedPolicy", "StraightRunner", "load"]


FILE_SUFFIXES = (".onnx", ".zip")
# keyword options each kind of file policy accepts through `load`
FILE_OPTIONS = {"onnx": ("intra_op_threads",), "zip": ("frame", "velocities", "history"),
                "released": ("axes", "deterministic", "intra_op_threads")}


def load(spec, role: str, n_chasers: int = 2, act_dim: int = 4, vmax: float = 1.0, seed=None, **options):
    """A policy for ``role`` ("runner" or "chaser") in a game with ``n_chasers`` chasers and ``act_dim``
    (3 or 4) actions.

    ``spec`` is a built-in name (`BUILT_IN`: "random", "pid", "pursuit", "lead", "apf", "straight"; ``vmax``
    [m/s] scales their velocity, ``seed`` seeds "random"), the name of a policy trained and shipped with the
    package ("ams", "ppo", "direct", "cpc-tp": `pb_pursuit.common.assets.shipped_policy_path`, an ONNX export
    as below), or a path:
    - ``*.onnx`` exported by this project: run by onnxruntime (one intra-op thread unless
      ``intra_op_threads`` says otherwise); its metadata (`pb_pursuit.policies.files`) must match role,
      n_chasers and act_dim, and gives the frame. A recurrent export (``pb_pursuit.recurrent`` in its
      metadata) is a `pb_pursuit.policies.recurrent.RecurrentOnnxPolicy`, stepped with its LSTM state.
    - ``*.onnx`` exported by Unity ML-Agents (input obs_0, output continuous_actions), i.e. the AMS-DRL
      authors' released policies: wrapped by `pb_pursuit.policies.released.ReleasedPolicy` (options ``axes``,
      ``deterministic``; ``seed`` seeds its action noise); n_chasers must be 2.
    - ``*.zip`` saved by stable-baselines3: acts deterministically on the CPU; its spaces must match role,
      n_chasers and act_dim; options ``frame`` ("yaw" default, or "world"), ``velocities`` (False) and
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
    if isinstance(spec, str) and spec in SHIPPED_POLICIES:
        spec = shipped_policy_path(spec, role)
    if not isinstance(spec, (str, os.PathLike)) or Path(spec).suffix.lower() not in FILE_SUFFIXES:
        raise ValueError(f"unknown policy {spec!r}; built in: {sorted(BUILT_IN)}, shipped: {list(SHIPPED_POLICIES)}, "
                         f"or a path to a "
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
        except (DecodeError, RuntimeError) as exc:
            raise ValueError(f"{path} is not a readable ONNX model: {excerpt(str(exc))}") from None
        kind = "released" if _damaged(path, is_ml_agents, model) else "onnx"
    unknown = sorted(set(options) - set(FILE_OPTIONS[kind]))
    if unknown:
        raise ValueError(f"option(s) {unknown} do not apply to {path.name} ({kind} policy); accepted: "
                         f"{list(FILE_OPTIONS[kind])}")
    if kind == "zip":
        return policy_files.SB3Policy(path, role, n_chasers, act_dim, **options)
    if kind == "released":
        return ReleasedPolicy(path, role, n_chasers, act_dim, seed=seed, model=model, **options)
    if _damaged(path, recurrent_size, model):
        return RecurrentOnnxPolicy(path, model, role, n_chasers, act_dim, **options)
    return policy_files.OnnxPolicy(path, model, role, n_chasers, act_dim, **options)


def _damaged(path: Path, inspect, *args):
    """``inspect(*args)`` of a model read from ``path``; whatever a damaged file makes it raise becomes one
    ValueError naming the file (a protobuf field that is not text, a graph that is not a graph, ...)."""
    try:
        return inspect(*args)
    except ValueError as exc:
        if str(path) in str(exc):
            raise
        raise ValueError(f"{path}: {exc}") from None
    except (TypeError, AttributeError, KeyError, IndexError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} is not a valid policy file ({type(exc).__name__}: {excerpt(str(exc))})") from None
