"""The `pb-pursuit` command line: one entry point, a subcommand per job."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.progress import Progress

from pb_pursuit.atomic_write import write_json
from pb_pursuit.tables import results_table

console = Console()


# the Simulator's physics models (kernel.PHYSICS_FLAGS; written out so that --help needs no compiled kernel)
PHYSICS = ("pyb", "drag", "downwash", "ground", "full")


def _fail(exc: Exception) -> int:
    """Report a refused command in red (as written, never as rich markup) and return exit status 2."""
    console.print(f"[red]{escape(str(exc))}[/red]")
    return 2


def cmd_demo(args) -> int:
    from pb_pursuit import demo

    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("flying three Tellos", total=len(demo.MANOEUVRE))
        flight = demo.fly(physics=args.physics, progress=lambda: progress.advance(task))
    rows = demo.summary_rows(flight)
    console.print(results_table(f"Demo: {flight['t'][-1]:.1f} s, physics={args.physics}", rows))
    png = demo.plot(flight, Path(args.out) / "trajectories.png")
    console.print(escape(f"contacts: {flight['contacts'] or 'none'}"))
    console.print(f"plot: {png}")
    if args.json:
        write_json(args.json, {"duration_s": float(flight["t"][-1]), "drones": rows})
    return 0


def cmd_bench(args) -> int:
    from pb_pursuit.bench import run_bench

    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("floor vs simulator", total=args.repeats)
        try:
            result = run_bench(drones=args.drones, physics=args.physics, steps=args.steps, repeats=args.repeats,
                               floor_script=args.floor, progress=lambda: progress.advance(task))
        except FileNotFoundError as exc:
            return _fail(exc)
    console.print(results_table(f"{result['drones']} drones, physics={result['physics']}, "
                                f"{result['pyb_hz']}/{result['ctrl_hz']} Hz (best of {args.repeats})", [
        {"what": "PyBullet floor", "control steps/s": result["floor_ctrl_steps_per_s"], "vs floor": 1.0,
         "vs Simulator": "", "target": ""},
        {"what": "Simulator", "control steps/s": result["simulator_ctrl_steps_per_s"],
         "vs floor": result["simulator_vs_floor"], "vs Simulator": 1.0, "target": ">= 0.5 of the floor"},
        {"what": f"game env (1 runner, {result['drones'] - 1} chasers)", "control steps/s": result["env_steps_per_s"],
         "vs floor": result["env_vs_floor"],
         "vs Simulator": result["env_vs_simulator"], "target": ">= 0.8 of the Simulator"},
    ]))
    if args.json:
        write_json(args.json, result)
    return 0


def cmd_view(args) -> int:
    from pb_pursuit import view

    what = f"{args.runner} runner vs {args.n_chasers} {args.chasers} chasers"
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task(f"{what}: " + (f"recording {args.video}" if args.video else "flying"),
                                 total=args.max_steps)
        try:
            result = view.play(runner=args.runner, chasers=args.chasers, n_chasers=args.n_chasers,
                               scenario=args.scenario, seed=args.seed, physics=args.physics,
                               max_steps=args.max_steps, video=args.video, every=args.every, width=args.width,
                               height=args.height, progress=lambda: progress.advance(task))
        except (RuntimeError, ValueError, FileNotFoundError) as exc:
            return _fail(exc)
    row = {"outcome": result["outcome"], "steps": result["steps"], "simulated [s]": result["seconds"],
           "runner-target [m]": result["runner_target_distance"]}
    if args.video:
        row.update({"frames": result["frames"], "video": result["video"]})
    console.print(results_table(f"{what}, scenario={args.scenario}, seed={args.seed}", [row]))
    if args.json:
        write_json(args.json, result)
    return 0


def cmd_calibrate(args) -> int:
    from pb_pursuit import flight_log, sysid

    out = Path(args.out)
    try:
        flight = flight_log.read_log(args.log)
        with Progress(console=console, transient=True) as progress:
            task = progress.add_task(f"fitting {Path(args.log).name}, then replaying it in the simulator",
                                     total=1 + sysid.REPLAY_ITERATIONS)
            calibration = sysid.calibrate(flight, drone=args.drone, urdf=args.urdf, log_name=Path(args.log).name,
                                          smoothing_s=args.smoothing, progress=lambda: progress.advance(task))
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        return _fail(exc)
    yaml_path = sysid.write_calibration(calibration, out / "tello.yaml")
    png = sysid.plot_calibration(calibration, out / "tello.png")
    rows = [{"axis": axis, "unit": sysid.UNITS[axis], "gain": fit["gain"], "tau [s]": fit["tau"],
             "dead time [s]": fit["dead_time"], "R2": fit["r2"], "RMSE": fit["rmse"],
             "simulator lag [s]": calibration.simulator_lag[axis], "latency to add [s]": calibration.dead_time[axis]}
            for axis, fit in calibration.fit.items()]
    console.print(results_table(f"{Path(args.log).name}, drone {calibration.drone}: first-order-plus-dead-time fit",
                                rows))
    console.print(results_table("simulator parameters", [{"parameter": k, "value": v}
                                                       for k, v in calibration.params.items()]
                                + [{"parameter": "action_delay [s]", "value": calibration.action_delay}]))
    console.print(f"calibration: {yaml_path} (on {calibration.urdf or 'the shipped tello.urdf'})")
    console.print(f"plot: {png}")
    if args.json:
        write_json(args.json, {**calibration.to_dict(), "yaml": str(yaml_path), "plot": str(png)})
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pb-pursuit", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="fly three Tellos headless through a manoeuvre; table and PNG plot")
    demo.add_argument("--out", default="runs/demo", help="folder for trajectories.png (default runs/demo)")
    demo.add_argument("--physics", default="full", choices=PHYSICS)
    demo.add_argument("--json", metavar="PATH", help="also write the table as JSON")
    demo.set_defaults(func=cmd_demo)

    bench = sub.add_parser("bench", help="Simulator control steps/s as a fraction of the PyBullet floor")
    bench.add_argument("--drones", type=int, default=3)
    bench.add_argument("--physics", default="full", choices=PHYSICS)
    bench.add_argument("--steps", type=int, default=3000, help="control steps per measurement")
    bench.add_argument("--repeats", type=int, default=3, help="alternating measurements; the best counts")
    bench.add_argument("--floor", metavar="PATH", help="pybullet_floor.py (default: ../shared/bench/)")
    bench.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    bench.set_defaults(func=cmd_bench)

    view = sub.add_parser("view", help="one episode between two policies: in the GUI, or recorded headless to MP4")
    view.add_argument("--runner", default="apf", help="runner policy spec for pb_pursuit.policies.load (apf)")
    view.add_argument("--chasers", default="pid", help="chaser policy spec for pb_pursuit.policies.load (pid)")
    view.add_argument("--n-chasers", type=int, default=2)
    view.add_argument("--scenario", default="random", choices=("random", "paper-test"))
    view.add_argument("--seed", type=int, default=0)
    view.add_argument("--physics", default="full", choices=PHYSICS)
    view.add_argument("--max-steps", type=int, default=1000, help="episode length limit (control steps)")
    view.add_argument("--video", metavar="OUT.mp4", help="record to this MP4 headless instead of opening the GUI")
    view.add_argument("--every", type=int, default=1, help="record every k-th step (the video plays at real speed)")
    view.add_argument("--width", type=int, default=320, help="video width [px]")
    view.add_argument("--height", type=int, default=240, help="video height [px]")
    view.add_argument("--json", metavar="PATH", help="also write the outcome as JSON")
    view.set_defaults(func=cmd_view)

    calibrate = sub.add_parser("calibrate", help="fit the velocity response and latency of a Tello from a flight "
                                                 "log; YAML for the simulator and a PNG of measured vs fitted")
    calibrate.add_argument("log", metavar="FLIGHT_LOG", help="CSV flight log (format: pb_pursuit.flight_log)")
    calibrate.add_argument("--out", default="runs/calibrate", help="folder for tello.yaml and tello.png "
                                                                   "(default runs/calibrate)")
    calibrate.add_argument("--drone", help="the drone to fit when the log holds several")
    calibrate.add_argument("--urdf", metavar="PATH", help="parameters the log does not excite come from this URDF "
                                                          "(default: the shipped tello.urdf)")
    calibrate.add_argument("--smoothing", type=float, default=0.15, metavar="SECONDS",
                           help="window of the velocity estimate from the mocap positions (default 0.15 s)")
    calibrate.add_argument("--json", metavar="PATH", help="also write the fit and parameters as JSON")
    calibrate.set_defaults(func=cmd_calibrate)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
