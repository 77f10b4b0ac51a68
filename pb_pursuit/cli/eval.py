"""`pb-pursuit eval`: a runner policy against a chaser policy over many seeded episodes, locally or on Ray; the
success rate with its Wilson 95% interval, the outcomes and the steps to reach, as a table and as JSON."""
from __future__ import annotations

import signal
import time

from pb_pursuit.cli.output import (
    add_json_option,
    check_outputs,
    console,
    errors,
    fail,
    policy_files,
    progress,
    write_result,
)
from pb_pursuit.cli.tables import results_table
from pb_pursuit.common.vocabulary import DYNAMICS, SCENARIO_NAMES


def register(sub) -> None:
    parser = sub.add_parser("eval", help="a runner policy against a chaser policy over seeded episodes: success "
                                         "rate with its 95%% interval, outcomes, steps")
    parser.add_argument("--runner", required=True, help="runner policy: a built-in, a shipped policy (ams, "
                                                        "ppo, direct, cpc-tp), a .onnx or .zip path, "
                                                        "mlagents:PATH, or 'released'")
    parser.add_argument("--chasers", required=True, help="chaser policy, the same forms")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--scenario", default="paper-test", choices=SCENARIO_NAMES)
    parser.add_argument("--angle", type=float, metavar="DEG", help="flight-geometry: the chasers' line (default: "
                                                                   "drawn per episode)")
    parser.add_argument("--n-chasers", type=int, default=2)
    parser.add_argument("--runner-speed", type=float, metavar="V", help="the runner's vmax [m/s] (default: the "
                                                                       "chasers' 1 m/s)")
    parser.add_argument("--dynamics", default="tello", choices=DYNAMICS)
    parser.add_argument("--max-steps", type=int, default=1000, help="episode length limit (control steps)")
    parser.add_argument("--seed", type=int, default=0, help="episode e is seeded with SEED + e")
    parser.add_argument("--workers", type=int, default=1, help="processes (local) or actors (ray)")
    parser.add_argument("--backend", default="local", choices=("local", "ray"))
    parser.add_argument("--ray-address", help="the Ray cluster (default: $RAY_ADDRESS, else a local Ray)")
    add_json_option(parser, "the result and every episode")
    parser.set_defaults(func=run)


def _terminated(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def run(args) -> int:
    from pb_pursuit.eval import evaluate  # here, so that the command line starts without PyBullet

    # SIGTERM as Ctrl-C: the worker processes are ended on the way out, not left running on their own
    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        return _evaluate(args, evaluate)
    except KeyboardInterrupt:
        errors.print("[red]interrupted: the workers are stopped and no result was written[/red]")
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)


def _evaluate(args, evaluate) -> int:
    try:
        check_outputs(args, inputs=policy_files(args.runner, args.chasers))
        with progress(f"{args.runner} runner vs {args.chasers} chasers, {args.scenario}", args.episodes) as advance:
            start = time.perf_counter()
            result = evaluate(args.runner, args.chasers, args.episodes, scenario=args.scenario,
                              n_chasers=args.n_chasers, runner_speed=args.runner_speed, dynamics=args.dynamics,
                              seed=args.seed, workers=args.workers, backend=args.backend, angle=args.angle,
                              ray_address=args.ray_address, max_steps=args.max_steps,
                              progress=advance)
            seconds = time.perf_counter() - start
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        return fail(exc)
    low, high = result["success_interval"]
    row = {"runner": args.runner, "chasers": args.chasers, "episodes": result["episodes"],
           "success [%]": 100 * result["success_rate"], "95% interval [%]": f"{100 * low:.1f}-{100 * high:.1f}",
           **result["counts"], "steps to reach": result["mean_steps_to_reach"] or "",
           "episodes/s": result["episodes"] / seconds}
    console.print(results_table(f"{args.scenario}, {args.dynamics} dynamics, seeds {args.seed}-"
                                f"{args.seed + args.episodes - 1}, {args.workers} {args.backend} worker(s)", [row]))
    write_result(args, result)
    return 0
