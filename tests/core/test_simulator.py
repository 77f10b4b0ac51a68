"""The Simulator in DIRECT mode: hover, free fall, step responses, motors, drag, downwash, ground effect."""
import math

import numpy as np
import pybullet as p
import pytest
from conftest import fly

from pb_pursuit.core.params import GRAVITY

HOVER_AT_1M = [[0.0, 0.0, 1.0]]


def test_reset_starts_motors_at_hover_rpm(make_sim, tello):
    sim = make_sim(2)
    state = sim.reset([[0, 0, 1], [1, 0, 1]], yaws=[0.0, 1.0])
    assert state.rpm == pytest.approx(np.full((2, 4), tello.hover_rpm))
    assert state.rpy[1, 2] == pytest.approx(1.0) and state.t == 0.0


def test_hover_holds_one_metre_for_ten_seconds(make_sim, tello):
    sim = make_sim(1, physics="full")
    sim.reset(HOVER_AT_1M)
    states = fly(sim, [0, 0, 0, 0], 10.0)
    pos = np.array([s.pos[0] for s in states])
    assert states[-1].t == pytest.approx(10.0)
    assert np.max(np.abs(pos - HOVER_AT_1M[0])) < 0.02
    assert states[-1].rpm == pytest.approx(np.full((1, 4), tello.hover_rpm), rel=1e-3)


def test_free_fall_at_g_with_motors_off(make_sim):
    sim = make_sim(1, physics="pyb")
    sim.reset([[0.0, 0.0, 2.8]])
    for _ in range(12):  # 0.25 s: the motors spin down (tau = 30 ms)
        sim.step_rpm(np.zeros((1, 4)))
    v0, t0 = sim.state.vel[0, 2], sim.state.t
    for _ in range(12):
        sim.step_rpm(np.zeros((1, 4)))
    accel = (sim.state.vel[0, 2] - v0) / (sim.state.t - t0)
    assert accel == pytest.approx(-GRAVITY, rel=2e-3)


def test_cut_motors_drop_a_drone_and_armed_again_it_climbs_from_a_fresh_controller(make_sim):
    sim = make_sim(2, physics="full")
    sim.reset([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    sim.cut_motors(np.array([True, False]))
    states = fly(sim, [[0, 0, 0, 0]] * 2, 2.0)  # long enough for its integrators to wind up against stopped motors
    assert states[-1].pos[0, 2] < 0.1 and states[-1].pos[1, 2] == pytest.approx(1.0, abs=0.02)
    sim.arm_motors(np.array([True, False]))
    states = fly(sim, [[0, 0, 0.5, 0], [0, 0, 0, 0]], 2.0)
    assert states[-1].pos[0, 2] > 0.6  # climbing at its command, not fighting its wound-up memory
    with pytest.raises(ValueError, match="boolean mask of shape"):
        sim.arm_motors([1, 0])


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_velocity_step_response(make_sim, axis):
    sim = make_sim(1, physics="full")
    sim.reset([[0.0, 0.0, 1.0]])
    cmd = np.zeros(4)
    cmd[axis] = 0.8
    states = fly(sim, cmd, 2.5)
    v = np.array([s.vel[0, axis] for s in states])
    t = np.array([s.t for s in states])
    assert v[-1] == pytest.approx(0.8, rel=0.03)
    assert v.max() < 0.8 * 1.10  # no wild overshoot
    rise = t[np.argmax(v > 0.63 * 0.8)]
    assert 0.1 < rise < 0.6  # first-order-like, a few tenths of a second
    others = np.array([s.vel[0, [a for a in range(3) if a != axis]] for s in states])
    assert np.max(np.abs(others)) < 0.05


def test_velocity_command_is_clipped_at_vmax(make_sim, tello):
    slow = tello.replace(vmax=0.5)
    sim = make_sim(2, params=[tello, slow])
    sim.reset([[-2, -1, 1], [-2, 1, 1]])
    states = fly(sim, [[3, 0, 0, 0], [3, 0, 0, 0]], 3.0)
    assert states[-1].vel[0, 0] == pytest.approx(tello.vmax, rel=0.03)
    assert states[-1].vel[1, 0] == pytest.approx(0.5, rel=0.03)


def test_yaw_rate_step_and_body_frame_rotates_with_yaw(make_sim):
    sim = make_sim(1)
    sim.reset([[0.0, 0.0, 1.0]])
    states = fly(sim, [0, 0, 0, 1.0], 2.0)
    rate = np.array([s.ang_vel[0, 2] for s in states])
    assert rate[-1] == pytest.approx(1.0, rel=0.03) and rate.max() < 1.1
    sim.reset([[0.0, 0.0, 1.0]], yaws=[math.pi / 2])
    states = fly(sim, [0.8, 0, 0, 0], 2.5)  # body forward = world +y
    assert states[-1].vel[0] == pytest.approx([0.0, 0.8, 0.0], abs=0.03)
    sim.reset([[0.0, 0.0, 1.0]], yaws=[math.pi / 2])
    states = fly(sim, [0, 0.8, 0, 0], 2.5)  # body left = world -x
    assert states[-1].vel[0] == pytest.approx([-0.8, 0.0, 0.0], abs=0.03)


def test_motor_lag_is_visible(make_sim, tello):
    sim = make_sim(1, physics="pyb")
    sim.reset([[0.0, 0.0, 1.0]])
    target = 1.2 * tello.hover_rpm
    sim.step_rpm(np.full((1, 4), target))
    expected = target + (tello.hover_rpm - target) * math.exp(-(1 / 48) / tello.motor_tau)
    assert sim.state.rpm[0] == pytest.approx(np.full(4, expected), rel=1e-9)
    assert sim.state.rpm[0, 0] < target - 0.3 * (target - tello.hover_rpm)


@pytest.mark.parametrize("physics, slows", [("pyb", False), ("drag", True), ("full", True)])
def test_drag_slows_a_coasting_drone_and_pyb_does_not(make_sim, tello, physics, slows):
    sim = make_sim(1, physics=physics)
    sim.reset([[-1.5, 0.0, 1.5]], velocities=[[1.0, 0.0, 0.0]])
    for _ in range(48):
        sim.step_rpm(np.full((1, 4), tello.hover_rpm))
    vx = sim.state.vel[0, 0]
    if slows:
        assert vx < 0.99
    else:
        assert vx == pytest.approx(1.0, abs=1e-6)  # PyBullet's own damping is zeroed


def _steady_rpm(sim, seconds=4.0):
    states = fly(sim, np.zeros((sim.n_drones, 4)), seconds)
    return np.mean([s.rpm.mean(axis=1) for s in states[-48:]], axis=0)


def test_downwash_needs_more_thrust_below_and_almost_none_to_the_side(make_sim, tello):
    sim = make_sim(2, physics="downwash")
    sim.reset([[0.0, 0.0, 1.0], [0.0, 0.0, 1.5]])
    below = _steady_rpm(sim)
    assert below[0] > 1.02 * tello.hover_rpm  # the lower drone works against the wake
    assert below[1] == pytest.approx(tello.hover_rpm, rel=1e-4)
    sim.reset([[0.0, 0.0, 1.0], [1.0, 0.0, 1.5]])
    aside = _steady_rpm(sim)
    assert aside[0] == pytest.approx(tello.hover_rpm, rel=1e-4)


def test_ground_effect_near_the_floor_and_none_at_one_metre(make_sim, tello):
    sim = make_sim(1, physics="ground")
    sim.reset([[0.0, 0.0, 0.08]])
    assert _steady_rpm(sim)[0] < (1 - 0.002) * tello.hover_rpm
    sim.reset([[0.0, 0.0, 1.0]])
    assert _steady_rpm(sim)[0] == pytest.approx(tello.hover_rpm, rel=1e-5)


def test_ground_effect_height_comes_from_a_ray_not_world_z(make_sim, tello):
    sim = make_sim(1, physics="ground")
    sim.reset([[0.0, 0.0, 0.75]], target=[0.0, 0.0, 0.55])  # 10 cm above the box top, 75 cm above the floor
    assert _steady_rpm(sim)[0] < (1 - 0.002) * tello.hover_rpm
    sim.reset([[1.0, 0.0, 0.75]])  # beside the box: nothing below within range
    assert _steady_rpm(sim)[0] == pytest.approx(tello.hover_rpm, rel=1e-5)


def test_contacts_report_walls_floor_ceiling_target_and_drones(make_sim):
    sim = make_sim(3)
    sim.reset([[2.2, 0.0, 1.0], [-1.0, 0.0, 2.8], [0.0, 0.0, 0.3]], target=[-1.0, -1.5, 1.0])
    seen = set()
    for _ in range(96):
        sim.step([[1, 0, 0, 0], [0, 0, 1, 0], [0, 0, -1, 0]])
        seen.update(sim.contacts)
    assert {(0, "wall"), (1, "ceiling"), (2, "floor")} <= seen
    sim.reset([[-0.4, 0.0, 1.0], [0.4, 0.0, 1.0], [-1.0, -1.0, 1.0]])
    seen = set()
    for _ in range(96):
        sim.step([[1, 0, 0, 0], [-1, 0, 0, 0], [0, -1, 0, 0]])
        seen.update(sim.contacts)
    assert (0, 1) in seen and (2, "target") in seen
    assert not any(pair[0] == 2 and pair[1] in (0, 1) for pair in seen)


def test_contacts_are_empty_in_free_flight(make_sim):
    sim = make_sim(2)
    sim.reset([[0, 0, 1], [1, 0, 1]])
    fly(sim, np.zeros((2, 4)), 0.5)
    assert sim.contacts == []


def test_same_inputs_same_trajectory_bit_for_bit(make_sim):
    runs = []
    for _ in range(2):
        sim = make_sim(3, seed=7)
        sim.reset([[0, 0, 1], [0.1, 0.05, 1.4], [-1, 0.5, 0.1]], yaws=[0.1, 0.2, 0.3])
        cmds = np.random.default_rng(3).uniform(-1, 1, size=(60, 3, 4))
        for cmd in cmds:
            sim.step(cmd)
        runs.append(sim.state)
    for field in ("pos", "vel", "quat", "ang_vel", "rpm"):
        assert np.array_equal(getattr(runs[0], field), getattr(runs[1], field))


def test_heavier_drone_needs_more_rpm(make_sim, tello):
    heavy = tello.replace(mass=1.2 * tello.mass)
    sim = make_sim(2, params=[tello, heavy])
    sim.reset([[-1, 0, 1], [1, 0, 1]])
    rpm = _steady_rpm(sim, 2.0)
    assert rpm[1] / rpm[0] == pytest.approx(math.sqrt(1.2), rel=1e-3)
    assert p.getDynamicsInfo(sim.drone_ids[1], -1, physicsClientId=sim.client)[0] == pytest.approx(heavy.mass)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_command_raises_and_steps_nothing(make_sim, bad):
    sim = make_sim(2)
    sim.reset([[0, 0, 1], [1, 0, 1]])
    before = sim.state
    cmd = np.zeros((2, 4))
    cmd[1, 2] = bad
    with pytest.raises(ValueError, match="vel_cmd"):
        sim.step(cmd)
    with pytest.raises(ValueError, match="rpm"):
        sim.step_rpm(np.full((2, 4), bad))
    after = sim.state
    assert after.t == before.t and np.array_equal(after.pos, before.pos)


def test_bad_shapes_and_ranges_raise(make_sim, tello):
    sim = make_sim(2)
    with pytest.raises(ValueError, match=r"vel_cmd must have shape \(2, 4\)"):
        sim.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="rpm must lie in"):
        sim.step_rpm(np.full((2, 4), -1.0))
    with pytest.raises(ValueError, match="rpm must lie in"):
        sim.step_rpm(np.full((2, 4), tello.max_rpm + 1))
    with pytest.raises(ValueError, match="collider inside the room"):
        sim.reset([[0, 0, 1], [9, 0, 1]])
    with pytest.raises(ValueError, match="yaws"):
        sim.reset([[0, 0, 1], [1, 0, 1]], yaws=[0.0])
    with pytest.raises(ValueError, match="vel_cmd must be a numeric"):
        sim.step([["a", "b", "c", "d"]] * 2)
    assert sim.state.t == 0.0


@pytest.mark.parametrize("kwargs, match", [
    ({"n_drones": 0}, "n_drones"),
    ({"n_drones": 1, "physics": "wind"}, "physics"),
    ({"n_drones": 1, "pyb_hz": 240, "ctrl_hz": 50}, "multiple"),
    ({"n_drones": 1, "ctrl_hz": 0}, "ctrl_hz"),
    ({"n_drones": 2, "params": []}, "params"),
    ({"n_drones": 2, "colors": [(1, 1, 1, 1)]}, "colors"),
])
def test_bad_construction_raises(kwargs, match):
    from pb_pursuit import Simulator

    with pytest.raises(ValueError, match=match):
        Simulator(**kwargs)


def test_a_drone_cannot_be_reset_with_its_collider_in_the_floor_or_a_wall(make_sim, tello):
    sim = make_sim(1)
    half_x, _, half_z = tello.collider_half_extents
    with pytest.raises(ValueError, match="collider inside the room"):
        sim.reset([[0.0, 0.0, half_z / 2]])  # half in the floor
    near_wall = 2.5 - half_x - 0.01
    sim.reset([[near_wall, 0.0, 1.0]], yaws=[0.0])  # square to the wall, it fits
    with pytest.raises(ValueError, match="collider inside the room"):
        sim.reset([[near_wall, 0.0, 1.0]], yaws=[np.pi / 4])  # turned 45 degrees, a corner is in the wall
    assert sim.state.pos[0] == pytest.approx([near_wall, 0.0, 1.0])  # the refused reset changed nothing


@pytest.mark.parametrize("n", [5, 9, 16])
def test_default_placements_never_overlap(make_sim, n):
    sim = make_sim(n)
    pos = sim.state.pos
    gaps = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(n) * 9
    assert gaps.min() >= 0.5 - 1e-9
    sim.step(np.zeros((n, 4)))
    assert not [c for c in sim.contacts if isinstance(c[1], int)]
