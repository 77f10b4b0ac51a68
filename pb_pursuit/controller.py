"""The Tello-like onboard velocity controller, one drone per call (the kernel loops over drones).

A Tello flown through its SDK's ``rc`` command takes stick values for vx, vy, vz (yaw frame) and a yaw rate;
its firmware tracks them with a first-order-like response of a few tenths of a second. This stand-in is a
cascade with explicit, calibratable parameters (columns of `pb_pursuit.params.TelloParams`):

    velocity error (world)  --PI, 1/vel_tau + vel_ki/s-->  desired acceleration, |a_xy| <= g tan(max_tilt)
    m (a + g e_z)           -->  collective thrust along the current body z, desired thrust axis
    attitude error (Lee et al. 2010, SO(3))  --att_gain-->  desired body rates (+ commanded yaw rate)
    body-rate error         --rate_gain_rp, rate_gain_yaw, times inertia-->  body torques
    inverse mixer           -->  per-motor thrusts, clipped to [0, kf max_rpm^2]  -->  rpm commands
"""
import math

import numba

from pb_pursuit.params import COLUMNS

# numba freezes these module constants into the compiled (and cached) code.
MASS, IXX, IYY, IZZ = COLUMNS["mass"], COLUMNS["ixx"], COLUMNS["iyy"], COLUMNS["izz"]
KF, MAX_RPM = COLUMNS["kf"], COLUMNS["max_rpm"]
VMAX, YAW_RATE_MAX = COLUMNS["vmax"], COLUMNS["yaw_rate_max"]
VEL_TAU_XY, VEL_TAU_Z, VEL_KI = COLUMNS["vel_tau_xy"], COLUMNS["vel_tau_z"], COLUMNS["vel_ki"]
MAX_TILT, ATT_GAIN = COLUMNS["max_tilt"], COLUMNS["att_gain"]
RATE_GAIN_RP, RATE_GAIN_YAW = COLUMNS["rate_gain_rp"], COLUMNS["rate_gain_yaw"]
MIXER_INV0 = COLUMNS["mixer_inv0"]

# Smallest collective thrust the controller asks for, as a fraction of the weight: it keeps attitude authority
# while the drone is commanded down fast (a Tello never cuts its motors in flight).
MIN_THRUST_FRACTION = 0.2


@numba.njit(cache=True)
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@numba.njit(cache=True)
def velocity_controller(p, rot, vel, omega_body, cmd, integral, dt, gravity, rpm_cmd):
    """Write the rpm commands (4,) for one drone tracking ``cmd`` = [vx, vy, vz, yaw_rate] (yaw frame, FLU).

    ``p`` is the drone's parameter row, ``rot`` its body-to-world rotation (3, 3), ``vel`` its world velocity,
    ``omega_body`` its body rates; ``integral`` (3,) is the velocity loop's integrator, updated in place.
    Commands beyond vmax (per axis) or yaw_rate_max are clipped, as the Tello clips stick values.
    """
    vmax = p[VMAX]
    vx, vy, vz = _clip(cmd[0], -vmax, vmax), _clip(cmd[1], -vmax, vmax), _clip(cmd[2], -vmax, vmax)
    yaw_rate = _clip(cmd[3], -p[YAW_RATE_MAX], p[YAW_RATE_MAX])
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    cy, sy = math.cos(yaw), math.sin(yaw)
    ref0, ref1, ref2 = cy * vx - sy * vy, sy * vx + cy * vy, vz

    a_max = gravity * math.tan(p[MAX_TILT])
    i_max = a_max / p[VEL_KI] if p[VEL_KI] > 0 else 0.0
    e0, e1, e2 = ref0 - vel[0], ref1 - vel[1], ref2 - vel[2]
    integral[0] = _clip(integral[0] + e0 * dt, -i_max, i_max)
    integral[1] = _clip(integral[1] + e1 * dt, -i_max, i_max)
    integral[2] = _clip(integral[2] + e2 * dt, -i_max, i_max)
    a0 = e0 / p[VEL_TAU_XY] + p[VEL_KI] * integral[0]
    a1 = e1 / p[VEL_TAU_XY] + p[VEL_KI] * integral[1]
    a2 = e2 / p[VEL_TAU_Z] + p[VEL_KI] * integral[2]
    a_xy = math.sqrt(a0 * a0 + a1 * a1)
    if a_xy > a_max:
        a0 *= a_max / a_xy
        a1 *= a_max / a_xy

    m = p[MASS]
    f0, f1, f2 = m * a0, m * a1, max(m * (a2 + gravity), MIN_THRUST_FRACTION * m * gravity)
    f_max = p[KF] * p[MAX_RPM] ** 2
    thrust = _clip(f0 * rot[0, 2] + f1 * rot[1, 2] + f2 * rot[2, 2], 0.0, 4.0 * f_max)

    # Desired attitude: thrust axis along f, heading kept (the yaw loop is rate-only, like the Tello's stick).
    norm = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    b30, b31, b32 = f0 / norm, f1 / norm, f2 / norm
    b20, b21, b22 = -b32 * sy, b32 * cy, b30 * sy - b31 * cy  # b3 x (cos yaw, sin yaw, 0)
    n2 = math.sqrt(b20 * b20 + b21 * b21 + b22 * b22)
    b20, b21, b22 = b20 / n2, b21 / n2, b22 / n2
    b10, b11, b12 = b21 * b32 - b22 * b31, b22 * b30 - b20 * b32, b20 * b31 - b21 * b30
    # e_R = 0.5 vee(R_des^T R - R^T R_des), with R_des = [b1 b2 b3] and R = [r1 r2 r3] by columns
    e_r0 = 0.5 * (b30 * rot[0, 1] + b31 * rot[1, 1] + b32 * rot[2, 1] - rot[0, 2] * b20 - rot[1, 2] * b21 - rot[2, 2] * b22)
    e_r1 = 0.5 * (b10 * rot[0, 2] + b11 * rot[1, 2] + b12 * rot[2, 2] - rot[0, 0] * b30 - rot[1, 0] * b31 - rot[2, 0] * b32)
    e_r2 = 0.5 * (b20 * rot[0, 0] + b21 * rot[1, 0] + b22 * rot[2, 0] - rot[0, 1] * b10 - rot[1, 1] * b11 - rot[2, 1] * b12)

    w0, w1, w2 = omega_body[0], omega_body[1], omega_body[2]
    wd0, wd1, wd2 = -p[ATT_GAIN] * e_r0, -p[ATT_GAIN] * e_r1, -p[ATT_GAIN] * e_r2 + yaw_rate
    j0, j1, j2 = p[IXX], p[IYY], p[IZZ]
    # rate loop plus the gyroscopic term w x J w
    t0 = j0 * p[RATE_GAIN_RP] * (wd0 - w0) + (w1 * j2 * w2 - w2 * j1 * w1)
    t1 = j1 * p[RATE_GAIN_RP] * (wd1 - w1) + (w2 * j0 * w0 - w0 * j2 * w2)
    t2 = j2 * p[RATE_GAIN_YAW] * (wd2 - w2) + (w0 * j1 * w1 - w1 * j0 * w0)

    for k in range(4):
        base = MIXER_INV0 + 4 * k
        f = p[base] * thrust + p[base + 1] * t0 + p[base + 2] * t1 + p[base + 3] * t2
        rpm_cmd[k] = math.sqrt(_clip(f, 0.0, f_max) / p[KF])
