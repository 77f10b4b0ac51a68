"""The twin's motion-capture stream: one UDP datagram per frame, so that a flight script in another process
reads the simulator's poses as it would a motion-capture system's (`pb_pursuit.sim2real.MocapAdapter` with
``system="stream"``).

A frame is UTF-8 JSON, ``{"t": SECONDS, "bodies": {NAME: [x, y, z, qx, qy, qz, qw], ...}}``: positions in
metres in the gym's world frame (Z up), orientations as unit quaternions (x, y, z, w), ``t`` the sender's
monotonic clock. `parse_poses` reads what comes off the network without ever raising: a datagram that is not
such a frame gives None, a body whose seven values are not finite numbers is left out.
"""
from __future__ import annotations

import json
import math

MAX_FRAME_BYTES = 60_000  # one UDP datagram; 200 drones take about 20 kB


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
    if not isinstance(bodies, dict) or isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
        return None
    poses = {}
    for name, values in bodies.items():
        if (isinstance(values, list) and len(values) == 7
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)):
            poses[name] = (tuple(values[:3]), tuple(values[3:]))
    return float(t), poses
