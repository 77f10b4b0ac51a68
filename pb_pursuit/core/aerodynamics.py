"""Aerodynamic effects as pure functions: no PyBullet, no state, callable from Python and from the kernel.

Each function is compiled with numba so that `pb_pursuit.core.kernel` can call it inside its per-substep loop at
no dispatch cost; from Python they take and return plain floats and arrays and are tested that way.
"""
import math

import numba


@numba.njit(cache=True)
def ground_effect_factor(height, prop_radius, cutoff_height):
    """Thrust multiplier for a rotor ``height`` metres above a surface (Cheeseman & Bennett 1955).

    T / T_inf = 1 / (1 - (R / 4h)^2), shifted by its value at ``cutoff_height`` so that it reaches exactly 1
    there and stays 1 above (a continuous cut-off: the shift is 0.04% for a Tello at 0.5 m). The formula is
    singular at h = R/4; below h = R/2 the factor is held at its value there (4/3 before the shift).
    """
    if not height < cutoff_height:
        return 1.0
    h = max(height, 0.5 * prop_radius)
    at_cutoff = 1.0 / (1.0 - (prop_radius / (4.0 * cutoff_height)) ** 2)
    return 1.0 / (1.0 - (prop_radius / (4.0 * h)) ** 2) - at_cutoff + 1.0


@numba.njit(cache=True)
def downwash_force(dz, dr, upper_thrust, upper_prop_radius, lower_prop_radius, coeff, spread):
    """Downward force [N] on a drone ``dz`` m below and ``dr`` m to the side of a drone producing ``upper_thrust``.

    The upper drone's four rotors act as one actuator disk of radius r0 = 2R (same area as four disks of
    radius R). Momentum theory gives its induced velocity v0 = sqrt(T / (2 rho A)). The wake is modelled as a
    turbulent round jet: a Gaussian velocity profile exp(-(dr/r)^2) whose radius grows linearly, r = r0 +
    spread * dz, with the centre-line velocity falling as r0 / r so that the jet's momentum flux is conserved.
    The lower drone loses ``coeff`` times the wake's dynamic pressure over its own rotor disks:

        F = coeff * rho * A_lower * v(dz, dr)^2 = coeff * T/2 * (A_lower/A_upper) * (r0/r)^2 * exp(-2 (dr/r)^2)

    Finite at every separation (at most coeff * T/2 just under the rotor), zero for a drone that is not below
    (dz <= 0), decreasing with dr at every height, with dz straight below, and along the line joining the
    drones as they move apart. (At a fixed sideways offset beyond 0.7 r the spreading wake reaches further
    down, as a real jet does; the force there is under e^-1 of the centre-line value.) 0.5 m under a hovering
    Tello it is 16% of the lower Tello's weight; 1 m to the side, 0 to within 1e-9.
    """
    if dz <= 0.0 or upper_thrust <= 0.0:
        return 0.0
    r0 = 2.0 * upper_prop_radius
    r = r0 + spread * dz
    area_ratio = (lower_prop_radius / upper_prop_radius) ** 2
    return coeff * 0.5 * upper_thrust * area_ratio * (r0 / r) ** 2 * math.exp(-2.0 * (dr / r) ** 2)


@numba.njit(cache=True)
def drag_force_body(v_body, rpm_sum, rotor_drag_xy, rotor_drag_z, area_xy, area_z, air_density, out):
    """Drag in the body frame [N], written to ``out`` (3,) and returned.

    Rotor drag, linear in velocity and proportional to the rotor speed sum (blade flapping and induced drag,
    Faessler et al. 2018), plus quadratic body drag 0.5 rho CdA |v| v per axis.
    """
    speed = math.sqrt(v_body[0] ** 2 + v_body[1] ** 2 + v_body[2] ** 2)
    q = 0.5 * air_density * speed
    out[0] = -(rotor_drag_xy * rpm_sum + q * area_xy) * v_body[0]
    out[1] = -(rotor_drag_xy * rpm_sum + q * area_xy) * v_body[1]
    out[2] = -(rotor_drag_z * rpm_sum + q * area_z) * v_body[2]
    return out
