"""Policy specs on the command line and in `evaluate`: a built-in name, a shipped trained policy's name (``ams``,
``ppo``, ``direct``, ``cpc-tp``), a ``.onnx`` or ``.zip`` path, an ML-Agents file as ``mlagents:PATH``, or
``released``, the authors' released model of the role."""
from __future__ import annotations

from pathlib import Path

from pb_pursuit.common.assets import SHIPPED_POLICIES, shipped_policy_path
from pb_pursuit.policies import BUILT_IN, FILE_SUFFIXES
from pb_pursuit.policies.released import find_released, is_ml_agents

RELEASED = "released"
MLAGENTS_PREFIX = "mlagents:"


def policy_spec(spec: str, role: str) -> str:
    """What `pb_pursuit.policies.load` takes for ``spec`` and ``role``; ValueError naming the accepted forms,
    FileNotFoundError for a file that is not there."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"a policy spec must be a non-empty string, got {spec!r}")
    if spec in BUILT_IN:
        return spec
    if spec == RELEASED:
        return str(find_released(role))
    if spec in SHIPPED_POLICIES:
        return str(shipped_policy_path(spec, role))
    path = Path(spec[len(MLAGENTS_PREFIX):] if spec.startswith(MLAGENTS_PREFIX) else spec)
    if spec.startswith(MLAGENTS_PREFIX) and path.suffix.lower() != ".onnx":
        raise ValueError(f"{spec!r}: an ML-Agents model is an .onnx file")
    if path.suffix.lower() not in FILE_SUFFIXES:
        raise ValueError(f"unknown policy {spec!r}; accepted: a built-in {sorted(BUILT_IN)}, a shipped policy "
                         f"{list(SHIPPED_POLICIES)}, {RELEASED!r} (the authors' released model), "
                         f"{MLAGENTS_PREFIX}PATH.onnx, or a path to a .onnx or .zip file")
    if not path.is_file():
        raise FileNotFoundError(f"policy file {path} does not exist")
    if spec.startswith(MLAGENTS_PREFIX):
        import onnx
        from google.protobuf.message import DecodeError

        try:
            model = onnx.load(path)
        except (DecodeError, RuntimeError) as exc:
            raise ValueError(f"{path} is not a readable ONNX model: {str(exc)[:200]}") from None
        if not is_ml_agents(model):
            raise ValueError(f"{path} is not an ML-Agents export (no input obs_0 and output continuous_actions)")
    return str(path)
