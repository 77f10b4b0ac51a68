"""Shipping a run's policies: `ship` puts the latest policies of a training run into ``training/policies/<name>/``,
where `pb_pursuit.policies.load(name, role=...)` finds them, with a model card that says how they were made and
how they fly.

    policies/<name>/runner.onnx, chaser.onnx   the teams' latest policies (a team that never trained: none)
    policies/<name>/manifest.json              the run's manifest: recipe, commits, env settings, phases
    policies/<name>/*.png                      the run's curves (`pb_pursuit.training.report`)
    policies/<name>/README.md                  the model card: recipe, seed, commit, steps, wall time, the
                                               phases, the curves and evaluations against the baselines

The evaluations are what `pb-pursuit eval` measures with its defaults on paper-test (deterministic actions,
seeded episodes), each shipped policy against the paper's scripted opponents, so a user can rerun every
figure of the card with the command printed beside it. The folder is assembled under a temporary name and
renamed into place, so a ship that fails while it evaluates or copies leaves the previous policies as they were.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from pb_pursuit.common.assets import SHIPPED_POLICIES
from pb_pursuit.common.checks import check_choice
from pb_pursuit.eval.evaluate import evaluate
from pb_pursuit.training.report import FIGURES, evaluated_phases, figure_links, markdown_table, phase_rows, write_report
from pb_pursuit.training.run_dir import MANIFEST, RunDirectory

POLICIES = Path(__file__).resolve().parent / "policies"
# the paper's baselines per role, and the runner against the stronger scripted chasers too
OPPONENTS = {"runner": ("random", "pid", "pursuit"), "chaser": ("straight", "apf")}
EVAL_SCENARIO = "paper-test"
EVAL_SEED = 20_000_000  # apart from the schedule's own evaluation seeds


def ship(run_dir, name: str, destination=None, unfinished: bool = False, episodes: int = 500,
         workers: int = 1, progress=None) -> Path:
    """Ship the latest policies of the run in ``run_dir`` as ``name`` (one of `SHIPPED_POLICIES`) into
    ``destination`` (default: this package's ``training/policies``); returns the policy folder. The run's
    report and curves are redrawn first, from its own records.

    A run that has not finished its schedule is refused unless ``unfinished``, and its card then says so in its
    first lines. Each policy is evaluated over ``episodes`` paper-test episodes against each of its role's
    baselines (`OPPONENTS`) on ``workers`` processes; ``progress(text)`` hears which evaluation runs."""
    check_choice("name", name, SHIPPED_POLICIES)
    run = RunDirectory.open(run_dir)
    if not run.manifest["finished"] and not unfinished:
        raise ValueError(f"{run.root} has not finished its schedule (its last phase is "
                         f"{_last_phase(run)}); finish it with pb-pursuit train --resume {run.root}, or ship "
                         f"it as it stands with unfinished=True (--unfinished)")
    roles = [role for role in ("runner", "chaser") if run.last_of(role) and (run.root / f"{role}.onnx").is_file()]
    if not roles:
        raise ValueError(f"{run.root} has no trained policy yet (no runner.onnx or chaser.onnx)")
    root = Path(destination) if destination is not None else POLICIES
    _check_replaceable(root / name)
    write_report(run)
    evaluations = []
    for role in roles:
        for opponent in OPPONENTS[role]:
            if progress is not None:
                progress(f"{name} {role} against {opponent}")
            evaluations.append(_evaluate(run.root / f"{role}.onnx", name, role, opponent, episodes, workers))
    folder, staging = root / name, root / f".{name}.staging"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    for role in roles:
        shutil.copyfile(run.root / f"{role}.onnx", staging / f"{role}.onnx")
    for file_name in (MANIFEST, *FIGURES.values()):
        shutil.copyfile(run.root / file_name, staging / file_name)
    (staging / "README.md").write_text(model_card(run, name, roles, evaluations), encoding="utf-8")
    retired = root / f".{name}.retired"
    shutil.rmtree(retired, ignore_errors=True)
    if folder.exists():
        folder.rename(retired)
    staging.rename(folder)
    shutil.rmtree(retired, ignore_errors=True)
    return folder


def _check_replaceable(folder: Path) -> None:
    """ValueError unless ``folder`` is free or holds a shipped policy, which shipping replaces: anything else
    there (a training run, say) would be deleted."""
    if not folder.exists():
        return
    shipped = {"runner.onnx", "chaser.onnx", "README.md", MANIFEST, *FIGURES.values()}
    foreign = [] if folder.is_dir() else [folder.name]
    if folder.is_dir():
        foreign = sorted(entry.name for entry in folder.iterdir() if entry.name not in shipped or entry.is_dir())
    if foreign:
        raise ValueError(f"{folder} exists and is not a shipped policy (it holds {foreign[:5]}); shipping would "
                         f"delete it: give another --out, or move it away")


def _last_phase(run: RunDirectory) -> str:
    phases = run.manifest["phases"]
    return phases[-1]["phase"] if phases else "none"


def _evaluate(policy: Path, name: str, role: str, opponent: str, episodes: int, workers: int) -> dict:
    """``policy`` (shipped as ``name``) against ``opponent``; the row of the card, with the command that
    reproduces it once shipped."""
    runner, chasers = (str(policy), opponent) if role == "runner" else (opponent, str(policy))
    result = evaluate(runner, chasers, episodes, scenario=EVAL_SCENARIO, seed=EVAL_SEED, workers=workers)
    shown = {"runner": name if role == "runner" else runner, "chasers": name if role == "chaser" else chasers}
    return {"role": role, "opponent": opponent, "episodes": result["episodes"], "counts": result["counts"],
            "sr_runner": result["success_rate"], "interval": result["success_interval"],
            "command": f"pb-pursuit eval --runner {shown['runner']} --chasers {shown['chasers']} "
                       f"--episodes {episodes} --scenario {EVAL_SCENARIO} --seed {EVAL_SEED}"}


def model_card(run: RunDirectory, name: str, roles: list[str], evaluations: list[dict]) -> str:
    """The README.md of a shipped policy: what it is, how it was trained, how it flies."""
    manifest, recipe = run.manifest, run.recipe
    phases = manifest["phases"]
    steps = sum(p["steps"] for p in phases)
    wall_h = sum(p["wall_s"] for p in phases) / 3600
    commits = sorted({p.get("commit", manifest["commit"]) for p in phases} | {manifest["commit"]})
    status = _status(run)
    lines = [f"# `{name}`: the {' and '.join(roles)} {'policy' if len(roles) == 1 else 'policies'}", "",
             status, "",
             f"Load it with `pb_pursuit.policies.load({name!r}, role=...)`, or fly it with "
             f"`pb-pursuit eval --runner {name} ...`. Each ONNX file carries its contract (role, number of "
             f"chasers, frame, velocities, history, action width) in its metadata.", "",
             "## How it was trained", "",
             f"- recipe `{recipe.name}` ({recipe.description}); the whole recipe is in `manifest.json`",
             f"- seed {recipe.seed}; commits {', '.join(f'`{c}`' for c in commits)}",
             f"- {steps:,} env steps over {len(phases)} phases, {wall_h:.1f} h of training (wall time)", "",
             markdown_table(phase_rows(run)), "",
             *figure_links(),
             "## How it flies", "",
             f"Deterministic actions, {EVAL_SCENARIO}, the env defaults of `pb-pursuit eval`; sr_r is the runner's "
             f"success rate with its 95% interval.", ""]
    rows = [{"policy": e["role"], "against": e["opponent"], "episodes": e["episodes"],
             **{k: e["counts"].get(k, 0) for k in ("reached", "captured", "runner_crash", "timeout")},
             "sr_r": f"{e['sr_runner']:.1%}", "95% interval": "{:.1%}-{:.1%}".format(*e["interval"]),
             "command": f"`{e['command']}`"} for e in evaluations]
    lines += [markdown_table(rows), ""]
    return "\n".join(lines)


def _status(run: RunDirectory) -> str:
    """The card's first word on the schedule: converged, stopped at its phase limit, or still training."""
    manifest, schedule = run.manifest, run.recipe.schedule
    evaluated = evaluated_phases(run)
    last = evaluated[-1] if evaluated else None
    gap = "" if last is None else (f" After {last['phase']}, sr_r {last['sr_runner']:.3f} and sr_c "
                                   f"{last['sr_chaser']:.3f} on `{last['eval']['scenario']}` (|sr_r - sr_c| = "
                                   f"{abs(last['sr_runner'] - last['sr_chaser']):.3f}, eta {schedule.eta}).")
    if not manifest["finished"]:
        return (f"**Not converged: a snapshot of a schedule still in progress** (last finished phase "
                f"{_last_phase(run)}).{gap}")
    if manifest["stop"] == "converged":
        return f"The schedule converged.{gap}"
    return f"The schedule ended: {manifest['stop']}.{gap}"
