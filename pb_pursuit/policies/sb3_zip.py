"""A stable-baselines3 .zip read without unpickling anything in it.

SB3's own loader (`stable_baselines3.common.save_util.load_from_zip_file`) runs cloudpickle on every object the
zip's ``data`` entry stores serialized (the policy class, the spaces, the policy's keyword arguments), so
loading a .zip from anywhere runs whatever code its author put there. Here those objects are rebuilt from the
readable description SB3 stores beside each of them instead: the policy class from its module and name,
looked up among `POLICY_CLASSES`; Box spaces from their shape, dtype and bounds; the classes its keyword
arguments name among `KWARG_CLASSES` (activations, and the features extractors SB3 and this project use); the
weights with ``torch.load(weights_only=True)``. A zip that needs anything else (another features extractor, a
Dict space) is refused with an error that says to export it to ONNX.
"""
from __future__ import annotations

import importlib
import io
import json
import pickle
import re
import zipfile

import numpy as np

# The SB3 policy classes a zip may name (module, class): those of PPO and A2C, SAC and TD3 (their MlpPolicy)
POLICY_CLASSES = (("stable_baselines3.common.policies", "ActorCriticPolicy"),
                  ("stable_baselines3.sac.policies", "SACPolicy"),
                  ("stable_baselines3.td3.policies", "TD3Policy"))
# The classes a policy's keyword arguments may name, as SB3 prints them: activations, features extractors
KWARG_CLASSES = tuple(f"torch.nn.modules.activation.{name}" for name in (
    "ReLU", "Tanh", "SiLU", "Sigmoid", "ELU", "LeakyReLU", "GELU", "Softplus", "Mish")) + (
    "stable_baselines3.common.torch_layers.FlattenExtractor", "pb_pursuit.policies.frame_differences.FrameDifferences")
BOX_TYPES = ("<class 'gymnasium.spaces.box.Box'>", "<class 'gym.spaces.box.Box'>")
UNUSED_FOR_ACTING = ("optimizer_class", "optimizer_kwargs")  # the optimiser is not rebuilt: nothing trains here
_METHOD = re.compile(r"<function (\w+)\.\w+ at 0x[0-9a-f]+>")
_CLASS = re.compile(r"<class '([\w.]+)'>")


def read_sb3_zip(path) -> tuple[dict, dict]:
    """(data, weights) of the SB3 zip at ``path``: ``data`` with ``policy_class``, ``observation_space``,
    ``action_space``, ``policy_kwargs`` and ``use_sde`` rebuilt (module docstring), ``weights`` the
    ``policy.pth`` state dict. ValueError naming the file and what it lacks or needs."""
    import torch

    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if "data" not in names or "policy.pth" not in names:
                raise ValueError(f"{path} is not a stable-baselines3 model (no policy class or weights in the zip)")
            text, weights_file = archive.read("data"), archive.read("policy.pth")
    except zipfile.BadZipFile:
        raise ValueError(f"{path} is not a zip file (a stable-baselines3 model is a .zip archive)") from None
    try:
        stored = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: unreadable stable-baselines3 data ({exc})") from None
    try:
        weights = torch.load(io.BytesIO(weights_file), map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as exc:
        raise ValueError(f"{path}: unreadable policy weights ({str(exc)[:200]})") from None
    if not isinstance(stored, dict) or any(key not in stored for key in
                                           ("policy_class", "observation_space", "action_space")):
        raise ValueError(f"{path} is not a stable-baselines3 model (its data lacks the policy class or a space)")
    data = {"policy_class": _policy_class(path, stored["policy_class"]),
            "observation_space": _box(path, "observation space", stored["observation_space"]),
            "action_space": _box(path, "action space", stored["action_space"]),
            "policy_kwargs": _policy_kwargs(path, stored.get("policy_kwargs") or {}),
            "use_sde": stored.get("use_sde", False) is True}
    return data, weights


def _policy_class(path, entry):
    """The class an entry describes (its ``__module__`` and the class name in its methods' reprs), if it is one
    of `POLICY_CLASSES`."""
    described = entry if isinstance(entry, dict) else {}
    module = described.get("__module__")
    names = {match.group(1) for value in described.values() if isinstance(value, str)
             for match in [_METHOD.fullmatch(value)] if match}
    named = (module, next(iter(names), None)) if len(names) == 1 else None
    if named not in POLICY_CLASSES:
        known = [f"{m}.{c}" for m, c in POLICY_CLASSES]
        raise ValueError(f"{path}: its policy class ({module}.{'/'.join(sorted(names)) or '?'}) is not one this "
                         f"loader rebuilds ({known}); export the model to ONNX "
                         f"(pb_pursuit.policies.files.export_sb3) and load that")
    module_name, class_name = next(known for known in POLICY_CLASSES if known == named)
    return getattr(importlib.import_module(module_name), class_name)


def _box(path, what: str, entry):
    """A Box space from SB3's description of it: shape, dtype and the bounds' printed values."""
    import gymnasium

    if not isinstance(entry, dict) or entry.get(":type:") not in BOX_TYPES:
        kind = entry.get(":type:") if isinstance(entry, dict) else type(entry).__name__
        raise ValueError(f"{path}: its {what} is {kind}, and only Box spaces are rebuilt; export the model to ONNX")
    try:
        shape, dtype = tuple(int(n) for n in entry["_shape"]), np.dtype(entry["dtype"])
        low, high = (_printed_array(entry[bound], shape) for bound in ("low", "high"))
        return gymnasium.spaces.Box(low.astype(dtype), high.astype(dtype), shape, dtype)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: its {what} cannot be read ({exc})") from None


def _printed_array(value, shape) -> np.ndarray:
    """An array numpy printed ("[-1. -1.  1.]", "[inf inf]"), or a JSON list, in ``shape``."""
    if isinstance(value, list):
        return np.array(value, dtype=float).reshape(shape)
    if not isinstance(value, str) or "..." in value:
        raise ValueError(f"bounds {str(value)[:80]!r} are not a complete printed array")
    return np.array(value.replace("[", " ").replace("]", " ").split(), dtype=float).reshape(shape)


def _policy_kwargs(path, entry) -> dict:
    """The policy's keyword arguments: JSON values as they are, classes among `KWARG_CLASSES`, the optimiser's
    left out; anything else refused. Stored serialized, a mapping keeps its JSON values and the printed form of
    the others, so there a string is always a printed object."""
    if not isinstance(entry, dict):
        raise ValueError(f"{path}: its policy_kwargs are not a mapping")
    printed = ":serialized:" in entry
    kwargs = {}
    for key, value in entry.items():
        if key.startswith(":") or key in UNUSED_FOR_ACTING:
            continue
        if not (printed and isinstance(value, str)):
            kwargs[key] = value
            continue
        named = _CLASS.fullmatch(value)
        if named is None or named.group(1) not in KWARG_CLASSES:
            raise ValueError(f"{path}: its policy_kwargs hold {key}={value[:80]}, which this loader does not "
                             f"rebuild (it knows {list(KWARG_CLASSES)}); export the model to ONNX")
        module, name = named.group(1).rsplit(".", 1)
        kwargs[key] = getattr(importlib.import_module(module), name)
    return kwargs
