"""The aerodynamic and motor models as pure functions, without PyBullet."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pb_pursuit.core.aerodynamics import downwash_force, drag_force_body, ground_effect_factor
from pb_pursuit.core.motors import motor_lag, rotor_wrench
from pb_pursuit.core.params import GRAVITY, TelloParams

T = TelloParams.from_urdf()
WEIGHT = T.mass * GRAVITY


def dw(dz, dr, thrust=WEIGHT):
    return downwash_force(dz, dr, thrust, T.prop_radius, T.prop_radius, T.downwash_coeff, T.downwash_spread)


def ge(height):
    return ground_effect_factor(height, T.prop_radius, T.ground_effect_height)


def test_downwash_half_a_metre_below_a_hovering_tello():
    share = dw(0.5, 0.0) / WEIGHT
    assert 0.03 <= share <= 0.60
    assert dw(0.5, 1.0) < 1e-9 * WEIGHT
    assert dw(-0.5, 0.0) == 0.0 and dw(0.5, 0.0, thrust=0.0) == 0.0


@settings(max_examples=300, deadline=None)
@given(dz=st.floats(1e-6, 3.0), dr=st.floats(0.0, 5.0), more=st.floats(1e-4, 1.0), apart=st.floats(1.0, 10.0))
def test_downwash_is_finite_and_never_grows_as_drones_move_apart(dz, dr, more, apart):
    """For a drone below (dz > 0); one at or above the upper rotor plane feels none (tested above)."""
    force = dw(dz, dr)
    assert math.isfinite(force) and 0.0 <= force <= 0.5 * WEIGHT * T.downwash_coeff
    assert dw(apart * dz, apart * dr) <= force + 1e-15  # along the line joining the drones
    assert dw(dz, dr + more) <= force + 1e-15  # sideways
    assert dw(dz + more, 0.0) <= dw(dz, 0.0)  # straight down


def test_downwash_grows_with_upper_thrust():
    assert dw(0.5, 0.05, thrust=2 * WEIGHT) == pytest.approx(2 * dw(0.5, 0.05))


def test_ground_effect_cheeseman_bennett():
    assert ge(0.09) >= 1.004
    assert ge(0.09) == pytest.approx(1 / (1 - (T.prop_radius / 0.36) ** 2)
                                     - 1 / (1 - (T.prop_radius / (4 * T.ground_effect_height)) ** 2) + 1)
    assert ge(1.0) == 1.0 and ge(T.ground_effect_height) == pytest.approx(1.0)
    heights = np.linspace(0.0, 0.6, 200)
    factors = np.array([ge(h) for h in heights])
    assert np.all(np.isfinite(factors)) and np.all(np.diff(factors) <= 1e-15)
    assert factors.max() < 1.4


def test_drag_opposes_motion_and_scales_with_rotor_speed():
    out = np.empty(3)
    v = np.array([1.0, -0.5, 0.2])
    slow = drag_force_body(v, 4 * T.hover_rpm, T.rotor_drag_xy, T.rotor_drag_z, 0.0, 0.0, T.air_density, out).copy()
    fast = drag_force_body(v, 8 * T.hover_rpm, T.rotor_drag_xy, T.rotor_drag_z, 0.0, 0.0, T.air_density, out).copy()
    assert np.all(slow * v < 0)
    assert fast == pytest.approx(2 * slow)
    body = drag_force_body(v, 0.0, 0.0, 0.0, T.body_drag_area_xy, T.body_drag_area_z, T.air_density, out).copy()
    assert body[0] == pytest.approx(-0.5 * T.air_density * T.body_drag_area_xy * np.linalg.norm(v) * v[0])
    assert drag_force_body(np.zeros(3), 1e5, 1.0, 1.0, 1.0, 1.0, 1.0, out) == pytest.approx(np.zeros(3))


def test_motor_lag_is_first_order():
    assert motor_lag(10000.0, 20000.0, T.motor_tau, T.motor_tau) == pytest.approx(20000 - 10000 / math.e)
    assert motor_lag(10000.0, 20000.0, T.motor_tau, 0.0) == 10000.0
    assert motor_lag(10000.0, 20000.0, T.motor_tau, 100.0) == pytest.approx(20000.0)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0.0, 0.5), min_size=4, max_size=4))
def test_rotor_wrench_equals_forces_applied_at_the_props(thrusts):
    thrusts = np.array(thrusts)
    rpm = np.sqrt(thrusts / T.kf)
    x, y = np.array(T.motor_xy).T
    out = rotor_wrench(thrusts, rpm, x, y, np.array(T.spin), T.km, np.empty(4))
    moment = sum(np.cross([x[k], y[k], T.prop_height], [0.0, 0.0, thrusts[k]]) for k in range(4))
    assert out[0] == pytest.approx(thrusts.sum())
    assert out[1:3] == pytest.approx(moment[:2], abs=1e-15)
    assert out[3] == pytest.approx(-np.sum(np.array(T.spin) * T.km * rpm**2), abs=1e-15)
