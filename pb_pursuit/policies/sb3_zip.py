"""A stable-baselines3 .zip read without unpickling anything in it.

SB3's own loader (`stable_baselines3.common.save_util.load_from_zip_file`) runs cloudpickle on every object the
zip's ``data`` entry stores serialized (the policy class, the spaces, the policy's keyword arguments), so
loading a .zip from anywhere runs whatever code its author put there. Here those objects are rebuilt from the
readable description SB3 stores beside each of them instead: the policy class from its module and name,
looked up among `POLICY_CLASSES`; Box spaces from their shape, dtype and bounds; the classes its keyword
arguments name among `KWARG_CLASSES` (activations, and the features extractors SB3 and this project use); the
weights with ``torch.load(weights_only=True)``. A zip that needs anything else (another features extractor, a
Dict space) is refused with an error that says to export it to ONNX.

A hostile or damaged zip gets a ValueError naming the file before it costs much: entries are read only up to
`ENTRY_LIMITS` unpacked (a zip bomb is refused by its declared size), the weights must be named finite
floating-point tensors, the keyword arguments only those the policy class takes (``net_arch`` as lists of
positive widths), and the network they describe no larger than the weights the zip holds, so that it is never
built at a size its weights cannot fill.
"""
from __future__ import annotations

import importlib
import inspect
import io
import json
import re
import zipfile
import zlib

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
CLASS_KWARGS = ("activation_fn", "features_extractor_class", "optimizer_class")  # stored as printed classes
# Unpacked bytes an entry may hold: SB3's description of a model is tens of kilobytes, the paper network's
# weights about 2 MB; a larger declared size is refused before anything is unpacked
ENTRY_LIMITS = {"data": 16 * 2**20, "policy.pth": 512 * 2**20}
MAX_WIDTH = 65536  # units in one hidden layer of net_arch
# Raised by zipfile for a damaged or unsupported archive: a bad CRC or header, an unknown compression method,
# an encrypted entry, a corrupt deflate stream, a truncated one
ZIP_ERRORS = (zipfile.BadZipFile, NotImplementedError, RuntimeError, zlib.error, EOFError)
_METHOD = re.compile(r"<function (\w+)\.\w+ at 0x[0-9a-f]+>")
_CLASS = re.compile(r"<class '([\w.]+)'>")


def read_sb3_zip(path) -> tuple[dict, dict]:
    """(data, weights) of the SB3 zip at ``path``: ``data`` with ``policy_class``, ``observation_space``,
    ``action_space``, ``policy_kwargs`` and ``use_sde`` rebuilt (module docstring), ``weights`` the
    ``policy.pth`` state dict. ValueError naming the file and what it lacks or needs."""
    import torch

    entries = read_entries(path, ENTRY_LIMITS)
    if entries["data"] is None or entries["policy.pth"] is None:
        raise ValueError(f"{path} is not a stable-baselines3 model (no policy class or weights in the zip)")
    stored = parse_json(path, "stable-baselines3 data", entries["data"])
    try:
        weights = torch.load(io.BytesIO(entries["policy.pth"]), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch's parser raises a different kind for every way a file can be damaged
        raise ValueError(f"{path}: unreadable policy weights ({type(exc).__name__}: {str(exc)[:200]})") from None
    _check_weights(path, weights)
    if not isinstance(stored, dict) or any(key not in stored for key in
                                           ("policy_class", "observation_space", "action_space")):
        raise ValueError(f"{path} is not a stable-baselines3 model (its data lacks the policy class or a space)")
    policy_class = _policy_class(path, stored["policy_class"])
    data = {"policy_class": policy_class,
            "observation_space": _box(path, "observation space", stored["observation_space"]),
            "action_space": _box(path, "action space", stored["action_space"]),
            "policy_kwargs": _policy_kwargs(path, stored.get("policy_kwargs") or {}, policy_class),
            "use_sde": stored.get("use_sde", False) is True}
    _check_network_size(path, data, weights)
    return data, weights


def read_entries(path, limits: dict) -> dict:
    """{name: bytes, or None where the zip at ``path`` has no such entry} for each name of ``limits``, each
    refused above its limit [bytes unpacked] before it is unpacked; ValueError naming the file for anything but a
    readable zip (a missing file stays FileNotFoundError)."""
    try:
        with zipfile.ZipFile(path) as archive:
            entries = {}
            for name, limit in limits.items():
                try:
                    size = archive.getinfo(name).file_size
                except KeyError:
                    entries[name] = None
                    continue
                if size > limit:
                    raise ValueError(f"{path}: its {name} entry unpacks to {size} bytes, more than the "
                                     f"{limit} a policy file's {name} may hold")
                entries[name] = archive.read(name)
            return entries
    except zipfile.BadZipFile:
        raise ValueError(f"{path} is not a zip file (a stable-baselines3 model is a .zip archive)") from None
    except ZIP_ERRORS as exc:
        raise ValueError(f"{path}: a damaged or unsupported zip archive ({type(exc).__name__}: {exc})") from None


def parse_json(path, what: str, raw: bytes):
    """The JSON value of an entry's bytes; ValueError naming the file and ``what`` if it is not UTF-8 JSON
    (or nests too deep, or holds a number too long to convert)."""
    try:
        return json.loads(raw.decode("utf-8"))
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise ValueError(f"{path}: unreadable {what} ({type(exc).__name__}: {str(exc)[:200]})") from None


def _check_weights(path, weights) -> None:
    """The weights must be a non-empty mapping of names to finite floating-point CPU tensors: a policy would
    otherwise cast them silently (complex, integer) or fly NaN actions."""
    import torch

    if not isinstance(weights, dict) or not weights:
        raise ValueError(f"{path}: its policy weights are {type(weights).__name__}, not a state dict of named "
                         f"tensors")
    for name, tensor in weights.items():
        if not isinstance(name, str) or not isinstance(tensor, torch.Tensor):
            raise ValueError(f"{path}: its policy weights hold {str(name)[:80]!r}: {type(tensor).__name__}, "
                             f"not a named tensor")
        if not tensor.is_floating_point() or tensor.device.type != "cpu":
            raise ValueError(f"{path}: its policy weight {name[:80]} is a {tensor.dtype} tensor on {tensor.device}; "
                             f"a policy's weights are floating-point numbers")
        if not bool(torch.isfinite(tensor).all()):
            raise ValueError(f"{path}: its policy weight {name[:80]} holds NaN or infinity")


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
        shape, dtype = entry["_shape"], entry["dtype"]
        if not isinstance(shape, list) or not all(type(n) is int and n >= 0 for n in shape):
            raise ValueError(f"its shape {str(shape)[:80]} is not a list of sizes")
        if not isinstance(dtype, str) or np.dtype(dtype).kind not in "fiu":
            raise ValueError(f"its dtype {str(dtype)[:80]} is not a number type")
        shape, dtype = tuple(shape), np.dtype(dtype)
        low, high = (_printed_array(entry[bound], shape) for bound in ("low", "high"))
        if dtype.kind in "iu" and not (np.isfinite(low).all() and np.isfinite(high).all()):
            raise ValueError(f"its {dtype} bounds are not finite")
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


def _policy_kwargs(path, entry, policy_class) -> dict:
    """The policy's keyword arguments: only those ``policy_class`` takes; JSON values as they are, ``net_arch``
    checked, classes among `KWARG_CLASSES`, the optimiser's left out; anything else refused. Stored serialized,
    a mapping keeps its JSON values and the printed form of the others, so there a string is always a printed
    object."""
    if not isinstance(entry, dict):
        raise ValueError(f"{path}: its policy_kwargs are not a mapping")
    accepted = sorted(set(inspect.signature(policy_class).parameters)
                      - {"self", "observation_space", "action_space", "lr_schedule"})
    printed = ":serialized:" in entry
    kwargs = {}
    for key, value in entry.items():
        if key.startswith(":") or key in UNUSED_FOR_ACTING:
            continue
        if key not in accepted:
            raise ValueError(f"{path}: its policy_kwargs hold {str(key)[:80]!r}, which {policy_class.__name__} "
                             f"does not take (it takes {accepted})")
        if key == "net_arch":
            kwargs[key] = _net_arch(path, value)
        elif printed and isinstance(value, str):
            kwargs[key] = _printed_class(path, key, value)
        elif key in CLASS_KWARGS:
            raise ValueError(f"{path}: its policy_kwargs hold {key}={str(value)[:80]!r}, not a class this loader "
                             f"rebuilds ({list(KWARG_CLASSES)})")
        elif key.endswith("_kwargs") and not isinstance(value, dict):
            raise ValueError(f"{path}: its policy_kwargs hold {key}={str(value)[:80]!r}, not a mapping")
        else:
            kwargs[key] = value
    return kwargs


def _printed_class(path, key: str, value: str):
    named = _CLASS.fullmatch(value)
    if named is None or named.group(1) not in KWARG_CLASSES:
        raise ValueError(f"{path}: its policy_kwargs hold {key}={value[:80]}, which this loader does not "
                         f"rebuild (it knows {list(KWARG_CLASSES)}); export the model to ONNX")
    module, name = named.group(1).rsplit(".", 1)
    return getattr(importlib.import_module(module), name)


def _net_arch(path, value):
    """``net_arch`` as SB3 takes it: a list of hidden-layer widths, a mapping of "pi", "vf" or "qf" to one, or (the
    form before SB3 1.8, still read) shared widths then one such mapping in a list."""
    if not _heads(value):
        raise ValueError(f"{path}: its policy_kwargs hold net_arch={str(value)[:80]}; SB3 takes a list of "
                         f"hidden-layer widths (1 to {MAX_WIDTH}) or a mapping of pi, vf or qf to one")
    return value


def _heads(value) -> list:
    """The layer widths of each head ``net_arch`` describes, shared layers first ([] when it is malformed)."""
    def widths(items) -> bool:
        return isinstance(items, list) and all(type(w) is int and 1 <= w <= MAX_WIDTH for w in items)

    if isinstance(value, dict):
        return [list(v) for v in value.values()] if value and all(
            head in ("pi", "vf", "qf") and widths(v) for head, v in value.items()) else []
    if isinstance(value, list) and value and isinstance(value[-1], dict):  # SB3 < 1.8: [shared..., {pi:, vf:}]
        shared, heads = value[:-1], _heads(value[-1])
        return [shared + head for head in heads] if widths(shared) and heads else []
    return [list(value)] if widths(value) else []


def _check_network_size(path, data, weights) -> None:
    """Refuse a ``net_arch`` whose largest head alone (inputs taken as the observation's entries, which no
    features extractor here shrinks) has more parameters than the weights hold: building it would allocate a
    network its weights cannot fill."""
    arch = data["policy_kwargs"].get("net_arch") or []
    inputs = int(np.prod(data["observation_space"].shape))
    largest = 0
    for widths in _heads(arch) if arch else []:
        sizes = [inputs, *widths]
        largest = max(largest, sum((a + 1) * b for a, b in zip(sizes, sizes[1:])))
    held = sum(tensor.numel() for tensor in weights.values())
    if largest > held:
        raise ValueError(f"{path}: its policy_kwargs net_arch={str(arch)[:80]} needs at least {largest} "
                         f"parameters, and its weights hold {held}")
