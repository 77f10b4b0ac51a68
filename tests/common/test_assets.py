"""The shipped models: the target's AprilTag renders and decodes; a non-editable install finds its URDFs and
its shipped trained policies."""
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from pb_pursuit.common.apriltag_detector import detector

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("side", [(1, 0), (0, 1), (-1, 0), (0, -1)])
def test_target_box_shows_tag36h11_id0_on_each_side_face(make_sim, side):
    sim = make_sim(1)
    sim.reset([[-2.0, -2.0, 2.5]], target=[0.0, 0.0, 1.0])
    eye = [0.6 * side[0], 0.6 * side[1], 1.0]
    view = p.computeViewMatrix(eye, [0, 0, 1.0], [0, 0, 1], physicsClientId=sim.client)
    proj = p.computeProjectionMatrixFOV(50, 1.0, 0.05, 5.0, physicsClientId=sim.client)
    _, _, rgb, _, _ = p.getCameraImage(400, 400, view, proj, renderer=p.ER_TINY_RENDERER,
                                       physicsClientId=sim.client)
    gray = np.asarray(rgb, dtype=np.uint8).reshape(400, 400, 4)[..., :3].mean(axis=2).astype(np.uint8)
    tags = detector("tag36h11").detect(gray)
    assert [t.tag_id for t in tags] == [0]
    corners = tags[0].corners
    side_px = np.mean(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1))
    # 16 cm square seen from 0.5 m (face at 0.1 m from the centre) with a 50 deg field of view on 400 px
    expected = 0.16 / (2 * 0.5 * np.tan(np.radians(25))) * 400
    assert side_px == pytest.approx(expected, rel=0.1)


def test_non_editable_install_finds_its_urdfs(tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(ROOT)], check=True, cwd=tmp_path)
    script = textwrap.dedent("""
        import numpy as np, pb_pursuit, pb_pursuit.sim2real, pb_pursuit.training
        from pb_pursuit import Simulator, TelloParams
        from pb_pursuit.common.assets import urdf_path
        print(pb_pursuit.__file__)
        print(pb_pursuit.training.__file__)
        print(pb_pursuit.sim2real.__file__)
        print(urdf_path("tello.urdf"))
        print(urdf_path("target_box_tag36h11_0.png"))
        from pb_pursuit.policies import load
        ams = load("ams", role="runner")
        print(ams.act(np.zeros((1, ams.obs_dim))).shape, load("ams", role="chaser").n_chasers)
        with Simulator(2) as sim:
            sim.step(np.zeros((2, 4)))
            print(round(TelloParams.from_urdf().hover_rpm), sim.state.t)
    """)
    env = dict(os.environ, PYTHONPATH=str(target))
    out = subprocess.run([sys.executable, "-c", script], check=True, capture_output=True, text=True,
                         cwd=tmp_path, env=env).stdout.split("\n")
    lines = [line for line in out if line.strip()][-7:]
    assert all(line.startswith(str(target)) for line in lines[:5]), lines
    assert lines[1].endswith("pb_pursuit/training/__init__.py") and lines[2].endswith("pb_pursuit/sim2real/__init__.py")
    assert not (target / "training").exists() and not (target / "sim2real").exists()  # nothing generic installed
    assert lines[5] == "(1, 4) 2"  # the shipped AMS policies load by name from the install
    assert lines[6].split() == ["15002", str(1 / 48)]
