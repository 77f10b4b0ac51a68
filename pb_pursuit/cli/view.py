"""`pb-pursuit view`: one episode of the game between two policies, watched in PyBullet's GUI or recorded to MP4.

Each side is flown through `pb_pursuit.eval.episodes.EpisodeWorker` (the same policy specs and seeding as
`pb-pursuit eval`), whose pilots show each policy its observations built the way it was trained. A
video is drawn headless by PyBullet's TinyRenderer and written with OpenCV (mp4v) at ctrl_hz / every frames
per second, so that it plays at real speed.
"""
from __future__ import annotations

import contextlib
import logging
from pathlib import Path

import numpy as np

from pb_pursuit.cli.output import add_json_option, check_outputs, console, fail, policy_files, progress, write_result
from pb_pursuit.cli.tables import results_table
from pb_pursuit.common.atomic_write import atomic_path
from pb_pursuit.common.checks import check_count
from pb_pursuit.common.vocabulary import PHYSICS, SCENARIO_NAMES
from pb_pursuit.core.camera import Camera

log = logging.getLogger(__name__)


def play(runner: str = "apf", chasers: str = "pid", n_chasers: int = 2, scenario: str = "random", seed: int = 0,
         physics: str = "full", max_steps: int = 1000, video: str | None = None, every: int = 1,
         width: int = 320, height: int = 240, progress=None) -> dict:
    """Fly one episode; with ``video`` record the start and every ``every``-th step to that .mp4 path at
    ``width`` x ``height`` from the default camera, else show it in the GUI. ``progress`` is called after each
    step. Returns the outcome, the steps flown, the simulated seconds, the runner's final distance to the
    target [m] and, with a video, its path and frame count."""
    from pb_pursuit.eval.episodes import EpisodeWorker, EvalJob  # here: the command line starts without PyBullet

    check_count("every", every, minimum=1)
    if video is not None and Path(video).suffix.lower() != ".mp4":
        raise ValueError(f"video must be a path ending in .mp4, got {video!r}")
    camera = Camera.overlooking(width=width, height=height)
    render_mode = "human" if video is None else "rgb_array"
    worker = EpisodeWorker(EvalJob(runner=runner, chasers=chasers, n_chasers=n_chasers, scenario=scenario,
                                   game=(("camera", camera), ("max_steps", max_steps), ("physics", physics),
                                         ("render_mode", render_mode))))
    env, cfg = worker.env, worker.env.config
    try:
        recorder = _Mp4(video, cfg.ctrl_hz / every, (width, height)) if video is not None else None
        with recorder or contextlib.nullcontext():
            steps = -1
            for _, infos, _ in worker.steps(seed):
                last, steps = infos, steps + 1
                if recorder and steps % every == 0:
                    recorder.write(env.render())
                if progress and steps:
                    progress()
    finally:
        worker.close()
    info = last["runner"]
    result = {"outcome": info["outcome"], "steps": steps, "seconds": steps / cfg.ctrl_hz,
              "runner_target_distance": float(np.linalg.norm(info["target"] - info["pos"]))}
    if recorder:
        result.update(video=str(recorder.path), frames=recorder.frames)
    return result


class _Mp4:
    """An MP4 (OpenCV, mp4v) written frame by frame to a temporary ``.mp4`` beside ``path`` (`atomic_path`) and
    renamed to ``path`` when the block ends without an error (deleted otherwise)."""

    def __init__(self, path, fps: float, size: tuple):
        try:
            import cv2
        except ImportError:
            raise RuntimeError("recording a video needs OpenCV: pip install opencv-python-headless") from None
        self._cv2 = cv2
        self.path = Path(path)
        with contextlib.ExitStack() as stack:  # the temporary file is removed if OpenCV cannot open it
            partial = stack.enter_context(atomic_path(self.path))
            self._writer = cv2.VideoWriter(str(partial), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
            if not self._writer.isOpened():
                raise RuntimeError(f"OpenCV could not open {partial} for writing (mp4v)")
            self._partial_file = stack.pop_all()
        self.frames = 0

    def write(self, rgb: np.ndarray) -> None:
        self._writer.write(self._cv2.cvtColor(rgb, self._cv2.COLOR_RGB2BGR))
        self.frames += 1

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        self._writer.release()
        self._partial_file.__exit__(exc_type, *exc)  # renames the video onto path, or removes it after an error
        if exc_type is None:
            log.info("wrote %d frames to %s", self.frames, self.path)


def register(sub) -> None:
    parser = sub.add_parser("view", help="one episode between two policies: in the GUI, or recorded headless to MP4")
    parser.add_argument("--runner", default="apf", help="runner policy spec for pb_pursuit.policies.load (apf)")
    parser.add_argument("--chasers", default="pid", help="chaser policy spec for pb_pursuit.policies.load (pid)")
    parser.add_argument("--n-chasers", type=int, default=2)
    parser.add_argument("--scenario", default="random", choices=SCENARIO_NAMES)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--physics", default="full", choices=PHYSICS)
    parser.add_argument("--max-steps", type=int, default=1000, help="episode length limit (control steps)")
    parser.add_argument("--video", metavar="OUT.mp4", help="record to this MP4 headless instead of opening the GUI")
    parser.add_argument("--every", type=int, default=1, help="record every k-th step (the video plays at real speed)")
    parser.add_argument("--width", type=int, default=320, help="video width [px]")
    parser.add_argument("--height", type=int, default=240, help="video height [px]")
    add_json_option(parser, "the outcome")
    parser.set_defaults(func=run)


def run(args) -> int:
    what = f"{args.runner} runner vs {args.n_chasers} {args.chasers} chasers"
    with progress(f"{what}: " + (f"recording {args.video}" if args.video else "flying"), args.max_steps) as advance:
        try:
            check_outputs(args, {"--video": args.video} if args.video else {}, policy_files(args.runner, args.chasers))
            result = play(runner=args.runner, chasers=args.chasers, n_chasers=args.n_chasers, scenario=args.scenario,
                          seed=args.seed, physics=args.physics, max_steps=args.max_steps, video=args.video,
                          every=args.every, width=args.width, height=args.height, progress=advance)
        except (RuntimeError, ValueError, FileNotFoundError) as exc:
            return fail(exc)
    row = {"outcome": result["outcome"], "steps": result["steps"], "simulated [s]": result["seconds"],
           "runner-target [m]": result["runner_target_distance"]}
    if args.video:
        row.update({"frames": result["frames"], "video": result["video"]})
    console.print(results_table(f"{what}, scenario={args.scenario}, seed={args.seed}", [row]))
    write_result(args, result)
    return 0
