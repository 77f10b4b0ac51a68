"""TelloParams: the URDF's numbers, read by name, and the relations the physics relies on."""
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from pb_pursuit.common.assets import urdf_path
from pb_pursuit.core.params import COLUMNS, GRAVITY, TelloParams


@pytest.fixture(scope="module")
def tello():
    return TelloParams.from_urdf()


def test_tello_numbers(tello):
    assert tello.mass == pytest.approx(0.087)
    assert (tello.ixx, tello.iyy, tello.izz) == pytest.approx((7.4e-5, 8.2e-5, 1.3e-4))
    assert sorted({abs(x) for x, _ in tello.motor_xy}) == pytest.approx([0.043])
    assert sorted({abs(y) for _, y in tello.motor_xy}) == pytest.approx([0.039])
    assert tello.arm == pytest.approx(math.hypot(0.043, 0.039))
    assert tello.prop_radius == pytest.approx(0.038)
    assert tello.collider_half_extents == pytest.approx((0.15, 0.15, 0.025))
    assert sum(tello.spin) == 0 and tello.spin[0] == tello.spin[2] != tello.spin[1] == tello.spin[3]


def test_hover_rpm_and_thrust_to_weight(tello):
    assert tello.hover_rpm == pytest.approx(math.sqrt(tello.mass * GRAVITY / (4 * tello.kf)))
    assert tello.hover_rpm == pytest.approx(15000, rel=0.01)
    assert tello.thrust_to_weight == pytest.approx(2.25, abs=0.02)


def test_parameters_are_read_by_name_not_position(tmp_path, tello):
    tree = ET.parse(urdf_path("tello.urdf"))
    props = tree.getroot().find("properties")
    params = list(props)
    for element in params:
        props.remove(element)
    for element in reversed(params):
        props.append(element)
    robot = tree.getroot()
    links = [e for e in robot if e.tag in ("link", "joint")]
    for element in links:
        robot.remove(element)
    robot.extend(reversed(links))
    shuffled = tmp_path / "tello_shuffled.urdf"
    tree.write(shuffled)
    assert TelloParams.from_urdf(shuffled) == tello


def test_missing_parameter_is_named(tmp_path):
    tree = ET.parse(urdf_path("tello.urdf"))
    props = tree.getroot().find("properties")
    props.remove(next(e for e in props if e.get("name") == "motor_tau"))
    broken = tmp_path / "broken.urdf"
    tree.write(broken)
    with pytest.raises(ValueError, match="motor_tau"):
        TelloParams.from_urdf(broken)


def test_replace_validates(tello):
    assert tello.replace(mass=0.1).mass == 0.1
    with pytest.raises(ValueError, match="mass"):
        tello.replace(mass=-1.0)
    with pytest.raises(ValueError, match="unknown"):
        tello.replace(weight=1.0)
    with pytest.raises(ValueError, match="thrust-to-weight"):
        tello.replace(mass=0.5)


def test_mixer_inverts_and_row_layout(tello):
    mixer = tello.mixer()
    hover = np.full(4, tello.mass * GRAVITY / 4)
    assert mixer @ hover == pytest.approx([tello.mass * GRAVITY, 0, 0, 0], abs=1e-12)
    row = tello.as_row()
    inv = row[COLUMNS["mixer_inv0"]:COLUMNS["mixer_inv0"] + 16].reshape(4, 4)
    assert inv @ mixer == pytest.approx(np.eye(4), abs=1e-9)
    assert row[COLUMNS["kf"]] == tello.kf and row[COLUMNS["vmax"]] == tello.vmax


def test_a_singular_motor_layout_and_a_non_xml_urdf_are_refused(tello, tmp_path):
    with pytest.raises(ValueError, match="singular mixer"):
        tello.replace(motor_xy=((0.04, 0.04), (0.04, 0.04), (-0.04, -0.04), (-0.04, -0.04)))
    bad = tmp_path / "tello.urdf"
    bad.write_text("not <xml")
    with pytest.raises(ValueError, match="is not a URDF"):
        TelloParams.from_urdf(bad)
    with pytest.raises(ValueError, match="does not exist"):
        TelloParams.from_urdf(tmp_path / "missing.urdf")
