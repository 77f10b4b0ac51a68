"""`pb-pursuit bench`: Simulator and game-env throughput against the PyBullet floor, all measured in this run.

The floor is ../shared/bench/pybullet_floor.py (what any per-motor drone simulator must do through PyBullet's
Python API, and nothing else), run as a subprocess with the same drone count and rates. Measurements
alternate between the floor and the Simulator, and the game env is timed against the Simulator in alternating
chunks in one process (same drones, physics, placement and manoeuvre); the best of each is kept, so a burst of
load on a shared machine does not decide the ratios.
"""
from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from pb_pursuit.cli.output import add_json_option, console, fail, progress, write_result
from pb_pursuit.cli.tables import results_table
from pb_pursuit.common.assets import find_shared
from pb_pursuit.common.vocabulary import PHYSICS

FLOOR_ENV = "PB_PURSUIT_FLOOR"
CHUNK = 250  # control steps per timed chunk of the Simulator / game comparison (about 0.1 s each)


def find_floor_script(explicit: str | None = None) -> Path:
    """The floor script: ``explicit`` (which must exist), else $PB_PURSUIT_FLOOR, else
    shared/bench/pybullet_floor.py in or beside the checkout or the working directory."""
    if explicit:
        if not Path(explicit).is_file():
            raise FileNotFoundError(f"floor script {explicit} does not exist")
        return Path(explicit)
    try:
        return find_shared("bench/pybullet_floor.py", FLOOR_ENV)
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"{exc}, or pass --floor PATH") from None


def floor_ctrl_steps_per_s(script: Path, drones: int, pyb_hz: int, ctrl_hz: int, substeps: int) -> float:
    out = subprocess.run([sys.executable, str(script), "--drones", str(drones), "--pyb-hz", str(pyb_hz),
                          "--ctrl-hz", str(ctrl_hz), "--substeps", str(substeps), "--json"],
                         check=True, capture_output=True, text=True).stdout
    return float(json.loads(out.strip().splitlines()[-1])["floor_ctrl_steps_per_s"])


def bench_positions(drones: int) -> np.ndarray:
    """Where both timed runs start: the drones between 0.3 and 1.7 m, so the lowest is in ground-effect range
    and its ray is cast every substep, and each flies over another's wake: no effect is skipped."""
    return np.column_stack([np.linspace(-1.0, 1.0, drones) * 0.2, np.zeros(drones), np.linspace(0.3, 1.7, drones)])


def bench_vx(k: int, ctrl_hz: int) -> float:
    """The slow manoeuvre both timed runs fly: forward speed [m/s] at control step k."""
    return 0.3 * np.sin(k / ctrl_hz)


def simulator_and_env_steps_per_s(drones: int, physics: str, pyb_hz: int, ctrl_hz: int, steps: int,
                                  chunk: int = CHUNK) -> tuple[float, float]:
    """Control steps per second of the bare Simulator and of the PettingZoo game, best chunk of each.

    Both fly the bench manoeuvre from the bench placement side by side in this process, timed in alternating
    chunks of ``chunk`` steps, so that both see the same load. The game has ``drones - 1`` chasers and the
    Simulator's target position, and each of its steps returns observations, rewards, outcome checks and infos
    as a user gets them."""
    from pb_pursuit.core.simulator import Simulator  # here, so that the command line starts without PyBullet
    from pb_pursuit.envs.pursuit_evasion import parallel_env
    from pb_pursuit.game import Spawn

    positions = bench_positions(drones)
    env = parallel_env(n_chasers=drones - 1, physics=physics, pyb_hz=pyb_hz, ctrl_hz=ctrl_hz, max_steps=steps + 2,
                       scenario=lambda rng, config: Spawn(np.asarray(config.arena.target_position), positions[0],
                                                          positions[1:], np.zeros(drones)))
    with Simulator(drones, physics=physics, pyb_hz=pyb_hz, ctrl_hz=ctrl_hz, seed=0) as sim, contextlib.closing(env):
        sim.reset(positions)
        env.reset(seed=0)
        cmd = np.zeros((drones, 4))
        commands = np.zeros((drones, 4), dtype=np.float32)  # vmax = 1 m/s: the normalised actions are m/s
        actions = dict(zip(env.agents, commands))

        def fly_simulator(k):
            cmd[:, 0] = bench_vx(k, ctrl_hz)
            sim.step(cmd)

        def fly_env(k):
            commands[:, 0] = bench_vx(k, ctrl_hz)
            env.step(actions)

        best = [0.0, 0.0]
        fly_simulator(0)  # compile / load the kernels outside the timing
        fly_env(0)
        for first in range(1, steps + 1, chunk):
            ks = range(first, min(first + chunk, steps + 1))
            for i, fly in enumerate((fly_simulator, fly_env)):
                start = time.perf_counter()
                for k in ks:
                    fly(k)
                best[i] = max(best[i], len(ks) / (time.perf_counter() - start))
        return best[0], best[1]


def run_bench(drones=3, physics="full", pyb_hz=240, ctrl_hz=48, steps=3000, repeats=3, floor_script=None,
              progress=None) -> dict:
    """Alternate floor and Simulator / game measurements ``repeats`` times; keep the best of each."""
    script = find_floor_script(floor_script)
    floor, sim, env = [], [], []
    for _ in range(repeats):
        floor.append(floor_ctrl_steps_per_s(script, drones, pyb_hz, ctrl_hz, steps * (pyb_hz // ctrl_hz)))
        sim_rate, env_rate = simulator_and_env_steps_per_s(drones, physics, pyb_hz, ctrl_hz, steps)
        sim.append(sim_rate)
        env.append(env_rate)
        if progress:
            progress()
    return {"drones": drones, "physics": physics, "pyb_hz": pyb_hz, "ctrl_hz": ctrl_hz,
            "floor_ctrl_steps_per_s": round(max(floor)), "simulator_ctrl_steps_per_s": round(max(sim)),
            "simulator_vs_floor": round(max(sim) / max(floor), 3), "env_steps_per_s": round(max(env)),
            "env_vs_simulator": round(max(env) / max(sim), 3), "env_vs_floor": round(max(env) / max(floor), 3),
            "floor_script": str(script)}


def register(sub) -> None:
    parser = sub.add_parser("bench", help="Simulator control steps/s as a fraction of the PyBullet floor")
    parser.add_argument("--drones", type=int, default=3)
    parser.add_argument("--physics", default="full", choices=PHYSICS)
    parser.add_argument("--steps", type=int, default=3000, help="control steps per measurement")
    parser.add_argument("--repeats", type=int, default=3, help="alternating measurements; the best counts")
    parser.add_argument("--floor", metavar="PATH", help="pybullet_floor.py (default: ../shared/bench/)")
    add_json_option(parser, "the figures")
    parser.set_defaults(func=run)


def run(args) -> int:
    with progress("floor vs simulator", args.repeats) as advance:
        try:
            result = run_bench(drones=args.drones, physics=args.physics, steps=args.steps, repeats=args.repeats,
                               floor_script=args.floor, progress=advance)
        except FileNotFoundError as exc:
            return fail(exc)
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
    write_result(args, result)
    return 0
