"""TelloLink against the digital twin over real loopback sockets: the protocol, the safety features, and the
faults a flight floor has (lost datagrams, a silent drone, replies from strangers, stale replies)."""
import socket
import threading
import time

import numpy as np
import pytest

from pb_pursuit.sim2real import protocol, tello_link
from pb_pursuit.sim2real.tello_link import StateReceiver, TelloError, TelloLink
from pb_pursuit.sim2real.twin import TelloTwin


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def state_port():
    return free_port()


def link_to(twin, k, **kwargs):
    link = TelloLink(twin.addresses[k], state_port=twin.state_port, local_ip="127.0.0.1", **kwargs)
    link.connect()
    return link


def wait_for(condition, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return False


def test_takeoff_fly_forward_hover_and_land(state_port):
    with TelloTwin(n_drones=1, state_port=state_port) as twin:
        with link_to(twin, 0) as link:
            assert link.query("battery?") == "87" and link.query("sdk?") == "20"
            link.takeoff()
            start = twin.poses()[twin.addresses[0]][0]
            assert start[2] > 0.7 and twin.modes() == ["flying"]
            for _ in range(40):  # 0.8 s at 0.5 m/s forward (the drone faces +x)
                assert link.send_velocity(0.5, 0.0, 0.0, 0.0) == (0, 25, 0, 0)
                time.sleep(0.02)
            moved = twin.poses()[twin.addresses[0]][0] - start
            assert 0.15 < moved[0] < 0.5 and abs(moved[1]) < 0.05
            assert wait_for(lambda: link.state.get("vgx", 0) >= 2)  # dm/s in the state string
        assert twin.modes() == ["landed"]  # leaving the block landed the flying drone
        assert twin.drones[0].commands["land"] == 1


def test_the_watchdog_hovers_a_drone_whose_velocities_stop(state_port):
    with TelloTwin(n_drones=1, state_port=state_port) as twin:
        with link_to(twin, 0, watchdog_s=0.2) as link:
            link.takeoff()
            link.send_velocity(0.6, 0.0, 0.0, 0.0)
            assert wait_for(lambda: twin.drones[0].current == (0, 30, 0, 0), timeout=1.0)  # the drone flies it
            assert wait_for(lambda: twin.drones[0].current == (0, 0, 0, 0) and twin.drones[0].commands["rc"] >= 2,
                            timeout=2.0)
            assert link.sticks_sent == (0, 0, 0, 0)
            # and again while no velocity comes, so that one lost datagram does not leave it on its last sticks
            sent = twin.drones[0].commands["rc"]
            time.sleep(5 * tello_link.HOVER_RESEND_S)
            assert 3 <= twin.drones[0].commands["rc"] - sent <= 7


def test_the_keepalive_speaks_when_the_link_is_quiet(state_port):
    with TelloTwin(n_drones=1, state_port=state_port) as twin:
        with link_to(twin, 0, keepalive_s=0.3):
            assert wait_for(lambda: twin.drones[0].commands["command"] >= 3, timeout=3.0)


def test_each_link_reads_its_own_drones_state_on_one_shared_port(state_port):
    with TelloTwin(n_drones=2, state_port=state_port) as twin:
        links = [link_to(twin, k) for k in range(2)]
        try:
            assert links[0]._receiver is links[1]._receiver  # one receiver for the port
            links[1].takeoff()
            assert wait_for(lambda: links[1].state.get("h", 0) > 50 and "h" in links[0].state)
            assert links[0].state["h"] < 20  # drone 0 is still parked
        finally:
            for link in links:
                link.land() if link.flying else None
                link.close()
        assert (("127.0.0.1", state_port) not in StateReceiver._shared)  # released with the last link


def test_commands_survive_a_fifth_of_the_datagrams_lost(state_port):
    with TelloTwin(n_drones=1, state_port=state_port, loss=0.2, seed=3) as twin:
        with link_to(twin, 0, timeout_s=0.3, retries=8) as link:
            answers = [link.query("battery?") for _ in range(10)]
            assert answers == ["87"] * 10


def test_a_silent_drone_raises_after_its_retries(state_port):
    with TelloTwin(n_drones=1, state_port=state_port) as twin:
        link = link_to(twin, 0, timeout_s=0.2, retries=2)
        try:
            twin.silence(0)
            started = time.monotonic()
            with pytest.raises(TelloError, match="did not answer 'battery\\?'"):
                link.query("battery?")
            assert 0.35 < time.monotonic() - started < 2.0
        finally:
            link.close()


@pytest.mark.parametrize("lost, lands, on_the_floor", [("answers", True, False), ("land commands", False, False),
                                                        ("land commands", False, True)])
def test_an_unanswered_landing_is_confirmed_only_by_a_state_that_says_the_drone_is_down(state_port, monkeypatch,
                                                                                       lost, lands, on_the_floor):
    monkeypatch.setitem(tello_link.CONTROL_TIMEOUTS, "land", 1.0)  # tries of 1 s: the landing itself takes seconds
    with TelloTwin(n_drones=1, state_port=state_port) as twin:
        link = link_to(twin, 0, retries=6)
        try:
            link.takeoff()
            if on_the_floor:  # flown down onto the floor, motors running, as a chaser that fell after a capture lies
                assert wait_for(lambda: link.send_velocity(0.0, 0.0, -1.0, 0.0) and link.state.get("h", 100) <= 5)
            if lost == "answers":  # every answer lost from now on: the drone lands, its "ok" never arrives
                monkeypatch.setattr(twin, "_reply", lambda drone, address, text: None)
            else:  # the land commands lost on the way: the drone flies on
                handle = twin._handle
                monkeypatch.setattr(twin, "_handle", lambda drone, command, address: None if command == "land"
                                    else handle(drone, command, address))
            if lands:
                link.land()  # no TelloError: the state stream says it is down
                assert twin.modes() == ["landed"] and not link.flying
                assert link.state["h"] <= tello_link.FLOOR_HEIGHT_CM and 1 <= twin.drones[0].commands["land"] < 6
            else:
                with pytest.raises(TelloError, match="did not answer 'land'"):
                    link.land()
                assert twin.modes() == ["flying"] and link.flying
        finally:
            link.emergency()
            link.close()


def test_a_takeoff_and_a_landing_whose_answers_are_lost_end_when_the_state_says_so(state_port, monkeypatch):
    # the tries keep their real lengths (takeoff 8 s, landing 10 s): waiting one out would fail the time limits
    with TelloTwin(n_drones=1, state_port=state_port) as twin:
        link = link_to(twin, 0)
        try:
            monkeypatch.setattr(twin, "_reply", lambda drone, address, text: None)  # every answer lost from now on
            started = time.monotonic()
            link.takeoff()  # no TelloError: the state says it hovers at its takeoff height
            assert time.monotonic() - started < 5.0 and twin.modes() == ["flying"] and link.flying
            assert link.state["h"] >= tello_link.AIRBORNE_HEIGHT_CM and twin.drones[0].commands["takeoff"] == 1
            started = time.monotonic()
            link.land()
            assert time.monotonic() - started < 7.0 and twin.modes() == ["landed"] and not link.flying
            assert twin.drones[0].commands["land"] == 1
        finally:
            link.emergency()
            link.close()


def test_a_takeoff_and_a_landing_lost_on_the_way_go_again_once_the_state_shows_no_sign_of_them(state_port,
                                                                                                 monkeypatch):
    # the tries keep their real lengths (8 s, 10 s): the second command goes after UNSEEN_S, not at their end
    with TelloTwin(n_drones=1, state_port=state_port) as twin:
        link = link_to(twin, 0)
        try:
            handle, dropped = twin._handle, []

            def drop_the_first(drone, command, address):
                if command in ("takeoff", "land") and command not in dropped:
                    dropped.append(command)
                    return None
                return handle(drone, command, address)

            monkeypatch.setattr(twin, "_handle", drop_the_first)
            started = time.monotonic()
            link.takeoff()
            assert tello_link.UNSEEN_S < time.monotonic() - started < 7.0 and twin.modes() == ["flying"]
            started = time.monotonic()
            link.land()
            assert tello_link.UNSEEN_S < time.monotonic() - started < 8.0 and twin.modes() == ["landed"]
            assert dropped == ["takeoff", "land"] and twin.drones[0].commands["takeoff"] == 1
        finally:
            link.emergency()
            link.close()


def test_a_takeoff_that_never_arrives_is_not_taken_for_one(state_port, monkeypatch):
    monkeypatch.setitem(tello_link.CONTROL_TIMEOUTS, "takeoff", 1.0)
    with TelloTwin(n_drones=1, state_port=state_port) as twin:
        link = link_to(twin, 0, retries=2)
        try:
            handle = twin._handle
            monkeypatch.setattr(twin, "_handle", lambda drone, command, address: None if command == "takeoff"
                                else handle(drone, command, address))
            with pytest.raises(TelloError, match="did not answer 'takeoff'"):
                link.takeoff()
            # unconfirmed, it counts as flying (a real one may be up), so that whatever lands the drones lands it
            assert twin.modes() == ["landed"] and link.flying
            link.land()
            assert not link.flying and twin.drones[0].commands["land"] == 1
        finally:
            link.close()


class FakeTello:
    """A UDP endpoint that answers what a test tells it to, from where a test tells it to ("ok" to anything else
    but ``rc``)."""

    def __init__(self, ip="127.0.0.9"):
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind((ip, 0))
        self.address = self.socket.getsockname()
        self.received = []
        self.script = {}
        self.delays = {}  # seconds before answering a command
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._running = True
        self._thread.start()

    def _serve(self):
        self.socket.settimeout(0.1)
        while self._running:
            try:
                data, client = self.socket.recvfrom(1024)
            except TimeoutError:
                continue
            except OSError:
                return
            text = data.decode()
            self.received.append(text)
            if text.startswith("rc "):
                continue  # never answered, as by a Tello
            time.sleep(self.delays.get(text, 0.0))
            for sender, reply in self.script.get(text, [(self.socket, "ok")]):
                sender.sendto(reply.encode(), client)

    def close(self):
        self._running = False
        self._thread.join()
        self.socket.close()


def test_replies_from_strangers_and_stale_replies_are_never_taken(state_port):
    fake = FakeTello()
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.10", 0))
    try:
        link = TelloLink(fake.address[0], cmd_port=fake.address[1], state_port=state_port, local_ip="127.0.0.1",
                         timeout_s=0.5)
        link.connect()
        # the answer, another address's, then the answer again (a duplicated datagram)
        fake.script["battery?"] = [(fake.socket, "64"), (stranger, "99"), (fake.socket, "64")]
        assert link.query("battery?") == "64"  # the first datagram from the drone is taken ...
        time.sleep(0.1)  # the duplicate has arrived before the next command is sent
        fake.script["battery?"] = [(stranger, "99"), (fake.socket, "63")]
        assert link.query("battery?") == "63"  # ... the stale "64" dropped, the stranger ignored
        # late replies that arrive after the command went, before its answer: passed over where they cannot be it
        fake.script["battery?"] = [(fake.socket, "ok"), (fake.socket, "61")]
        assert link.query("battery?") == "61"  # no query is answered "ok"
        fake.script["takeoff"] = [(fake.socket, "61"), (fake.socket, "ok")]
        link.takeoff()  # a control command is answered "ok" or "error": the late "61" is not its refusal
        assert link.flying
        link.close()
    finally:
        stranger.close()
        fake.close()


def test_a_keepalive_s_late_answer_never_passes_for_the_answer_to_the_next_command(state_port):
    fake = FakeTello()
    try:
        link = TelloLink(fake.address[0], cmd_port=fake.address[1], state_port=state_port, local_ip="127.0.0.1",
                         timeout_s=1.0, keepalive_s=0.2)
        link.connect()
        fake.delays["command"] = 0.15
        fake.script["battery?"] = [(fake.socket, "64")]
        assert wait_for(lambda: fake.received.count("command") >= 2)  # a keepalive went, its "ok" is on its way
        assert link.query("battery?") == "64"
        link.close()
    finally:
        fake.close()


def test_a_drone_on_the_floor_that_refuses_to_land_counts_as_landed(state_port):
    """A real Tello may answer "error" to a landing when it is on the floor already; its state then says so."""
    fake = FakeTello()
    state = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    state.bind((fake.address[0], 0))  # the drone's address: a link reads the states that come from its drone
    try:
        link = TelloLink(fake.address[0], cmd_port=fake.address[1], state_port=state_port, local_ip="127.0.0.1")
        link.connect()
        fake.script["land"] = [(fake.socket, "error")]
        with pytest.raises(TelloError, match="answered 'error' to 'land'"):
            link.land()  # no state says where it is: refused is refused
        link.flying = True
        running = threading.Event()
        running.set()

        def on_the_floor():  # motors still since long ago ("time" unchanged), 0 cm up, at 10 Hz
            while running.is_set():
                state.sendto(protocol.format_state(0, 0, 0, 0, 0, 0, h=0, bat=80, tof=10, baro=0.0, time_s=12),
                             ("127.0.0.1", state_port))
                time.sleep(0.1)

        sender = threading.Thread(target=on_the_floor, daemon=True)
        sender.start()
        assert wait_for(lambda: link.state.get("h") == 0)
        time.sleep(tello_link.MOTORS_STILL_S)  # the motor time has not changed for that long
        link.land()
        assert not link.flying and fake.received.count("land") == 2
        running.clear()
        sender.join()
        link.close()
    finally:
        state.close()
        fake.close()


def test_after_an_emergency_the_link_refuses_to_take_off(state_port):
    with TelloTwin(n_drones=1, state_port=state_port) as twin:
        link = link_to(twin, 0)
        try:
            link.emergency()
            with pytest.raises(TelloError, match="stopped by an emergency"):
                link.takeoff()
            assert wait_for(lambda: twin.modes() == ["stopped"])  # its motors stopped (they were, on the floor)
            assert twin.drones[0].commands["takeoff"] == 0 and not link.flying
            assert wait_for(lambda: np.linalg.norm(twin.sim.state.vel[0]) < 0.05)  # settled where it lies
            time.sleep(1.0)  # its controller meanwhile winds up against the stopped motors
        finally:
            link.close()
        link.connect()  # closed and connected anew, it flies again
        try:
            link.takeoff()
            assert twin.modes() == ["flying"]
            link.land()
        finally:
            link.close()


def test_the_watchdog_survives_a_send_that_fails(state_port, monkeypatch):
    """The radio dropping for a moment must not end the watchdog: it is what hovers a drone whose program
    stalled."""
    fake = FakeTello()
    try:
        link = TelloLink(fake.address[0], cmd_port=fake.address[1], state_port=state_port, local_ip="127.0.0.1",
                         watchdog_s=0.1)
        link.connect()
        link.takeoff()
        send, failed = link._send, []

        def fails_once(data):
            if not failed:
                failed.append(data)
                raise OSError(101, "Network is unreachable")
            send(data)

        link.send_velocity(0.5, 0.0, 0.0, 0.0)  # then nothing more: the program has stalled
        monkeypatch.setattr(link, "_send", fails_once)  # the watchdog's next send fails
        assert wait_for(lambda: failed) and failed[0].startswith(b"rc 0 0 0 0")
        time.sleep(0.2)
        assert link._guard.is_alive()
        hovers = fake.received.count("rc 0 0 0 0")
        assert wait_for(lambda: fake.received.count("rc 0 0 0 0") > hovers + 2)  # it goes on hovering the drone
        link.land()
        link.close()
    finally:
        fake.close()


def test_after_an_emergency_the_drone_still_counts_as_flying_until_its_landing_is_confirmed(state_port):
    """Both emergency datagrams may be lost: the drone may still be up, and the landing must still go."""
    fake = FakeTello()
    try:
        link = TelloLink(fake.address[0], cmd_port=fake.address[1], state_port=state_port, local_ip="127.0.0.1")
        link.connect()
        link.takeoff()
        link.emergency()
        assert wait_for(lambda: fake.received.count("emergency") == 2) and link.flying
        link.land()
        assert not link.flying and fake.received.count("land") == 1
        link.close()
    finally:
        fake.close()


def test_a_state_port_taken_is_refused_naming_it():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:  # bound without SO_REUSEADDR: exclusive
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        link = TelloLink("127.0.0.1", state_port=port, local_ip="127.0.0.1")
        with pytest.raises(OSError, match=f"cannot listen for Tello states on 127.0.0.1:{port} .the link's "
                                          f"state_port.: Address already in use"):
            link.connect()
        assert (("127.0.0.1", port)) not in StateReceiver._shared


def test_a_link_that_cannot_bind_is_not_left_half_connected():
    link = TelloLink("127.0.0.1", local_ip="192.0.2.1")  # an address of no interface here (TEST-NET-1)
    for _ in range(2):  # the second try fails the same way instead of passing for connected
        with pytest.raises(OSError):
            link.connect()
        assert link._socket is None and link._keepalive_socket is None


def test_bad_link_settings_are_refused():
    with pytest.raises(ValueError, match="IPv4"):
        TelloLink("192.168.10")
    with pytest.raises(ValueError, match="watchdog_s"):
        TelloLink("127.0.0.1", watchdog_s=0)
    with pytest.raises(ValueError, match="cmd_port"):
        TelloLink("127.0.0.1", cmd_port=70000)
    with pytest.raises(RuntimeError, match="connect"):
        TelloLink("127.0.0.1").send_velocity(0.1, 0, 0, 0)


def test_velocity_nan_sends_nothing(state_port):
    with TelloTwin(n_drones=1, state_port=state_port) as twin:
        with link_to(twin, 0, watchdog_s=5.0) as link:  # its hover would be an rc of its own
            link.takeoff()
            link.send_velocity(0.0, 0.0, 0.0, 0.0)  # fed: the watchdog keeps quiet for 5 s
            time.sleep(0.1)
            before = twin.drones[0].commands["rc"]
            with pytest.raises(ValueError, match="finite"):
                link.send_velocity(float("nan"), 0.0, 0.0, 0.0)
            time.sleep(0.1)
            assert twin.drones[0].commands["rc"] == before
            assert np.isfinite(twin.poses()[twin.addresses[0]][0]).all()



def tilt_of(twin, k) -> float:
    import pybullet as p

    _, quaternion = p.getBasePositionAndOrientation(twin.sim.drone_ids[k], physicsClientId=twin.sim.client)
    return float(np.degrees(np.abs(p.getEulerFromQuaternion(quaternion)[:2])).max())


def test_a_drone_on_its_side_is_set_upright_only_when_every_drone_is_down():
    import pybullet as p

    twin = TelloTwin(n_drones=2, positions=[[2.3, 0.0], [0.0, 0.5]])  # not started: the physics stands still
    try:
        body, client = twin.sim.drone_ids[0], twin.sim.client
        p.resetBasePositionAndOrientation(body, (2.45, 0.0, 0.05), p.getQuaternionFromEuler((1.57, 0.0, 0.3)),
                                          physicsClientId=client)  # on its side, against the wall at x = 2.5
        twin.sim.step(np.zeros((2, 4)))  # one control step: the twin's state sees it
        twin.drones[1].mode = "flying"
        twin._right_tipped()  # a drone in the air: the fallen one lies where it is (and will refuse to take off)
        assert tilt_of(twin, 0) > 80
        twin.drones[1].mode = "landed"
        twin._right_tipped()  # every drone down: upright, a little away from the wall
        state = twin.sim.state
        assert tilt_of(twin, 0) < 1 and state.pos[0, 0] == pytest.approx(2.5 - 0.3, abs=0.01)
        assert state.pos[1, :2] == pytest.approx([0.0, 0.5])  # the other stays where it is
    finally:
        twin.close()


def test_the_twin_command_serves_the_bodies_it_is_given(capsys):
    from pb_pursuit.cli import main

    ports = ["--state-port", str(free_port()), "--pose-port", str(free_port())]
    assert main(["twin", "--drones", "1", "--bodies", "solo", "--seconds", "0.3", *ports]) == 0
    assert "body solo" in capsys.readouterr().out
    assert main(["twin", "--drones", "1", "--seconds", "-1", *ports]) == 2
    assert "--seconds must be a finite number > 0" in capsys.readouterr().err


def test_a_second_twin_on_the_same_addresses_is_refused_naming_the_address():
    with TelloTwin(n_drones=2) as twin:
        with pytest.raises(OSError, match=f"cannot serve drone 0 at {twin.addresses[1]}:8889"):
            TelloTwin(n_drones=1, first=int(twin.addresses[1].rsplit(".", 1)[1]))
        link = link_to(twin, 0)  # the first twin serves on, untouched
        assert link.query("battery?") == str(twin.drones[0].battery)
        link.close()


def _ask(client, twin, k, text, timeout=8.0):
    """``text`` to drone ``k`` from the socket ``client``; its answer, or None after ``timeout``."""
    client.settimeout(timeout)
    client.sendto(text.encode(), (twin.addresses[k], twin.cmd_port))
    try:
        return client.recvfrom(1024)[0].decode()
    except TimeoutError:
        return None


def _client():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock


def test_the_twin_takes_sticks_only_while_a_drone_flies_and_counts_unknown_words_as_one(state_port):
    with TelloTwin(n_drones=1, state_port=state_port) as twin, _client() as client:
        assert _ask(client, twin, 0, "command") == "ok"
        for _ in range(100):  # on the floor: a Tello ignores them, and they must not fly at takeoff
            client.sendto(b"rc 100 100 100 100", (twin.addresses[0], twin.cmd_port))
            time.sleep(0.001)  # a burst could overflow the socket's buffer, which would drop some
        for k in range(30):
            client.sendto(f"junk{k} 1 2".encode(), (twin.addresses[0], twin.cmd_port))
            time.sleep(0.001)
        assert wait_for(lambda: twin.drones[0].commands["other"] == 30)
        client.settimeout(1.0)
        assert [client.recvfrom(1024)[0] for _ in range(30)] == [b"error"] * 30  # each junk word's answer
        client.settimeout(0.2)
        with pytest.raises(TimeoutError):
            client.recvfrom(1024)  # nothing else: rc is never answered
        assert len(twin.drones[0].sticks) == 0 and twin.drones[0].commands["rc"] == 100
        assert _ask(client, twin, 0, "takeoff") == "ok"
        time.sleep(0.5)
        assert np.linalg.norm(twin.sim.state.vel[0]) < 0.3 and twin.drones[0].current == (0, 0, 0, 0)
        assert _ask(client, twin, 0, "land") == "ok"


def test_a_takeoff_cut_short_by_another_client_s_landing_answers_error_and_emergency_drops_the_drone(state_port):
    with TelloTwin(n_drones=1, state_port=state_port) as twin, _client() as first, _client() as second:
        assert _ask(first, twin, 0, "command") == "ok"
        first.sendto(b"takeoff", (twin.addresses[0], twin.cmd_port))
        assert wait_for(lambda: twin.modes() == ["taking_off"])
        second.sendto(b"land", (twin.addresses[0], twin.cmd_port))
        first.settimeout(1.0)
        assert first.recvfrom(1024)[0] == b"error"  # the takeoff the landing cut short: "error" at once, ...
        second.settimeout(10.0)
        assert second.recvfrom(1024)[0] == b"ok" and twin.modes() == ["landed"]  # ... the landing on the floor
        assert _ask(first, twin, 0, "takeoff") == "ok"
        assert _ask(first, twin, 0, "takeoff") == "ok"  # asked again when up: "ok"
        height = twin.sim.state.pos[0, 2]
        assert _ask(first, twin, 0, "emergency") == "ok" and twin.modes() == ["stopped"]
        assert _ask(first, twin, 0, "takeoff", timeout=2.0) == "error"  # falling: it refuses
        time.sleep(0.6)
        assert twin.sim.state.pos[0, 2] < min(height, 0.3) and twin.drones[0].pending is None  # on the floor
        assert wait_for(lambda: np.linalg.norm(twin.sim.state.vel[0]) < 0.05, timeout=5.0)
        assert _ask(first, twin, 0, "takeoff") == "ok" and twin.modes() == ["flying"]  # lying still: it flies again
        assert _ask(first, twin, 0, "land") == "ok"


@pytest.mark.parametrize("options, message", [
    ({"state_port": 70000}, "state_port must be an integer in"),
    ({"cmd_port": 0}, "cmd_port must be an integer in"),
    ({"latency_s": float("nan")}, "latency_s must be a finite number >= 0"),
    ({"positions": [[0.0, 0.0, 0.1, 5.0]]}, "positions must be 1 finite"),
])
def test_bad_twin_settings_are_refused_before_anything_opens(options, message, monkeypatch):
    from pb_pursuit.core import simulator

    made = []
    monkeypatch.setattr(simulator.Simulator, "__init__", lambda self, *a, **k: made.append(self) or None)
    with pytest.raises(ValueError, match=message):
        TelloTwin(n_drones=1, **options)
    assert not made


def test_a_twin_that_fails_after_its_simulator_opened_closes_it(monkeypatch):
    from pb_pursuit.core import simulator

    closed = []
    monkeypatch.setattr(simulator.Simulator, "close", lambda self: closed.append(self))
    with pytest.raises(ValueError):
        TelloTwin(n_drones=1, positions=[[100.0, 0.0]])  # outside the room: the simulator refuses the start
    assert len(closed) == 1
