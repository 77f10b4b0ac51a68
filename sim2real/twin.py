"""The digital twin: simulated Tellos that speak the real SDK 2.0 protocol over real UDP sockets, and the
motion capture of the same simulator, so that unchanged flight code (`TelloLink`, the flight-day runner, any
SDK 2.0 client) flies against the simulator.

    with TelloTwin(n_drones=3) as twin:          # drones at 127.0.0.2, .3, .4, port 8889
        link = TelloLink(twin.addresses[0], state_port=twin.state_port, local_ip="127.0.0.1")
        ...                                      # twin.poses(): the mocap frame of every drone

Each drone is one UDP endpoint on its own loopback address (127.0.0.x: the same port on every drone, as on a
flight floor). It answers ``command``, ``takeoff``, ``land``, ``emergency``, ``stop``, ``streamon``,
``streamoff`` with "ok", the read commands ``battery?``, ``speed?``, ``time?``, ``height?``, ``temp?``,
``attitude?``, ``baro?``, ``tof?``, ``wifi?``, ``sdk?``, ``sn?`` with their values, ``rc a b c d`` with
nothing, anything else with "error"; and it sends its state string 10 times a second to port ``state_port``
of the last client that sent ``command``. Sticks become body velocities through
`pb_pursuit.sim2real.protocol.velocities_from_sticks`, reach the simulated drone after ``latency_s`` and are
flown by the Simulator's Tello-like onboard controller, in real time. ``takeoff`` climbs to 0.8 m and answers
once there ("error" if it cannot within 6 s); ``land`` descends and answers on the floor (or on whatever the
drone came down on, once it has not sunk for ``STOPPED_SINKING_S``); a landed drone is held on the floor;
``emergency`` stops the motors (the drone falls), and a takeoff is refused ("error") until it lies still. Sticks
are taken only while a drone flies (a Tello ignores them on the floor and while it takes off). A takeoff or
landing asked again while one is under way answers once it is done; asked by another client, it answers
"error" to the client that was waiting. Like a Tello, a flying drone that hears nothing for ``auto_land_s``
(15 s) lands itself. A drone that came down on its side (a capture is a collision) refuses to
take off, as a Tello does, unless every drone is down: then the twin sets it upright where it lies (a little
away from a wall it lies against), as the lab would between two flights, so that a flight day of many episodes
goes on.
Faults for tests: ``loss`` (the fraction of datagrams dropped each way, seeded) and `silence` (a drone's radio
dies: it neither hears nor answers).

Motion capture: in the same process, `poses` (``MocapAdapter("twin", {"twin": twin})``); for a flight script in
another process, ``pose_port`` streams every physics tick's poses as one UDP datagram to ``pose_host`` (loopback)
and that port, read by ``MocapAdapter("stream", {"port": PORT})`` (`pb_pursuit.sim2real.pose_stream` has the
format), with the drones named ``bodies`` (default: their addresses).

This module is the only part of the sim2real package that imports the simulator (PyBullet).
"""
from __future__ import annotations

import collections
import logging
import select
import socket
import threading
import time

import numpy as np

from pb_pursuit.common.checks import check_count, check_positive, is_number
from pb_pursuit.sim2real import pose_stream, protocol

log = logging.getLogger(__name__)
TAKEOFF_HEIGHT = 0.8  # m, the SDK's takeoff height
TAKEOFF_LIMIT_S = 6.0  # a takeoff that has not reached its height by then answers "error"
TIPPED_DEG = 45.0  # a landed drone tilted more than this lies on its side
UPRIGHT_MARGIN = 0.3  # m from the walls where a drone found against one is set down
CLIMB_SPEED, SINK_SPEED = 0.6, 0.4  # m/s
STOPPED_SINKING_S = 0.5  # a landing drone that has not sunk for this long is down (on the floor, or on whatever
                         # it came down on: a drone on its side against a wall, on another drone)
REST_HEIGHT = 0.1  # m: a parked drone's centre (its collider clear of the floor at reset)
STATE_HZ = 10.0
STILL_SPEED = 0.1  # m/s: a drone whose motors were stopped takes off again only once it moves slower than this
COMMANDS = ("command", "takeoff", "land", "emergency", "stop", "streamon", "streamoff", "rc")
QUERIES = ("battery?", "speed?", "time?", "height?", "temp?", "attitude?", "baro?", "tof?", "wifi?", "sdk?", "sn?")


class _Drone:
    def __init__(self, ip: str, sock: socket.socket, start):
        self.ip, self.socket, self.start = ip, sock, np.asarray(start, dtype=float)
        self.client = None  # where replies go: the last sender of "command"
        self.mode = "landed"  # landed, taking_off, flying, landing, stopped (motors off by an emergency)
        self.sticks = collections.deque()  # (time it takes effect, sticks)
        self.current = (0, 0, 0, 0)
        self.pending = None  # the address waiting for takeoff's or land's "ok"
        self.silent = False
        self.battery = 87
        self.motor_time = 0.0
        self.commands = collections.Counter()
        self.heard = time.monotonic()  # when a datagram last reached it
        self.climbing = 0.0  # seconds of the takeoff in progress
        self.not_sinking = 0.0  # seconds of the landing in progress without a descent


class TelloTwin:
    """``n_drones`` emulated Tellos (module docstring) at ``host_prefix`` + (first .. first + n - 1), parked at
    ``positions`` (n, 2) or (n, 3) [m] (default: a row along y); ``physics``, ``pyb_hz``, ``ctrl_hz`` of the
    Simulator and its ``arena`` (the default room, or e.g. `pb_pursuit.game.FLIGHT_ARENA`); ``rc_full_scale``
    [m/s] and ``yaw_full_scale`` [rad/s] as the link's; ``latency_s``, ``loss``."""

    def __init__(self, n_drones: int = 1, positions=None, host_prefix: str = "127.0.0.", first: int = 2,
                 cmd_port: int = 8889, state_port: int = 8890, physics: str = "full", pyb_hz: int = 240,
                 ctrl_hz: int = 48, rc_full_scale: float = 2.0, yaw_full_scale: float = 1.75,
                 latency_s: float = 0.05, loss: float = 0.0, seed: int = 0, arena=None, auto_land_s: float = 15.0,
                 pose_port: int | None = None, pose_host: str = "127.0.0.1", bodies=None):
        from pb_pursuit.core.simulator import Simulator  # the twin only: a flight laptop never imports PyBullet

        self.n = check_count("n_drones", n_drones, minimum=1, maximum=200)
        self.bodies = [f"{host_prefix}{first + k}" for k in range(self.n)] if bodies is None else list(bodies)
        if len(self.bodies) != self.n or len(set(self.bodies)) != self.n or not all(
                isinstance(b, str) and b for b in self.bodies):
            raise ValueError(f"bodies must name each of the {self.n} drones once, got {bodies!r}")
        self._pose_target = None if pose_port is None else (
            pose_host, check_count("pose_port", pose_port, minimum=1, maximum=65535))
        if not is_number(loss) or not 0.0 <= loss < 1.0:
            raise ValueError(f"loss must be a fraction in [0, 1), got {loss!r}")
        if not is_number(latency_s) or latency_s < 0:
            raise ValueError(f"latency_s must be a finite number >= 0 [s], got {latency_s!r}")
        self.cmd_port = check_count("cmd_port", cmd_port, minimum=1, maximum=65535)
        self.state_port = check_count("state_port", state_port, minimum=1, maximum=65535)
        self.rc_full_scale = check_positive("rc_full_scale", rc_full_scale)
        self.yaw_full_scale = check_positive("yaw_full_scale", yaw_full_scale)
        self.latency_s, self.loss = float(latency_s), float(loss)
        self.auto_land_s = check_positive("auto_land_s", auto_land_s)
        self._rng = np.random.default_rng(seed)
        if positions is None:
            positions = [[0.0, 0.8 * (k - (self.n - 1) / 2)] for k in range(self.n)]
        try:
            positions = np.asarray(positions, dtype=float)
        except (TypeError, ValueError):
            positions = None
        if positions is None or positions.ndim != 2 or positions.shape not in ((self.n, 2), (self.n, 3)) or \
                not np.isfinite(positions).all():
            raise ValueError(f"positions must be {self.n} finite [x, y] or [x, y, z] [m], one per drone")
        if positions.shape[1] == 2:
            positions = np.column_stack([positions, np.full(len(positions), REST_HEIGHT)])
        self.dt = 1.0 / ctrl_hz
        self._lock = threading.Lock()
        self.drones: list[_Drone] = []
        self._running = False
        self._threads: list[threading.Thread] = []
        self._pose_socket = None
        self.sim = Simulator(n_drones=self.n, physics=physics, pyb_hz=pyb_hz, ctrl_hz=ctrl_hz, seed=seed, arena=arena)
        try:  # whatever fails from here closes what was opened (the simulator's PyBullet connection, sockets)
            self.sim.reset(positions)
            for k in range(self.n):
                ip = f"{host_prefix}{first + k}"
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                try:
                    sock.bind((ip, cmd_port))  # not shared: a second twin on these addresses would take its replies
                except OSError as exc:
                    sock.close()
                    raise OSError(exc.errno, f"the twin cannot serve drone {k} at {ip}:{cmd_port}: {exc.strerror} "
                                             f"(another twin or SDK server there?)") from None
                self.drones.append(_Drone(ip, sock, positions[k]))
            self._pose_time = time.monotonic()
            if self._pose_target is not None:
                self._pose_socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self._pose_socket.bind((pose_host, 0))  # sent from loopback, never from every interface
        except BaseException:
            self.close()
            raise

    @property
    def addresses(self) -> list[str]:
        return [d.ip for d in self.drones]

    # ------------------------------------------------------------------ life cycle
    def start(self) -> TelloTwin:
        """Serve the drones. The first physics tick runs here, before any datagram is read: on a fresh install it
        compiles the simulator's kernels (seconds), which must not keep the drones' first answers waiting."""
        self._tick(np.zeros((self.n, 4)))
        self._running = True
        for target, name in ((self._serve, "twin-sockets"), (self._fly, "twin-physics")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        return self

    def close(self) -> None:
        self._running = False
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._threads = []
        for drone in self.drones:
            drone.socket.close()
        if self._pose_socket is not None:
            self._pose_socket.close()
            self._pose_socket = None
        if self.sim is not None:
            self.sim.close()
            self.sim = None

    def __enter__(self) -> TelloTwin:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def silence(self, index: int, silent: bool = True) -> None:
        """Drone ``index`` loses (or regains) its radio: it neither hears nor answers, and flies its last sticks."""
        self.drones[index].silent = silent

    # ------------------------------------------------------------------ what mocap sees
    def poses(self) -> dict:
        """{drone ip: (position (3,) m, quaternion (4,) xyzw, time)} of every drone, Z up (world frame)."""
        with self._lock:
            state = self.sim.state
            return {d.ip: (state.pos[k].copy(), state.quat[k].copy(), self._pose_time)
                    for k, d in enumerate(self.drones)}

    def modes(self) -> list[str]:
        return [d.mode for d in self.drones]

    # ------------------------------------------------------------------ sockets
    def _lost(self) -> bool:
        return self.loss > 0 and self._rng.random() < self.loss

    def _reply(self, drone: _Drone, address, text: str) -> None:
        if drone.silent or self._lost():
            return
        try:
            drone.socket.sendto(text.encode("ascii"), address)
        except OSError:
            pass

    def _serve(self) -> None:
        sockets = {d.socket: d for d in self.drones}
        next_state = time.monotonic()
        while self._running:
            try:
                ready, _, _ = select.select(list(sockets), [], [], 0.02)
            except (OSError, ValueError):
                return
            for sock in ready:
                try:
                    data, address = sock.recvfrom(2048)
                except OSError:
                    continue
                drone = sockets[sock]
                if drone.silent or self._lost():
                    continue
                drone.heard = time.monotonic()
                self._handle(drone, data.decode("ascii", errors="replace").strip(), address)
            if time.monotonic() >= next_state:
                next_state += 1.0 / STATE_HZ
                self._send_states()

    def _handle(self, drone: _Drone, command: str, address) -> None:
        word = command.split(" ")[0]
        drone.commands[word if word in COMMANDS or word in QUERIES else "other"] += 1
        sticks = protocol.parse_rc(command)
        with self._lock:
            if sticks is not None:
                if drone.mode == "flying":
                    drone.sticks.append((time.monotonic() + self.latency_s, sticks))
                return
            if command == "command":
                drone.client = address
            elif command == "takeoff":
                if drone.mode == "stopped":
                    k = self.drones.index(drone)
                    if np.linalg.norm(self.sim.state.vel[k]) > STILL_SPEED:
                        self._reply(drone, address, "error")  # still falling after its emergency
                        return
                    drone.mode = "landed"
                    self.sim.arm_motors(np.arange(self.n) == k)
                if drone.mode == "landed":
                    self._right_tipped()
                if drone.mode in ("landed", "landing", "taking_off"):
                    if drone.mode != "taking_off":
                        drone.climbing = 0.0
                    self._begin(drone, "taking_off", address)
                    return  # "ok" once at the takeoff height
            elif command == "land":
                if drone.mode in ("flying", "taking_off", "landing"):
                    if drone.mode != "landing":
                        drone.not_sinking = 0.0
                    self._begin(drone, "landing", address)
                    return  # "ok" once on the floor
            elif command == "emergency":
                drone.mode, drone.current, drone.pending = "stopped", (0, 0, 0, 0), None
                drone.sticks.clear()
                self.sim.cut_motors(np.arange(self.n) == self.drones.index(drone))
            elif command == "stop":
                drone.sticks.clear()
                drone.current = (0, 0, 0, 0)
            elif command.endswith("?"):
                self._reply(drone, address, self._answer(drone, command))
                return
            elif command not in ("streamon", "streamoff"):
                self._reply(drone, address, "error")
                return
        self._reply(drone, address, "ok")

    def _begin(self, drone: _Drone, mode: str, address) -> None:
        """A takeoff or landing (``mode``) under way for ``address``: the drone's sticks dropped, the answer due
        when it is done."""
        drone.mode = mode
        drone.sticks.clear()
        drone.current = (0, 0, 0, 0)
        self._wait_for(drone, address)

    def _wait_for(self, drone: _Drone, address) -> None:
        """``address`` now waits for the takeoff's or landing's answer. Another client that was waiting (for a
        takeoff this landing cuts short, or for the same) is answered "error"; the same client asking again,
        for the same or the other, gets one answer, when it is done (an "error" for what it asked before would
        pass for the answer to what it asks now)."""
        if drone.pending is not None and drone.pending != address:
            self._reply(drone, drone.pending, "error")
        drone.pending = address

    def _right_tipped(self) -> None:
        """Set every drone lying on its side upright where it lies, when all of them are down (under the lock)."""
        state = self.sim.state
        tipped = np.degrees(np.abs(state.rpy[:, :2])).max(axis=1) > TIPPED_DEG
        if not tipped.any() or any(d.mode not in ("landed", "stopped") for d in self.drones):
            return
        low, high = self.sim.arena.bounds()[:, :2] + np.array([[UPRIGHT_MARGIN], [-UPRIGHT_MARGIN]])
        positions = np.column_stack([np.clip(state.pos[:, :2], low, high), np.full(self.n, REST_HEIGHT)])
        names = [d.ip for d, t in zip(self.drones, tipped) if t]
        try:
            self.sim.reset(positions, yaws=state.rpy[:, 2])
        except ValueError as exc:  # against a wall, say: it stays where it is and refuses to take off
            log.warning("twin: %s lies on its side and cannot be set upright there: %s", names, exc)
            return
        log.warning("twin: %s lay on its side; set upright where it landed, as the lab would between flights", names)
        for drone, position in zip(self.drones, positions):
            drone.start = position.copy()

    def _answer(self, drone: _Drone, query: str) -> str:
        k = self.drones.index(drone)
        state = self.sim.state
        values = {"battery?": str(drone.battery), "speed?": f"{100 * np.linalg.norm(state.vel[k]):.1f}",
                  "time?": f"{round(drone.motor_time)}s", "height?": f"{round(10 * state.pos[k, 2])}dm",
                  "temp?": "60~62C", "baro?": f"{100 + state.pos[k, 2]:.2f}",
                  "tof?": f"{round(1000 * state.pos[k, 2])}mm",
                  "wifi?": "90", "sdk?": "20", "sn?": f"0TQZTWIN{k:04d}",
                  "attitude?": "pitch:{:.0f};roll:{:.0f};yaw:{:.0f};".format(*np.degrees(state.rpy[k][[1, 0, 2]]))}
        return values.get(query, "error")

    def _send_states(self) -> None:
        with self._lock:
            state = self.sim.state
        for k, drone in enumerate(self.drones):
            if drone.client is None or drone.silent or self._lost():
                continue
            roll, pitch, yaw = np.degrees(state.rpy[k])
            vel = 10.0 * state.vel[k]  # dm/s
            height = 100.0 * (state.pos[k, 2] - drone.start[2])
            text = protocol.format_state(pitch, roll, yaw, vel[0], vel[1], vel[2], height, drone.battery,
                                         100.0 * state.pos[k, 2], 100.0 + state.pos[k, 2], drone.motor_time)
            try:
                drone.socket.sendto(text, (drone.client[0], self.state_port))
            except OSError:
                pass

    # ------------------------------------------------------------------ physics
    def _fly(self) -> None:
        commands = np.zeros((self.n, 4))
        next_tick = time.monotonic()
        while self._running:
            now = time.monotonic()
            if now < next_tick:
                time.sleep(next_tick - now)
            next_tick += self.dt
            if not self._tick(commands):
                return

    def _tick(self, commands) -> bool:
        """One control period of physics (``commands`` (n, 4) is scratch space) and its pose datagram; False once
        the twin is closed."""
        with self._lock:
            if self.sim is None:
                return False
            pos, vel = self.sim.state.pos, self.sim.state.vel
            for k, drone in enumerate(self.drones):
                commands[k] = self._command(drone, pos[k], vel[k], time.monotonic())
            self.sim.step(commands)
            self._pose_time = time.monotonic()
            sock, frame = self._pose_socket, None
            if sock is not None:
                state = self.sim.state
                frame = pose_stream.format_poses(self._pose_time, self.bodies, state.pos, state.quat)
        if frame is not None:  # sent outside the lock
            try:
                sock.sendto(frame, self._pose_target)
            except OSError:
                pass  # nobody listening yet, or closing
        return True

    def _command(self, drone: _Drone, pos, vel, now: float) -> np.ndarray:
        """This tick's body velocity command of one drone, and its mode's progress (replies on arrival)."""
        if drone.mode not in ("landed", "stopped"):
            drone.motor_time += self.dt
        if drone.mode in ("flying", "taking_off") and now - drone.heard > self.auto_land_s:
            log.warning("twin %s: nothing heard for %.0f s, landing itself (commands so far: %s)", drone.ip,
                        self.auto_land_s, dict(drone.commands))
            drone.mode, drone.current = "landing", (0, 0, 0, 0)
            drone.sticks.clear()
        if drone.mode == "taking_off":
            drone.climbing += self.dt
            if pos[2] >= drone.start[2] + TAKEOFF_HEIGHT - 0.05:
                drone.mode = "flying"
                self._finish(drone)
            elif drone.climbing > TAKEOFF_LIMIT_S:  # stuck (under something, or upside down): refuse, as a Tello does
                drone.mode = "landed"
                self._finish(drone, "error")
            return np.array([0.0, 0.0, CLIMB_SPEED, 0.0])
        if drone.mode == "landing":
            drone.not_sinking = drone.not_sinking + self.dt if vel[2] > -0.05 else 0.0
            if pos[2] <= drone.start[2] + 0.05 or drone.not_sinking >= STOPPED_SINKING_S:
                drone.mode = "landed"
                self._finish(drone)
            return np.array([0.0, 0.0, -SINK_SPEED, 0.0])
        if drone.mode in ("landed", "stopped"):
            return np.array([0.0, 0.0, -SINK_SPEED, 0.0])  # held on the floor (stopped: no motor to hold it)
        while drone.sticks and drone.sticks[0][0] <= now:
            drone.current = drone.sticks.popleft()[1]
        return np.array(protocol.velocities_from_sticks(*drone.current, self.rc_full_scale, self.yaw_full_scale))

    def _finish(self, drone: _Drone, answer: str = "ok") -> None:
        if drone.pending is not None:
            self._reply(drone, drone.pending, answer)
            drone.pending = None
