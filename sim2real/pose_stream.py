"""The twin's motion-capture stream: one UDP datagram per frame, so that a flight script in another process
reads the simulator's poses as it would a motion-capture system's (`pb_pursuit.sim2real.MocapAdapter` with
``system="stream"``).

A frame is UTF-8 JSON, ``{"t": SECONDS, "bodies": {NAME: [x, y, z, qx, qy, qz, qw], ...}}``: positions in
metres in the gym's world frame (Z up), orientations as unit quaternions (x, y, z, w), ``t`` the sender's
monotonic clock. `parse_poses` reads what comes off the network without ever raising: a datagram that is not
such a frame gives None, a body whose seven values are not finite numbers, or whose quaternion is not of unit
length, is left out.
"""
from __future__ import annotations

import json
import math

MAX_FRAME_BYTES = 60_000  # one UDP datagram; 200 drones take about 20 kB
QUATERNION_TOLERANCE = 1e-3  # the sender rounds each value to 5 decimals


def format_poses(t: float, names, positions, quaternions) -> bytes:
    """The frame of ``names`` at ``positions`` (n, 3) and ``quaternions`` (n, 4, xyzw), at time ``t`` [s]."""
    bodies = {str(name): [round(float(v), 5) for v in (*p, *q)] for name, p, q in zip(names, positions, quaternions)}
    return json.dumps({"t": round(float(t), 6), "bodies": bodies}, separators=(",", ":")).encode("utf-8")


def parse_poses(data: bytes) -> tuple[float, dict] | None:
    """(t, {name: (position (3,), quaternion (4,))}) of a frame (module docstring), or None if it is not one."""
    if len(data) > MAX_FRAME_BYTES:
        return None
    try:
        frame = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None
    bodies = frame.get("bodies") if isinstance(frame, dict) else None
    t = frame.get("t") if isinstance(frame, dict) else None
    if not isinstance(bodies, dict) or not _finite(t):
        return None
    poses = {}
    for name, values in bodies.items():
        if isinstance(values, list) and len(values) == 7 and all(_finite(v) for v in values):
            quaternion = tuple(float(v) for v in values[3:])
            if abs(math.hypot(*quaternion) - 1.0) <= QUATERNION_TOLERANCE:
                poses[name] = (tuple(float(v) for v in values[:3]), quaternion)
    return float(t), poses


def _finite(value) -> bool:
    """A JSON number that is finite as a float (an integer of 400 digits is not: it overflows)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False
