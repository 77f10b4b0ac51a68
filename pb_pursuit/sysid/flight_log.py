"""Flight logs: the CSV a flight writes, one row per control tick of one drone — the command sent, the mocap pose.

The flight-day runner writes this format and `pb-pursuit calibrate` reads it. Columns (header row required,
any order; extra columns are kept out of the way and ignored):

| column | unit | meaning |
| --- | --- | --- |
| t | s | time of the tick, strictly increasing per drone (any origin) |
| drone | text | drone id (a name or number); several drones may share one file, rows interleaved |
| rc_a, rc_b, rc_c, rc_d | int in [-100, 100] | the Tello SDK ``rc a b c d`` sent at t: a roll (+ right), |
| | | b pitch (+ forward), c throttle (+ up), d yaw (+ clockwise seen from above) |
| cmd_vx, cmd_vy, cmd_vz | m/s | the velocity the flight stack meant by it, body yaw frame FLU |
| | | (x forward, y left, z up) |
| cmd_yaw_rate | rad/s | the yaw rate it meant, + counter-clockwise seen from above (Z up) |
| x, y, z | m | the mocap position at t, world frame, Z up |
| qx, qy, qz, qw | | the mocap attitude at t, unit quaternion xyzw, body FLU to world |

A row says: at time t the pose was (x, y, z, q) and the command (rc, cmd) was sent, to be held until the next
row. `rc_from_velocity` is the stick mapping (full stick = vmax, yaw_rate_max) the simulator's log generator
uses; the fit reads the cmd_* columns, the rc_* columns record what went over the wire.
"""
from __future__ import annotations

import csv
import dataclasses
import logging
from pathlib import Path

import numpy as np

from pb_pursuit.common.atomic_write import atomic_path
from pb_pursuit.common.yaml_files import excerpt

log = logging.getLogger(__name__)

RC_COLUMNS = ("rc_a", "rc_b", "rc_c", "rc_d")
CMD_COLUMNS = ("cmd_vx", "cmd_vy", "cmd_vz", "cmd_yaw_rate")
POS_COLUMNS = ("x", "y", "z")
QUAT_COLUMNS = ("qx", "qy", "qz", "qw")
COLUMNS = ("t", "drone") + RC_COLUMNS + CMD_COLUMNS + POS_COLUMNS + QUAT_COLUMNS
RC_LIMIT = 100
QUAT_NORM_TOLERANCE = 1e-3  # mocap streams unit quaternions; anything further off is a corrupted row


@dataclasses.dataclass(frozen=True, eq=False)
class FlightLog:
    """One log's rows as arrays: t (n,) s, drone (n,) str ids, rc (n, 4) int, cmd (n, 4) m/s and rad/s,
    pos (n, 3) m, quat (n, 4) xyzw. Array-likes are converted and everything is validated on construction
    (see `validate`); `make_log` also takes one drone id for all rows."""

    t: np.ndarray
    drone: np.ndarray
    rc: np.ndarray
    cmd: np.ndarray
    pos: np.ndarray
    quat: np.ndarray

    def __post_init__(self):
        for name in ("t", "cmd", "pos", "quat"):
            object.__setattr__(self, name, _as_float(getattr(self, name), name))
        object.__setattr__(self, "rc", _as_rc(self.rc))
        object.__setattr__(self, "drone", np.asarray(self.drone, dtype=str))
        validate(self.t, self.drone, self.rc, self.cmd, self.pos, self.quat)

    @property
    def drones(self) -> list[str]:
        """The drone ids in the log, in order of first appearance."""
        _, first = np.unique(self.drone, return_index=True)
        return [str(self.drone[i]) for i in sorted(first)]

    def of_drone(self, drone: str | None = None) -> FlightLog:
        """The rows of one drone; ``drone=None`` is allowed when the log holds only one."""
        ids = self.drones
        if drone is None:
            if len(ids) != 1:
                raise ValueError(f"drone must be given: the log holds drones {ids}")
            return self
        if str(drone) not in ids:
            raise ValueError(f"drone {drone!r} is not in the log; it holds drones {ids}")
        rows = self.drone == str(drone)
        return FlightLog(t=self.t[rows], drone=self.drone[rows], rc=self.rc[rows], cmd=self.cmd[rows],
                         pos=self.pos[rows], quat=self.quat[rows])


def make_log(t, rc, cmd, pos, quat, drone="0") -> FlightLog:
    """A FlightLog from array-likes; ``drone`` is one id for every row or one per row."""
    if np.ndim(drone) == 0:
        drone = [str(drone)] * len(np.atleast_1d(t))
    return FlightLog(t=t, drone=[str(d) for d in drone], rc=rc, cmd=cmd, pos=pos, quat=quat)


def validate(t, drone, rc, cmd, pos, quat, first_line: int | None = None) -> None:
    """Raise ValueError naming the array (or column) and the first bad row: shapes, NaN/inf, rc outside
    [-100, 100], quaternions off unit norm, time not strictly increasing per drone. Rows count from 0; with
    ``first_line`` (the file line of row 0) the message names file lines instead."""
    def where(row):
        return f"row {row}" if first_line is None else f"line {row + first_line}"

    if t.ndim != 1:
        raise ValueError(f"t must be one-dimensional, got shape {t.shape}")
    n = t.shape[0]
    if n < 2:
        raise ValueError(f"a flight log needs at least 2 rows, got {n}")
    arrays = {"t": t, "rc": rc, "cmd": cmd, "pos": pos, "quat": quat}
    for name, columns in (("rc", RC_COLUMNS), ("cmd", CMD_COLUMNS), ("pos", POS_COLUMNS), ("quat", QUAT_COLUMNS)):
        if arrays[name].shape != (n, len(columns)):
            raise ValueError(f"{name} must have shape ({n}, {len(columns)}) (columns {', '.join(columns)}), "
                             f"got {arrays[name].shape}")
    if drone.shape != (n,):
        raise ValueError(f"drone must hold one id per row ({n}), got shape {drone.shape}")
    for name, columns in (("t", ("t",)), ("cmd", CMD_COLUMNS), ("pos", POS_COLUMNS), ("quat", QUAT_COLUMNS)):
        value = arrays[name].reshape(n, -1)
        bad = ~np.isfinite(value)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise ValueError(f"column {columns[col]!r}, {where(row)}: {value[row, col]} is not a finite number")
    if np.any(np.abs(rc) > RC_LIMIT):
        row, col = np.argwhere(np.abs(rc) > RC_LIMIT)[0]
        raise ValueError(f"column {RC_COLUMNS[col]!r}, {where(row)}: {rc[row, col]} is outside the Tello rc "
                         f"range [-{RC_LIMIT}, {RC_LIMIT}]")
    norm_error = np.abs(np.linalg.norm(quat, axis=1) - 1.0)
    if np.any(norm_error > QUAT_NORM_TOLERANCE):
        row = int(np.argmax(norm_error > QUAT_NORM_TOLERANCE))
        raise ValueError(f"columns qx, qy, qz, qw, {where(row)}: the quaternion {quat[row].tolist()} is not "
                         f"unit length (tolerance {QUAT_NORM_TOLERANCE})")
    for name in np.unique(drone):
        rows = np.flatnonzero(drone == name)
        steps = np.diff(t[rows])
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0))
            raise ValueError(f"column 't', {where(rows[k + 1])}: time {t[rows[k + 1]]} is not after "
                             f"{t[rows[k]]} ({where(rows[k])}) of drone {name!r}; t must increase strictly")


def rc_from_velocity(cmd, vmax: float, yaw_rate_max: float) -> np.ndarray:
    """Tello ``rc a b c d`` sticks (n, 4) int for body velocity commands (n, 4) [vx, vy, vz, yaw_rate]: full
    stick (100) is vmax [m/s] or yaw_rate_max [rad/s]; a = right = -vy, d = clockwise = -yaw_rate."""
    if not (np.isfinite(vmax) and vmax > 0 and np.isfinite(yaw_rate_max) and yaw_rate_max > 0):
        raise ValueError(f"vmax and yaw_rate_max must be > 0, got vmax={vmax!r}, yaw_rate_max={yaw_rate_max!r}")
    cmd = _as_float(cmd, "cmd").reshape(-1, 4)
    sticks = np.column_stack([-cmd[:, 1] / vmax, cmd[:, 0] / vmax, cmd[:, 2] / vmax, -cmd[:, 3] / yaw_rate_max])
    return np.clip(np.rint(RC_LIMIT * sticks), -RC_LIMIT, RC_LIMIT).astype(int)


def write_log(path: str | Path, flight: FlightLog) -> Path:
    """Write ``flight`` as CSV to ``path`` (a temporary name, then renamed: a reader never sees half a file)."""
    path = Path(path)
    numbers = np.column_stack([flight.t, flight.rc, flight.cmd, flight.pos, flight.quat])
    with atomic_path(path) as temporary, open(temporary, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(COLUMNS)
        for drone, row in zip(flight.drone, numbers):
            writer.writerow([repr(float(row[0])), drone, *(str(int(v)) for v in row[1:5]),
                             *(repr(float(v)) for v in row[5:])])
    log.debug("wrote %d rows to %s", len(flight.t), path)
    return path


def read_log(path: str | Path) -> FlightLog:
    """Read and validate a flight log CSV; ValueError names the file, the column and the line at fault."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"flight log {path} does not exist")
    try:
        rows = _read_rows(path)
    except UnicodeDecodeError as exc:
        raise ValueError(f"flight log {path} is not UTF-8 text (byte {exc.start}); save it as UTF-8 CSV") from None
    except csv.Error as exc:  # a field past the csv module's limit (128 kB), a NUL byte, an open quote
        raise ValueError(f"flight log {path} is not a readable CSV: {excerpt(str(exc))}") from None
    if not rows:
        raise ValueError(f"flight log {path} has a header but no rows")
    table = np.array(rows, dtype=object)
    values = {name: _column(table[:, col], name, path, integer=name in RC_COLUMNS)
              for col, name in enumerate(COLUMNS) if name != "drone"}
    arrays = {"t": values["t"], "drone": table[:, 1].astype(str)}
    for name, columns in (("rc", RC_COLUMNS), ("cmd", CMD_COLUMNS), ("pos", POS_COLUMNS), ("quat", QUAT_COLUMNS)):
        arrays[name] = np.column_stack([values[c] for c in columns])
    try:
        validate(**arrays, first_line=2)
    except ValueError as exc:
        raise ValueError(f"flight log {path}: {exc}") from None
    return FlightLog(**arrays)


def _read_rows(path: Path) -> list:
    """The rows of the known columns, in COLUMNS order (a UTF-8 CSV, a byte-order mark allowed)."""
    with open(path, newline="", encoding="utf-8-sig") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None or not any(name.strip() for name in header):  # no line, or a blank first one
            raise ValueError(f"flight log {path} is empty (expected the header {','.join(COLUMNS)})")
        header = [name.strip() for name in header]
        missing = [name for name in COLUMNS if name not in header]
        if missing:
            raise ValueError(f"flight log {path} lacks the column(s) {', '.join(missing)}; expected "
                             f"{', '.join(COLUMNS)}")
        extra = [name for name in header if name not in COLUMNS]
        if extra:
            log.info("%s: ignoring extra column(s) %s", path, ", ".join(extra))
        index = [header.index(name) for name in COLUMNS]
        rows = []
        for line, row in enumerate(reader, start=2):
            if len(row) != len(header):
                raise ValueError(f"flight log {path}, line {line}: {len(row)} fields, the header has {len(header)}")
            rows.append([row[i].strip() for i in index])
    return rows


def _column(cells, name, path, integer):
    out = np.empty(len(cells), dtype=int if integer else float)
    for row, cell in enumerate(cells):
        try:
            out[row] = int(cell) if integer else float(cell)
        except ValueError:
            kind = "an integer" if integer else "a number"
            raise ValueError(f"flight log {path}, column {name!r}, line {row + 2}: {excerpt(cell)} is not "
                             f"{kind}") from None
    return out


def _as_float(value, name) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array, got {value!r}") from None


def _as_rc(value) -> np.ndarray:
    rc = np.asarray(value)
    if rc.dtype.kind not in "iu":
        as_float = _as_float(rc, "rc")
        if not np.all(np.isfinite(as_float)) or np.any(as_float != np.round(as_float)):
            raise ValueError(f"rc must hold integer stick values in [-{RC_LIMIT}, {RC_LIMIT}], got {value!r}")
        return as_float.astype(int)
    return rc.astype(int)
