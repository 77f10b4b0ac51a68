"""Policies read from files: our own ONNX exports (with their contract in the metadata) and SB3 .zip models.

An ONNX policy of this project carries its contract in the model's ``metadata_props``, under these keys:

| key | value | meaning |
| --- | --- | --- |
| ``pb_pursuit.role`` | "runner" or "chaser" | the side it plays |
| ``pb_pursuit.n_chasers`` | integer >= 0 | the game it was trained for (the observation layout depends on it) |
| ``pb_pursuit.act_dim`` | 3 or 4 | action width: [vx, vy, vz] or [vx, vy, vz, yaw_rate], normalised |
| ``pb_pursuit.frame`` | "world" or "yaw" | the frame its observations are expressed in |
| ``pb_pursuit.velocities`` | "true" or "false" | whether its observations end with the drone's own velocity |
| ``pb_pursuit.history`` | integer >= 1 | how many frames its observations stack, newest last |
| ``pb_pursuit.obs_dim`` | integer >= 1 | observation width, which the fields above fix |

The game's options ``velocities`` and ``history`` are part of the contract: an opponent driven by an env
(`pb_pursuit.envs.pilots.Pilot`) is shown observations built the way it was trained.

`export_metadata` writes them (and checks them), `save_onnx` writes a model atomically, `export_sb3` does both
for a stable-baselines3 model. The graph must have one input (batch, obs_dim) and its first output must be the
actions (batch, act_dim); actions are clipped to [-1, 1] like SB3's ``predict`` does, so an SB3 model and its
ONNX export give the same actions.
"""
from __future__ import annotations

import inspect
import io
import warnings
from pathlib import Path

import numpy as np

from pb_pursuit.common.atomic_write import atomic_path
from pb_pursuit.common.checks import (
    check_array,
    check_choice,
    check_count,
    check_observations,
    check_switch,
    is_count,
)
from pb_pursuit.common.vocabulary import ACT_DIMS, FRAMES, ROLES, observation_width
from pb_pursuit.common.yaml_files import excerpt

METADATA_PREFIX = "pb_pursuit."
METADATA_KEYS = tuple(METADATA_PREFIX + k for k in ("role", "n_chasers", "act_dim", "frame", "velocities",
                                                    "history", "obs_dim"))


def check_contract(role, n_chasers, act_dim, frame, obs_dim, velocities=False, history=1) -> dict:
    """The contract as a dict of plain values; ValueError naming the first bad field."""
    check_choice("role", role, ROLES)
    check_count("n_chasers", n_chasers)
    check_choice("act_dim", act_dim, ACT_DIMS)
    check_choice("frame", frame, FRAMES)
    check_switch("velocities", velocities)
    check_count("history", history, minimum=1)
    width = observation_width(role, int(n_chasers), bool(velocities), int(history))
    if not is_count(obs_dim) or int(obs_dim) != width:
        raise ValueError(f"obs_dim {obs_dim!r} does not match a {role} with {n_chasers} chaser(s), "
                         f"velocities={bool(velocities)} and history={int(history)}, whose observations are "
                         f"{width} wide (3 per vector, +3 with velocities, times history)")
    return {"role": role, "n_chasers": int(n_chasers), "act_dim": int(act_dim), "frame": frame,
            "velocities": bool(velocities), "history": int(history), "obs_dim": int(obs_dim)}


def export_metadata(model, role: str, n_chasers: int, act_dim: int, frame: str, obs_dim: int,
                    velocities: bool = False, history: int = 1):
    """Write the policy contract into ``model.metadata_props`` (an onnx.ModelProto, changed in place and
    returned); existing pb_pursuit keys are replaced, other keys kept."""
    contract = check_contract(role, n_chasers, act_dim, frame, obs_dim, velocities, history)
    kept = [(p.key, p.value) for p in model.metadata_props if p.key not in METADATA_KEYS]
    del model.metadata_props[:]
    text = {k: (str(v).lower() if isinstance(v, bool) else str(v)) for k, v in contract.items()}
    for key, value in kept + [(METADATA_PREFIX + k, v) for k, v in text.items()]:
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    return model


def read_metadata(model) -> dict | None:
    """The contract stored by `export_metadata`, or None when the model carries no pb_pursuit key.
    ValueError if some keys are missing or malformed."""
    if not all(isinstance(p.key, str) and isinstance(p.value, str) for p in model.metadata_props):
        raise ValueError("ONNX metadata holds entries that are not text")
    props = {p.key: p.value for p in model.metadata_props if p.key.startswith(METADATA_PREFIX)}
    if not props:
        return None
    missing = [k for k in METADATA_KEYS if k not in props]
    if missing:
        raise ValueError(f"ONNX metadata lacks {missing} (has {sorted(props)})")
    raw = {k[len(METADATA_PREFIX):]: props[k] for k in METADATA_KEYS}
    try:
        numbers = {k: int(raw[k]) for k in ("n_chasers", "act_dim", "history", "obs_dim")}
    except ValueError as exc:
        raise ValueError(f"ONNX metadata holds a non-integer count: {raw}") from exc
    if raw["velocities"] not in ("true", "false"):
        raise ValueError(f"ONNX metadata pb_pursuit.velocities must be 'true' or 'false', got {raw['velocities']!r}")
    return check_contract(raw["role"], numbers["n_chasers"], numbers["act_dim"], raw["frame"], numbers["obs_dim"],
                          raw["velocities"] == "true", numbers["history"])


def save_onnx(model, path) -> Path:
    """Write an onnx.ModelProto to ``path`` through a temporary name and a rename; returns the path."""
    import onnx

    target = Path(path)
    with atomic_path(target) as temporary:
        onnx.save_model(model, temporary)
    return target


def export_sb3(model, path, role: str, n_chasers: int, frame: str, velocities: bool = False, history: int = 1,
               opset: int = 17, normalization: dict | None = None) -> Path:
    """Export a stable-baselines3 model's deterministic action (before clipping) to ONNX with its contract.

    Input "obs" (batch, obs_dim), output "actions" (batch, act_dim); `OnnxPolicy` clips to [-1, 1] as SB3's
    ``predict`` does. ``frame``, ``velocities`` and ``history`` are the observation options the model was
    trained with (SB3 does not record them). ``normalization`` puts SB3's VecNormalize observation scaling
    inside the graph: a dict with ``mean`` and ``var`` (obs_dim,), ``epsilon`` and ``clip`` (VecNormalize's
    ``obs_rms.mean``, ``obs_rms.var``, ``epsilon``, ``clip_obs``), so that the file takes raw observations.
    """
    import onnx
    import torch

    obs_dim, act_dim = _sb3_widths(model.observation_space, model.action_space)
    contract = check_contract(role, n_chasers, act_dim, frame, obs_dim, velocities, history)
    low, high = model.action_space.low, model.action_space.high
    if not (np.all(low == -1.0) and np.all(high == 1.0)):
        raise ValueError(f"export_sb3 needs the game's Box(-1, 1) action space (SB3 rescales others outside "
                         f"the network), got low={low}, high={high}")
    policy = model.policy
    policy.set_training_mode(False)  # as SB3's own predict does
    buffer = io.BytesIO()
    # the torch.export-based exporter needs onnxscript, which the train extra does not install; the
    # TorchScript exporter handles these MLPs exactly and only warns that it is legacy
    with torch.no_grad(), warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        # the action distribution's argument checks warn while traced (TracerWarning); the graph is exact
        warnings.filterwarnings("ignore", message="Converting a tensor to a Python boolean")
        torch.onnx.export(_deterministic_actor(policy, _normalizer(normalization, obs_dim)),
                          (torch.zeros(1, obs_dim, device=policy.device),),
                          buffer,  # pyright: ignore[reportArgumentType]  (a file object is accepted)
                          dynamo=False, opset_version=opset, input_names=["obs"], output_names=["actions"],
                          dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}})
    proto = export_metadata(onnx.load_from_string(buffer.getvalue()), **contract)
    return save_onnx(proto, path)


CONTRACT_ENTRY = "pb_pursuit_contract.json"  # inside an SB3 zip saved by `save_sb3`
CONTRACT_LIMIT = 2**20  # bytes the contract may unpack to: it is a few hundred


def save_sb3(model, path, role: str, n_chasers: int, frame: str, velocities: bool = False, history: int = 1,
             normalization: dict | None = None) -> Path:
    """Save a stable-baselines3 model as its .zip with the policy contract (and any VecNormalize observation
    statistics, which its network expects applied) added as ``pb_pursuit_contract.json``, atomically: loaded
    by `load`, such a zip is refused for a role or game it was not made for, and normalises its observations."""
    import json
    import zipfile

    obs_dim, act_dim = _sb3_widths(model.observation_space, model.action_space)
    contract = check_contract(role, n_chasers, act_dim, frame, obs_dim, velocities, history)
    if normalization is not None:
        contract["normalization"] = {"mean": check_array("normalization mean", normalization["mean"],
                                                         (obs_dim,)).tolist(),
                                     "var": check_array("normalization var", normalization["var"],
                                                        (obs_dim,)).tolist(),
                                     "epsilon": float(normalization["epsilon"]), "clip": float(normalization["clip"])}
    target = Path(path)
    with atomic_path(target) as temporary:
        with open(temporary, "wb") as handle:
            model.save(handle)  # a file object: given a path without ".zip", SB3 would append one
        with zipfile.ZipFile(temporary, "a") as archive:
            archive.writestr(CONTRACT_ENTRY, json.dumps(contract))
    return target


def read_sb3_contract(path) -> dict | None:
    """The contract `save_sb3` stored in the zip at ``path``, or None for a plain SB3 zip."""
    from pb_pursuit.policies.sb3_zip import parse_json, read_entries

    raw = read_entries(path, {CONTRACT_ENTRY: CONTRACT_LIMIT})[CONTRACT_ENTRY]
    if raw is None:
        return None
    data = parse_json(path, CONTRACT_ENTRY, raw)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: {CONTRACT_ENTRY} is not a mapping")
    normalization = data.pop("normalization", None)
    try:
        contract = check_contract(**data)
    except TypeError as exc:
        raise ValueError(f"{path}: {CONTRACT_ENTRY} has the wrong fields ({exc})") from None
    contract["normalization"] = normalization
    return contract


def _sb3_widths(observation_space, action_space) -> tuple[int, int]:
    for name, space in (("observation", observation_space), ("action", action_space)):
        if len(getattr(space, "shape", ()) or ()) != 1:
            raise ValueError(f"SB3 model's {name} space must be a flat Box, got {space!r}")
    return int(observation_space.shape[0]), int(action_space.shape[0])


def _normalizer(normalization: dict | None, obs_dim: int):
    """VecNormalize's observation scaling, clip((obs - mean) / sqrt(var + epsilon), -clip, clip), as a function
    of torch tensors (the identity without ``normalization``)."""
    import torch

    if normalization is None:
        return lambda obs: obs
    mean = torch.as_tensor(check_array("normalization mean", normalization["mean"], (obs_dim,)), dtype=torch.float32)
    var = torch.as_tensor(check_array("normalization var", normalization["var"], (obs_dim,)), dtype=torch.float32)
    epsilon, clip = float(normalization["epsilon"]), float(normalization["clip"])
    scale = 1.0 / torch.sqrt(var + epsilon)
    return lambda obs: torch.clamp((obs - mean) * scale, -clip, clip)


def _deterministic_actor(policy, normalize):
    """A torch module computing ``policy``'s deterministic action of ``normalize(obs)``, what torch.onnx.export
    traces: ``_predict`` is the step every SB3 policy's ``predict`` runs between preprocessing and clipping."""
    import torch

    class DeterministicActor(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.policy = policy

        def forward(self, obs):
            return self.policy._predict(normalize(obs), deterministic=True)

    return DeterministicActor()


def _check_request(what: str, contract: dict, role: str, n_chasers: int, act_dim: int) -> None:
    for name, wanted in (("role", role), ("n_chasers", n_chasers), ("act_dim", act_dim)):
        if contract[name] != wanted:
            raise ValueError(f"{what} is a policy for {name}={contract[name]!r}, but {name}={wanted!r} was "
                             f"requested")


class FilePolicy:
    """Common part of file-backed policies: the contract attributes and the observation width check."""

    def __init__(self, path: Path, contract: dict):
        self.path = path
        self.role, self.n_chasers, self.act_dim = contract["role"], contract["n_chasers"], contract["act_dim"]
        self.frame, self.velocities, self.history = contract["frame"], contract["velocities"], contract["history"]
        self.obs_dim = contract["obs_dim"]

    def _observations(self, obs_batch) -> np.ndarray:
        return check_observations(self.path.name, obs_batch, self.obs_dim, dtype=np.float32)

    def __repr__(self):
        return (f"{type(self).__name__}({str(self.path)!r}, role={self.role!r}, n_chasers={self.n_chasers}, "
                f"act_dim={self.act_dim}, frame={self.frame!r})")


def onnx_session(model_bytes: bytes, intra_op_threads: int = 1, what: str = "the ONNX model"):
    """An onnxruntime CPU session; one intra-op thread by default, since a policy is called every step on
    tiny batches where thread hand-offs cost more than they save. ValueError naming ``what`` when onnxruntime
    cannot build it (a damaged or invalid graph: its errors are not Python's)."""
    import onnxruntime as ort

    check_count("intra_op_threads", intra_op_threads, minimum=1)
    options = ort.SessionOptions()
    options.intra_op_num_threads = int(intra_op_threads)
    options.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(model_bytes, options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime's own exception classes (Fail, InvalidArgument, InvalidGraph, ...)
        raise ValueError(f"{what} cannot be run by onnxruntime: {excerpt(str(exc))}") from None


def probe_run(session, feeds: dict, what: str) -> list:
    """``session.run`` on probe inputs; ValueError naming ``what`` when the graph fails on them."""
    try:
        return session.run(None, feeds)
    except Exception as exc:  # as in onnx_session
        raise ValueError(f"{what} fails on a probe input: {excerpt(str(exc))}") from None


def requested_contract(path, model, role: str, n_chasers: int, act_dim: int) -> dict:
    """The contract in the metadata of the ONNX ``model`` read from ``path``; ValueError naming the file when it
    has none, or when it is not a policy for the ``role``, ``n_chasers`` and ``act_dim`` asked for."""
    try:
        contract = read_metadata(model)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    if contract is None:
        raise ValueError(f"{path} carries no pb_pursuit metadata (keys {list(METADATA_KEYS)}): write them "
                         f"with pb_pursuit.policies.files.export_metadata before saving")
    _check_request(str(path), contract, role, n_chasers, act_dim)
    return contract


class OnnxPolicy(FilePolicy):
    """An ONNX export of this project (contract in its metadata, see the module docstring), run by onnxruntime."""

    def __init__(self, path, model, role: str, n_chasers: int, act_dim: int, intra_op_threads: int = 1):
        super().__init__(Path(path), requested_contract(path, model, role, n_chasers, act_dim))
        self.session = onnx_session(model.SerializeToString(), intra_op_threads, str(path))
        inputs = [i.name for i in self.session.get_inputs()]
        if len(inputs) != 1:
            raise ValueError(f"{path} must have one input (the observations), has {inputs}")
        self._input = self.session.get_inputs()[0].name
        self._output = self.session.get_outputs()[0].name
        self._check_widths()

    def _check_widths(self) -> None:
        declared = self.session.get_inputs()[0].shape
        if len(declared) != 2 or (isinstance(declared[1], int) and declared[1] != self.obs_dim):
            raise ValueError(f"{self.path} input {self._input!r} has shape {declared}, but its metadata says "
                             f"obs_dim={self.obs_dim}")
        probe = np.zeros((1, self.obs_dim), np.float32)
        outputs = probe_run(self.session, {self._input: probe}, str(self.path))
        width = np.shape(np.asarray(outputs[0]))
        if width != (1, self.act_dim):
            raise ValueError(f"{self.path} output {self._output!r} has shape {width} for one observation, but its "
                             f"metadata says act_dim={self.act_dim}")

    def act(self, obs_batch) -> np.ndarray:
        actions = np.asarray(self.session.run([self._output], {self._input: self._observations(obs_batch)})[0])
        return np.clip(actions, -1.0, 1.0).astype(np.float32, copy=False)


class SB3Policy(FilePolicy):
    """A stable-baselines3 model (.zip), acting deterministically on the CPU.

    A zip saved by `save_sb3` (every training run's) carries its contract and observation statistics: it is
    refused for another role or game, and normalises what it is shown. A plain SB3 zip records its spaces only:
    ``frame`` (default "yaw"), ``velocities`` (False) and ``history`` (1) say which options it was trained
    with. The model is rebuilt from the zip's policy class and weights, so any SB3 algorithm (PPO, A2C, SAC,
    TD3) loads without naming it, and nothing in the zip is unpickled (`pb_pursuit.policies.sb3_zip`): a .zip
    from anywhere runs no code of its author's.
    """

    def __init__(self, path, role: str, n_chasers: int, act_dim: int, frame: str | None = None,
                 velocities: bool | None = None, history: int | None = None):
        from pb_pursuit.policies.sb3_zip import read_sb3_zip

        stored = read_sb3_contract(path)
        data, weights = read_sb3_zip(path)  # nothing in the zip is unpickled
        obs_dim, model_act_dim = _sb3_widths(data["observation_space"], data["action_space"])
        given = {"frame": frame, "velocities": velocities, "history": history}
        self.normalization = None
        if stored is not None:
            clash = {k: v for k, v in given.items() if v is not None and v != stored[k]}
            if clash:
                raise ValueError(f"{path} was trained with {({k: stored[k] for k in clash})}, not {clash}")
            contract, self.normalization = dict(stored), stored["normalization"]
            contract.pop("normalization")
        else:
            try:
                contract = check_contract(role, n_chasers, model_act_dim, frame or "yaw", obs_dim,
                                          False if velocities is None else velocities, history or 1)
            except ValueError as exc:
                raise ValueError(f"{path}: {exc}") from None
        if contract["obs_dim"] != obs_dim or contract["act_dim"] != model_act_dim:
            raise ValueError(f"{path}: its {CONTRACT_ENTRY} does not match the model's spaces")
        _check_request(str(path), contract, role, n_chasers, act_dim)
        super().__init__(Path(path), contract)
        policy_class, kwargs = data["policy_class"], dict(data.get("policy_kwargs", {}))
        parameters = inspect.signature(policy_class).parameters
        if "use_sde" in parameters:  # on-policy algorithms pass it apart
            kwargs.setdefault("use_sde", data.get("use_sde", False))
        if "ortho_init" in parameters:  # the weights below replace any initial ones, and orthogonal ones cost
            kwargs["ortho_init"] = False  # a QR decomposition of every layer
        try:
            self.policy = policy_class(data["observation_space"], data["action_space"], lambda _: 0.0, **kwargs)
        except (TypeError, ValueError, RuntimeError, AssertionError, KeyError) as exc:  # SB3 asserts some of them
            raise ValueError(f"{path}: its policy_kwargs do not build its policy ({type(exc).__name__}: "
                             f"{str(exc)[:200]})") from None
        try:
            self.policy.load_state_dict(weights)
        except RuntimeError as exc:
            raise ValueError(f"{path}: its weights do not fit its policy ({str(exc)[:200]})") from None
        self.policy.set_training_mode(False)

    def act(self, obs_batch) -> np.ndarray:
        obs = self._observations(obs_batch)
        if self.normalization is not None:
            n = self.normalization
            scaled = (obs - np.asarray(n["mean"])) / np.sqrt(np.asarray(n["var"]) + n["epsilon"])
            obs = np.clip(scaled, -n["clip"], n["clip"]).astype(np.float32)
        actions, _ = self.policy.predict(obs, deterministic=True)
        return np.clip(actions, -1.0, 1.0).astype(np.float32, copy=False)
