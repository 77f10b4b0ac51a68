"""System identification: a Tello's velocity response to ``rc`` commands, fitted from a flight log.

Per axis (forward, left, up: body yaw frame velocities; yaw rate) the fit finds a first-order-plus-dead-time
(FOPDT) model of the response to the command the flight stack meant (`pb_pursuit.flight_log`):

    y(t) = K x(t - theta),   tau dx/dt = u(t) - x,   K static gain (achieved / commanded), tau time constant [s],
                                                      theta dead time [s]

1. Measure: resample the log on a uniform grid (its median tick), hold each command until the next row, and
   differentiate the mocap positions and yaw with a centred least-squares slope over ``smoothing_s`` (no
   delay); rotate world velocities into the yaw frame.
2. Fit: for every tau on a log grid and every theta on a grid of a quarter tick, the unit response x is
   simulated (exact zero-order-hold recursion; theta by interpolation, as the model is time-invariant) and
   passed through the same differentiation, so smoothing biases neither tau nor theta; K and a decaying initial
   condition follow in closed form (linear least squares). The best cell is refined on a finer grid.
3. Map to the simulator: its attitude and motor loops add a lag of their own on top of the reference model
   (`pb_pursuit.controller`), so the fitted numbers are not yet its parameters. The logged commands are flown
   again in the Simulator (no latency) with candidate parameters, the replay is fitted exactly like the log,
   and the gains and time constants are corrected until the replay's fit matches the log's; the dead time left
   over is the latency the simulator must add (``action_delay``). The simulator's own lag is reported too.

The result is written as a YAML (`write_calibration`) that `TelloParams.from_calibration` and the latency
presets (`read_calibration(path).action_delay`) read, with a plot of measured vs fitted response beside it. The
YAML records the URDF the fit was laid on (its absolute path; null for the shipped ``tello.urdf``), so that
`TelloParams.from_calibration` rebuilds the same drone.
"""
from __future__ import annotations

import dataclasses
import datetime
import logging
from pathlib import Path

import numpy as np
import yaml

from pb_pursuit.arena import ArenaConfig
from pb_pursuit.assets import urdf_path
from pb_pursuit.atomic_write import save_figure, write_text
from pb_pursuit.flight_log import FlightLog, make_log
from pb_pursuit.params import TelloParams

log = logging.getLogger(__name__)

AXES = ("forward", "left", "up", "yaw_rate")
UNITS = {"forward": "m/s", "left": "m/s", "up": "m/s", "yaw_rate": "rad/s"}
# Simulator parameters per group of axes (the simulator has one horizontal response for both xy axes).
GROUPS = {"xy": ("forward", "left"), "z": ("up",), "yaw": ("yaw_rate",)}
GROUP_PARAMS = {"xy": ("vel_gain_xy", "vel_tau_xy"), "z": ("vel_gain_z", "vel_tau_z"),
                "yaw": ("vel_gain_yaw", "vel_tau_yaw")}
CALIBRATED_FIELDS = tuple(name for pair in GROUP_PARAMS.values() for name in pair)

MIN_EXCITATION = 0.05  # std of a command [m/s or rad/s] below which its axis is left out of the fit
MIN_DURATION = 3.0  # s of log the fit needs at least
TAU_RANGE = (0.02, 3.0)  # s, searched on a log grid
MAX_DEAD_TIME = 0.5  # s
POOR_FIT = 0.8  # R2 below which calibrate warns that the axis is not first-order-plus-dead-time
REPLAY_TOLERANCE = 0.01  # replay vs log mismatch of gain and tau that ends the loop: below what mocap noise leaves
REPLAY_ITERATIONS = 5
REPLAY_HZ = 240  # the replay changes commands at every physics substep, so their timing is kept to 4 ms
REPLAY_ARENA = ArenaConfig(size=(60.0, 60.0, 30.0), target_position=(29.0, 29.0, 0.1))  # no walls in reach
REPLAY_START = (0.0, 0.0, 15.0)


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
        return {name: getattr(self, name) for name in _FIT_FIELDS}


@dataclasses.dataclass(frozen=True)
class Calibration:
    """What `calibrate` found: ``params`` (TelloParams fields for the simulator), ``action_delay`` [s] (the
    latency the simulator must add: mean of ``dead_time`` over the fitted axes), per-axis ``dead_time`` and
    ``simulator_lag`` [s], the per-axis ``fit`` summaries (gain, tau, dead_time, r2, rmse, samples), the log's
    name, the drone, the date and ``urdf``, the absolute path of the URDF that supplied every other parameter
    (None: the shipped ``tello.urdf``). From `calibrate` also ``response``, the log's ``axis_fits`` and the
    simulator ``replay`` (its measured response with the calibrated parameters), for the plot; a calibration
    read back from YAML has them as None."""

    params: dict
    action_delay: float
    dead_time: dict
    simulator_lag: dict
    fit: dict
    log: str
    drone: str
    date: str
    urdf: str | None
    response: Response | None = dataclasses.field(default=None, repr=False, compare=False)
    axis_fits: dict | None = dataclasses.field(default=None, repr=False, compare=False)
    replay: np.ndarray | None = dataclasses.field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """What the calibration YAML holds: every field but the ones kept for the plot, as plain values."""
        return _plain({name: getattr(self, name) for name in _CALIBRATION_FIELDS})


_FIT_FIELDS = tuple(f.name for f in dataclasses.fields(AxisFit) if f.compare)
_CALIBRATION_FIELDS = tuple(f.name for f in dataclasses.fields(Calibration) if f.compare)
_TOP_KEYS = set(_CALIBRATION_FIELDS)
_REQUIRED_KEYS = _TOP_KEYS - {"urdf"}  # YAMLs written before the URDF was recorded were laid on the shipped one
_FIT_KEYS = set(_FIT_FIELDS)


# ------------------------------------------------------------------------------------------------ measuring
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
    if duration < MIN_DURATION:
        raise ValueError(f"the flight log spans {duration:.2f} s; the fit needs at least {MIN_DURATION} s")
    gaps = np.diff(flight.t)
    if gaps.max() > 5 * dt:
        log.warning("the log has a gap of %.3f s (ticks are %.3f s); commands are held and poses interpolated "
                    "across it", gaps.max(), dt)
    t = flight.t[0] + dt * np.arange(int(np.floor(duration / dt + 1e-9)) + 1)
    held = np.searchsorted(flight.t, t + 1e-6 * dt, side="right") - 1
    cmd = flight.cmd[held]
    pos = np.column_stack([np.interp(t, flight.t, flight.pos[:, a]) for a in range(3)])
    yaw = np.interp(t, flight.t, np.unwrap(_yaw(flight.quat)))
    m = max(1, int(round(0.5 * smoothing_s / dt)))
    vel = _slope(pos.T, m, dt)
    yaw_rate = _slope(yaw, m, dt)
    heading = yaw[m:len(t) - m]
    c, s = np.cos(heading), np.sin(heading)
    measured = np.column_stack([c * vel[0] + s * vel[1], -s * vel[0] + c * vel[1], vel[2], yaw_rate])
    return Response(t=t, cmd=cmd, measured=measured, half_window=m)


def _yaw(quat):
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


def _as_measured(velocity, m, dt):
    """What the measurement makes of a velocity signal (..., n): integrate to a position, take its slope."""
    position = np.concatenate([np.zeros(velocity.shape[:-1] + (1,)),
                               np.cumsum(0.5 * (velocity[..., 1:] + velocity[..., :-1]), axis=-1) * dt], axis=-1)
    return _slope(position, m, dt)


# ------------------------------------------------------------------------------------------------ fitting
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
    forced = _as_measured(forced, m, dt)  # sample k + pad of the log is index k + pad here
    free = _as_measured(np.exp(-dt * np.arange(n) / taus[:, None]), m, dt)  # decay of a nonzero start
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


# ------------------------------------------------------------------------------------------------ calibrating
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
    for name, fit in fits.items():
        if fit.r2 < POOR_FIT:
            log.warning("axis %s: the first-order-plus-dead-time model explains only R2 = %.2f of the response",
                        name, fit.r2)
    target = {g: _group_mean(fits, axes) for g, axes in groups.items()}
    params = _replaced(base, {name: value for g in groups for name, value in zip(GROUP_PARAMS[g], target[g])})
    yaw0 = float(_yaw(flight.quat[:1])[0])
    history = {}  # parameter name -> (value, replay's fitted value) of the previous replay, for the secant step
    for iteration in range(REPLAY_ITERATIONS):
        replay = measure_response(fly_commands(params, response.t, response.cmd, yaw0), dt=response.dt,
                                  smoothing_s=smoothing_s)
        replay_fits = {a: fit_fopdt(replay, AXES.index(a)) for a in fits}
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
        if mismatch < REPLAY_TOLERANCE or iteration == REPLAY_ITERATIONS - 1:
            break
        params = _replaced(params, changes)
    if mismatch >= REPLAY_TOLERANCE:
        log.warning("the simulator replay still misses the log's fit by %.1f%% after %d replays", 100 * mismatch,
                    REPLAY_ITERATIONS)
    lag = {a: replay_fits[a].dead_time for a in fits}
    dead_time = {}
    for a in fits:
        dead_time[a] = fits[a].dead_time - lag[a]
        if dead_time[a] < -0.5 * response.dt:
            log.warning("axis %s responds %.3f s sooner than the simulator can (its own lag is %.3f s): its "
                        "latency is taken as 0", a, -dead_time[a], lag[a])
        dead_time[a] = max(dead_time[a], 0.0)
    replay_signal = np.column_stack([replay.measured[:, AXES.index(a)] if a in fits
                                     else np.full(len(replay.measured), np.nan) for a in AXES])
    return Calibration(
        params={name: float(getattr(params, name)) for g in groups for name in GROUP_PARAMS[g]},
        action_delay=float(np.mean(list(dead_time.values()))), dead_time=dead_time, simulator_lag=lag,
        fit={a: fits[a].summary() for a in fits}, log=log_name, drone=str(flight.drone[0]),
        date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), urdf=_recorded_urdf(urdf),
        response=response, axis_fits=fits, replay=replay_signal)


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
    from pb_pursuit.simulator import Simulator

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


# ------------------------------------------------------------------------------------------------ files
def write_calibration(calibration: Calibration, path: str | Path) -> Path:
    """Write the calibration YAML (a temporary name, then renamed)."""
    header = ("# pb-pursuit calibrate: a Tello's velocity response fitted from a flight log.\n"
              "# urdf: the URDF every parameter not in params comes from (null: the shipped tello.urdf).\n"
              "# params: TelloParams fields for the simulator (TelloParams.from_calibration). action_delay [s]: the\n"
              "# command latency the simulator must add (Latency.from_spec({'calibration': this file})), the mean\n"
              "# of dead_time per axis, which is the log's dead time less the simulator's own lag (simulator_lag).\n"
              "# fit: the log's first-order-plus-dead-time fit per axis (gain, tau [s], dead_time [s], r2, rmse in\n"
              "# m/s or rad/s, samples).\n")
    return write_text(path, header + yaml.safe_dump(calibration.to_dict(), sort_keys=False))


def read_calibration(path: str | Path) -> Calibration:
    """Read a calibration YAML; unknown keys, unknown TelloParams fields or missing entries raise ValueError.
    A YAML without ``urdf`` (written before it was recorded) was laid on the shipped URDF; a relative ``urdf``
    is taken from the YAML's folder."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"calibration file {path} does not exist")
    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a calibration YAML is a mapping with keys {sorted(_TOP_KEYS)}")
    _check_keys(data, _TOP_KEYS, _REQUIRED_KEYS, str(path))
    sections = {name: data[name] or {} for name in ("params", "dead_time", "simulator_lag", "fit")}
    _check_keys(sections["params"], set(CALIBRATED_FIELDS), set(), f"{path}: params")
    for name in ("dead_time", "simulator_lag", "fit"):
        _check_keys(sections[name], set(AXES), set(), f"{path}: {name}")
    for axis, fit in sections["fit"].items():
        _check_keys(fit, _FIT_KEYS, _FIT_KEYS, f"{path}: fit: {axis}")
    delay = data["action_delay"]
    if isinstance(delay, bool) or not isinstance(delay, (int, float)) or not (np.isfinite(delay) and delay >= 0):
        raise ValueError(f"{path}: action_delay must be a number >= 0 [s], got {delay!r}")
    urdf = data.get("urdf")
    if urdf is not None and not (isinstance(urdf, str) and urdf):
        raise ValueError(f"{path}: urdf must be the path of a URDF, or null for the shipped tello.urdf; got {urdf!r}")
    return Calibration(params=dict(sections["params"]), action_delay=float(delay), dead_time=sections["dead_time"],
                       simulator_lag=sections["simulator_lag"], fit=sections["fit"], log=str(data["log"]),
                       drone=str(data["drone"]), date=str(data["date"]),
                       urdf=None if urdf is None else str((path.parent / urdf).resolve()))


def read_dead_time(path: str | Path) -> float:
    """The command latency [s] a calibration YAML asks the simulator to add (its action_delay)."""
    return read_calibration(path).action_delay


def _check_keys(mapping, allowed, required, where):
    if not isinstance(mapping, dict):
        raise ValueError(f"{where} must be a mapping, got {mapping!r}")
    unknown = sorted(set(mapping) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    missing = sorted(required - set(mapping))
    if missing:
        raise ValueError(f"{where}: missing key(s) {missing}")


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (np.floating, float)):
        return round(float(value), 6)
    if isinstance(value, (np.integer, int)):
        return int(value)
    return value


def plot_calibration(calibration: Calibration, path: str | Path) -> Path:
    """PNG of each fitted axis: the command, the measured response, the FOPDT fit and the calibrated simulator
    (the replay with its latency added)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if calibration.response is None:
        raise ValueError("plot_calibration needs a Calibration from calibrate() (one read from YAML has no data)")
    response, fits = calibration.response, calibration.axis_fits
    t = response.measured_t - response.t[0]
    fig, axes = plt.subplots(len(fits), 1, figsize=(11, 2.6 * len(fits)), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], fits):
        a, fit = AXES.index(name), fits[name]
        ax.step(response.t - response.t[0], response.cmd[:, a], where="post", color="0.6", lw=1, label="command")
        ax.plot(t, response.measured[:, a], color="k", lw=1, label="measured")
        ax.plot(t, fit.fitted, color="tab:orange", lw=1.3,
                label=f"FOPDT: K={fit.gain:.2f}, tau={fit.tau:.3f} s, theta={fit.dead_time:.3f} s, R2={fit.r2:.3f}")
        ax.plot(t + calibration.dead_time[name], calibration.replay[:, a], color="tab:blue", lw=1, ls="--",
                label=f"calibrated simulator (replay, {calibration.dead_time[name]:.3f} s latency added)")
        ax.set_ylabel(f"{name} [{UNITS[name]}]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{calibration.log or 'flight log'}, drone {calibration.drone}: measured vs fitted response")
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)
