"""`pb-pursuit bench`: Simulator and game-env throughput, each as a ratio to a reference measured in this run.

The Simulator against the floor: ../shared/bench/pybullet_floor.py (what any per-motor drone simulator must do
through PyBullet's Python API, and nothing else), run as a subprocess with the same drone count and rates,
alternating with the Simulator flying the same placement and manoeuvre. The game env against the Simulator:
whole episodes (APF against PID on seeded random spawns), recorded once, then replayed from the same starts
with the same commands through the env and through its own Simulator bare, resets included, interleaved episode
by episode. The best of the repeats is kept, so a burst of load on a shared machine does not decide the ratios.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from pb_pursuit.cli.output import add_json_option, check_outputs, console, fail, progress, write_result
from pb_pursuit.cli.tables import results_table
from pb_pursuit.common.assets import find_shared
from pb_pursuit.common.checks import MAX_BENCH_STEPS, MAX_CHASERS, MAX_EPISODES, MAX_REPEATS, check_count
from pb_pursuit.common.vocabulary import PHYSICS, UPDATE_PRECISIONS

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


def simulator_steps_per_s(drones: int, physics: str, pyb_hz: int, ctrl_hz: int, steps: int,
                          chunk: int = CHUNK) -> float:
    """Control steps per second of the bare Simulator flying the bench manoeuvre from the bench placement, the
    best chunk of ``chunk`` steps (the floor script flies the same)."""
    from pb_pursuit.core.simulator import Simulator  # here, so that the command line starts without PyBullet

    with Simulator(drones, physics=physics, pyb_hz=pyb_hz, ctrl_hz=ctrl_hz, seed=0) as sim:
        sim.reset(bench_positions(drones))
        cmd = np.zeros((drones, 4))
        sim.step(cmd)  # compile / load the kernels outside the timing
        best = 0.0
        for first in range(1, steps + 1, chunk):
            ks = range(first, min(first + chunk, steps + 1))
            start = time.perf_counter()
            for k in ks:
                cmd[:, 0] = bench_vx(k, ctrl_hz)
                sim.step(cmd)
            best = max(best, len(ks) / (time.perf_counter() - start))
        return best


@dataclasses.dataclass(frozen=True)
class RecordedEpisode:
    """One episode as flown: its start (positions (n, 3), yaws (n,), target (3,)), the live agents' actions
    each step, the velocity commands (n, 4) they became, and the drones whose motors the game cut after each
    step (chasers that crashed out), so that the Simulator replays the same flight."""

    positions: np.ndarray
    yaws: np.ndarray
    target: np.ndarray
    actions: list
    commands: np.ndarray
    cut: np.ndarray


def record_episodes(drones: int, physics: str, pyb_hz: int, ctrl_hz: int, episodes: int) -> list:
    """APF against PID on the seeded random spawns 0, 1, ... (flown as `pb-pursuit eval` flies them): what each
    episode's replays need."""
    from pb_pursuit.eval.episodes import EpisodeWorker, EvalJob

    worker = EpisodeWorker(EvalJob("apf", "pid", n_chasers=drones - 1, scenario="random",
                                   game=(("ctrl_hz", ctrl_hz), ("physics", physics), ("pyb_hz", pyb_hz))))
    env = worker.env
    try:
        recorded = []
        for seed in range(episodes):
            actions, commands, cut = [], [], []
            for step, _, terminations in worker.steps(seed):
                if step is None:
                    start = (env.sim.positions, env.sim.yaws, env.target.copy())
                    continue
                actions.append(step)
                commands.append(env.commands)
                cut.append([bool(terminations.get(agent)) and bool(env.agents) for agent in env.possible_agents])
            recorded.append(RecordedEpisode(*start, actions, np.array(commands), np.array(cut)))
        return recorded
    finally:
        worker.close()


def episode_replay_rates(recorded: list, physics: str, pyb_hz: int, ctrl_hz: int, repeats: int) -> dict:
    """The recorded episodes replayed, resets included, through the PettingZoo game and through the bare
    Simulator, interleaved episode by episode (which goes first alternating) so both see the same load; the best
    of ``repeats`` passes. The bare replays fly the env's own Simulator, so that the ratio is the env's own work
    and not where two PyBullet worlds happen to lie in memory. Control steps per second of each, their ratio
    and the game's mean reset time [ms]."""
    from pb_pursuit.envs.pursuit_evasion import parallel_env
    from pb_pursuit.game import Spawn

    drones = len(recorded[0].positions)
    starts = {}
    env = parallel_env(n_chasers=drones - 1, physics=physics, pyb_hz=pyb_hz, ctrl_hz=ctrl_hz,
                       scenario=lambda rng, config: starts["next"])
    sim = env.sim

    def through_env(episode, spent):
        starts["next"] = Spawn(episode.target, episode.positions[0], episode.positions[1:], episode.yaws)
        start = time.perf_counter()
        env.reset(seed=0)
        spent["reset"] += time.perf_counter() - start
        for actions in episode.actions:
            env.step(actions)
        spent["env"] += time.perf_counter() - start

    def through_simulator(episode, spent):
        start = time.perf_counter()
        sim.reset(episode.positions, yaws=episode.yaws, target=episode.target)
        for command, cut in zip(episode.commands, episode.cut):
            sim.step(command)
            if cut.any():
                sim.cut_motors(cut)
        spent["simulator"] += time.perf_counter() - start

    steps = sum(len(episode.actions) for episode in recorded)
    best = {"env": np.inf, "simulator": np.inf, "reset": np.inf}
    with contextlib.closing(env):
        for repeat in range(repeats + 1):  # the first pass warms up, the others count
            spent = {"env": 0.0, "simulator": 0.0, "reset": 0.0}
            for k, episode in enumerate(recorded):
                for fly in (through_env, through_simulator)[::1 if k % 2 == 0 else -1]:
                    fly(episode, spent)
            if repeat > 0:
                best = {key: min(best[key], spent[key]) for key in best}
    return {"episodes": len(recorded), "episode_steps": steps, "env_episode_steps_per_s": round(steps / best["env"]),
            "simulator_episode_steps_per_s": round(steps / best["simulator"]),
            "env_vs_simulator_episodes": round(best["simulator"] / best["env"], 3),
            "reset_ms": round(1e3 * best["reset"] / len(recorded), 3)}


def run_bench(drones=3, physics="full", pyb_hz=240, ctrl_hz=48, steps=3000, repeats=3, episodes=20,
              floor_script=None, progress=None) -> dict:
    """Alternate floor and Simulator measurements ``repeats`` times (the best of each counts), then replay
    ``episodes`` whole episodes through the game and the Simulator."""
    check_count("drones", drones, minimum=2, maximum=MAX_CHASERS + 1)
    check_count("steps", steps, minimum=1, maximum=MAX_BENCH_STEPS)
    check_count("repeats", repeats, minimum=1, maximum=MAX_REPEATS)
    check_count("episodes", episodes, minimum=1, maximum=MAX_EPISODES)
    script = find_floor_script(floor_script)
    floor, sim = [], []
    for _ in range(repeats):
        floor.append(floor_ctrl_steps_per_s(script, drones, pyb_hz, ctrl_hz, steps * (pyb_hz // ctrl_hz)))
        sim.append(simulator_steps_per_s(drones, physics, pyb_hz, ctrl_hz, steps))
        if progress:
            progress()
    replay = episode_replay_rates(record_episodes(drones, physics, pyb_hz, ctrl_hz, episodes), physics, pyb_hz,
                                  ctrl_hz, repeats)
    if progress:
        progress()
    return {"drones": drones, "physics": physics, "pyb_hz": pyb_hz, "ctrl_hz": ctrl_hz,
            "floor_ctrl_steps_per_s": round(max(floor)), "simulator_ctrl_steps_per_s": round(max(sim)),
            "simulator_vs_floor": round(max(sim) / max(floor), 3), **replay, "floor_script": str(script)}


def register(sub) -> None:
    parser = sub.add_parser("bench", help="Simulator control steps/s as a fraction of the PyBullet floor")
    parser.add_argument("--drones", type=int, default=3)
    parser.add_argument("--physics", default="full", choices=PHYSICS)
    parser.add_argument("--steps", type=int, default=3000, help="control steps per measurement")
    parser.add_argument("--repeats", type=int, default=3, help="alternating measurements; the best counts")
    parser.add_argument("--episodes", type=int, default=20, help="whole episodes replayed through the game")
    parser.add_argument("--floor", metavar="PATH", help="pybullet_floor.py (default: ../shared/bench/)")
    parser.add_argument("--training", action="store_true", help="instead: PPO learning vs the raw vectorised env "
                                                                "with the paper recipe's network, and ONNX latency")
    parser.add_argument("--rounds", type=int, default=4, help="--training: rounds of a raw and a learning "
                                                             "rollout, measured in alternation")
    parser.add_argument("--precision", default=None, choices=UPDATE_PRECISIONS,
                        help="--training: the update's precision (the recipe's ppo.update_precision; default: the "
                             "paper recipe's)")
    parser.add_argument("--tags", action="store_true", help="instead: AprilTag detection time per 960 x 720 frame "
                                                            "of the Tello-like camera, at 1, 2 and 3 m")
    add_json_option(parser, "the figures")
    parser.set_defaults(func=run)


def run_training_bench(rounds: int = 4, rollout: int = 2048, precision: str | None = None) -> dict:
    """The paper recipe's runner training rate against its raw env rate, in ``rounds`` alternating rounds of
    ``rollout`` agent steps each (shorter than the recipe's, to keep the measurement short), its update in
    ``precision`` (default: the recipe's), and the onnxruntime latency of one observation: a paper-network
    export and, where shared/ has them, the authors' released runner."""
    import tempfile

    import gymnasium
    from stable_baselines3.common.vec_env import DummyVecEnv

    from pb_pursuit.policies import load
    from pb_pursuit.policies.files import export_sb3
    from pb_pursuit.policies.released import find_released
    from pb_pursuit.training import ppo, throughput
    from pb_pursuit.training.recipe import load_recipe

    check_count("rounds", rounds, minimum=1, maximum=MAX_REPEATS)
    recipe = throughput.smaller_rollouts(load_recipe("paper"), rollout)
    if precision is not None:
        recipe = dataclasses.replace(recipe, ppo=dataclasses.replace(recipe.ppo, update_precision=precision))
    ppo.check_update_precision(recipe.ppo)  # before any env process starts
    result = throughput.training_throughput(recipe, "runner", rounds)
    venv = DummyVecEnv([lambda: gymnasium.make("pb_pursuit/Runner-v0", velocities=True)])
    try:
        one_env = dataclasses.replace(recipe.ppo, batch_size=recipe.ppo.n_steps)  # the network only, to export
        model = ppo.build_model(one_env, venv, seed=0)
        with tempfile.TemporaryDirectory() as folder:
            path = export_sb3(model, Path(folder) / "runner.onnx", role="runner", n_chasers=2, frame="yaw",
                              velocities=True)
            result["onnx_ms_paper_network"] = round(throughput.onnx_latency_ms(load(path, role="runner")), 4)
    finally:
        venv.close()
    try:
        released = load(find_released("runner"), role="runner")
        result["onnx_ms_released_runner"] = round(throughput.onnx_latency_ms(released), 4)
    except FileNotFoundError:
        result["onnx_ms_released_runner"] = None
    return result


def _run_training(args) -> int:
    with progress("raw env and PPO learning in alternation, then ONNX latency", 1) as advance:
        try:
            check_outputs(args)
            result = run_training_bench(args.rounds, precision=args.precision)
            advance()
        except (FileNotFoundError, ValueError) as exc:
            return fail(exc)
    console.print(results_table(f"runner training, paper network {result['net_arch']}, {result['n_envs']} "
                                f"sub-process envs, update in {result['update_precision']}", [
        {"what": "raw vectorised env (random actions)", "steps/s or ms": result["raw_env_steps_per_s"],
         "ratio": 1.0, "target": ""},
        {"what": "PPO learning in the same env", "steps/s or ms": result["training_steps_per_s"],
         "ratio": result["training_vs_raw"], "target": ">= 0.6"},
        {"what": "the rounds' ratios (the median above)", "steps/s or ms": "",
         "ratio": " ".join(f"{r:.2f}" for r in result["round_ratios"]), "target": ""},
        {"what": "its rollouts alone (env steps, inference)", "steps/s or ms": "",
         "ratio": result["rollouts_vs_raw"], "target": ""},
        {"what": "its update, share of the learning time", "steps/s or ms": "",
         "ratio": result["update_share"], "target": ""},
        {"what": "onnxruntime, one observation, paper network [ms]", "steps/s or ms": result["onnx_ms_paper_network"],
         "ratio": "", "target": "paper 0.085"},
        {"what": "onnxruntime, one observation, released runner [ms]",
         "steps/s or ms": result["onnx_ms_released_runner"] or "not found", "ratio": "", "target": ""},
    ]))
    write_result(args, result)
    return 0


def run_tag_bench(repeats: int = 20) -> dict:
    """Median time of `pb_pursuit.sim2real.TagLocalizer.locate` on rendered 960 x 720 frames of the box, and the
    localization error, at 1, 2 and 3 m."""
    from pb_pursuit.core.camera import Camera
    from pb_pursuit.core.simulator import Simulator
    from pb_pursuit.sim2real.tag_localizer import TagLocalizer, look_at, tello_camera_matrix, vertical_fov

    check_count("repeats", repeats, minimum=1, maximum=MAX_REPEATS)
    matrix, target = tello_camera_matrix(), np.array([1.5, 0.3, 0.1])
    localizer = TagLocalizer(matrix, tag_size=0.16)
    rows = []
    with Simulator(n_drones=1) as sim:
        sim.reset([[-1.5, -1.5, 1.0]], target=target)
        for distance in (1.0, 2.0, 3.0):
            eye = target + np.array([-distance, 0.2, 0.6])
            camera = Camera(eye=tuple(eye), target=tuple(target), fov=vertical_fov(matrix, 720), width=960,
                            height=720)
            gray = (sim.render(camera) @ [0.299, 0.587, 0.114]).astype(np.uint8)
            times, centre = [], None
            for _ in range(repeats):
                centre = localizer.locate(gray, look_at(eye, target))
                times.append(localizer.last_detection_s)
            error = None if centre is None else round(float(np.linalg.norm(centre - target)), 4)
            rows.append({"distance_m": distance, "detect_ms": round(1e3 * float(np.median(times)), 2),
                         "error_m": error})
    return {"frame": [960, 720], "per_distance": rows}


def _run_tags(args) -> int:
    try:
        check_outputs(args)
        result = run_tag_bench()
    except (FileNotFoundError, ValueError) as exc:
        return fail(exc)
    console.print(results_table("AprilTag localizer, 960 x 720 Tello-like frames (median of 20)",
                                result["per_distance"]))
    write_result(args, result)
    return 0


def run(args) -> int:
    if args.training:
        return _run_training(args)
    if args.tags:
        return _run_tags(args)
    with progress("floor vs simulator, then whole episodes", args.repeats + 1) as advance:
        try:
            check_outputs(args)
            result = run_bench(drones=args.drones, physics=args.physics, steps=args.steps, repeats=args.repeats,
                               episodes=args.episodes, floor_script=args.floor, progress=advance)
        except (FileNotFoundError, ValueError) as exc:
            return fail(exc)
    console.print(results_table(f"{result['drones']} drones, physics={result['physics']}, "
                                f"{result['pyb_hz']}/{result['ctrl_hz']} Hz (best of {args.repeats})", [
        {"what": "PyBullet floor (fixed placement)", "control steps/s": result["floor_ctrl_steps_per_s"],
         "ratio": 1.0, "target": ""},
        {"what": "Simulator (fixed placement), vs the floor", "control steps/s": result["simulator_ctrl_steps_per_s"],
         "ratio": result["simulator_vs_floor"], "target": ">= 0.5"},
        {"what": f"Simulator, {result['episodes']} whole episodes replayed",
         "control steps/s": result["simulator_episode_steps_per_s"], "ratio": 1.0, "target": ""},
        {"what": f"game env (1 runner, {result['drones'] - 1} chasers), the same episodes, vs the Simulator",
         "control steps/s": result["env_episode_steps_per_s"], "ratio": result["env_vs_simulator_episodes"],
         "target": ">= 0.9"},
    ]))
    console.print(f"game env reset: {result['reset_ms']:.3f} ms (target < 1 ms)")
    write_result(args, result)
    return 0
