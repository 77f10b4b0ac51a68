"""System identification: a Tello's velocity response to ``rc`` commands, fitted from a flight log.

Per axis (forward, left, up: body yaw frame velocities; yaw rate) the fit finds a first-order-plus-dead-time
(FOPDT) model of the response to the command the flight stack meant (`pb_pursuit.sysid.flight_log`):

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
   (`pb_pursuit.core.controller`), so the fitted numbers are not yet its parameters. The logged commands are flown
   again in the Simulator (no latency) with candidate parameters, the replay is fitted exactly like the log,
   and the gains and time constants are corrected until the replay's fit matches the log's; the dead time left
   over is the latency the simulator must add (``action_delay``). The simulator's own lag is reported too.

The result is written as a YAML (`pb_pursuit.core.calibration`, the file's schema) that
`TelloParams.from_calibration` and the latency settings read, with a plot of measured vs fitted response beside
it. Modules: `flight_log` (the CSV format), `measure` (step 1), `fit` (step 2), `calibrate` (step 3), `plots`.
"""
from pb_pursuit.core.calibration import (
                                         AXES,
                                         CALIBRATED_FIELDS,
                                         GROUP_PARAMS,
                                         GROUPS,
                                         UNITS,
                                         Calibration,
                                         read_calibration,
                                         read_dead_time,
                                         write_calibration,
)
from pb_pursuit.sysid.calibrate import REPLAY_ITERATIONS, calibrate, fly_commands
from pb_pursuit.sysid.fit import AxisFit, fit_fopdt, fit_log
from pb_pursuit.sysid.flight_log import FlightLog, make_log, read_log, write_log
from pb_pursuit.sysid.measure import Response, measure_response
from pb_pursuit.sysid.plots import plot_calibration

__all__ = ["AXES", "CALIBRATED_FIELDS", "GROUPS", "GROUP_PARAMS", "REPLAY_ITERATIONS", "UNITS", "AxisFit",
           "Calibration", "FlightLog", "Response", "calibrate", "fit_fopdt", "fit_log", "fly_commands", "make_log",
           "measure_response", "plot_calibration", "read_calibration", "read_dead_time", "read_log",
           "write_calibration", "write_log"]
