"""The Tello-like onboard velocity controller, one drone per call (the kernel loops over drones).

A Tello flown through its SDK's ``rc`` command takes stick values for vx, vy, vz (yaw frame) and a yaw rate;
its firmware tracks them with a first-order-like response of a few tenths of a second. This stand-in makes that
response its parameters: on each axis the velocity follows a first-order reference model with static gain
``vel_gain_*`` and time constant ``vel_tau_*`` (xy, z, yaw), the numbers `pb-pursuit calibrate` fits from
flight logs, and a fast cascade tracks the reference (all columns of `pb_pursuit.core.params.TelloParams`):

    command, clipped  --K / (tau s + 1)-->  reference v_ref (world), r_ref (yaw rate); a_ref = dv_ref/dt
    a_ref + vel_track_gain (v_ref - v) + vel_ki int (v_ref - v)  -->  desired acceleration, |a_xy| <= g tan(max_tilt)
    m (a + g e_z)           -->  collective thrust along the current body z, desired thrust axis
    attitude error (Lee et al. 2010, SO(3))  --att_gain-->  desired body rates (+ r_ref)
    body-rate error         --rate_gain_rp, rate_gain_yaw, times inertia (+ dr_ref/dt)-->  body torques
    inverse mixer           -->  per-motor thrusts, clipped to [0, kf max_rpm^2]  -->  rpm commands

Why a reference model: a plain velocity loop a = (K v_cmd - v) / tau behind the attitude and motor lags gives a
second-order response, 1 / (tau tau_in s^2 + tau s + 1) for an inner lag tau_in. With the acceleration
feed-forward a_ref, the tracking loop's closed loop is (s + k) / (tau_in s^2 + s + k): unit gain and no mean
delay, so the response keeps the reference model's gain and mean delay (tau) and the parameters mean what they
say. The attitude loop's lag still shapes the start of each step, so a first-order-plus-dead-time fit of the
simulated response sees a shorter tau and some dead time (the README gives the figures and the test that
measures them); `pb-pursuit calibrate` accounts for exactly this by flying the logged commands in the simulator
(`pb_pursuit.sysid.calibrate`).
"""
import math

import numba

from pb_pursuit.core.params import COLUMNS

# numba freezes these module constants into the compiled (and cached) code.
MASS, IXX, IYY, IZZ = COLUMNS["mass"], COLUMNS["ixx"], COLUMNS["iyy"], COLUMNS["izz"]
KF, MAX_RPM = COLUMNS["kf"], COLUMNS["max_rpm"]
VMAX, YAW_RATE_MAX = COLUMNS["vmax"], COLUMNS["yaw_rate_max"]
VEL_GAIN_XY, VEL_GAIN_Z, VEL_GAIN_YAW = COLUMNS["vel_gain_xy"], COLUMNS["vel_gain_z"], COLUMNS["vel_gain_yaw"]
VEL_TAU_XY, VEL_TAU_Z, VEL_TAU_YAW = COLUMNS["vel_tau_xy"], COLUMNS["vel_tau_z"], COLUMNS["vel_tau_yaw"]
VEL_TRACK_GAIN, VEL_KI = COLUMNS["vel_track_gain"], COLUMNS["vel_ki"]
MAX_TILT, ATT_GAIN = COLUMNS["max_tilt"], COLUMNS["att_gain"]
RATE_GAIN_RP, RATE_GAIN_YAW = COLUMNS["rate_gain_rp"], COLUMNS["rate_gain_yaw"]
MIXER_INV0 = COLUMNS["mixer_inv0"]

# Smallest collective thrust the controller asks for, as a fraction of the weight: it keeps attitude authority
# while the drone is commanded down fast (a Tello never cuts its motors in flight).
MIN_THRUST_FRACTION = 0.2

# The controller's memory per drone (the simulator zeroes it on reset): the velocity-loop integrator (world,
# 3), the reference model (world velocity, 3; yaw rate, 1) and a flag set once the reference has been started
# from the drone's actual motion, so that a drone reset with a velocity does not brake towards zero first.
INTEGRAL, REF_VEL, REF_YAW_RATE, STARTED = 0, 3, 6, 7
MEMORY_WIDTH = 8


@numba.njit(cache=True)
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@numba.njit(cache=True, inline="always")
def _advance_reference(p, memory, vx, vy, vz, yaw_rate, cy, sy, a_max, dt):
    """One step of the first-order reference model (exactly discretised) towards the commanded velocity,
    rotated from the yaw frame to the world; its horizontal acceleration is held within the tilt limit
    ``a_max``. Updates the reference in ``memory``; returns its acceleration (world, 3) and yaw acceleration."""
    k_xy, k_z = p[VEL_GAIN_XY], p[VEL_GAIN_Z]
    alpha_xy = (1.0 - math.exp(-dt / p[VEL_TAU_XY])) / dt
    alpha_z = (1.0 - math.exp(-dt / p[VEL_TAU_Z])) / dt
    alpha_yaw = (1.0 - math.exp(-dt / p[VEL_TAU_YAW])) / dt
    ar0 = alpha_xy * (k_xy * (cy * vx - sy * vy) - memory[REF_VEL])
    ar1 = alpha_xy * (k_xy * (sy * vx + cy * vy) - memory[REF_VEL + 1])
    ar2 = alpha_z * (k_z * vz - memory[REF_VEL + 2])
    ar_xy = math.sqrt(ar0 * ar0 + ar1 * ar1)
    if ar_xy > a_max:
        ar0 *= a_max / ar_xy
        ar1 *= a_max / ar_xy
    yaw_accel = alpha_yaw * (p[VEL_GAIN_YAW] * yaw_rate - memory[REF_YAW_RATE])
    memory[REF_VEL] += ar0 * dt
    memory[REF_VEL + 1] += ar1 * dt
    memory[REF_VEL + 2] += ar2 * dt
    memory[REF_YAW_RATE] += yaw_accel * dt
    return ar0, ar1, ar2, yaw_accel


@numba.njit(cache=True, inline="always")
def _attitude_error(rot, f0, f1, f2, cy, sy):
    """The SO(3) attitude error e_R (Lee et al. 2010) between ``rot`` and the desired attitude: thrust axis
    along the force (f0, f1, f2), heading (cos yaw, sin yaw) kept (the yaw loop is rate-only, like the
    Tello's stick)."""
    norm = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    b30, b31, b32 = f0 / norm, f1 / norm, f2 / norm
    b20, b21, b22 = -b32 * sy, b32 * cy, b30 * sy - b31 * cy  # b3 x (cos yaw, sin yaw, 0)
    n2 = math.sqrt(b20 * b20 + b21 * b21 + b22 * b22)
    b20, b21, b22 = b20 / n2, b21 / n2, b22 / n2
    b10, b11, b12 = b21 * b32 - b22 * b31, b22 * b30 - b20 * b32, b20 * b31 - b21 * b30
    # e_R = 0.5 vee(R_des^T R - R^T R_des), with R_des = [b1 b2 b3] and R = [r1 r2 r3] by columns
    e_r0 = 0.5 * (b30 * rot[0, 1] + b31 * rot[1, 1] + b32 * rot[2, 1]
                  - rot[0, 2] * b20 - rot[1, 2] * b21 - rot[2, 2] * b22)
    e_r1 = 0.5 * (b10 * rot[0, 2] + b11 * rot[1, 2] + b12 * rot[2, 2]
                  - rot[0, 0] * b30 - rot[1, 0] * b31 - rot[2, 0] * b32)
    e_r2 = 0.5 * (b20 * rot[0, 0] + b21 * rot[1, 0] + b22 * rot[2, 0]
                  - rot[0, 1] * b10 - rot[1, 1] * b11 - rot[2, 1] * b12)
    return e_r0, e_r1, e_r2


@numba.njit(cache=True)
def velocity_controller(p, rot, vel, omega_body, cmd, memory, dt, gravity, rpm_cmd):
    """Write the rpm commands (4,) for one drone tracking ``cmd`` = [vx, vy, vz, yaw_rate] (yaw frame, FLU).

    ``p`` is the drone's parameter row, ``rot`` its body-to-world rotation (3, 3), ``vel`` its world velocity,
    ``omega_body`` its body rates; ``memory`` (MEMORY_WIDTH,) holds the integrator and the reference model and is
    updated in place. Commands beyond vmax (per axis) or yaw_rate_max are clipped, as the Tello clips stick
    values, before the static gains scale them.
    """
    vmax = p[VMAX]
    vx, vy, vz = _clip(cmd[0], -vmax, vmax), _clip(cmd[1], -vmax, vmax), _clip(cmd[2], -vmax, vmax)
    yaw_rate = _clip(cmd[3], -p[YAW_RATE_MAX], p[YAW_RATE_MAX])
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    cy, sy = math.cos(yaw), math.sin(yaw)
    if memory[STARTED] == 0.0:
        memory[REF_VEL], memory[REF_VEL + 1], memory[REF_VEL + 2] = vel[0], vel[1], vel[2]
        memory[REF_YAW_RATE] = omega_body[2]
        memory[STARTED] = 1.0

    a_max = gravity * math.tan(p[MAX_TILT])
    ar0, ar1, ar2, yaw_accel = _advance_reference(p, memory, vx, vy, vz, yaw_rate, cy, sy, a_max, dt)

    i_max = a_max / p[VEL_KI] if p[VEL_KI] > 0 else 0.0
    e0, e1, e2 = memory[REF_VEL] - vel[0], memory[REF_VEL + 1] - vel[1], memory[REF_VEL + 2] - vel[2]
    memory[INTEGRAL] = _clip(memory[INTEGRAL] + e0 * dt, -i_max, i_max)
    memory[INTEGRAL + 1] = _clip(memory[INTEGRAL + 1] + e1 * dt, -i_max, i_max)
    memory[INTEGRAL + 2] = _clip(memory[INTEGRAL + 2] + e2 * dt, -i_max, i_max)
    k_track, k_i = p[VEL_TRACK_GAIN], p[VEL_KI]
    a0 = ar0 + k_track * e0 + k_i * memory[INTEGRAL]
    a1 = ar1 + k_track * e1 + k_i * memory[INTEGRAL + 1]
    a2 = ar2 + k_track * e2 + k_i * memory[INTEGRAL + 2]
    a_xy = math.sqrt(a0 * a0 + a1 * a1)
    if a_xy > a_max:
        a0 *= a_max / a_xy
        a1 *= a_max / a_xy

    m = p[MASS]
    f0, f1, f2 = m * a0, m * a1, max(m * (a2 + gravity), MIN_THRUST_FRACTION * m * gravity)
    f_max = p[KF] * p[MAX_RPM] ** 2
    thrust = _clip(f0 * rot[0, 2] + f1 * rot[1, 2] + f2 * rot[2, 2], 0.0, 4.0 * f_max)

    e_r0, e_r1, e_r2 = _attitude_error(rot, f0, f1, f2, cy, sy)

    w0, w1, w2 = omega_body[0], omega_body[1], omega_body[2]
    wd0, wd1, wd2 = -p[ATT_GAIN] * e_r0, -p[ATT_GAIN] * e_r1, -p[ATT_GAIN] * e_r2 + memory[REF_YAW_RATE]
    j0, j1, j2 = p[IXX], p[IYY], p[IZZ]
    # rate loop plus the gyroscopic term w x J w
    t0 = j0 * p[RATE_GAIN_RP] * (wd0 - w0) + (w1 * j2 * w2 - w2 * j1 * w1)
    t1 = j1 * p[RATE_GAIN_RP] * (wd1 - w1) + (w2 * j0 * w0 - w0 * j2 * w2)
    t2 = j2 * (p[RATE_GAIN_YAW] * (wd2 - w2) + yaw_accel) + (w0 * j1 * w1 - w1 * j0 * w0)

    for k in range(4):
        base = MIXER_INV0 + 4 * k
        f = p[base] * thrust + p[base + 1] * t0 + p[base + 2] * t1 + p[base + 3] * t2
        rpm_cmd[k] = math.sqrt(_clip(f, 0.0, f_max) / p[KF])
