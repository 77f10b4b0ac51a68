"""`pb-pursuit calibrate FLIGHT_LOG`: fit a Tello's velocity response and latency from a flight log
(`pb_pursuit.sysid`); a YAML for the simulator, a PNG of measured vs fitted, and the fit as tables."""
from __future__ import annotations

from pathlib import Path

from pb_pursuit.cli.output import add_json_option, check_outputs, console, fail, progress, write_result
from pb_pursuit.cli.tables import results_table
from pb_pursuit.core.calibration import UNITS, write_calibration


def register(sub) -> None:
    parser = sub.add_parser("calibrate", help="fit the velocity response and latency of a Tello from a flight log; "
                                              "YAML for the simulator and a PNG of measured vs fitted")
    parser.add_argument("log", metavar="FLIGHT_LOG", help="CSV flight log (format: pb_pursuit.sysid.flight_log)")
    parser.add_argument("--out", default="runs/calibrate", help="folder for tello.yaml and tello.png "
                                                                "(default runs/calibrate)")
    parser.add_argument("--drone", help="the drone to fit when the log holds several")
    parser.add_argument("--urdf", metavar="PATH", help="parameters the log does not excite come from this URDF "
                                                       "(default: the shipped tello.urdf)")
    parser.add_argument("--smoothing", type=float, default=0.15, metavar="SECONDS",
                        help="window of the velocity estimate from the mocap positions (default 0.15 s)")
    add_json_option(parser, "the fit and parameters")
    parser.set_defaults(func=run)


def run(args) -> int:
    from pb_pursuit.sysid.calibrate import (  # here: the command line starts without PyBullet
        REPLAY_ITERATIONS,
        calibrate,
    )
    from pb_pursuit.sysid.flight_log import read_log
    from pb_pursuit.sysid.plots import plot_calibration

    out = Path(args.out)
    name = Path(args.log).name
    try:
        check_outputs(args, {"the calibration": out / "tello.yaml", "the plot": out / "tello.png"}, (args.log,))
        flight = read_log(args.log)
        with progress(f"fitting {name}, then replaying it in the simulator", 1 + REPLAY_ITERATIONS) as advance:
            calibration = calibrate(flight, drone=args.drone, urdf=args.urdf, log_name=name,
                                    smoothing_s=args.smoothing, progress=advance)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        return fail(exc)
    yaml_path = write_calibration(calibration, out / "tello.yaml")
    png = plot_calibration(calibration, out / "tello.png")
    rows = [{"axis": axis, "unit": UNITS[axis], "gain": fit["gain"], "tau [s]": fit["tau"],
             "dead time [s]": fit["dead_time"], "R2": fit["r2"], "RMSE": fit["rmse"],
             "simulator lag [s]": calibration.simulator_lag[axis], "latency to add [s]": calibration.dead_time[axis]}
            for axis, fit in calibration.fit.items()]
    console.print(results_table(f"{name}, drone {calibration.drone}: first-order-plus-dead-time fit", rows))
    console.print(results_table("simulator parameters", [{"parameter": k, "value": v}
                                                       for k, v in calibration.params.items()]
                                + [{"parameter": "action_delay [s]", "value": calibration.action_delay}]))
    console.print(f"calibration: {yaml_path} (on {calibration.urdf or 'the shipped tello.urdf'})")
    console.print(f"plot: {png}")
    write_result(args, {**calibration.to_dict(), "yaml": str(yaml_path), "plot": str(png)})
    return 0
