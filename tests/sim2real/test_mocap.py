"""The mocap adapter: Y-up to Z-up for positions and orientations, bodies lost and stale, the velocity estimate,
over the motioncapture library's mock backend, the twin and a replayed log."""
import socket
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from pb_pursuit.sim2real.mocap import MocapAdapter, quat_multiply, to_z_up


def rotate(q, v):
    qv = np.concatenate([v, [0.0]])
    conj = q * np.array([-1, -1, -1, 1.0])
    return quat_multiply(quat_multiply(q, qv), conj)[:3]


def test_y_up_becomes_z_up_for_positions_and_orientations():
    position, quaternion = to_z_up([1.0, 2.0, 3.0], [0, 0, 0, 1.0], "y")
    np.testing.assert_allclose(position, [1.0, -3.0, 2.0])
    # a body yawed 90 deg about the Y-up system's up axis (y) is yawed 90 deg about z in the world
    yaw_about_y = np.array([0.0, np.sin(np.pi / 4), 0.0, np.cos(np.pi / 4)])
    _, q = to_z_up([0, 0, 0], yaw_about_y, "y")
    # its nose (x in the body) points where it pointed in the system, converted: the system's -z is world +y
    nose_system = rotate(yaw_about_y, np.array([1.0, 0, 0]))
    np.testing.assert_allclose(rotate(q, np.array([1.0, 0, 0])), to_z_up(nose_system, [0, 0, 0, 1], "y")[0],
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q), 1.0)
    np.testing.assert_allclose(to_z_up([1, 2, 3], [0, 0, 0, 1], "z")[0], [1, 2, 3])


def _read_until_flying(twin, index, read, speed=0.95, timeout_s=10.0):
    """``read()`` mocap every 20 ms until the twin's drone ``index`` flies forward at ``speed`` m/s, then ten
    times more (what ``read`` last returned): the twin keeps real time only as far as a busy machine lets it, so
    wait on what it has flown, not on the wall clock."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        last = read()
        time.sleep(0.02)
        with twin._lock:
            if twin.sim.state.vel[index, 0] >= speed:
                break
    for _ in range(10):
        last = read()
        time.sleep(0.02)
    return last


def test_the_library_mock_backend_through_the_adapter():
    mocap = MocapAdapter("mock", {"rigid_bodies": "runner(1,2,3,1,0,0,0);"}, bodies=["runner", "box"])
    poses = mocap.poses()
    assert poses["runner"].valid and not poses["box"].valid  # the box is not tracked
    np.testing.assert_allclose(poses["runner"].position, [1.0, -3.0, 2.0], atol=1e-6)
    assert np.isnan(poses["box"].position).all()
    mocap.close()


class StallingSystem:
    """A motioncapture system that sends ``frames`` frames at 100 Hz, then nothing: its wait never returns."""

    def __init__(self, frames):
        self.frames, self.sent, self.stalled = frames, 0, threading.Event()
        self.rigidBodies = {"runner": SimpleNamespace(position=np.array([1.0, 2.0, 3.0]),
                                                      rotation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0))}

    def waitForNextFrame(self):
        if self.sent >= self.frames:
            self.stalled.set()
            threading.Event().wait()  # the stream died: no frame ever again
        time.sleep(0.01)
        self.sent += 1


def test_a_library_system_that_stops_sending_leaves_its_bodies_stale_not_the_loop_blocked(monkeypatch):
    import motioncapture

    system = StallingSystem(frames=5)
    monkeypatch.setattr(motioncapture, "connect", lambda name, params: system)
    mocap = MocapAdapter("vrpn", {"hostname": "192.0.2.1"}, bodies=["runner"], up_axis="z", stale_s=0.1)
    assert mocap.poses()["runner"].valid
    assert system.stalled.wait(timeout=2.0)
    started = time.monotonic()
    seen = [mocap.poses()["runner"].valid for _ in range(5)]
    assert time.monotonic() - started < 5 * 0.1 + 0.5  # each call waited its wait_s (0.1 s), not for ever
    assert not any(seen[1:])  # stale since the last frame came
    np.testing.assert_allclose(mocap.poses()["runner"].position, [1.0, 2.0, 3.0])  # where it was last seen
    mocap.close()


def test_the_twin_source_estimates_velocity_and_goes_stale():
    from pb_pursuit.sim2real.twin import TelloTwin

    with TelloTwin(n_drones=1) as twin:
        mocap = MocapAdapter("twin", {"twin": twin, "names": {twin.addresses[0]: "runner"}}, bodies=["runner"],
                             stale_s=0.2)
        with twin._lock:
            twin.drones[0].mode = "flying"
            twin.drones[0].current = (0, 50, 0, 0)  # 1 m/s forward
        pose = _read_until_flying(twin, 0, lambda: mocap.poses()["runner"])
        assert pose.valid
        assert mocap.velocity("runner")[0] == pytest.approx(1.0, abs=0.25)
        twin._running = False  # the physics stops: the pose stops changing time stamp
        time.sleep(0.3)
        assert not mocap.poses()["runner"].valid


def wait_for(condition, timeout=3.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return False


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_the_pose_stream_of_a_twin_reads_as_its_own_poses_and_survives_garbage():
    from pb_pursuit.sim2real.twin import TelloTwin

    port = free_port()
    mocap = MocapAdapter("stream", {"port": port}, bodies=["runner", "chaser_0"], stale_s=0.2)
    try:
        with TelloTwin(n_drones=2, pose_port=port, bodies=["runner", "chaser_0"]) as twin:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as hostile:
                for junk in (b"", b"\xff\xfe", b"[" * 5000, b'{"bodies": {"runner": [1, 2]}}', b"x" * 60_001):
                    hostile.sendto(junk, ("127.0.0.1", port))
                with twin._lock:
                    twin.drones[1].mode = "flying"
                    twin.drones[1].current = (0, 50, 0, 0)  # 1 m/s forward
                poses = _read_until_flying(twin, 1, mocap.poses)
                truth = twin.poses()
            assert mocap.source.errors >= 4  # the junk was counted, not flown
            for name, ip in zip(("runner", "chaser_0"), twin.addresses):
                assert poses[name].valid
                np.testing.assert_allclose(poses[name].position, truth[ip][0], atol=0.06)  # a frame or two behind
            assert mocap.velocity("chaser_0")[0] == pytest.approx(1.0, abs=0.3)
        time.sleep(0.3)
        assert not any(pose.valid for pose in mocap.poses().values())  # the twin stopped: no frames, stale
        assert mocap.source._reader.is_alive()  # the junk did not stop the reader
    finally:
        mocap.close()


def test_a_stream_frame_stamped_far_off_is_dropped_and_a_clock_that_changed_is_followed():
    import json

    port = free_port()
    mocap = MocapAdapter("stream", {"port": port}, bodies=["runner"], up_axis="z")

    def frame(t, x):
        return json.dumps({"t": t, "bodies": {"runner": [x, 0, 1, 0, 0, 0, 1]}}).encode()

    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
            for datagram in (frame(0.0, 0.0), frame(1e300, 9.0), frame(int("9" * 400), 9.0),
                             b'{"t": 0.05, "bodies": {"runner": [9, 0, 1, 0, 0, 0, 0]}}', frame(0.1, 0.1)):
                sender.sendto(datagram, ("127.0.0.1", port))
                time.sleep(0.01)
            assert wait_for(lambda: mocap.poses()["runner"].position[0] == pytest.approx(0.1))
            assert mocap.source.errors == 2 and mocap.source._reader.is_alive()  # the zero quaternion: left out
            for k in range(25):  # a sender restarted with another clock: followed after 20 frames
                sender.sendto(frame(5000.0 + 0.01 * k, 1.0 + 0.01 * k), ("127.0.0.1", port))
                time.sleep(0.005)
            assert wait_for(lambda: mocap.poses()["runner"].position[0] == pytest.approx(1.24))
    finally:
        mocap.close()


def test_a_replayed_log_and_a_lost_body(tmp_path):
    log = tmp_path / "poses.csv"
    rows = ["t,name,x,y,z,qx,qy,qz,qw"]
    for k in range(5):
        rows.append(f"{0.01 * k},runner,{0.02 * k},1.0,0.0,0,0,0,1")
        if k < 2:
            rows.append(f"{0.01 * k},chaser_0,0,1.0,1.0,0,0,0,1")
        if k != 2:  # chaser_1 lost in frame 2 the way some systems report it: a row of NaN
            rows.append(f"{0.01 * k},chaser_1,1.0,1.0,1.0,0,0,0,1")
        else:
            rows.append(f"{0.01 * k},chaser_1,nan,nan,nan,nan,nan,nan,nan")
    log.write_text("\n".join(rows) + "\n")
    mocap = MocapAdapter("replay", {"log": log}, bodies=["runner", "chaser_0", "chaser_1"])
    seen = [mocap.poses() for _ in range(5)]
    assert all(frame["runner"].valid for frame in seen)
    assert seen[1]["chaser_0"].valid and not seen[2]["chaser_0"].valid  # lost after two frames
    assert [frame["chaser_1"].valid for frame in seen] == [True, True, False, True, True]
    np.testing.assert_allclose(mocap.velocity("runner"), [2.0, 0.0, 0.0], atol=1e-9)  # x of Y-up is x of Z-up
    assert seen[4]["runner"].position[2] == pytest.approx(1.0)  # Y-up height 1.0 is world z


def test_a_pose_log_that_lacks_a_column_or_a_number_is_refused_naming_it(tmp_path):
    log = tmp_path / "poses.csv"
    log.write_text("t,name,x,y,z,qx,qy,qw\n0.0,runner,0,1,0,0,0,1\n")
    with pytest.raises(ValueError, match=r"poses.csv lacks the column\(s\) \['qz'\]; it needs \['t', 'name'"):
        MocapAdapter("replay", {"log": log})
    log.write_text("t,name,x,y,z,qx,qy,qz,qw\n0.0,runner,0,1,0,0,0,0,1\n0.01,runner,0,one,0,0,0,0,1\n")
    with pytest.raises(ValueError, match="poses.csv, line 3: t, x, y, z, qx, qy, qz and qw must be numbers"):
        MocapAdapter("replay", {"log": log})


def test_bad_adapter_settings_are_refused():
    with pytest.raises(ValueError, match="system"):
        MocapAdapter("optitrak")
    with pytest.raises(ValueError, match="up_axis"):
        MocapAdapter("mock", up_axis="x")
    with pytest.raises(ValueError, match="twin"):
        MocapAdapter("twin")
    with pytest.raises(ValueError, match="port"):
        MocapAdapter("stream")
