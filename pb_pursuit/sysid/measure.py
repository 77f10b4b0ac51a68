"""Measuring a flight log: its commands held on a uniform grid and the yaw-frame velocity response read off the
motion-capture poses by a centred least-squares slope (no delay), so that a fit sees what the drone did."""
from __future__ import annotations

import dataclasses
import logging

import numpy as np

from pb_pursuit.sysid.flight_log import FlightLog

log = logging.getLogger(__name__)

MIN_DURATION = 3.0  # s of log the fit needs at least
MAX_TICK_S = 0.25  # s between a log's rows (its median): a flight log comes at 4 Hz or more


@dataclasses.dataclass(frozen=True, eq=False)
class Response:
    """A log on the fit's uniform grid: t (n,) s, cmd (n, 4) held commands; measured (n - 2 m, 4) yaw-frame
    velocities and yaw rate at t[m:n-m], the samples where the centred slope of half-width m is defined."""

    t: np.ndarray
    cmd: np.ndarray
    measured: np.ndarray
    half_window: int

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def measured_t(self) -> np.ndarray:
        m = self.half_window
        return self.t[m:len(self.t) - m]



def measure_response(flight: FlightLog, dt: float | None = None, smoothing_s: float = 0.15) -> Response:
    """The log's commands and measured yaw-frame response on a uniform grid of step ``dt`` (default: the
    median tick), velocities from a centred least-squares slope over about ``smoothing_s`` seconds."""
    if len(set(flight.drone.tolist())) != 1:
        raise ValueError(f"measure_response takes one drone's log; this one holds {flight.drones} "
                         f"(select one with FlightLog.of_drone)")
    dt = float(np.median(np.diff(flight.t))) if dt is None else float(dt)
    duration = float(flight.t[-1] - flight.t[0])
    if not (np.isfinite(smoothing_s) and smoothing_s > 0):
        raise ValueError(f"smoothing_s must be > 0 [s], got {smoothing_s!r}")
    if not 0 < dt <= MAX_TICK_S:
        raise ValueError(f"the log's ticks are {dt:.3g} s apart; a flight log is timed in seconds, at "
                         f"{1 / MAX_TICK_S:.0f} Hz or more (times in milliseconds would look like this)")
    if duration < MIN_DURATION:
        raise ValueError(f"the flight log spans {duration:.2f} s; the fit needs at least {MIN_DURATION} s")
    if smoothing_s > duration / 4:
        raise ValueError(f"smoothing_s ({smoothing_s} s) must be at most a quarter of the log ({duration:.2f} s): "
                         f"the velocities are slopes over that long")
    gaps = np.diff(flight.t)
    if gaps.max() > 5 * dt:
        log.warning("the log has a gap of %.3f s (ticks are %.3f s); commands are held and poses interpolated "
                    "across it", gaps.max(), dt)
    t = flight.t[0] + dt * np.arange(int(np.floor(duration / dt + 1e-9)) + 1)
    held = np.searchsorted(flight.t, t + 1e-6 * dt, side="right") - 1
    cmd = flight.cmd[held]
    pos = np.column_stack([np.interp(t, flight.t, flight.pos[:, a]) for a in range(3)])
    yaw = np.interp(t, flight.t, np.unwrap(yaw_of(flight.quat)))
    m = max(1, int(round(0.5 * smoothing_s / dt)))
    vel = _slope(pos.T, m, dt)
    yaw_rate = _slope(yaw, m, dt)
    heading = yaw[m:len(t) - m]
    c, s = np.cos(heading), np.sin(heading)
    measured = np.column_stack([c * vel[0] + s * vel[1], -s * vel[0] + c * vel[1], vel[2], yaw_rate])
    return Response(t=t, cmd=cmd, measured=measured, half_window=m)


def yaw_of(quat) -> np.ndarray:
    """Yaw [rad] of unit quaternions (n, 4) xyzw."""
    x, y, z, w = quat.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _slope(values, m, dt):
    """Centred least-squares slope over 2 m + 1 samples along the last axis (the Savitzky-Golay first
    derivative); the output is m samples shorter at each end."""
    n = values.shape[-1]
    out = np.zeros(values.shape[:-1] + (n - 2 * m,))
    for i in range(1, m + 1):
        out += i * (values[..., m + i:n - m + i] - values[..., m - i:n - m - i])
    return out / (dt * 2 * sum(i * i for i in range(1, m + 1)))


def as_measured(velocity, m, dt):
    """What the measurement makes of a velocity signal (..., n): integrate to a position, take its slope."""
    position = np.concatenate([np.zeros(velocity.shape[:-1] + (1,)),
                               np.cumsum(0.5 * (velocity[..., 1:] + velocity[..., :-1]), axis=-1) * dt], axis=-1)
    return _slope(position, m, dt)

