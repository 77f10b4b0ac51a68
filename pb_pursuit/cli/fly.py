"""`pb-pursuit fly`: a flight day (`pb_pursuit.sim2real.flight_day`) on real Tellos over motion capture, or with
``--twin`` against the simulator over the same sockets; the eval harness's table and JSON at the end."""
from __future__ import annotations

import sys
import threading

from pb_pursuit.cli.output import add_json_option, check_outputs, console, fail, write_result
from pb_pursuit.cli.tables import results_table
from pb_pursuit.common.checks import MAX_EPISODES, MAX_SEED, check_count


def register(sub) -> None:
    parser = sub.add_parser("fly", help="a flight day: policies on Tellos over motion capture (--twin: against "
                                        "the simulator), every drone landed whatever happens")
    parser.add_argument("--config", required=True, metavar="FLIGHTDAY", help="the flight-day YAML "
                                                                             "(sim2real/configs/flightday.yaml)")
    parser.add_argument("--runner", default="released", help="runner policy spec, as for eval")
    parser.add_argument("--chasers", default="released", help="chaser policy spec, as for eval")
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0, help="episode e draws its starts with SEED + e")
    parser.add_argument("--twin", action="store_true", help="fly the simulator's twin Tellos on 127.0.0.x")
    add_json_option(parser, "the flight day's summary (eval format, plus landed and log per episode)")
    parser.set_defaults(func=run)


def _emergency_key(day) -> None:
    """Read the terminal: a line starting with "e" stops every motor."""
    for line in sys.stdin:
        if line.strip().lower().startswith("e"):
            day.emergency("emergency key")
            return


def run(args) -> int:
    from pb_pursuit.sim2real.flight_day import load_flight_day, open_flight_day

    try:
        check_outputs(args, inputs=(args.config,))
        check_count("--episodes", args.episodes, minimum=1, maximum=MAX_EPISODES)
        check_count("--seed", args.seed, maximum=MAX_SEED)
        config = load_flight_day(args.config)
        with open_flight_day(config, args.runner, args.chasers, twin=args.twin) as day:
            console.print(f"flying {args.episodes} episode(s), logs in {config.log_dir}")
            if sys.stdin is not None and sys.stdin.isatty():
                console.print("[bold red]emergency: type e and Enter to stop every motor[/bold red]; "
                              "Ctrl-C lands everyone")
                threading.Thread(target=_emergency_key, args=(day,), daemon=True).start()
            result = day.run(args.episodes, seed=args.seed)
    except KeyboardInterrupt:
        console.print("[yellow]interrupted: every drone was sent hover and land; see the log[/yellow]")
        return 130
    except (ValueError, FileNotFoundError, RuntimeError, OSError) as exc:
        return fail(exc)
    rows = [{"seed": r["seed"], "outcome": r["outcome"], "steps": r["steps"], "landed": r["landed"],
             "reason": r["reason"], "log": r["log"]} for r in result["per_episode"]]
    title = f"{args.runner} runner vs {args.chasers} chasers, flight geometry{' (twin)' if args.twin else ''}"
    console.print(results_table(title, rows))
    latency = result["loop_latency_ms"]
    if latency:
        console.print(f"loop latency (mocap frame to sticks), {latency['ticks']} ticks: p50 {latency['p50']:.3f} ms, "
                      f"p99 {latency['p99']:.3f} ms, max {latency['max']:.3f} ms")
    write_result(args, result)
    return 0
