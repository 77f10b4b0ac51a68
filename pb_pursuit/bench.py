"""`pb-pursuit bench`: Simulator and game-env throughput against the PyBullet floor, all measured in this run.

The floor is ../shared/bench/pybullet_floor.py (what any per-motor drone simulator must do through PyBullet's
Python API, and nothing else), run as a subprocess with the same drone count and rates. Measurements
alternate between the two and the best of each is kept, so a burst of load on a shared machine does not
decide the ratio.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from pb_pursuit.simulator import Simulator

FLOOR_ENV = "PB_PURSUIT_FLOOR"


def find_floor_script(explicit: str | None = None) -> Path:
    """The floor script: ``explicit`` (which must exist), else $PB_PURSUIT_FLOOR, else
    shared/bench/pybullet_floor.py beside the checkout or the working directory."""
    if explicit:
        if not Path(explicit).is_file():
            raise FileNotFoundError(f"floor script {explicit} does not exist")
        return Path(explicit)
    candidates = [os.environ[FLOOR_ENV]] if os.environ.get(FLOOR_ENV) else []
    for root in (Path(__file__).resolve().parents[1], Path.cwd()):
        candidates += [root / "shared/bench/pybullet_floor.py", root.parent / "shared/bench/pybullet_floor.py"]
    for candidate in candidates:
        if Path(candidate).is_file():
            return Path(candidate)
    raise FileNotFoundError(f"pybullet_floor.py not found (looked at {', '.join(map(str, candidates))}); "
                            f"pass --floor PATH or set ${FLOOR_ENV}")


def floor_ctrl_steps_per_s(script: Path, drones: int, pyb_hz: int, ctrl_hz: int, substeps: int) -> float:
    out = subprocess.run([sys.executable, str(script), "--drones", str(drones), "--pyb-hz", str(pyb_hz),
                          "--ctrl-hz", str(ctrl_hz), "--substeps", str(substeps), "--json"],
                         check=True, capture_output=True, text=True).stdout
    return float(json.loads(out.strip().splitlines()[-1])["floor_ctrl_steps_per_s"])


def simulator_ctrl_steps_per_s(drones: int, physics: str, pyb_hz: int, ctrl_hz: int, steps: int) -> float:
    """Control steps per second of the Simulator flying its drones through a slow manoeuvre.

    The drones fly between 0.3 and 1.7 m, so the lowest is in ground-effect range and its ray is cast every
    substep, and each flies over another's wake: no effect is skipped."""
    with Simulator(drones, physics=physics, pyb_hz=pyb_hz, ctrl_hz=ctrl_hz, seed=0) as sim:
        sim.reset(np.column_stack([np.linspace(-1.0, 1.0, drones) * 0.2, np.zeros(drones),
                                   np.linspace(0.3, 1.7, drones)]))
        cmd = np.zeros((drones, 4))
        sim.step(cmd)  # compile / load the kernel outside the timing
        start = time.perf_counter()
        for k in range(steps):
            cmd[:, 0] = 0.3 * np.sin(k / ctrl_hz)
            sim.step(cmd)
        return steps / (time.perf_counter() - start)


def env_steps_per_s(drones: int, physics: str, pyb_hz: int, ctrl_hz: int, steps: int) -> float:
    """Steps per second of the PettingZoo game with ``drones - 1`` chasers, every agent hovering."""
    from pb_pursuit.pursuit_evasion_v0 import parallel_env

    env = parallel_env(n_chasers=drones - 1, physics=physics, pyb_hz=pyb_hz, ctrl_hz=ctrl_hz,
                       max_steps=steps + 1)
    try:
        env.reset(seed=0)
        actions = {agent: np.zeros(4, dtype=np.float32) for agent in env.agents}
        env.step(actions)
        start = time.perf_counter()
        for _ in range(steps):
            env.step(actions)
        return steps / (time.perf_counter() - start)
    finally:
        env.close()


def run_bench(drones=3, physics="full", pyb_hz=240, ctrl_hz=48, steps=3000, repeats=3, floor_script=None,
              progress=None) -> dict:
    """Alternate floor and Simulator measurements ``repeats`` times; keep the best of each."""
    script = find_floor_script(floor_script)
    floor, sim, env = [], [], []
    for _ in range(repeats):
        floor.append(floor_ctrl_steps_per_s(script, drones, pyb_hz, ctrl_hz, steps * (pyb_hz // ctrl_hz)))
        sim.append(simulator_ctrl_steps_per_s(drones, physics, pyb_hz, ctrl_hz, steps))
        env.append(env_steps_per_s(drones, physics, pyb_hz, ctrl_hz, steps))
        if progress:
            progress()
    return {"drones": drones, "physics": physics, "pyb_hz": pyb_hz, "ctrl_hz": ctrl_hz,
            "floor_ctrl_steps_per_s": round(max(floor)), "simulator_ctrl_steps_per_s": round(max(sim)),
            "simulator_vs_floor": round(max(sim) / max(floor), 3), "env_steps_per_s": round(max(env)),
            "env_vs_simulator": round(max(env) / max(sim), 3), "floor_script": str(script)}
