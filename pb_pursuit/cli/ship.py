"""`pb-pursuit ship RUN NAME`: a training run's latest policies into ``training/policies/NAME/`` (where
``load(NAME)`` finds them) with their manifest, curves and a model card that evaluates them against the
paper's baselines."""
from __future__ import annotations

from pathlib import Path

from pb_pursuit.cli.output import check_outputs, console, fail
from pb_pursuit.common.assets import SHIPPED_POLICIES
from pb_pursuit.common.checks import MAX_EPISODES, MAX_WORKERS, check_count


def register(sub) -> None:
    parser = sub.add_parser("ship", help="ship a training run's policies as a named policy with a model card")
    parser.add_argument("run_dir", metavar="RUN", help="the training run (its runner.onnx and chaser.onnx)")
    parser.add_argument("name", choices=SHIPPED_POLICIES, help="the name load() will know them by")
    parser.add_argument("--unfinished", action="store_true",
                        help="ship a run whose schedule has not finished (the card says so)")
    parser.add_argument("--episodes", type=int, default=500, help="paper-test episodes per evaluation "
                                                                  "(default 500)")
    parser.add_argument("--workers", type=int, default=1, help="processes for the evaluations (default 1)")
    parser.add_argument("--out", metavar="DIR", help="the folder of shipped policies (default: the package's "
                                                     "training/policies)")
    parser.set_defaults(func=run)


def run(args) -> int:
    from pb_pursuit.training.ship import ship

    try:
        check_count("--episodes", args.episodes, minimum=1, maximum=MAX_EPISODES)
        check_count("--workers", args.workers, minimum=1, maximum=MAX_WORKERS)
        if args.out is not None:
            check_outputs(args, {"--out": Path(args.out) / args.name / "README.md"})
        with console.status("evaluating the policies for the model card") as status:
            folder = ship(args.run_dir, args.name, destination=args.out, unfinished=args.unfinished,
                          episodes=args.episodes, workers=args.workers,
                          progress=lambda text: status.update(f"evaluating {text}"))
    except (ValueError, FileNotFoundError) as exc:
        return fail(exc)
    console.print(f"shipped {args.name}: {folder} (model card {folder / 'README.md'})")
    return 0
