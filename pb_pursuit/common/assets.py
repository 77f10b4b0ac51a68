"""Where data files are: the package's own models (in a checkout and in a non-editable install alike) and the
workplace's ``shared/`` folder (the speed-reference script, the authors' released models)."""
from __future__ import annotations

import os
from importlib import resources
from pathlib import Path


def urdf_path(name: str) -> Path:
    """Path of a model shipped in ``pb_pursuit.urdf`` (e.g. ``"tello.urdf"``); raises FileNotFoundError."""
    path = Path(str(resources.files("pb_pursuit.urdf").joinpath(name)))
    if not path.is_file():
        raise FileNotFoundError(f"no model {name!r} in {path.parent}")
    return path


SHIPPED_POLICIES = ("ams", "ppo", "direct", "cpc-tp")  # trained here, shipped in training/policies/<name>/


def shipped_policy_path(name: str, role: str) -> Path:
    """The ONNX file of the shipped trained policy ``name`` for ``role`` (``training/policies/<name>/<role>.onnx``,
    installed as package data of ``pb_pursuit.training``); FileNotFoundError when this install has none."""
    folder = Path(str(resources.files("pb_pursuit.training"))) / "policies" / name
    path = folder / f"{role}.onnx"
    if not path.is_file():
        raise FileNotFoundError(f"no shipped {name!r} {role} policy in this install ({path} is missing); train "
                                f"one with `pb-pursuit train --config paper` and load its {role}.onnx by path")
    return path


def shared_candidates(relative: str | Path, env_var: str) -> list[Path]:
    """Where something of the workplace's ``shared/`` folder (``relative`` to it) may be, in order: the path in
    $``env_var``, then ``shared/`` in or beside the checkout, then in or beside the working directory."""
    candidates = [Path(os.environ[env_var])] if os.environ.get(env_var) else []
    for root in (Path(__file__).resolve().parents[2], Path.cwd()):
        candidates += [root / "shared" / relative, root.parent / "shared" / relative]
    return candidates


def find_shared(relative: str | Path, env_var: str, file_name: str = "") -> Path:
    """The first of `shared_candidates` that holds ``file_name`` (``relative`` itself when it is empty), as
    the path of that file; FileNotFoundError listing where it looked, and naming $``env_var``."""
    candidates = shared_candidates(relative, env_var)
    for candidate in candidates:
        path = candidate / file_name if file_name else candidate
        if path.is_file():
            return path
    what = file_name or Path(relative).name
    raise FileNotFoundError(f"{what} not found (looked in {', '.join(map(str, candidates))}); set ${env_var}")
