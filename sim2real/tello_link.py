"""`TelloLink`: one Tello EDU over the SDK 2.0 UDP protocol (`pb_pursuit.sim2real.protocol`), made safe to fly.

    link = TelloLink("192.168.10.1")      # or the twin's 127.0.0.x address
    link.connect()                        # "command" with retries; starts the state receiver and the watchdog
    link.takeoff()
    link.send_velocity(0.5, 0.0, 0.0, 0.0)   # body FLU m/s, rad/s -> "rc" sticks, fire-and-forget
    print(link.state)                     # the latest state string, parsed, with its receive time
    link.land(); link.close()

- The command socket binds an ephemeral local port, so any number of links and processes share a machine; the
  drone answers to it. Replies from any other address are ignored: a link talks only to the drone it was given.
- A reply is matched to its command: replies still queued (late or duplicated datagrams) are discarded before a
  command is sent, and one that cannot be the answer (anything but "ok" or "error ..." to a control command,
  "ok" to a query) is passed over when it arrives later; control commands wait for "ok" (takeoff and land for
  seconds) and raise `TelloError` on "error" or silence (a takeoff or landing whose "ok" was lost counts as
  done once the drone's state says it is hovering at its takeoff height, or down with its motors off; one that
  the state shows no sign of within ``UNSEEN_S`` is sent again; a landing refused by a drone whose state says
  it is down with its motors off counts as done: it was on the floor already);
  ``rc`` is never answered and is sent at most ``max_rc_hz`` times a second.
- The state port is shared by every drone (8890 on a real network): one `StateReceiver` per port and process
  demultiplexes the datagrams by source address, so each link reads its own drone's state.
- Safety: a watchdog sends ``rc 0 0 0 0`` (hover) when no velocity has come for ``watchdog_s``, and again every
  ``HOVER_RESEND_S`` while none comes (one lost datagram must not leave the drone on its last sticks); a
  keepalive sends ``command`` from a socket of its own when the link has been quiet for ``keepalive_s`` (a
  Tello lands itself after 15 s without a command); `emergency` stops the motors, and the link then refuses
  to take off; ``flying`` is set when a takeoff is sent, not when it is confirmed, so that whatever lands the
  flying drones also lands one whose takeoff was under way or unconfirmed; leaving a ``with TelloLink(...)``
  block lands a flying drone.
"""
from __future__ import annotations

import ipaddress
import logging
import math
import socket
import threading
import time

from pb_pursuit.common.checks import check_count, check_positive
from pb_pursuit.sim2real import protocol

log = logging.getLogger(__name__)
CONTROL_TIMEOUTS = {"takeoff": 8.0, "land": 10.0}  # seconds per try (a Tello takes 3-6 s); others: ``timeout_s``
FLOOR_HEIGHT_CM = 10  # the state's "h" (cm above the takeoff point) of a drone that has landed
MOTORS_STILL_S = 1.5  # the state's "time" (motor seconds, whole) unchanged this long: the motors are off
AIRBORNE_HEIGHT_CM = 50  # the state's "h" of a drone whose takeoff is done (a Tello climbs to about 80 cm)...
AIRBORNE_VZ_DMS = 1  # ... once it no longer climbs: "vgz" at most this [dm/s]
SETTLED_POLL_S = 0.1  # how often an unanswered takeoff or landing checks the drone's state
UNSEEN_S = 3.0  # a takeoff or landing the state shows no sign of after this long was lost on the way: sent again
SINKING_CM = 10  # a landing has begun once "h" is this much lower than when it was sent
REFUSED_LAND_S = 1.0  # how long a refused landing waits for a state saying the drone is down (the state: 10 Hz)
HOVER_RESEND_S = 0.2  # while no velocity comes, the watchdog's hover goes again this often


class TelloError(RuntimeError):
    """A Tello refused a command ("error ...") or did not answer it."""


class StateReceiver:
    """The state datagrams arriving on one UDP port, kept per source address (the latest parsed state and its
    receive time) for every link of this process that listens on that port. Get one with `acquire`."""

    _shared: dict = {}
    _lock = threading.Lock()

    def __init__(self, host: str, port: int):
        self.address = (host, port)
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:  # no SO_REUSEADDR: a second program bound to the port would silently take every state datagram
            self.socket.bind(self.address)
        except OSError as exc:
            self.socket.close()
            raise OSError(exc.errno, f"cannot listen for Tello states on {host or '*'}:{port} (the link's "
                                     f"state_port): {exc.strerror}") from None
        self.socket.settimeout(0.2)
        self.states: dict[str, dict] = {}
        self.parse_errors: dict[str, int] = {}
        self.users = 0
        self._running = True
        self._thread = threading.Thread(target=self._receive, name=f"tello-state-{port}", daemon=True)
        self._thread.start()

    @classmethod
    def acquire(cls, host: str, port: int) -> StateReceiver:
        with cls._lock:
            receiver = cls._shared.get((host, port))
            if receiver is None:
                receiver = cls._shared[(host, port)] = cls(host, port)
            receiver.users += 1
            return receiver

    def release(self) -> None:
        with self._lock:
            self.users -= 1
            if self.users > 0:
                return
            self._shared.pop(self.address, None)
        self._running = False
        self._thread.join(timeout=1.0)
        self.socket.close()

    def _receive(self) -> None:
        while self._running:
            try:
                data, (source, _) = self.socket.recvfrom(protocol.MAX_STATE_BYTES + 1)
            except TimeoutError:
                continue
            except OSError:
                return
            fields, errors = protocol.parse_state(data.decode("ascii", errors="replace"))
            if errors:
                self.parse_errors[source] = self.parse_errors.get(source, 0) + errors
            if fields:
                now = fields["received"] = time.monotonic()
                previous = self.states.get(source, {})
                same = "time" in fields and previous.get("time") == fields["time"]
                fields["time_since"] = previous["time_since"] if same else now
                self.states[source] = fields

    def state_of(self, ip: str) -> dict:
        return dict(self.states.get(ip, {}))


class TelloLink:
    """One drone (module docstring). Arguments: the drone's ``ip``, its ``cmd_port`` and the ``state_port`` its
    state arrives on; ``rc_full_scale`` [m/s] and ``yaw_full_scale`` [rad/s], the speeds of a full stick;
    ``watchdog_s``, ``keepalive_s``; ``timeout_s`` and ``retries`` for commands; ``max_rc_hz``;
    ``local_ip`` the address to bind (all interfaces by default; the twin's tests use loopback).

    ``keepalive_s`` is 3 s, not the 10 s one might take from the 15 s auto-land: at 10 s a single lost
    ``command`` lets an idle drone (one that took off while another's takeoff is retried) land itself, which
    against the twin at 20% loss ended flight days; at 3 s four in a row must be lost."""

    def __init__(self, ip: str, cmd_port: int = 8889, state_port: int = 8890, rc_full_scale: float = 2.0,
                 yaw_full_scale: float = 1.75, watchdog_s: float = 0.3, keepalive_s: float = 3.0,
                 timeout_s: float = 0.5, retries: int = 5, max_rc_hz: float = 100.0, local_ip: str = ""):
        try:
            ipaddress.IPv4Address(ip)
        except (ipaddress.AddressValueError, TypeError):
            raise ValueError(f"ip must be a dotted IPv4 address like '192.168.10.1', got {ip!r}") from None
        self.ip, self.cmd_port, self.state_port = ip, check_count("cmd_port", cmd_port, 1, 65535), \
            check_count("state_port", state_port, 1, 65535)
        self.rc_full_scale = check_positive("rc_full_scale [m/s]", rc_full_scale)
        self.yaw_full_scale = check_positive("yaw_full_scale [rad/s]", yaw_full_scale)
        self.watchdog_s = check_positive("watchdog_s", watchdog_s)
        self.keepalive_s = check_positive("keepalive_s", keepalive_s)
        self.timeout_s = check_positive("timeout_s", timeout_s)
        self.retries = check_count("retries", retries, minimum=1)
        self.min_rc_interval = 1.0 / check_positive("max_rc_hz", max_rc_hz)
        self.local_ip = local_ip
        self.flying = False  # a takeoff was sent and no landing has been confirmed since
        self.emergency_stopped = False  # `emergency` was sent: the link refuses to take off until it is closed
        self.sticks_sent = (0, 0, 0, 0)
        self._socket: socket.socket | None = None
        self._keepalive_socket: socket.socket | None = None
        self._receiver: StateReceiver | None = None
        self._command_lock = threading.Lock()
        self._takeoff_lock = threading.Lock()  # `emergency` and each takeoff datagram: one never overtakes the other
        self._last_velocity = 0.0
        self._last_rc = 0.0
        self._last_command = 0.0
        self._running = False
        self._guard: threading.Thread | None = None

    # ------------------------------------------------------------------ connection
    def connect(self) -> None:
        """Open the sockets, enter SDK mode (``command``, with retries) and start the watchdog."""
        if self._socket is not None:
            return
        try:
            self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._socket.bind((self.local_ip, 0))
            self._keepalive_socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._keepalive_socket.bind((self.local_ip, 0))
            self._receiver = StateReceiver.acquire(self.local_ip, self.state_port)
            self._control("command")
        except BaseException:
            self.close()
            raise
        self._running = True
        self._guard = threading.Thread(target=self._watch, name=f"tello-guard-{self.ip}", daemon=True)
        self._guard.start()

    def close(self) -> None:
        """Stop the watchdog and close the sockets (a flying drone should be landed first: see `__exit__`)."""
        self._running = False
        if self._guard is not None:
            self._guard.join(timeout=1.0)
            self._guard = None
        if self._receiver is not None:
            self._receiver.release()
            self._receiver = None
        for sock in (self._socket, self._keepalive_socket):
            if sock is not None:
                sock.close()
        self._socket = self._keepalive_socket = None
        self.emergency_stopped = False

    def __enter__(self) -> TelloLink:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        try:
            if self.flying:
                self.land()
        finally:
            self.close()

    # ------------------------------------------------------------------ commands
    def takeoff(self) -> None:
        """Take off, waiting until the drone says "ok" or, where that answer was lost, until a state it sent after
        the command says it hovers at its takeoff height (`_airborne_since`). A takeoff whose motors the state
        has not shown running within ``UNSEEN_S`` was lost on the way and is sent again. ``flying`` is set
        when the first datagram goes: a takeoff that fails may still have lifted the drone. TelloError, and
        nothing sent, after `emergency`."""
        self._control("takeoff", settled=self._airborne_since, started=self._motors_run_since)

    def land(self, wait: bool = True) -> None:
        """Land; with ``wait`` (the default) until the drone says "ok", or, where that answer was lost, until a
        state it sent after the command says it is down with its motors off (`_down_since`): on a lossy radio the
        "ok" of the landing may be the datagram that is lost, and the next try would wait for it again. Without
        ``wait`` (a drone that no longer answers) the command is sent three times and not waited for. A landing
        that the state has shown neither sinking by ``SINKING_CM`` nor done within ``UNSEEN_S`` was lost on the
        way and is sent again."""
        self._send_rc((0, 0, 0, 0))
        if wait:
            height, asked = self.state.get("h", float("inf")), time.monotonic()
            try:
                self._control("land", settled=self._down_since, started=lambda sent: (
                    self.state.get("received", -1.0) > sent and self.state.get("h", height) <= height - SINKING_CM))
            except TelloError:
                # after an emergency the motors may have stopped only just: the state shows it once they have
                # been still for MOTORS_STILL_S
                wait = REFUSED_LAND_S + (MOTORS_STILL_S if self.emergency_stopped else 0.0)
                if not self._becomes(lambda: self._down_since(asked), wait):
                    raise
                log.info("Tello %s refused to land, and its state says it is down: it was on the floor", self.ip)
        else:
            for _ in range(3):
                self._send(b"land")
        self.flying = False

    def emergency(self) -> None:
        """Stop the motors at once (the drone falls): sent without waiting, twice, for a lossy link. From then on
        the link refuses to take off (a takeoff under way sends no more tries); closing it clears that. A link
        that was flying still counts as flying: both datagrams may have been lost, so the landing that follows
        an emergency must still go, and it is confirmed by the state of a drone that is down (`land`)."""
        with self._takeoff_lock:
            self.emergency_stopped = True
            for _ in range(2):
                self._send(b"emergency")

    def stop(self) -> None:
        """Hover where it is."""
        self._control("stop")

    def send_velocity(self, vx: float, vy: float, vz: float, yaw_rate: float) -> tuple[int, int, int, int]:
        """Fly at body FLU velocities [m/s] and yaw rate [rad/s] (as sticks; ValueError for NaN or inf, and
        nothing is sent); returns the sticks. Calls faster than ``max_rc_hz`` keep the watchdog fed but send
        nothing new."""
        values = protocol.sticks(vx, vy, vz, yaw_rate, self.rc_full_scale, self.yaw_full_scale)
        self._last_velocity = time.monotonic()
        self._send_rc(values)
        return values

    def query(self, command: str) -> str:
        """A read command ("battery?", "sdk?", ...): its answer as text; TelloError on silence."""
        if not command.endswith("?"):
            raise ValueError(f"a query ends with '?', got {command!r}; use the control methods for commands")
        return self._exchange(command, self.timeout_s)

    @property
    def state(self) -> dict:
        """The drone's latest state (protocol field names and units) with ``received`` (time.monotonic) and
        ``time_since`` (when its motor time "time" last changed: while the motors run, once a second), or {}."""
        return {} if self._receiver is None else self._receiver.state_of(self.ip)

    @property
    def parse_errors(self) -> int:
        return 0 if self._receiver is None else self._receiver.parse_errors.get(self.ip, 0)

    # ------------------------------------------------------------------ wire
    def _require_socket(self) -> socket.socket:
        if self._socket is None:
            raise RuntimeError(f"TelloLink({self.ip!r}) is not connected: call connect() first")
        return self._socket

    def _send(self, data: bytes) -> None:
        self._require_socket().sendto(data, (self.ip, self.cmd_port))
        self._last_command = time.monotonic()

    def _send_rc(self, values) -> None:
        now = time.monotonic()
        if values == self.sticks_sent and now - self._last_rc < self.min_rc_interval:
            return
        if now - self._last_rc < self.min_rc_interval and values != (0, 0, 0, 0):
            return
        self._send(protocol.rc_command(*values))
        self.sticks_sent, self._last_rc = tuple(values), now

    def _control(self, command: str, settled=None, started=None) -> None:
        answer = self._exchange(command, CONTROL_TIMEOUTS.get(command, self.timeout_s), settled, started,
                                answers=_is_control_answer)
        if answer.lower() != "ok":
            raise TelloError(f"Tello {self.ip} answered {answer!r} to {command!r}")

    def _becomes(self, condition, seconds: float) -> bool:
        """Whether ``condition()`` holds within ``seconds``, asked every ``SETTLED_POLL_S``."""
        deadline = time.monotonic() + seconds
        while not condition():
            if time.monotonic() > deadline:
                return False
            time.sleep(SETTLED_POLL_S)
        return True

    def _down_since(self, sent: float) -> bool:
        """Whether a state received after time ``sent`` (time.monotonic) says the drone is on the floor with its
        motors off: "h" at most ``FLOOR_HEIGHT_CM`` and its motor time unchanged for ``MOTORS_STILL_S``. The
        height alone is not enough: a drone that fell (a capture is a collision) lies on the floor with its
        motors running until a landing or an emergency stops them."""
        state = self.state
        received = state.get("received", -1.0)
        return (received > sent and state.get("h", FLOOR_HEIGHT_CM + 1) <= FLOOR_HEIGHT_CM
                and received - state.get("time_since", received) >= MOTORS_STILL_S)

    def _motors_run_since(self, sent: float) -> bool:
        """Whether the drone's motor time "time" has changed since time ``sent``: its motors run."""
        return self.state.get("time_since", -1.0) > sent

    def _airborne_since(self, sent: float) -> bool:
        """Whether a state received after time ``sent`` says the drone's takeoff is done: "h" at least
        ``AIRBORNE_HEIGHT_CM`` and no longer climbing."""
        state = self.state
        return (state.get("received", -1.0) > sent and state.get("h", 0) >= AIRBORNE_HEIGHT_CM
                and abs(state.get("vgz", AIRBORNE_VZ_DMS + 1)) <= AIRBORNE_VZ_DMS)

    def _exchange(self, command: str, timeout: float, settled=None, started=None, answers=None) -> str:
        """Send ``command`` and return the drone's answer, retrying on silence; stale replies are dropped: those
        queued before the command goes, and those arriving later that ``answers(text)`` says cannot be its answer
        (default: "ok", which no query is answered with). While no answer has come, ``settled(time the command
        was first sent)`` is asked every ``SETTLED_POLL_S``: once it says the command has taken effect, that
        counts as "ok" (the next try would only wait for the same answer again); and when ``started(time this
        try was sent)`` still says no after ``UNSEEN_S``, the command never arrived, and the next try goes at
        once instead of at the end of this one."""
        sock = self._require_socket()
        answers = answers or _is_query_answer
        with self._command_lock:
            first_sent = time.monotonic()
            for attempt in range(self.retries):
                self._drain(sock)
                self._send_command(command)
                sent = time.monotonic()
                deadline = sent + timeout
                while (left := deadline - time.monotonic()) > 0:
                    sock.settimeout(left if settled is None else min(left, SETTLED_POLL_S))
                    try:
                        data, source = sock.recvfrom(1024)
                    except TimeoutError:
                        if settled is not None and settled(first_sent):
                            log.warning("Tello %s: %r unanswered, but its state says it took effect", self.ip,
                                        command)
                            return "ok"
                        if started is not None and time.monotonic() - sent > UNSEEN_S and not started(sent):
                            break  # it never arrived
                        continue
                    if source != (self.ip, self.cmd_port):
                        continue  # not our drone
                    answer = data.decode("ascii", errors="replace").strip()
                    if answers(answer):
                        return answer
                    log.warning("Tello %s: %r passed over as the answer to %r (a late reply)", self.ip, answer,
                                command)
                log.warning("Tello %s: no answer to %r (try %d of %d)", self.ip, command, attempt + 1, self.retries)
        raise TelloError(f"Tello {self.ip} did not answer {command!r} ({self.retries} tries, {timeout} s each)")

    def _send_command(self, command: str) -> None:
        """One datagram of ``command``; a takeoff only while no `emergency` has been sent (TelloError), and it
        sets ``flying``."""
        if command != "takeoff":
            self._send(command.encode("ascii"))
            return
        with self._takeoff_lock:
            if self.emergency_stopped:
                raise TelloError(f"Tello {self.ip} was stopped by an emergency: it does not take off again until "
                                 f"the link is closed and connected anew")
            self.flying = True
            self._send(b"takeoff")

    def _keepalive(self) -> None:
        """``command`` from a socket of its own, answers unread: its "ok" then never reaches the command socket,
        where, arriving late, it could pass for the answer to the next command."""
        sock = self._keepalive_socket
        if sock is None:
            return
        self._drain(sock)
        sock.sendto(b"command", (self.ip, self.cmd_port))
        self._last_command = time.monotonic()

    @staticmethod
    def _drain(sock: socket.socket) -> None:
        sock.setblocking(False)
        try:
            while True:
                sock.recvfrom(1024)
        except (BlockingIOError, OSError):
            pass
        finally:
            sock.setblocking(True)

    def _watch(self) -> None:
        """The watchdog (hover when velocities stop) and the keepalive (a command when the link is quiet). A send
        that fails (the radio dropped for a moment) is logged, at most once a second, and the watch goes on: it is
        what hovers a drone whose program has stalled."""
        warned = -math.inf
        while self._running:
            time.sleep(min(0.05, self.watchdog_s / 3))
            now = time.monotonic()
            try:
                idle = now - self._last_velocity
                if self.flying and idle > self.watchdog_s and not self._command_lock.locked() and (
                        self.sticks_sent != (0, 0, 0, 0) or now - self._last_rc >= HOVER_RESEND_S):
                    if self.sticks_sent != (0, 0, 0, 0):
                        log.warning("Tello %s: no velocity for %.2f s, hovering", self.ip, idle)
                    self._send_rc((0, 0, 0, 0))
                if now - self._last_command > self.keepalive_s:
                    self._keepalive()
            except (OSError, RuntimeError) as exc:  # RuntimeError: the link was closed meanwhile
                if not self._running:
                    return
                if now - warned >= 1.0:
                    log.warning("Tello %s: the watchdog could not send (%s); it keeps watching", self.ip, exc)
                    warned = now


def _is_control_answer(text: str) -> bool:
    """A control command is answered "ok" or "error ..." (the Tello's reason after it, if any)."""
    word = text.lower()
    return word == "ok" or word.startswith("error")


def _is_query_answer(text: str) -> bool:
    """A query is answered with its value, never "ok" (that is a control command's late answer)."""
    return text.lower() != "ok"
