"""First-order-plus-dead-time (FOPDT) fits of a measured response, axis by axis, on a grid of time constants
and dead times; the model's response is passed through the same differentiation as the measurement, so the
smoothing biases neither tau nor theta."""
from __future__ import annotations

import dataclasses
import logging

import numpy as np

from pb_pursuit.core.calibration import AXES, FIT_KEYS, UNITS
from pb_pursuit.sysid.measure import Response, as_measured

log = logging.getLogger(__name__)

MIN_EXCITATION = 0.05  # std of a command [m/s or rad/s] below which its axis is left out of the fit
TAU_RANGE = (0.02, 3.0)  # s, searched on a log grid
MAX_DEAD_TIME = 0.5  # s


@dataclasses.dataclass(frozen=True)
class AxisFit:
    """One axis' FOPDT fit: gain, tau [s], dead_time [s], r2 and rmse of the fit, samples used, and the fitted
    response (the model passed through the measurement's smoothing) at Response.measured_t."""

    gain: float
    tau: float
    dead_time: float
    r2: float
    rmse: float
    samples: int
    fitted: np.ndarray = dataclasses.field(repr=False, compare=False)

    def summary(self) -> dict:
        """The fit's numbers (every field but the fitted response), as the calibration YAML keeps them."""
        return {name: getattr(self, name) for name in FIT_KEYS}



def fit_fopdt(response: Response, axis: int, tau_range=TAU_RANGE, max_dead_time: float = MAX_DEAD_TIME) -> AxisFit:
    """Least-squares FOPDT fit of measured axis ``axis`` (0..3, see AXES) against its command."""
    u, y = response.cmd[:, axis], response.measured[:, axis]
    dt, m = response.dt, response.half_window
    taus = np.geomspace(tau_range[0], tau_range[1], 48)
    shifts = np.arange(0.0, max_dead_time / dt + 1e-9, 0.5)  # dead time in ticks
    best = _grid_search(u, y, dt, m, taus, shifts)
    i, j = best[1], best[2]
    fine_taus = np.geomspace(taus[max(i - 1, 0)], taus[min(i + 1, len(taus) - 1)], 21)
    fine_shifts = np.linspace(max(shifts[j] - 0.5, 0.0), shifts[j] + 0.5, 21)
    sse, i, j, gain, _, fitted = _grid_search(u, y, dt, m, fine_taus, fine_shifts)
    total = float(np.sum((y - y.mean()) ** 2))
    return AxisFit(gain=float(gain), tau=float(fine_taus[i]), dead_time=float(fine_shifts[j] * dt),
                   r2=float(1.0 - sse / total) if total > 0 else 0.0, rmse=float(np.sqrt(sse / len(y))),
                   samples=len(y), fitted=fitted)


def _grid_search(u, y, dt, m, taus, shifts):
    """(sse, tau index, shift index, gain, initial-condition weight, fitted) of the best grid cell."""
    n = len(u)
    pad = int(np.ceil(shifts.max())) + 1
    forced = _first_order(np.concatenate([np.zeros(pad), u]), dt, taus)  # unit responses, zero before the log
    forced = np.concatenate([np.zeros((len(taus), m)), forced], axis=1)  # the slope's window reaches back m
    forced = as_measured(forced, m, dt)  # sample k + pad of the log is index k + pad here
    free = as_measured(np.exp(-dt * np.arange(n) / taus[:, None]), m, dt)  # decay of a nonzero start
    whole, frac = np.floor(shifts).astype(int), shifts - np.floor(shifts)
    k = np.arange(m, n - m)
    lagged_index = pad + k[None, :] - whole[:, None]  # (shifts, samples)
    yy = float(y @ y)
    best = (np.inf,)
    for i in range(len(taus)):
        row = forced[i]
        a = (1 - frac)[:, None] * row[lagged_index] + frac[:, None] * row[lagged_index - 1]
        b = free[i]
        saa, sab, sbb = np.einsum("ij,ij->i", a, a), a @ b, b @ b
        say, sby = a @ y, b @ y
        det = saa * sbb - sab * sab
        ok = det > 1e-12 * saa * sbb
        gain = np.where(ok, (say * sbb - sby * sab) / np.where(ok, det, 1.0), say / np.maximum(saa, 1e-300))
        start = np.where(ok, (saa * sby - sab * say) / np.where(ok, det, 1.0), 0.0)
        sse = yy - gain * say - start * sby
        j = int(np.argmin(sse))
        if sse[j] < best[0]:
            best = (float(max(sse[j], 0.0)), i, j, gain[j], start[j], gain[j] * a[j] + start[j] * b)
    return best


def _first_order(u, dt, taus):
    """Unit-gain first-order responses (taus, n) to the held input u (n,), from rest: x[k+1] = a x[k] + (1-a) u[k]."""
    decay = np.exp(-dt / taus)
    x = np.zeros((len(taus), len(u)))
    for k in range(1, len(u)):
        x[:, k] = decay * x[:, k - 1] + (1 - decay) * u[k - 1]
    return x


def fit_log(response: Response) -> dict:
    """{axis: AxisFit} for every axis whose command varies enough (std >= MIN_EXCITATION); others are left out."""
    fits = {}
    for a, name in enumerate(AXES):
        spread = float(np.std(response.cmd[:, a]))
        if spread < MIN_EXCITATION:
            log.info("axis %s not excited (command std %.3f %s < %.2f): not fitted", name, spread, UNITS[name],
                     MIN_EXCITATION)
            continue
        fits[name] = fit_fopdt(response, a)
    return fits

