"""Where the package's data files are, in a checkout and in a non-editable install alike."""
from importlib import resources
from pathlib import Path


def urdf_path(name: str) -> Path:
    """Path of a model shipped in ``pb_pursuit.urdf`` (e.g. ``"tello.urdf"``); raises FileNotFoundError."""
    path = Path(str(resources.files("pb_pursuit.urdf").joinpath(name)))
    if not path.is_file():
        raise FileNotFoundError(f"no model {name!r} in {path.parent}")
    return path
