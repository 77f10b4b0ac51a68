"""Perturbation settings given as plain data: a preset name, a dict, or a YAML file (the randomisation and
latency specs), resolved to one dict."""
from __future__ import annotations

import contextlib
from pathlib import Path

from pb_pursuit.common.yaml_files import excerpt, read_yaml


def resolve_settings(spec, presets: dict, section: str, what: str) -> dict:
    """The settings dict that ``spec`` names: None (the "none" preset), a preset name, a dict, or the path of a
    YAML file holding such a dict, either as the whole file or under the key ``section``. ``what`` names the
    setting in error messages."""
    if spec is None:
        spec = "none"
    if isinstance(spec, (str, Path)) and str(spec) in presets:
        return dict(presets[str(spec)])
    if isinstance(spec, (str, Path)):
        path = Path(spec)
        if path.suffix not in (".yaml", ".yml"):
            raise ValueError(f"{what} must be one of the presets {sorted(presets)}, a dict or a YAML path, "
                             f"got {excerpt(spec)}")
        loaded = read_yaml(path, what)
        spec = loaded.get(section, loaded) if isinstance(loaded, dict) else loaded
    if not isinstance(spec, dict):
        raise ValueError(f"{what} must be a preset name, a dict or a YAML path, got {excerpt(spec)}")
    return dict(spec)


@contextlib.contextmanager
def naming_the_file(spec):
    """While the settings of ``spec`` are checked: a ValueError names the YAML file they came from, if any."""
    try:
        yield
    except ValueError as exc:
        from_file = isinstance(spec, (str, Path)) and Path(spec).suffix in (".yaml", ".yml")
        if from_file and str(spec) not in str(exc):
            raise ValueError(f"{spec}: {exc}") from None
        raise
