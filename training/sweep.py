"""A sweep: the independent training runs of a recipe with a ``sweep`` key (one per value), side by side on a
process pool or on a Ray cluster, each into its own run directory under the sweep's.

    OUT/sweep.json          the sweep's recipe and its variants, {label: run directory}
    OUT/<label>/            one ordinary run directory per variant (`pb_pursuit.training.run_dir`)

Each variant is seeded by its recipe alone, so a variant trains the same on either backend and with any number
of workers; resuming a sweep resumes every variant (finished ones do nothing).
"""
from __future__ import annotations

import json
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from pb_pursuit.common.atomic_write import write_json
from pb_pursuit.common.checks import check_choice, check_count
from pb_pursuit.common.vocabulary import BACKENDS
from pb_pursuit.training.recipe import from_dict, load_recipe

SWEEP = "sweep.json"


def _train_variant(recipe_data: dict, folder: str, resume: bool) -> dict:
    """One variant's run, in a worker: a new run, or the continuation of one begun before."""
    from pb_pursuit.training.report import write_report
    from pb_pursuit.training.schedule import train_recipe

    run = train_recipe(from_dict(recipe_data), folder, resume=resume)
    write_report(run)
    return {"folder": folder, "stop": run.manifest["stop"], "phases": len(run.manifest["phases"])}


def run_sweep(config=None, out=None, resume=None, workers: int = 1, backend: str = "local",
              ray_address: str | None = None) -> dict:
    """Train every variant of the sweep recipe ``config`` into ``out`` (or continue the sweep in ``resume``) on
    ``workers`` processes or Ray tasks; returns {label: summary of its run}."""
    check_count("workers", workers, minimum=1)
    check_choice("backend", backend, BACKENDS)
    if (config is None) == (resume is None):
        raise ValueError("give either a sweep recipe (config) and out, or resume=SWEEP_DIR")
    if resume is not None:
        root = Path(resume)
        path = root / SWEEP
        if not path.is_file():
            raise ValueError(f"{root} is not a sweep (no {SWEEP})")
        try:
            recipe = from_dict(json.loads(path.read_text(encoding="utf-8"))["recipe"])
        except (ValueError, KeyError, TypeError) as exc:  # not JSON, no recipe, or a recipe that is wrong
            raise ValueError(f"{path} is damaged ({type(exc).__name__}: {exc}); restore it") from None
    else:
        recipe = load_recipe(config)
        if not recipe.sweep:
            raise ValueError(f"recipe {recipe.name!r} has no sweep; train it with pb-pursuit train --config")
        root = Path(out)
        if root.exists() and any(root.iterdir()):
            raise ValueError(f"{root} exists and is not empty; pick a new --out, or --resume a sweep")
    variants = recipe.variants()
    jobs = [(variant.as_dict(), str(root / label), (root / label / "manifest.json").is_file())
            for label, variant in variants]
    write_json(root / SWEEP, {"recipe": recipe.as_dict(), "variants": {label: label for label, _ in variants}})
    if backend == "ray":
        results = _on_ray(jobs, ray_address)
    elif workers == 1:
        results = [_train_variant(*job) for job in jobs]
    else:
        # spawned, not forked: a forked worker would inherit this process's forkserver, which is not its child;
        # the workers are not daemons, so each run can start its own env processes
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=context) as pool:
            results = list(pool.map(_train_variant, *zip(*jobs)))
    return {label: result for (label, _), result in zip(variants, results)}


def _on_ray(jobs, address):
    import ray

    if not ray.is_initialized():
        ray.init(address=address or os.environ.get("RAY_ADDRESS"), include_dashboard=False, log_to_driver=False)
    task = ray.remote(_train_variant)
    return ray.get([task.remote(*job) for job in jobs])
