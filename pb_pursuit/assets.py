"""Where the package's data files are, in a checkout and in a non-editable install alike."""
import os
from importlib import resources
from pathlib import Path


def urdf_path(name: str) -> Path:
    """Path of a model shipped in ``pb_pursuit.urdf`` (e.g. ``"tello.urdf"``); raises FileNotFoundError."""
    path = Path(str(resources.files("pb_pursuit.urdf").joinpath(name)))
    if not path.is_file():
        raise FileNotFoundError(f"no model {name!r} in {path.parent}")
    return path


def shared_candidates(relative: str | Path, env_var: str) -> list[Path]:
    """Where something of the workplace's ``shared/`` folder (``relative`` to it) may be, in order: the path in
    $``env_var``, then ``shared/`` in or beside the checkout, then in or beside the working directory."""
    candidates = [Path(os.environ[env_var])] if os.environ.get(env_var) else []
    for root in (Path(__file__).resolve().parents[1], Path.cwd()):
        candidates += [root / "shared" / relative, root.parent / "shared" / relative]
    return candidates
