"""Motors: first-order lag from commanded to actual speed, and the wrench four spinning props put on the body."""
import math

import numba


@numba.njit(cache=True)
def motor_lag(rpm, rpm_cmd, tau, dt):
    """Actual speed after ``dt`` seconds of a first-order lag towards ``rpm_cmd`` (exact discretisation)."""
    return rpm_cmd + (rpm - rpm_cmd) * math.exp(-dt / tau)


@numba.njit(cache=True)
def rotor_wrench(thrusts, rpm, motor_x, motor_y, spin, km, out):
    """Body-frame [F_z, tau_x, tau_y, tau_z] of per-motor thrusts [N] at (motor_x, motor_y), written to ``out``.

    Each thrust acts along body +z at its prop; summing the forces and their moments about the centre of mass
    is exactly equivalent, for a rigid body, to applying them at the four prop links. Each prop's drag torque
    km * rpm^2 pushes the body against the prop's spin (spin = +1: counter-clockwise seen from above).
    """
    out[:] = 0.0
    for k in range(4):
        out[0] += thrusts[k]
        out[1] += motor_y[k] * thrusts[k]
        out[2] -= motor_x[k] * thrusts[k]
        out[3] -= spin[k] * km * rpm[k] * rpm[k]
    return out
