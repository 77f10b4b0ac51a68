"""Headless rendering: frames show the scene where a pinhole projection says, the envs' render modes,
PettingZoo's render results (Gymnasium's render check is in test_game.py), and `pb-pursuit view --video`."""
import json
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
from pettingzoo.test.render_test import collect_render_results

from pb_pursuit import game, pursuit_evasion_v0
from pb_pursuit.cli import main
from pb_pursuit.common.apriltag_detector import detector
from pb_pursuit.core.camera import Camera

SMALL = Camera.overlooking(width=160, height=120)
HIDDEN = [[-2.3, -2.0, 0.3], [-2.0, -2.3, 0.3]]  # below the default camera's view


def project(camera: Camera, point) -> np.ndarray:
    """Pixel (column, row) of a world point through an ideal pinhole camera with ``camera``'s pose and fov."""
    eye = np.asarray(camera.eye)
    forward = np.subtract(camera.target, eye) / np.linalg.norm(np.subtract(camera.target, eye))
    right = np.cross(forward, camera.up) / np.linalg.norm(np.cross(forward, camera.up))
    up = np.cross(right, forward)
    d = np.asarray(point, dtype=float) - eye
    focal = camera.height / 2 / np.tan(camera.fov / 2)
    return np.array([camera.width / 2 + focal * d @ right / (d @ forward),
                     camera.height / 2 - focal * d @ up / (d @ forward)])


def blob(before, after, near, radius=12):
    """Pixels (rows, cols) that changed between two frames within ``radius`` px of ``near`` (column, row)."""
    changed = np.abs(after.astype(int) - before.astype(int)).sum(axis=2) > 40
    rows, cols = np.nonzero(changed)
    keep = np.hypot(cols - near[0], rows - near[1]) < radius
    return rows[keep], cols[keep]


def test_drones_appear_where_the_projection_says_in_their_colours(make_sim):
    sim = make_sim(2)
    camera = Camera.overlooking(sim.arena)
    runner, chaser = [0.5, 0.5, 1.0], [-0.5, 1.0, 1.5]
    sim.reset(HIDDEN, target=[2.0, -2.0, 0.1])
    empty = sim.render()
    sim.reset([runner, chaser], target=[2.0, -2.0, 0.1])
    frame = sim.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    for point, colour in ((runner, "white"), (chaser, "blue")):
        expected = project(camera, point)
        rows, cols = blob(empty, frame, expected)
        assert len(rows) >= 10, f"no {colour} drone near pixel {expected}"
        assert np.hypot(cols.mean() - expected[0], rows.mean() - expected[1]) < 3.0
        r, g, b = frame[rows, cols].astype(float).mean(axis=0)
        if colour == "white":
            assert min(r, g, b) > 150 and max(r, g, b) - min(r, g, b) < 30
        else:
            assert b > r + 60 and b > g + 40
    assert np.array_equal(sim.render(), frame)  # rendering changes nothing


def test_target_box_is_red_with_its_apriltag(make_sim):
    sim = make_sim(1)
    sim.reset([HIDDEN[0]], target=[1.5, -1.0, 0.1])
    frame = sim.render()
    top = project(Camera.overlooking(sim.arena), [1.5, -1.0, 0.2])
    red = (frame[..., 0] > 120) & (frame[..., 1] < 60) & (frame[..., 2] < 60)
    rows, cols = np.nonzero(red)
    assert len(rows) >= 10 and np.hypot(cols.mean() - top[0], rows.mean() - top[1]) < 4.0
    # Close up, the side face's tag decodes: the texture is in the rendered image, not only in the PNG.
    close = Camera(eye=(1.5, -0.45, 0.1), target=(1.5, -1.0, 0.1), fov=np.radians(40), width=320, height=320)
    gray = cv2.cvtColor(sim.render(close), cv2.COLOR_RGB2GRAY)
    assert [tag.tag_id for tag in detector("tag36h11").detect(gray)] == [0]


@pytest.mark.parametrize("kwargs, match", [
    ({"eye": (0, 0, 1), "target": (0, 0, 1)}, "target"), ({"eye": (0, 0, 1), "target": (0, 0, 0)}, "up"),
    ({"eye": (0, 0, 1), "target": (1, 0, 1), "fov": 4.0}, "fov"),
    ({"eye": (0, 0, 1), "target": (1, 0, 1), "width": 0}, "width"),
    ({"eye": (0, 0, 1), "target": (1, 0, 1), "near": 2.0, "far": 1.0}, "near"),
    ({"eye": (0, np.nan, 1), "target": (1, 0, 1)}, "eye"),
])
def test_bad_cameras_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Camera(**kwargs)


def test_render_refuses_what_is_not_a_camera(make_sim):
    with pytest.raises(TypeError, match="camera"):
        make_sim(1).render(camera=(0, 0, 1))


def test_rgb_array_env_frames_follow_the_flight():
    env = pursuit_evasion_v0.parallel_env(n_chasers=2, render_mode="rgb_array", camera=SMALL)
    try:
        assert env.metadata["render_fps"] == env.config.ctrl_hz
        env.reset(seed=1)
        first = env.render()
        assert first.shape == (120, 160, 3) and first.dtype == np.uint8
        for _ in range(24):
            env.step({a: np.array([0.0, 0.0, 1.0, 0.0]) for a in env.agents})  # everyone climbs
        assert np.abs(env.render().astype(int) - first.astype(int)).sum(axis=2).max() > 60
    finally:
        env.close()


def test_render_modes_are_checked():
    with pytest.raises(ValueError, match=r"\['human', 'rgb_array'\]"):
        pursuit_evasion_v0.parallel_env(render_mode="rgb")
    with pytest.raises(TypeError, match="camera"):
        pursuit_evasion_v0.parallel_env(camera="overhead")


def test_human_mode_without_a_display_says_so(monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is for Linux, where PyBullet's GUI exits the process without one")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="DISPLAY is not set.*rgb_array"):
        pursuit_evasion_v0.parallel_env(render_mode="human")


def test_pettingzoo_render_results_are_images():
    # pettingzoo.test.render_test starts with render_mode="human", which needs a display: run its rgb_array half.
    env = pursuit_evasion_v0.env(n_chasers=2, render_mode="rgb_array", camera=SMALL, max_steps=40)
    try:
        results = collect_render_results(env)
    finally:
        env.close()
    assert len(results) == 5
    for frame in results:
        assert isinstance(frame, np.ndarray) and frame.shape == (120, 160, 3) and frame.dtype == np.uint8


def test_view_records_an_mp4_headless(tmp_path):
    video, summary = tmp_path / "runs" / "episode.mp4", tmp_path / "view.json"
    assert main(["view", "--runner", "apf", "--chasers", "pid", "--seed", "0", "--video", str(video), "--every",
                 "4", "--width", "160", "--height", "120", "--json", str(summary)]) == 0
    result = json.loads(summary.read_text())
    assert result["outcome"] in game.OUTCOMES and result["steps"] > 8
    assert result["frames"] == 1 + result["steps"] // 4
    assert sorted(p.name for p in video.parent.iterdir()) == ["episode.mp4"]  # the partial file was renamed
    capture = cv2.VideoCapture(str(video))
    fps = capture.get(cv2.CAP_PROP_FPS)
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    assert len(frames) == result["frames"] and frames[0].shape == (120, 160, 3)
    assert fps == pytest.approx(48 / 4)  # real speed
    first, last = frames[0].astype(int), frames[-1].astype(int)
    assert first.std() > 10  # a scene, not a blank frame
    assert np.abs(last - first).sum(axis=2).max() > 60  # the drones moved between the first and the last frame


def test_view_killed_mid_recording_leaves_a_temporary_that_its_next_run_removes(tmp_path):
    video = tmp_path / "episode.mp4"
    command = [sys.executable, "-m", "pb_pursuit.cli", "view", "--runner", "apf", "--chasers", "pid", "--video",
               str(video), "--scenario", "flight-geometry"]  # seconds of rendering at 320 x 240
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not list(tmp_path.glob("episode.*.tmp.mp4")) and time.monotonic() < deadline and child.poll() is None:
            time.sleep(0.05)
        assert child.poll() is None, "the episode ended before it could be killed"
    finally:
        child.kill()
        child.wait(timeout=30)
    orphans = list(tmp_path.glob("episode.*.tmp.mp4"))
    assert len(orphans) == 1 and orphans[0].name.startswith(f"episode.{child.pid}-") and not video.exists()
    assert main(["view", "--runner", "apf", "--chasers", "pid", "--video", str(video), "--max-steps", "20",
                 "--width", "64", "--height", "48"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode.mp4"]  # the stale temporary is gone


def test_view_refuses_bad_options_before_flying(tmp_path, monkeypatch, capsys, unwrapped):
    assert main(["view", "--video", str(tmp_path / "out.avi")]) == 2
    assert "must be a path ending in .mp4" in capsys.readouterr().err
    assert main(["view", "--video", str(tmp_path / "out.mp4"), "--every", "0"]) == 2
    assert "every must be an integer >= 1" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "cv2", None)  # as if OpenCV were not installed
    assert main(["view", "--video", str(tmp_path / "out.mp4")]) == 2
    assert unwrapped("pip install opencv-python-headless") in unwrapped(capsys.readouterr().err)
    assert not list(tmp_path.iterdir())
