"""The Tello SDK 2.0 text protocol, both ways: velocities to ``rc`` stick commands, and the state string.

Commands are ASCII over UDP to the drone's port 8889; the drone answers "ok", "error ..." or a value to the
sender's address. ``rc a b c d`` sets the four sticks, each an integer in [-100, 100]: a = roll (right),
b = pitch (forward), c = throttle (up), d = yaw (clockwise). From body FLU velocities (x forward, y left, z up,
yaw rate counter-clockwise):

    a = -vy, b = vx, c = vz (each x 100 / rc_full_scale [m/s]),  d = -yaw_rate x 100 / yaw_full_scale [rad/s]

rounded and clamped to +-100. The default full scales assume what the paper's flights did: their 1 m/s
maximum was half stick (rc_full_scale = 2 m/s); a calibration (`pb-pursuit calibrate`) measures them.

The drone broadcasts its state about 10 times a second to the client's port 8890 as ``key:value;`` pairs.
SDK 2.0 fields and units (EDU drones add the mission-pad fields ``mid``, ``x``, ``y``, ``z`` [cm] and
``mpry`` [deg, three values]):

| key | unit | meaning |
| --- | --- | --- |
| ``pitch``, ``roll``, ``yaw`` | deg | attitude |
| ``vgx``, ``vgy``, ``vgz`` | dm/s | velocity in the drone's frame at takeoff |
| ``templ``, ``temph`` | deg C | lowest and highest board temperature |
| ``tof`` | cm | time-of-flight distance below the drone |
| ``h`` | cm | height above the takeoff point |
| ``bat`` | % | battery |
| ``baro`` | m | barometric altitude |
| ``time`` | s | time the motors have run |
| ``agx``, ``agy``, ``agz`` | 0.001 g | acceleration (agz is about -1000 at rest) |

`parse_state` reads what it can: a field whose value is not a number is skipped and counted, a string that is
not ``key:value`` pairs at all gives an empty dict; it never raises on what comes off the network.
"""
from __future__ import annotations

import math

STICK_LIMIT = 100
STATE_FIELDS = ("pitch", "roll", "yaw", "vgx", "vgy", "vgz", "templ", "temph", "tof", "h", "bat", "baro", "time",
                "agx", "agy", "agz")
MAX_STATE_BYTES = 2048  # a real state string is about 150 bytes; anything longer is not one


def sticks(vx: float, vy: float, vz: float, yaw_rate: float, rc_full_scale: float = 2.0,
           yaw_full_scale: float = 1.75) -> tuple[int, int, int, int]:
    """Stick values (a, b, c, d) for body FLU velocities [m/s] and a yaw rate [rad/s]; ValueError for NaN or
    inf, so that nothing is ever sent from a broken number."""
    values = (vx, vy, vz, yaw_rate)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values):
        raise ValueError(f"velocity command must be four finite numbers (vx, vy, vz [m/s], yaw_rate [rad/s]), "
                         f"got {values!r}")
    scaled = (-vy / rc_full_scale, vx / rc_full_scale, vz / rc_full_scale, -yaw_rate / yaw_full_scale)
    return tuple(max(-STICK_LIMIT, min(STICK_LIMIT, round(STICK_LIMIT * s))) for s in scaled)  # type: ignore[return-value]


def rc_command(a: int, b: int, c: int, d: int) -> bytes:
    return f"rc {a} {b} {c} {d}".encode("ascii")


def parse_rc(command: str) -> tuple[int, int, int, int] | None:
    """The four stick values of an ``rc`` command, clamped to +-100, or None if it is not a well-formed one."""
    parts = command.split()
    if len(parts) != 5 or parts[0] != "rc":
        return None
    try:
        values = [int(p) for p in parts[1:]]
    except ValueError:
        return None
    return tuple(max(-STICK_LIMIT, min(STICK_LIMIT, v)) for v in values)  # type: ignore[return-value]


def velocities_from_sticks(a: int, b: int, c: int, d: int, rc_full_scale: float = 2.0,
                           yaw_full_scale: float = 1.75) -> tuple[float, float, float, float]:
    """The inverse of `sticks`: body FLU velocities [m/s] and yaw rate [rad/s] a stick setting asks for."""
    s = rc_full_scale / STICK_LIMIT
    return b * s, -a * s, c * s, -d * yaw_full_scale / STICK_LIMIT


def parse_state(text: str) -> tuple[dict, int]:
    """({field: number}, number of fields that could not be read) of a state string (module docstring)."""
    fields, errors = {}, 0
    if len(text) > MAX_STATE_BYTES:
        return {}, 1
    for item in text.strip().split(";"):
        if not item.strip():
            continue
        key, sep, value = item.partition(":")
        key = key.strip()
        if not sep or not key.isidentifier():
            errors += 1
            continue
        try:
            if key == "mpry":
                fields[key] = tuple(float(v) for v in value.split(","))
            else:
                number = float(value)
                if not math.isfinite(number):
                    raise ValueError(value)
                fields[key] = int(number) if number.is_integer() and "." not in value else number
        except ValueError:
            errors += 1
    return fields, errors


def format_state(pitch: float, roll: float, yaw: float, vgx: float, vgy: float, vgz: float, h: float, bat: int,
                 tof: float, baro: float, time_s: float, agx: float = 0.0, agy: float = 0.0, agz: float = -1000.0,
                 templ: int = 60, temph: int = 62) -> bytes:
    """A state string as a Tello sends it, from values in its units (module docstring)."""
    return (f"pitch:{round(pitch)};roll:{round(roll)};yaw:{round(yaw)};vgx:{round(vgx)};vgy:{round(vgy)};"
            f"vgz:{round(vgz)};templ:{templ};temph:{temph};tof:{round(tof)};h:{round(h)};bat:{bat};"
            f"baro:{baro:.2f};time:{round(time_s)};agx:{agx:.2f};agy:{agy:.2f};agz:{agz:.2f};\r\n").encode("ascii")
