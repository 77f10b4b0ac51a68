"""The AprilTag localizer on frames the simulator renders from a Tello-like camera (960 x 720, 82.6 deg
diagonal) looking at the textured target box: the box centre within a few centimetres at 1-3 m."""
import numpy as np
import pytest

from pb_pursuit import Simulator
from pb_pursuit.core.camera import Camera
from pb_pursuit.sim2real.tag_localizer import TagLocalizer, look_at, tello_camera_matrix, vertical_fov

TARGET = np.array([1.5, 0.3, 0.1])
K = tello_camera_matrix()


@pytest.fixture(scope="module")
def frames():
    """(gray image, cam_to_world, distance) from three viewpoints 1, 2 and 3 m away, and one with no box."""
    out = []
    with Simulator(n_drones=1) as sim:
        sim.reset([[-1.5, -1.5, 1.0]], target=TARGET)
        for distance, side, height in [(1.0, 0.0, 0.6), (2.0, 0.4, 0.8), (3.0, -0.6, 0.5), (2.0, 0.0, -0.05)]:
            eye = TARGET + np.array([-distance, side, height])
            look = TARGET if height > 0 else TARGET + np.array([0.0, 3.0, 1.5])  # the last looks away
            camera = Camera(eye=tuple(eye), target=tuple(look), fov=vertical_fov(K, 720), width=960, height=720)
            gray = (sim.render(camera) @ [0.299, 0.587, 0.114]).astype(np.uint8)
            out.append((gray, look_at(eye, look), distance))
    return out


def test_the_intrinsics_of_the_tello_camera():
    assert K[0, 2] == 480 and K[1, 2] == 360 and K[0, 0] == K[1, 1]
    diagonal = 2 * np.degrees(np.arctan(np.hypot(480, 360) / K[0, 0]))
    assert diagonal == pytest.approx(82.6)


def test_the_box_centre_within_a_few_centimetres_at_one_to_three_metres(frames):
    localizer = TagLocalizer(K, tag_size=0.16)
    for gray, pose, distance in frames[:3]:
        centre = localizer.locate(gray, pose)
        assert centre is not None, f"no tag seen at {distance} m"
        assert np.linalg.norm(centre - TARGET) < 0.04, (distance, centre)
        assert localizer.last_detection_s > 0
    assert np.linalg.norm(localizer.fused() - TARGET) < 0.03


def test_no_box_in_view_gives_none_and_an_outlier_is_dropped(frames):
    localizer = TagLocalizer(K, tag_size=0.16, outlier_m=0.1)
    assert localizer.locate(frames[3][0], frames[3][1]) is None and localizer.fused() is None
    for gray, pose, _ in frames[:3]:
        localizer.locate(gray, pose)
    localizer.estimates.append(TARGET + np.array([1.0, 0.0, 0.0]))  # a wrong pose of the camera, say
    assert np.linalg.norm(localizer.fused() - TARGET) < 0.03


def test_undistortion_with_zero_coefficients_changes_nothing(frames):
    plain = TagLocalizer(K, tag_size=0.16).locate(frames[0][0], frames[0][1])
    undistorted = TagLocalizer(K, tag_size=0.16, dist_coeffs=np.zeros(5)).locate(frames[0][0], frames[0][1])
    np.testing.assert_allclose(plain, undistorted, atol=1e-3)


def test_bad_inputs_are_refused(frames):
    localizer = TagLocalizer(K, tag_size=0.16)
    with pytest.raises(ValueError, match="grayscale"):
        localizer.locate(np.zeros((720, 960, 3), np.uint8), frames[0][1])
    with pytest.raises(ValueError, match="cam_to_world"):
        localizer.locate(frames[0][0], np.eye(3))
    with pytest.raises(ValueError, match="tag_size"):
        TagLocalizer(K, tag_size=0)


def test_bench_tags_reports_detection_time_and_error(tmp_path):
    import json
    import subprocess
    import sys

    # as a user runs it, in a process of its own
    out = tmp_path / "tags.json"
    done = subprocess.run([sys.executable, "-m", "pb_pursuit.cli", "bench", "--tags", "--json", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = json.loads(out.read_text())["per_distance"]
    assert [r["distance_m"] for r in rows] == [1.0, 2.0, 3.0]
    assert all(r["detect_ms"] > 0 and r["error_m"] is not None and r["error_m"] < 0.1 for r in rows)
