"""AMS-PPO, the paper's Algorithm 1, over a run directory; `train` starts a run or continues one.

    S0 (cold start): the runner alone learns to reach random targets.
    for k = 1 .. k_max:
        team_k = the chasers for odd k, the runner for even k (``first_team`` swaps them)
        train team_k against the other team frozen at its latest policy, warm-starting team_k's own,
            until its mean return plateaus (`pb_pursuit.training.stopping.plateaued`) or the phase budget
        evaluate sr_r and sr_c over ws test episodes (deterministic actions, fixed seeds)
        stop when |sr_r - sr_c| <= eta, from phase min_phases on (`pb_pursuit.training.stopping`)

Recipes of the same machinery (``schedule.kind``): "ams" (above), "direct" (the paper's ablation: both teams
learn at once; here in turns of one rollout each, ``direct_steps``, with no stop rule but the budget) and
"fixed" (a listed sequence of phases against named opponents: the "PPO" baseline, a runner trained once against
PID chasers, and the two halves of CPC-TP; each phase ends by the AMS phases' plateau rule or its budget, so
that a baseline trains as long as its learning lasts, by the same measure). A team that has not trained yet is
flown by ``schedule.opponents`` (a straight-flying runner, PID chasers).

A run may take its cold start from another run (``cold_start_from``): S0 and S0+ are copied from it when the
two recipes train S0 alike (the same game, shaping, PPO settings, seed and S0 budget), so that the baselines
start from the AMS run's own S0 and differ from it only in what follows.

Resuming: finished phases are read from the manifest and never trained again; the phase in progress continues
from its last checkpoint; the evaluation and the stop rule then run as they would have.
"""
from __future__ import annotations

import logging
import os
import shutil
import signal
from pathlib import Path

from pb_pursuit.common.atomic_write import atomic_path
from pb_pursuit.common.vocabulary import ROLES
from pb_pursuit.eval.evaluate import evaluate
from pb_pursuit.policies.files import save_sb3
from pb_pursuit.training import ppo, team_envs
from pb_pursuit.training.phase import (
    MODEL,
    STATISTICS,
    Phase,
    contract_of,
    request_stop,
    train_phase,
    warm_learner,
)
from pb_pursuit.training.recipe import Recipe, load_recipe
from pb_pursuit.training.run_dir import RunDirectory, commit, save_statistics
from pb_pursuit.training.stopping import schedule_converged
from pb_pursuit.training.validation import evaluation_game

log = logging.getLogger(__name__)
OTHER = {"runner": "chaser", "chaser": "runner"}
COLD_START_PHASES = ("S0", "S0+")  # what a run adopting another run's cold start copies from it


def train(config=None, out=None, resume=None, progress=None, workers: int | None = None,
          cold_start_from=None, amend: dict | None = None) -> RunDirectory:
    """Run the recipe ``config`` (a name or YAML path) into the new directory ``out``, or continue the run
    in ``resume``; returns the run directory. ``progress(phase_name, steps_done, budget)`` hears of progress.
    ``cold_start_from`` (a new run only) is a run whose S0 this one adopts instead of training its own.
    ``amend`` (a resumed run only) changes when its remaining phases end (`RunDirectory.amend`).
    SIGTERM and Ctrl-C stop the run with a checkpoint of the phase that was learning (a second one at once,
    from the last checkpoint), and ``resume`` continues from it."""
    if (config is None) == (resume is None):
        raise ValueError("give either a recipe (config) and out, or resume=RUN_DIR")
    if amend and resume is None:
        raise ValueError("amend goes with a resumed run; a new run takes its settings from its recipe")
    if resume is not None:
        if cold_start_from is not None:
            raise ValueError("cold_start_from goes with a new run; a resumed run keeps the cold start it had")
        run = RunDirectory.open(resume)
        if amend:
            run.amend(amend, check=check_machine)
        return train_recipe(run.recipe, resume, True, progress, workers)
    if out is None:
        raise ValueError("out (the new run directory) is needed with a recipe")
    recipe = load_recipe(config)
    if recipe.sweep:
        raise ValueError(f"recipe {recipe.name!r} is a sweep of {recipe.sweep[0]}: run it with "
                         f"pb_pursuit.training.sweep.run_sweep (pb-pursuit train --config does)")
    return train_recipe(recipe, out, False, progress, workers, cold_start_from)


def train_recipe(recipe: Recipe, out, resume: bool = False, progress=None, workers: int | None = None,
                 cold_start_from=None):
    """`train` for a checked `Recipe`: a new run in ``out``, or (``resume``) the continuation of the run there."""
    check_machine(recipe)
    if resume:
        run = RunDirectory.open(out)
    else:
        source = None if cold_start_from is None else _cold_start_source(recipe, cold_start_from)
        run = RunDirectory.create(out, recipe, environment=_environment(recipe))
        if source is not None:
            run.manifest["cold_start_from"] = str(source.root.resolve())
            run.save_manifest()
    previous = {}
    if _main_thread():
        for signum in (signal.SIGTERM, signal.SIGINT):
            if signal.getsignal(signum) is not signal.SIG_IGN:  # a job started in the background keeps ignoring it
                previous[signum] = signal.signal(signum, _interrupt)
    try:
        _schedule(run, run.recipe, progress, workers)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return run


def check_machine(recipe: Recipe) -> None:
    """ValueError naming the key when ``recipe`` asks for a bfloat16 update this machine would emulate
    (`pb_pursuit.training.ppo.check_update_precision`); checked before anything is written, a run's or an
    amendment's."""
    for team in ROLES:
        overridden = team == "chaser" and "update_precision" in dict(recipe.ppo_chaser)
        ppo.check_update_precision(recipe.ppo_for(team), "ppo_chaser" if overridden else "ppo")


def _schedule(run: RunDirectory, recipe: Recipe, progress, workers) -> None:
    if run.manifest["finished"]:
        return
    schedule, n_chasers = recipe.schedule, int(recipe.game_settings.get("n_chasers", 2))
    if schedule.cold_start_steps:
        source = run.manifest.get("cold_start_from")
        if source and any(run.finished(name) is None for name in COLD_START_PHASES):  # once copied, not needed
            _adopt_cold_start(run, RunDirectory.open(source))
        phase = Phase("S0", "runner", None, 0, schedule.cold_start_steps, stop_rule=False)
        _run_phase(run, recipe, phase, progress, workers, evaluate_in=("random", 0))
        _widen_cold_start(run, recipe, n_chasers)
    for k, (team, opponent, last_phase) in enumerate(_phases(run, recipe), start=1):
        previous, rule = run.last_of(team), recipe.phase_for(team)
        budget = (schedule.direct_steps or recipe.ppo.rollout) if schedule.kind == "direct" else rule.max_steps
        phase = Phase(f"S{k}", team, opponent, n_chasers, budget, stop_rule=schedule.kind != "direct",
                      warm_from=None if previous is None else str(Path(previous["policy"]).parent),
                      select_best=rule.select == "best" and schedule.kind != "direct")
        # a "direct" run's turns are short: only its last is evaluated
        evaluated = schedule.kind != "direct" or last_phase
        record = _run_phase(run, recipe, phase, progress, workers,
                            evaluate_in=(schedule.eval_scenario, n_chasers) if evaluated else None)
        if schedule.kind == "ams" and schedule_converged(k, record["sr_runner"], record["sr_chaser"], schedule.eta,
                                                         schedule.min_phases):
            run.finish("converged")
            return
    run.finish("k_max" if schedule.kind == "ams" else "done")


def _phases(run: RunDirectory, recipe: Recipe):
    """(team, opponent spec, whether it is the last) of phases S1, S2, ... as the recipe's kind lays them out
    ("direct": k_max turns of each team)."""
    schedule = recipe.schedule
    if schedule.kind == "fixed":
        for k, entry in enumerate(schedule.phases, start=1):
            yield entry["team"], entry.get("opponent") or schedule.opponent(entry["team"]), k == len(schedule.phases)
        return
    count = schedule.k_max if schedule.kind == "ams" else 2 * schedule.k_max
    for k in range(1, count + 1):
        team = schedule.first_team if k % 2 else OTHER[schedule.first_team]
        yield team, _latest_policy(run, OTHER[team]) or schedule.opponent(team), k == count


def _latest_policy(run: RunDirectory, team: str) -> str | None:
    record = run.last_of(team)
    return None if record is None else str(run.root / record["policy"])


def _run_phase(run, recipe, phase: Phase, progress, workers, evaluate_in) -> dict:
    record = run.finished(phase.name)
    if record is not None:
        return record
    log.info("phase %s: %s against %s, up to %d steps", phase.name, phase.team, phase.opponent, phase.budget)
    done = [0]

    def advance(steps):
        done[0] += steps
        if progress is not None:
            progress(phase.name, done[0], phase.budget)

    code = commit()  # the code this process loaded: a run resumed on newer code says which code trained each phase
    record = train_phase(run, recipe, phase, recipe.seed, on_progress=advance)
    record["commit"] = code
    if evaluate_in is None:
        record.update(sr_runner=None, sr_chaser=None)
    else:
        record.update(_evaluate(run, recipe, record, *evaluate_in, workers))
    _publish(run, phase, record)
    run.record(record)
    shutil.rmtree(run.checkpoint_dir(phase.name), ignore_errors=True)
    return record


def _evaluate(run, recipe, record, scenario, n_chasers, workers) -> dict:
    """sr_r and sr_c of the teams' latest policies over ``eval_episodes`` deterministic, seeded episodes."""
    policies = {record["team"]: str(run.root / record["policy"])}
    other = OTHER[record["team"]]
    policies[other] = _latest_policy(run, other) or recipe.schedule.opponent(record["team"])
    if n_chasers == 0:
        policies["chaser"] = "random"
    dynamics, game = evaluation_game(recipe)
    result = evaluate(policies["runner"], policies["chaser"], recipe.schedule.eval_episodes, scenario=scenario,
                      n_chasers=n_chasers, dynamics=dynamics, seed=10_000_000, workers=workers or
                      team_envs.worker_count(recipe.schedule.eval_episodes), **game)
    sr_runner = result["success_rate"]  # every other outcome is the chasers' success
    return {"sr_runner": sr_runner, "sr_chaser": 1.0 - sr_runner, "sr_runner_interval": result["success_interval"],
            "eval": {"runner": _relative(run, policies["runner"]), "chasers": _relative(run, policies["chaser"]),
                     "scenario": scenario, "episodes": result["episodes"], "counts": result["counts"]}}


def _relative(run: RunDirectory, spec: str) -> str:
    """A policy file of the run as a path relative to it (the run may move); other specs as they are."""
    path = Path(spec)
    return str(path.relative_to(run.root)) if path.is_absolute() and path.is_relative_to(run.root) else spec


def _publish(run: RunDirectory, phase: Phase, record: dict) -> None:
    """Copy the phase's policy to RUN/<team>.onnx, the team's latest (before the manifest names the phase)."""
    source = run.root / record["policy"]
    with atomic_path(run.root / f"{phase.team}.onnx") as temporary:
        shutil.copyfile(source, temporary)


def _widen_cold_start(run: RunDirectory, recipe: Recipe, n_chasers: int) -> None:
    """S0's runner (trained alone) as a runner of the n-chaser game: phase "S0+" holds it with its input layer
    widened, the chaser inputs at zero weight, so that it flies exactly as S0 did until it learns to see them."""
    if run.finished("S0+") is not None or n_chasers == 0:
        return
    folder = run.phase_dir("S0+")
    venv = team_envs.runner_venv(recipe, "random", n_chasers, recipe.seed)
    try:
        model, normalized = warm_learner(recipe, run.phase_dir("S0"), venv, recipe.seed)
        statistics = team_envs.statistics_of(normalized)
        contract = contract_of(recipe, "runner", n_chasers)
        save_sb3(model, folder / MODEL, normalization=statistics, **contract)
        save_statistics(folder / STATISTICS, statistics)
        ppo.export_policy(model, folder / "runner.onnx", statistics, **contract)
    finally:
        venv.close()
    s0 = run.finished("S0")
    record = {"phase": "S0+", "team": "runner", "opponent": None, "n_chasers": n_chasers, "steps": 0,
              "episodes": 0, "wall_s": 0.0, "steps_per_s": None, "stop": "widened",
              "sr_runner": s0["sr_runner"], "sr_chaser": s0["sr_chaser"],
              "policy": str((folder / "runner.onnx").relative_to(run.root))}
    _publish(run, Phase("S0+", "runner", None, n_chasers, 0, False), record)
    run.record(record)


COLD_START_SECTIONS = ("game", "shaping", "ppo", "seed")  # what S0's training depends on, with its budget


def _cold_start_source(recipe: Recipe, source_dir) -> RunDirectory:
    """The run ``source_dir`` if its S0 is the one ``recipe`` would train: finished, with the same game,
    shaping, PPO settings, seed, S0 budget and evaluation; ValueError naming what differs."""
    source = RunDirectory.open(source_dir)
    if not recipe.schedule.cold_start_steps:
        raise ValueError(f"recipe {recipe.name!r} has no cold start (schedule.cold_start_steps is 0) to take "
                         f"from {source.root}")
    if source.finished("S0") is None:
        raise ValueError(f"{source.root} has not finished its S0 yet; resume it first, or train this run's own")
    mine, theirs = recipe.as_dict(), source.recipe.as_dict()
    differences = [key for key in COLD_START_SECTIONS if mine[key] != theirs[key]]
    differences += [f"schedule.{key}" for key in ("cold_start_steps", "eval_episodes")
                    if mine["schedule"][key] != theirs["schedule"][key]]
    if differences:
        raise ValueError(f"the S0 of {source.root} (recipe {source.recipe.name!r}) is not the one recipe "
                         f"{recipe.name!r} trains: they differ in {', '.join(differences)}")
    return source


def _adopt_cold_start(run: RunDirectory, source: RunDirectory) -> None:
    """Copy S0 and S0+ (the phase folders, then their records) from ``source``; phases already copied stay."""
    for name in COLD_START_PHASES:
        record = source.finished(name)
        if record is None or run.finished(name) is not None:
            continue
        shutil.rmtree(run.phase_dir(name), ignore_errors=True)  # a copy cut short by a kill
        shutil.copytree(source.phase_dir(name), run.phase_dir(name), ignore=shutil.ignore_patterns("checkpoint"))
        _publish(run, Phase(name, "runner", None, record["n_chasers"], 0, False), record)
        run.record({**record, "copied_from": str(source.root)})


def _environment(recipe: Recipe) -> dict:
    """Every env setting of the run, defaults included, so that the policies' contract is complete."""
    import dataclasses

    from pb_pursuit.game import GameConfig

    settings = recipe.game_settings
    fields = {f.name for f in dataclasses.fields(GameConfig)}
    config = GameConfig(**{k: v for k, v in settings.items() if k in fields})
    values = {k: v for k, v in dataclasses.asdict(config).items() if k != "arena"}
    values["arena"] = dataclasses.asdict(config.arena)
    for key in ("scenario", "randomization", "latency"):
        values[key] = settings.get(key, "random" if key == "scenario" else "none")
    return values


def _interrupt(signum, frame):
    """SIGTERM or Ctrl-C: a learning phase stops at its next step with a checkpoint (`request_stop`); outside
    one, or at a second signal, the run stops at once (the last checkpoint stays)."""
    if not request_stop():
        raise KeyboardInterrupt(f"signal {signum}")


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread() and os.name == "posix"
