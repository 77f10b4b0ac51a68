"""One physics substep for all drones, compiled: controller, motor lag, thrust, drag, downwash, ground effect.

The simulator reads the drones' states from PyBullet into one array, calls `substep` once, and applies the
resulting world-frame wrench (force at the centre of mass, torque) with two PyBullet calls per drone. Keeping
every per-drone computation in one compiled call is what lets the simulator run near the PyBullet floor.
"""
import math

import numba
import numpy as np

from pb_pursuit.common.vocabulary import PHYSICS
from pb_pursuit.core.aerodynamics import downwash_force, drag_force_body, ground_effect_factor
from pb_pursuit.core.controller import velocity_controller
from pb_pursuit.core.motors import motor_lag, rotor_wrench
from pb_pursuit.core.params import COLUMNS

DRAG, DOWNWASH, GROUND, CONTROLLER = 1, 2, 4, 8
# the kernel flags of each physics model that `pb_pursuit.common.vocabulary.PHYSICS` names
PHYSICS_FLAGS: dict[str, int] = dict(zip(PHYSICS, (0, DRAG, DOWNWASH, GROUND, DRAG | DOWNWASH | GROUND)))

# Columns of a drone's state row: position (3), quaternion xyzw (4), world velocity (3), world angular velocity (3).
POS, QUAT, VEL, ANG = 0, 3, 7, 10
STATE_WIDTH = 13

KF, KM, PROP_RADIUS, MOTOR_TAU = COLUMNS["kf"], COLUMNS["km"], COLUMNS["prop_radius"], COLUMNS["motor_tau"]
ROTOR_DRAG_XY, ROTOR_DRAG_Z = COLUMNS["rotor_drag_xy"], COLUMNS["rotor_drag_z"]
AREA_XY, AREA_Z, RHO = COLUMNS["body_drag_area_xy"], COLUMNS["body_drag_area_z"], COLUMNS["air_density"]
DW_COEFF, DW_SPREAD = COLUMNS["downwash_coeff"], COLUMNS["downwash_spread"]
GE_HEIGHT, PROP_HEIGHT = COLUMNS["ground_effect_height"], COLUMNS["prop_height"]
MOTOR_X0, MOTOR_Y0, SPIN0 = COLUMNS["motor_x0"], COLUMNS["motor_y0"], COLUMNS["spin0"]


@numba.njit(cache=True)
def quat_to_rot(q, out):
    """Body-to-world rotation matrix of the unit quaternion q = (x, y, z, w), written to ``out`` (3, 3)."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    out[0, 0], out[0, 1], out[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    out[1, 0], out[1, 1], out[1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    out[2, 0], out[2, 1], out[2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    return out


@numba.njit(cache=True)
def substep(params, state, cmd, rpm_cmd, rpm, memory, armed, ray_fraction, ray_length, flags, dt, gravity,
            wrench):
    """Advance motors and controller by ``dt`` and write each drone's world wrench [F (3), tau (3)] to ``wrench``.

    params (n, N_COLUMNS), state (n, 13), cmd (n, 4) velocity commands, rpm_cmd (n, 4) motor commands (written
    by the controller when ``flags & CONTROLLER``, else read as given), rpm (n, 4) actual speeds (updated),
    memory (n, controller.MEMORY_WIDTH) the onboard controllers' memory (updated), armed (n,) False for drones
    whose motors are cut (commanded to 0 rpm whatever the input), ray_fraction (n,) where the downward ray of length
    ray_length from each centre of mass hit the surface below (1: nothing in range). Gravity is PyBullet's; the
    wrench holds everything else.
    """
    n = state.shape[0]
    rot = np.empty((3, 3))
    omega_body = np.empty(3)
    thrusts = np.empty(4)
    body = np.empty(4)
    v_body = np.empty(3)
    drag = np.empty(3)
    total_thrust = np.empty(n)
    for i in range(n):
        p = params[i]
        quat_to_rot(state[i, QUAT:QUAT + 4], rot)
        vel = state[i, VEL:VEL + 3]
        omega_world = state[i, ANG:ANG + 3]
        for a in range(3):
            omega_body[a] = rot[0, a] * omega_world[0] + rot[1, a] * omega_world[1] + rot[2, a] * omega_world[2]
        if not armed[i]:
            rpm_cmd[i, :] = 0.0
        elif flags & CONTROLLER:
            velocity_controller(p, rot, vel, omega_body, cmd[i], memory[i], dt, gravity, rpm_cmd[i])
        ge = 1.0
        if flags & GROUND and ray_fraction[i] < 1.0:
            ge = ground_effect_factor(ray_fraction[i] * ray_length + p[PROP_HEIGHT], p[PROP_RADIUS], p[GE_HEIGHT])
        rpm_sum = 0.0
        for k in range(4):
            rpm[i, k] = motor_lag(rpm[i, k], rpm_cmd[i, k], p[MOTOR_TAU], dt)
            thrusts[k] = p[KF] * rpm[i, k] * rpm[i, k] * ge
            rpm_sum += rpm[i, k]
        rotor_wrench(thrusts, rpm[i], p[MOTOR_X0:MOTOR_X0 + 4], p[MOTOR_Y0:MOTOR_Y0 + 4], p[SPIN0:SPIN0 + 4],
                     p[KM], body)
        total_thrust[i] = body[0]
        f_body0, f_body1, f_body2 = 0.0, 0.0, body[0]
        if flags & DRAG:
            for a in range(3):
                v_body[a] = rot[0, a] * vel[0] + rot[1, a] * vel[1] + rot[2, a] * vel[2]
            drag_force_body(v_body, rpm_sum, p[ROTOR_DRAG_XY], p[ROTOR_DRAG_Z], p[AREA_XY], p[AREA_Z], p[RHO], drag)
            f_body0, f_body1, f_body2 = drag[0], drag[1], body[0] + drag[2]
        for a in range(3):
            wrench[i, a] = rot[a, 0] * f_body0 + rot[a, 1] * f_body1 + rot[a, 2] * f_body2
            wrench[i, 3 + a] = rot[a, 0] * body[1] + rot[a, 1] * body[2] + rot[a, 2] * body[3]
    if flags & DOWNWASH:
        for i in range(n):
            for j in range(n):
                if i == j:
                    continue
                dz = state[j, POS + 2] - state[i, POS + 2]
                dr = math.hypot(state[j, POS] - state[i, POS], state[j, POS + 1] - state[i, POS + 1])
                wrench[i, 2] -= downwash_force(dz, dr, total_thrust[j], params[j, PROP_RADIUS],
                                               params[i, PROP_RADIUS], params[j, DW_COEFF], params[j, DW_SPREAD])


@numba.njit(cache=True)
def yaw_readout(state, yaws):
    """Yaw (Z-Y-X, as in `attitude_readout`) of every drone, written to ``yaws`` (n,)."""
    for i in range(state.shape[0]):
        x, y, z, w = state[i, QUAT], state[i, QUAT + 1], state[i, QUAT + 2], state[i, QUAT + 3]
        yaws[i] = math.atan2(2 * (x * y + z * w), 1 - 2 * (y * y + z * z))


@numba.njit(cache=True)
def attitude_readout(state, rpy, omega_body):
    """Roll, pitch, yaw (Z-Y-X, like PyBullet's getEulerFromQuaternion) and body rates of every drone."""
    rot = np.empty((3, 3))
    for i in range(state.shape[0]):
        quat_to_rot(state[i, QUAT:QUAT + 4], rot)
        rpy[i, 0] = math.atan2(rot[2, 1], rot[2, 2])
        rpy[i, 1] = math.asin(min(1.0, max(-1.0, -rot[2, 0])))
        rpy[i, 2] = math.atan2(rot[1, 0], rot[0, 0])
        for a in range(3):
            omega_body[i, a] = (rot[0, a] * state[i, ANG] + rot[1, a] * state[i, ANG + 1]
                                + rot[2, a] * state[i, ANG + 2])
