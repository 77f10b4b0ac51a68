"""`MocapAdapter`: rigid-body poses from motion capture, in the gym's world frame (Z up, metres, xyzw), with
staleness and a velocity estimate, whatever the source.

    mocap = MocapAdapter("vrpn", {"hostname": "192.168.1.10"}, bodies=["runner", "chaser_0", "box"])
    poses = mocap.poses()          # {name: Pose(position, quaternion, t, valid)}; waits for the next frame
    mocap.velocity("runner")       # (3,) m/s, smoothed finite differences

Sources (``system``): the `motioncapture` library's backends ("optitrack", "vrpn" as the paper's flights used,
"vicon", "qualisys", "mock", with their ``params`` dict), "twin" (``params={"twin": TelloTwin}``: the
simulator's poses, already Z up), "stream" (``params={"port": PORT, "host": "127.0.0.1"}``: the frames a twin in
another process streams, `pb_pursuit.sim2real.pose_stream`, Z up; ``pb-pursuit twin --pose-port PORT``) and
"replay" (``params={"log": path}``: a CSV of recorded poses with the columns t, name, x, y, z, qx, qy, qz, qw in
the system's own axes, replayed one frame per call). The library's systems and "stream" are read by a thread of
their own: `poses` waits at most ``wait_s`` (a ``params`` key, 0.1 s; ``FIRST_FRAME_S`` for the first frame)
for a newer frame, so that a system that stops sending leaves its bodies stale instead of the caller blocked.

Axes: a Y-up system (``up_axis="y"``, the default: OptiTrack and VRPN setups usually are) is turned Z-up by a
+90 deg rotation about x, (x, y, z) -> (x, -z, y), applied to positions and orientations alike; ``up_axis="z"``
leaves them. A body the system does not report, or last reported more than ``stale_s`` ago, comes back with
``valid=False`` and its last known pose (NaN before the first).
"""
from __future__ import annotations

import atexit
import dataclasses
import math
import socket
import threading
import time

import numpy as np

from pb_pursuit.common.checks import check_choice, check_count, check_positive
from pb_pursuit.sim2real.pose_stream import MAX_FRAME_BYTES, parse_poses

LIBRARY_SYSTEMS = ("optitrack", "vrpn", "vicon", "qualisys", "mock")
SYSTEMS = LIBRARY_SYSTEMS + ("twin", "stream", "replay")
UP_AXES = ("y", "z")
CLOCK_JUMP_S = 5.0  # s: a streamed frame's clock gap this far off the offset is not the sender's clock
RESYNC_FRAMES = 20  # such frames in a row: the sender's clock has changed, take the offset anew
FIRST_FRAME_S = 2.0  # s: how long the first call waits for a source's first frame (later calls: its ``wait_s``)
_Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_Y_UP_TO_Z_UP_QUAT = np.array([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)])  # xyzw: +90 deg about x


@dataclasses.dataclass(frozen=True)
class Pose:
    position: np.ndarray  # (3,) m, world frame, Z up
    quaternion: np.ndarray  # (4,) xyzw
    t: float  # time.monotonic() of the frame it came in
    valid: bool


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product of xyzw quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def to_z_up(position, quaternion, up_axis: str) -> tuple[np.ndarray, np.ndarray]:
    """A pose of a ``up_axis``-up system in the Z-up world frame (module docstring)."""
    position, quaternion = np.asarray(position, dtype=float), np.asarray(quaternion, dtype=float)
    if up_axis == "z":
        return position, quaternion
    conjugate = _Y_UP_TO_Z_UP_QUAT * np.array([-1.0, -1.0, -1.0, 1.0])
    return _Y_UP_TO_Z_UP @ position, quat_multiply(quat_multiply(_Y_UP_TO_Z_UP_QUAT, quaternion), conjugate)


class _NewestFrame:
    """The newest frame a reader thread has put, for `take` to wait for: a source whose reads block (a socket, a
    library's wait for the next frame) is read by a thread of its own, so that the flight loop never blocks
    longer than ``wait_s`` on it and a stream that stops makes the bodies stale instead of hanging the loop."""

    def __init__(self, wait_s: float):
        self.wait_s = wait_s
        self._newest, self._received, self._returned = None, 0, 0
        self._arrived = threading.Condition()

    def put(self, stamp: float, frame) -> None:
        """Keep ``frame`` if its ``stamp`` is newer than the newest kept."""
        with self._arrived:
            if self._newest is None or stamp > self._newest[0]:
                self._newest = (stamp, frame)
                self._received += 1
                self._arrived.notify_all()

    def restart(self) -> None:
        """Forget the newest frame: the next one put is kept whatever its stamp (the sender's clock has
        changed)."""
        with self._arrived:
            self._newest = None

    def take(self):
        """(stamp, frame) of the newest frame, waiting up to ``wait_s`` for one newer than the last taken (the
        same again when none came), or up to ``FIRST_FRAME_S`` for the first (a system may take a moment to
        send it after connecting); None when none has come."""
        with self._arrived:
            wait_s = self.wait_s if self._newest is not None else max(self.wait_s, FIRST_FRAME_S)
            self._arrived.wait_for(lambda: self._received > self._returned, timeout=wait_s)
            self._returned = self._received
            return self._newest


class _LibrarySource:
    """A `motioncapture` backend, read by a thread of its own (the library's wait for the next frame has no
    timeout and releases the GIL): `frame` waits up to ``wait_s`` for a newer frame, so a system that stops
    sending leaves its bodies stale (and the flight day aborting) rather than the loop blocked."""

    live = True

    def __init__(self, system, params):
        import motioncapture

        params = dict(params)
        wait_s = check_positive("wait_s", params.pop("wait_s", 0.1))
        self.mc = motioncapture.connect(system, {str(k): str(v) for k, v in params.items()})
        self._frames = _NewestFrame(wait_s)
        self._running = True
        self._reader = threading.Thread(target=self._read, name=f"mocap-{system}", daemon=True)
        self._reader.start()
        atexit.register(self.close)  # a reader still inside the library when the interpreter ends aborts it

    def _read(self) -> None:
        while self._running:
            self.mc.waitForNextFrame()
            now = time.monotonic()
            self._frames.put(now, {name: (np.asarray(body.position, dtype=float),
                                          np.array([body.rotation.x, body.rotation.y, body.rotation.z,
                                                    body.rotation.w]), now)
                                   for name, body in self.mc.rigidBodies.items()})

    def frame(self) -> dict:
        newest = self._frames.take()
        return {} if newest is None else newest[1]

    def close(self) -> None:
        """Stop reading: the reader ends after the library's next frame (waited for up to a second)."""
        self._running = False
        atexit.unregister(self.close)
        self._reader.join(timeout=1.0)


class _TwinSource:
    live = True

    def __init__(self, params):
        self.twin, self.names = params["twin"], params.get("names")

    def frame(self) -> dict:
        poses = self.twin.poses()
        if self.names:  # the twin names drones by address; a flight day names them by role
            poses = {self.names.get(k, k): v for k, v in poses.items()}
        return poses


class _StreamSource:
    """The frames a twin streams to ``host:port``, read as they come by a thread of their own (a socket left
    unread while the drones land would fill and then drop the newest frames); `frame` returns the newest,
    waiting up to ``wait_s`` for one newer than the last it returned. Datagrams that are not frames are counted
    in ``errors``. A pose's time is the sender's, on this clock: the smallest arrival-minus-sent gap seen is
    taken as the clocks' offset, so that a frame is as old as it is. A frame whose gap is ``CLOCK_JUMP_S`` off
    that offset is counted in ``errors`` and dropped (one datagram stamped far in the future would otherwise
    hold every later frame for older); ``RESYNC_FRAMES`` such frames in a row mean the sender's clock has
    changed (a twin restarted elsewhere), and the offset is taken anew from them."""

    live = True

    def __init__(self, params):
        self.address = (str(params.get("host", "127.0.0.1")), check_count("port", params.get("port"), minimum=1,
                                                                         maximum=65535))
        self.wait_s = check_positive("wait_s", params.get("wait_s", 0.1))
        self.errors, self.offset, self._jumps = 0, float("inf"), 0
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.socket.bind(self.address)
        except OSError as exc:
            self.socket.close()
            raise OSError(f"cannot listen for the pose stream on {self.address[0]}:{self.address[1]}: {exc}") from exc
        self.socket.settimeout(0.2)
        self._frames = _NewestFrame(self.wait_s)
        self._running = True
        self._reader = threading.Thread(target=self._read, name="mocap-stream", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while self._running:
            try:
                data = self.socket.recv(MAX_FRAME_BYTES + 1)
            except TimeoutError:
                continue
            except OSError:  # closed
                return
            frame = parse_poses(data)
            if frame is None:
                self.errors += 1
                continue
            gap = time.monotonic() - frame[0]
            if math.isfinite(self.offset) and abs(gap - self.offset) > CLOCK_JUMP_S:
                self._jumps += 1
                if self._jumps < RESYNC_FRAMES:
                    self.errors += 1
                    continue
                self.offset = gap  # taken anew (never inf meanwhile: frame() may read it at any moment)
                self._frames.restart()
            self._jumps = 0
            self.offset = min(self.offset, gap)
            self._frames.put(*frame)

    def frame(self) -> dict:
        newest = self._frames.take()
        if newest is None:
            return {}
        sent, poses = newest
        t = sent + self.offset
        return {name: (np.array(p, dtype=float), np.array(q, dtype=float), t) for name, (p, q) in poses.items()}

    def close(self) -> None:
        self._running = False
        self.socket.close()
        self._reader.join(timeout=1.0)


REPLAY_COLUMNS = ("t", "name", "x", "y", "z", "qx", "qy", "qz", "qw")


class _ReplaySource:
    """Frames of a recorded log: rows of (t, name, x, y, z, qx, qy, qz, qw), one time stamp per frame."""

    live = False  # recorded times: a body is fresh when its frame holds it

    def __init__(self, params):
        import csv

        self.frames = []
        with open(params["log"], newline="", encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
        missing = [k for k in REPLAY_COLUMNS if rows and k not in rows[0]]
        if missing:
            raise ValueError(f"pose log {params['log']} lacks the column(s) {missing}; it needs {list(REPLAY_COLUMNS)}")
        current, stamp = {}, None
        for line, row in enumerate(rows, start=2):
            try:
                t = float(row["t"])
                pose = (np.array([float(row[k]) for k in ("x", "y", "z")]),
                        np.array([float(row[k]) for k in ("qx", "qy", "qz", "qw")]), t)
            except (TypeError, ValueError):
                raise ValueError(f"pose log {params['log']}, line {line}: t, x, y, z, qx, qy, qz and qw must be "
                                 f"numbers (nan for a lost body), got {dict(row)}") from None
            if stamp is not None and t != stamp:
                self.frames.append(current)
                current = {}
            stamp = t
            current[row["name"]] = pose
        if current:
            self.frames.append(current)
        self.index = 0

    def frame(self) -> dict:
        if self.index >= len(self.frames):
            return {}
        frame = self.frames[self.index]
        self.index += 1
        return frame


class MocapAdapter:
    """Poses of ``bodies`` from ``system`` (module docstring). ``stale_s``: a body not seen for longer is
    invalid; ``smoothing``: the exponential filter's weight of a new velocity sample (1: none)."""

    def __init__(self, system: str, params: dict | None = None, bodies=(), up_axis: str = "y",
                 stale_s: float = 0.1, smoothing: float = 0.5):
        check_choice("system", system, SYSTEMS)
        self.up_axis = check_choice("up_axis", up_axis, UP_AXES)
        self.stale_s = check_positive("stale_s", stale_s)
        if not 0.0 < smoothing <= 1.0:
            raise ValueError(f"smoothing must be in (0, 1], got {smoothing!r}")
        self.smoothing = smoothing
        params = dict(params or {})
        if system == "twin":
            if "twin" not in params:
                raise ValueError("system 'twin' needs params={'twin': a TelloTwin}")
            self.source = _TwinSource(params)
            self.up_axis = "z"  # the simulator is Z up already
        elif system == "stream":
            if "port" not in params:
                raise ValueError("system 'stream' needs params={'port': the port the twin streams its poses to}")
            self.source = _StreamSource(params)
            self.up_axis = "z"
        elif system == "replay":
            if "log" not in params:
                raise ValueError("system 'replay' needs params={'log': path of a recorded pose log}")
            self.source = _ReplaySource(params)
        else:
            self.source = _LibrarySource(system, params)
        self.bodies = list(bodies)
        self._last: dict[str, Pose] = {}
        self._velocity: dict[str, np.ndarray] = {}

    def poses(self) -> dict[str, Pose]:
        """The next frame's poses of every body asked for (or every body seen, when none was named)."""
        frame = self.source.frame()
        now = time.monotonic()
        seen = set()  # the bodies this frame gives a pose of
        for name, (position, quaternion, t) in frame.items():
            if self.bodies and name not in self.bodies:
                continue
            position, quaternion = to_z_up(position, quaternion, self.up_axis)
            if not (np.isfinite(position).all() and np.isfinite(quaternion).all()):
                continue  # a lost marker set comes back as NaN from some systems: not a pose
            seen.add(name)
            previous = self._last.get(name)
            if previous is not None and previous.valid and t > previous.t:
                sample = (position - previous.position) / (t - previous.t)
                old = self._velocity.get(name, sample)
                self._velocity[name] = self.smoothing * sample + (1.0 - self.smoothing) * old
            self._last[name] = Pose(position, quaternion, t, True)
        out = {}
        for name in self.bodies or list(self._last):
            pose = self._last.get(name)
            if pose is None:
                out[name] = Pose(np.full(3, np.nan), np.array([0.0, 0.0, 0.0, 1.0]), float("nan"), False)
            else:
                fresh = name in seen and (not self.source.live or now - pose.t <= self.stale_s)
                out[name] = pose if fresh else dataclasses.replace(pose, valid=False)
                if not fresh:
                    self._velocity.pop(name, None)
        return out

    def velocity(self, name: str) -> np.ndarray:
        """The body's smoothed velocity [m/s] (zeros until two valid frames have come)."""
        return self._velocity.get(name, np.zeros(3)).copy()

    def close(self) -> None:
        """Release the source's connection or socket."""
        close = getattr(self.source, "close", None)
        if close is not None:
            close()
