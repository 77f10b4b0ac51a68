"""Calibrating the simulator from a flight log (`pb-pursuit calibrate`): fit the log, then fly its commands
again in the Simulator and correct the velocity-loop parameters until the replay's fit matches the log's.

The simulator's attitude and motor loops add a lag of their own on top of its velocity reference model
(`pb_pursuit.core.controller`), so the log's fitted gains and time constants are not yet its parameters. The
logged commands are flown again in the Simulator (no latency) with candidate parameters, the replay is fitted
exactly like the log, and the gains and time constants are corrected (a secant step) until the replay's fit
matches the log's; the dead time left over is the latency the simulator must add (``action_delay``). The
simulator's own lag is reported too.
"""
from __future__ import annotations

import datetime
import logging
from pathlib import Path

import numpy as np

from pb_pursuit.common.assets import urdf_path
from pb_pursuit.core.arena import ArenaConfig
from pb_pursuit.core.calibration import AXES, GROUP_PARAMS, GROUPS, Calibration
from pb_pursuit.core.params import TelloParams
from pb_pursuit.core.simulator import Simulator
from pb_pursuit.sysid.fit import MAX_DEAD_TIME, MIN_EXCITATION, TAU_RANGE, fit_fopdt, fit_log
from pb_pursuit.sysid.flight_log import FlightLog, make_log
from pb_pursuit.sysid.measure import measure_response, yaw_of

log = logging.getLogger(__name__)

POOR_FIT = 0.8  # R2 below which calibrate warns that the axis is not first-order-plus-dead-time
MIN_FIT = 0.5  # R2 below which it refuses: the model explains less than half of the response, no calibration
GAIN_RANGE = (0.2, 5.0)  # a Tello reaches 0.2 to 5 times its command; outside, the log's units are wrong
MAX_REPLAY_MISS = 0.25  # a simulator replay still this far from the log's fit: no parameters reproduce it
REPLAY_TOLERANCE = 0.01  # replay vs log mismatch of gain and tau that ends the loop: below what mocap noise leaves
REPLAY_ITERATIONS = 5
REPLAY_HZ = 240  # the replay changes commands at every physics substep, so their timing is kept to 4 ms
REPLAY_ARENA = ArenaConfig(size=(60.0, 60.0, 30.0), target_position=(29.0, 29.0, 0.1))  # no walls in reach
REPLAY_START = (0.0, 0.0, 15.0)


def calibrate(flight: FlightLog, drone: str | None = None, urdf: str | Path | None = None,
              log_name: str = "", smoothing_s: float = 0.15, progress=None) -> Calibration:
    """Fit the log (one drone's rows; ``drone`` selects one in a shared log) and find the simulator parameters
    that reproduce the fit (module docstring, step 3). ``urdf`` (default: the shipped ``tello.urdf``) supplies
    every parameter the log does not excite and is recorded in the calibration; ``progress`` is called once per
    fit or replay."""
    flight = flight.of_drone(drone)
    base = TelloParams.from_urdf(urdf)
    response = measure_response(flight, smoothing_s=smoothing_s)
    fits = fit_log(response)
    if not fits:
        raise ValueError(f"no axis of the log is excited: every command's std is below {MIN_EXCITATION}; fly "
                         f"steps or chirps on at least one axis")
    if progress:
        progress()
    groups = {g: [a for a in axes if a in fits] for g, axes in GROUPS.items()}
    groups = {g: axes for g, axes in groups.items() if axes}
    unrelated = {name: fit.r2 for name, fit in fits.items() if fit.r2 < MIN_FIT}
    if unrelated:
        raise ValueError(f"the logged motion does not follow the logged commands on {sorted(unrelated)} (the model "
                         f"explains R2 {', '.join(f'{r2:.3g}' for r2 in unrelated.values())} of the response, less "
                         f"than {MIN_FIT}); check that the log's poses are this drone's (its mocap body, the drone "
                         f"column), in the world frame with Z up, and its commands in the body frame")
    _check_plausible(fits)
    for name, fit in fits.items():
        if fit.r2 < POOR_FIT:
            log.warning("axis %s: the first-order-plus-dead-time model explains only R2 = %.2f of the response",
                        name, fit.r2)
    target = {g: _group_mean(fits, axes) for g, axes in groups.items()}
    params = _replaced(base, {name: value for g in groups for name, value in zip(GROUP_PARAMS[g], target[g])})
    yaw0 = float(yaw_of(flight.quat[:1])[0])
    params, replay, replay_fits, miss = _replay_until_matched(params, response, groups, target, yaw0, smoothing_s,
                                                              progress)
    if miss > MAX_REPLAY_MISS:
        raise ValueError(f"the simulator cannot reproduce the log: after {REPLAY_ITERATIONS} replays its fit still "
                         f"misses the log's by {100 * miss:.0f}% (more than {100 * MAX_REPLAY_MISS:.0f}%); nothing "
                         f"was written")
    lag = {a: replay_fits[a].dead_time for a in fits}
    dead_time = _dead_times(fits, lag, response.dt)
    replay_signal = np.column_stack([replay.measured[:, AXES.index(a)] if a in fits
                                     else np.full(len(replay.measured), np.nan) for a in AXES])
    return Calibration(
        params={name: float(getattr(params, name)) for g in groups for name in GROUP_PARAMS[g]},
        action_delay=float(np.mean(list(dead_time.values()))), dead_time=dead_time, simulator_lag=lag,
        fit={a: fits[a].summary() for a in fits}, log=log_name, drone=str(flight.drone[0]),
        date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), urdf=_recorded_urdf(urdf),
        response=response, axis_fits=fits, replay=replay_signal)


def _replay_until_matched(params, response, groups, target, yaw0, smoothing_s, progress):
    """Fly the log's commands with ``params``, fit the replay like the log, and correct the groups' gains and
    time constants (a secant step each) until the replay's fit is within REPLAY_TOLERANCE of ``target``, for at
    most REPLAY_ITERATIONS replays; the last parameters, the replay's measured response, its fits and how far
    they still miss (the largest relative difference)."""
    axes_fitted = [a for axes in groups.values() for a in axes]
    history = {}  # parameter name -> (value, replay's fitted value) of the previous replay, for the secant step
    for iteration in range(REPLAY_ITERATIONS):
        replay = measure_response(fly_commands(params, response.t, response.cmd, yaw0), dt=response.dt,
                                  smoothing_s=smoothing_s)
        replay_fits = {a: fit_fopdt(replay, AXES.index(a)) for a in axes_fitted}
        if progress:
            progress()
        mismatch, changes = 0.0, {}
        for g, axes in groups.items():
            for name, wanted, got in zip(GROUP_PARAMS[g], target[g], _group_mean(replay_fits, axes)):
                mismatch = max(mismatch, abs(wanted / got - 1))
                changes[name] = _next_guess(getattr(params, name), got, wanted, history.get(name))
                history[name] = (getattr(params, name), got)
        log.debug("replay %d: %s misses the log's fit by %.2f%%", iteration + 1,
                  {name: round(value, 4) for name, (value, _) in history.items()}, 100 * mismatch)
        if mismatch < REPLAY_TOLERANCE:
            return params, replay, replay_fits, mismatch
        if iteration < REPLAY_ITERATIONS - 1:
            params = _replaced(params, changes)
    log.warning("the simulator replay still misses the log's fit by %.1f%% after %d replays", 100 * mismatch,
                REPLAY_ITERATIONS)
    return params, replay, replay_fits, mismatch


def _check_plausible(fits) -> None:
    """ValueError unless every axis' fit is one a Tello could have: a gain in GAIN_RANGE (else a unit is wrong:
    positions in mm, commands in mm/s) and a time constant and dead time inside the searched ranges, not on
    their edge (where the search stopped, not where the response is)."""
    for name, fit in fits.items():
        if not GAIN_RANGE[0] <= fit.gain <= GAIN_RANGE[1]:
            raise ValueError(f"axis {name}: the drone moved {fit.gain:.3g} times its command, outside the "
                             f"{GAIN_RANGE[0]} to {GAIN_RANGE[1]} a Tello reaches; check the log's units: positions "
                             f"in metres, commands in m/s and rad/s")
        edge = ((fit.tau <= TAU_RANGE[0] * 1.01 or fit.tau >= TAU_RANGE[1] * 0.99) and "time constant") or (
            fit.dead_time >= MAX_DEAD_TIME * 0.99 and "dead time")
        if edge:
            raise ValueError(f"axis {name}: its {edge} (tau {fit.tau:.3g} s, dead time {fit.dead_time:.3g} s) lies "
                             f"on the edge of the search (tau {TAU_RANGE[0]} to {TAU_RANGE[1]} s, dead time up to "
                             f"{MAX_DEAD_TIME} s): the log's times are likely not in seconds, or the drone did not "
                             f"answer its commands")


def _dead_times(fits, lag, dt) -> dict:
    """Per axis, the latency the simulator must add: the log's dead time less the simulator's own lag, never
    below 0 (with a warning where the drone answers sooner than the simulator can)."""
    dead_time = {}
    for a in fits:
        dead_time[a] = fits[a].dead_time - lag[a]
        if dead_time[a] < -0.5 * dt:
            log.warning("axis %s responds %.3f s sooner than the simulator can (its own lag is %.3f s): its "
                        "latency is taken as 0", a, -dead_time[a], lag[a])
        dead_time[a] = max(dead_time[a], 0.0)
    return dead_time


def _recorded_urdf(urdf):
    """How a calibration names its URDF: None for the shipped one (wherever the package is installed), else
    the absolute path."""
    if urdf is None:
        return None
    path = Path(urdf).resolve()
    return None if path == urdf_path("tello.urdf").resolve() else str(path)


def _next_guess(value, got, wanted, previous):
    """The parameter value whose replay should give ``wanted``: a secant step through this replay and the
    previous one, or, for the first, the proportional guess value * wanted / got."""
    if previous is not None and abs(got - previous[1]) > 1e-9 * abs(got):
        step = (wanted - got) * (value - previous[0]) / (got - previous[1])
        return max(value + step, 0.5 * value)  # a noisy slope must not drive a gain or tau to zero
    return value * wanted / got


def _group_mean(fits, axes):
    """(gain, tau) averaged over the fitted axes of a group."""
    return tuple(float(np.mean([getattr(fits[a], key) for a in axes])) for key in ("gain", "tau"))


def _replaced(params, changes):
    try:
        return params.replace(**changes)
    except ValueError as exc:
        raise ValueError(f"the fit gives simulator parameters TelloParams rejects: {exc} (a gain <= 0 means the "
                         f"logged commands and the motion disagree in sign: check the log's frames)") from None


def fly_commands(params: TelloParams, t, cmd, yaw0: float = 0.0) -> FlightLog:
    """Fly the held commands (t (n,) s, cmd (n, 4)) in the Simulator with ``params`` and no latency, from
    hover in a room too big to reach a wall, and log the flight at the ticks t like a runner would."""
    t = np.asarray(t, dtype=float) - t[0]
    cmd = np.asarray(cmd, dtype=float)
    ticks = int(round(t[-1] * REPLAY_HZ)) + 1
    held = np.searchsorted(t, np.arange(ticks) / REPLAY_HZ + 1e-6 / REPLAY_HZ, side="right") - 1
    logged = np.rint(t * REPLAY_HZ).astype(int)  # the tick nearest each log row
    is_logged = np.zeros(ticks, dtype=bool)
    is_logged[logged] = True
    pos, quat = np.empty((ticks, 3)), np.empty((ticks, 4))
    with Simulator(1, physics="full", pyb_hz=REPLAY_HZ, ctrl_hz=REPLAY_HZ, params=params,
                   arena=REPLAY_ARENA) as sim:
        sim.reset([REPLAY_START], yaws=[yaw0])
        for k in range(ticks):
            if is_logged[k]:
                state = sim.state
                pos[k], quat[k] = state.pos[0], state.quat[0]
            sim.step(cmd[held[k]][None])
            if sim.contacts:
                raise RuntimeError(f"the simulator replay touched {sim.contacts} at t = {k / REPLAY_HZ:.2f} s")
    return make_log(t, np.zeros((len(t), 4), dtype=int), cmd, pos[logged], quat[logged])
