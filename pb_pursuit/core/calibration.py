"""The calibration file: what `pb-pursuit calibrate` writes and the simulator reads back, as a dataclass and
its YAML schema.

It sits below both the parameters (`TelloParams.from_calibration` lays the fitted fields on a URDF) and the
latency settings (``Latency.from_spec({"calibration": path})`` takes its dead time), and above neither: the
fit that produces it lives in `pb_pursuit.sysid`.

The YAML records the URDF the fit was laid on (its absolute path; null for the shipped ``tello.urdf``), so
that `TelloParams.from_calibration` rebuilds the same drone.
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pb_pursuit.common.atomic_write import write_text
from pb_pursuit.common.checks import check_keys, check_number
from pb_pursuit.common.yaml_files import read_yaml

AXES = ("forward", "left", "up", "yaw_rate")
UNITS = {"forward": "m/s", "left": "m/s", "up": "m/s", "yaw_rate": "rad/s"}
# Simulator parameters per group of axes (the simulator has one horizontal response for both xy axes).
GROUPS = {"xy": ("forward", "left"), "z": ("up",), "yaw": ("yaw_rate",)}
GROUP_PARAMS = {"xy": ("vel_gain_xy", "vel_tau_xy"), "z": ("vel_gain_z", "vel_tau_z"),
                "yaw": ("vel_gain_yaw", "vel_tau_yaw")}
CALIBRATED_FIELDS = tuple(name for pair in GROUP_PARAMS.values() for name in pair)
# What the YAML keeps of each axis' fit (`pb_pursuit.sysid.fit.AxisFit` has these fields and its fitted signal).
FIT_KEYS = ("gain", "tau", "dead_time", "r2", "rmse", "samples")


@dataclasses.dataclass(frozen=True)
class Calibration:
    """What `calibrate` found: ``params`` (TelloParams fields for the simulator), ``action_delay`` [s] (the
    latency the simulator must add: mean of ``dead_time`` over the fitted axes), per-axis ``dead_time`` and
    ``simulator_lag`` [s], the per-axis ``fit`` summaries (gain, tau, dead_time, r2, rmse, samples), the log's
    name, the drone, the date and ``urdf``, the absolute path of the URDF that supplied every other parameter
    (None: the shipped ``tello.urdf``). From `calibrate` also ``response``, the log's ``axis_fits`` and the
    simulator ``replay`` (its measured response with the calibrated parameters), for the plot; a calibration
    read back from YAML has them as None."""

    params: dict
    action_delay: float
    dead_time: dict
    simulator_lag: dict
    fit: dict
    log: str
    drone: str
    date: str
    urdf: str | None
    # filled by `pb_pursuit.sysid.calibrate` for the plot: a `pb_pursuit.sysid.measure.Response`, the log's
    # {axis: AxisFit} and the replay's measured response (n, 4)
    response: object | None = dataclasses.field(default=None, repr=False, compare=False)
    axis_fits: dict | None = dataclasses.field(default=None, repr=False, compare=False)
    replay: np.ndarray | None = dataclasses.field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """What the calibration YAML holds: every field but the ones kept for the plot, as plain values."""
        return _plain({name: getattr(self, name) for name in _CALIBRATION_FIELDS})


_CALIBRATION_FIELDS = tuple(f.name for f in dataclasses.fields(Calibration) if f.compare)
_TOP_KEYS = set(_CALIBRATION_FIELDS)
_REQUIRED_KEYS = _TOP_KEYS - {"urdf"}  # YAMLs written before the URDF was recorded were laid on the shipped one
_FIT_KEYS = set(FIT_KEYS)


def write_calibration(calibration: Calibration, path: str | Path) -> Path:
    """Write the calibration YAML (a temporary name, then renamed)."""
    header = ("# pb-pursuit calibrate: a Tello's velocity response fitted from a flight log.\n"
              "# urdf: the URDF every parameter not in params comes from (null: the shipped tello.urdf).\n"
              "# params: TelloParams fields for the simulator (TelloParams.from_calibration). action_delay [s]: the\n"
              "# command latency the simulator must add (Latency.from_spec({'calibration': this file})), the mean\n"
              "# of dead_time per axis, which is the log's dead time less the simulator's own lag (simulator_lag).\n"
              "# fit: the log's first-order-plus-dead-time fit per axis (gain, tau [s], dead_time [s], r2, rmse in\n"
              "# m/s or rad/s, samples).\n")
    return write_text(path, header + yaml.safe_dump(calibration.to_dict(), sort_keys=False))


def read_calibration(path: str | os.PathLike) -> Calibration:
    """Read a calibration YAML; unknown keys, unknown TelloParams fields or missing entries raise ValueError.
    A YAML without ``urdf`` (written before it was recorded) was laid on the shipped URDF; a relative ``urdf``
    is taken from the YAML's folder."""
    path = Path(path)
    data = read_yaml(path, "calibration")
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a calibration YAML is a mapping with keys {sorted(_TOP_KEYS)}")
    _check_keys(data, _TOP_KEYS, _REQUIRED_KEYS, str(path))
    sections = {name: data[name] or {} for name in ("params", "dead_time", "simulator_lag", "fit")}
    _check_keys(sections["params"], set(CALIBRATED_FIELDS), set(), f"{path}: params")
    for name in ("dead_time", "simulator_lag", "fit"):
        _check_keys(sections[name], set(AXES), set(), f"{path}: {name}")
    for axis, fit in sections["fit"].items():
        _check_keys(fit, _FIT_KEYS, _FIT_KEYS, f"{path}: fit: {axis}")
        for key, value in fit.items():
            check_number(f"{path}: fit: {axis}: {key}", value)
    for name in ("params", "dead_time", "simulator_lag"):
        for key, value in sections[name].items():
            check_number(f"{path}: {name}: {key}", value)
    delay = data["action_delay"]
    if isinstance(delay, bool) or not isinstance(delay, (int, float)) or not (np.isfinite(delay) and delay >= 0):
        raise ValueError(f"{path}: action_delay must be a number >= 0 [s], got {delay!r}")
    urdf = data.get("urdf")
    if urdf is not None and not (isinstance(urdf, str) and urdf):
        raise ValueError(f"{path}: urdf must be the path of a URDF, or null for the shipped tello.urdf; got {urdf!r}")
    return Calibration(params=dict(sections["params"]), action_delay=float(delay), dead_time=sections["dead_time"],
                       simulator_lag=sections["simulator_lag"], fit=sections["fit"], log=str(data["log"]),
                       drone=str(data["drone"]), date=str(data["date"]),
                       urdf=None if urdf is None else str((path.parent / urdf).resolve()))


def read_dead_time(path: str | Path) -> float:
    """The command latency [s] a calibration YAML asks the simulator to add (its action_delay)."""
    return read_calibration(path).action_delay


def _check_keys(mapping, allowed, required, where):
    check_keys(where, mapping, allowed)
    missing = sorted(required - set(mapping))
    if missing:
        raise ValueError(f"{where}: missing key(s) {missing}")


def _plain(value) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (np.floating, float)):
        return round(float(value), 6)
    if isinstance(value, (np.integer, int)):
        return int(value)
    return value

