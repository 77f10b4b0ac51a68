"""`pb-pursuit train`: an AMS-PPO run from a recipe into a run directory, or the continuation of a stopped one;
a progress bar per phase (steps, rate, time left), the phase table at the end, and the run's report."""
from __future__ import annotations

from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn, TimeRemainingColumn
from rich.text import Text

from pb_pursuit.cli.output import check_outputs, console, fail
from pb_pursuit.cli.tables import results_table
from pb_pursuit.common.checks import MAX_WORKERS, check_count
from pb_pursuit.training.recipe import recipe_names


def register(sub) -> None:
    parser = sub.add_parser("train", help="AMS-PPO training from a recipe (resumable): S0, then chasers and runner "
                                          "in turn until their success rates meet")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--config", metavar="RECIPE", help=f"a shipped recipe ({', '.join(recipe_names())}) or a "
                                                           f"recipe YAML path")
    source.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
    parser.add_argument("--out", metavar="DIR", help="the new run directory (with --config; default runs/RECIPE)")
    parser.add_argument("--cold-start-from", metavar="RUN", help="adopt the S0 of the run in RUN (trained by a "
                                                                 "recipe with the same game, shaping, PPO "
                                                                 "settings and seed) instead of training one")
    parser.add_argument("--amend", metavar="SECTION.KEY=VALUE", action="append", default=[],
                        help="with --resume: change when the remaining phases end, e.g. phase_runner.window=3000 "
                             "(sections phase, phase_runner, phase_chaser), where they are scored "
                             "(schedule.eval_scenario) or the update's precision (ppo.update_precision, "
                             "ppo_chaser.update_precision); recorded in the manifest")
    parser.add_argument("--workers", type=int, help="processes for the evaluations (default: every core); for a "
                                                    "sweep, the runs trained side by side (default 1)")
    parser.add_argument("--backend", default="local", choices=("local", "ray"), help="a sweep's runs on this "
                                                                                    "machine or on Ray")
    parser.add_argument("--ray-address", help="the Ray cluster (default: $RAY_ADDRESS, else a local Ray)")
    parser.set_defaults(func=run)


class _RateColumn(ProgressColumn):
    """Env steps per second of the phase."""

    def render(self, task):
        return Text("" if task.speed is None else f"{task.speed:,.0f} steps/s")


class _PhaseBars:
    """One bar per phase: the phase, steps done of its budget, env steps per second, time left."""

    def __init__(self, bar: Progress):
        self.bar, self.tasks = bar, {}

    def __call__(self, phase: str, done: int, budget: int) -> None:
        if phase not in self.tasks:
            self.tasks[phase] = self.bar.add_task(phase, total=budget)
        self.bar.update(self.tasks[phase], completed=min(done, budget))


def _amendments(items: list[str]) -> dict:
    """{"section.key": value} from the ``--amend SECTION.KEY=VALUE`` arguments, each value read as YAML."""
    from pb_pursuit.common.yaml_files import parse_yaml_value

    amend = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--amend takes SECTION.KEY=VALUE, e.g. phase_runner.window=3000; got {item!r}")
        if key in amend:
            raise ValueError(f"--amend {key} is given twice")
        amend[key] = parse_yaml_value(text, f"--amend {key}")
    return amend


def _sweep(args, out) -> int:
    from pb_pursuit.training.sweep import run_sweep

    with console.status("training the sweep's runs (each writes its own report)"):
        results = run_sweep(args.config, out=out if args.config else None, resume=args.resume,
                            workers=args.workers or 1, backend=args.backend, ray_address=args.ray_address)
    console.print(results_table("sweep", [{"run": label, **summary} for label, summary in results.items()]))
    return 0


def run(args) -> int:
    from pathlib import Path

    from pb_pursuit.training.recipe import load_recipe
    from pb_pursuit.training.report import phase_rows, write_report
    from pb_pursuit.training.schedule import train
    from pb_pursuit.training.sweep import SWEEP

    try:
        if args.resume is not None and args.out is not None:
            raise ValueError("--out goes with --config; a resumed run continues in its own directory")
        if args.workers is not None:
            check_count("--workers", args.workers, minimum=1, maximum=MAX_WORKERS)
        amend = _amendments(args.amend)
        out = args.out
        recipe = load_recipe(args.config) if args.config is not None else None
        if recipe is not None and out is None:
            out = str(Path("runs") / recipe.name)
        if out is not None:
            check_outputs(args, {"--out": Path(out) / "manifest.json"})
        if (recipe is not None and recipe.sweep) or (args.resume and (Path(args.resume) / SWEEP).is_file()):
            if args.cold_start_from is not None or amend:
                raise ValueError(f"{'--cold-start-from' if args.cold_start_from else '--amend'} goes with one run, "
                                 f"not with a sweep's runs")
            return _sweep(args, out)
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), _RateColumn(),
                      TimeRemainingColumn(), console=console, transient=True) as bar:
            directory = train(args.config, out=out, resume=args.resume, progress=_PhaseBars(bar),
                              workers=args.workers, cold_start_from=args.cold_start_from, amend=amend)
    except KeyboardInterrupt:
        where = args.resume or out
        console.print(f"[yellow]stopped; continue with: pb-pursuit train --resume {where}[/yellow]")
        return 130
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        return fail(exc)
    paths = write_report(directory)
    manifest = directory.manifest
    console.print(results_table(f"{directory.recipe.name}: {manifest['stop']}", phase_rows(directory)))
    policies = [f"{role}.onnx" for role in ("runner", "chaser") if (directory.root / f"{role}.onnx").is_file()]
    report = paths["report"]
    console.print(f"run {directory.root}: {', '.join(policies + [f'report {report}'])}")
    return 0
