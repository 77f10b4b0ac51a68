"""`evaluate`: episodes between a runner and a chaser policy, summed up with intervals."""
from __future__ import annotations

from pb_pursuit.common.checks import MAX_EPISODES, MAX_SEED, MAX_WORKERS, check_choice, check_count
from pb_pursuit.common.vocabulary import BACKENDS
from pb_pursuit.eval.results import summarise
from pb_pursuit.game import FlightGeometry, resolve_scenario


def evaluate(runner: str, chasers: str, episodes: int, scenario: str = "paper-test", n_chasers: int = 2,
             runner_speed: float | None = None, dynamics: str = "tello", seed: int = 0, workers: int = 1,
             backend: str = "local", angle: float | None = None, ray_address: str | None = None, progress=None,
             **game) -> dict:
    """Fly ``episodes`` episodes of ``runner`` against ``chasers`` (specs for `pb_pursuit.eval.specs.policy_spec`)
    in ``scenario`` (``angle`` [deg] picks the flight-geometry line), episode e seeded with ``seed + e``, on
    ``workers`` processes (``backend="local"``) or Ray actors (``"ray"``, at ``ray_address`` or
    $RAY_ADDRESS, else a local Ray). ``runner_speed`` [m/s] is the runner's vmax (the chasers keep the game's),
    ``dynamics`` "tello" or "paper"; other keywords are game settings. ``progress(n)`` is called as episodes
    finish. Returns `pb_pursuit.eval.results.summarise`'s dict plus the settings: nothing in it depends on how
    the episodes were spread, so the same call returns the same dict with any workers or backend.

    Everything is checked before any episode runs: bad specs, contracts that do not fit the game and unknown
    settings raise ValueError (FileNotFoundError for a missing file)."""
    check_count("episodes", episodes, minimum=1, maximum=MAX_EPISODES)
    check_count("workers", workers, minimum=1, maximum=MAX_WORKERS)
    check_count("seed", seed, maximum=MAX_SEED)
    check_choice("backend", backend, BACKENDS)
    if progress is not None and not callable(progress):
        raise ValueError(f"progress must be a function of the number of episodes finished, or None, got "
                         f"{progress!r}")
    if ray_address is not None and backend != "ray":
        raise ValueError(f"ray_address is for backend='ray'; backend={backend!r} flies the episodes here")
    if runner_speed is not None and "runner_vmax" in game:
        raise ValueError("give the runner's speed once: runner_speed or the game setting runner_vmax, not both")
    # the simulator only when episodes are flown: the flight laptop imports this package's results and specs
    from pb_pursuit.eval import backends
    from pb_pursuit.eval.episodes import EpisodeWorker, EvalJob

    if angle is not None:
        if scenario != "flight-geometry":
            raise ValueError(f"angle picks a line of the flight-geometry scenario, not of {scenario!r}")
        scenario = FlightGeometry(angle=angle)
    settings = dict(game, dynamics=dynamics)
    if runner_speed is not None:
        settings["runner_vmax"] = runner_speed
    job = EvalJob(runner=runner, chasers=chasers, n_chasers=n_chasers, scenario=scenario,
                  game=tuple(sorted(settings.items())))
    here = EpisodeWorker(job)  # builds the game and both pilots here: every mistake is raised before any work
    seeds = [seed + e for e in range(episodes)]
    if backend == "local" and workers == 1:
        rows = backends.run_here(here, seeds, progress)
    else:
        here.close()
        if backend == "ray":
            rows = backends.run_ray(job, seeds, workers, ray_address, progress)
        else:
            _check_picklable(job)
            rows = backends.run_pool(job, seeds, min(workers, episodes), progress)
    scenario_name = resolve_scenario(scenario).name
    return {"runner": runner, "chasers": chasers, "n_chasers": n_chasers, "scenario": scenario_name, "angle": angle,
            "dynamics": dynamics, "runner_speed": runner_speed, "seed": seed, "game": dict(game), **summarise(rows)}


def _check_picklable(job) -> None:
    """ValueError unless ``job`` can go to the pool's worker processes: a scenario given as a lambda or a local
    function cannot (Ray, which sends it with cloudpickle, can)."""
    import pickle

    try:
        pickle.dumps(job)
    except (pickle.PicklingError, AttributeError, TypeError) as exc:
        raise ValueError(f"with more than one local worker the episodes are flown in other processes, and this "
                         f"job cannot be sent there ({exc}); give the scenario as a module-level function, or use "
                         f"workers=1 or the ray backend") from None
