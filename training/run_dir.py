"""A training run's directory: what it holds, written so that a run stopped at any moment resumes.

    RUN/manifest.json         the recipe, the commit, the env settings, the finished phases in order
    RUN/runner.onnx, chaser.onnx   each team's latest policy (raw observations in, normalised actions out)
    RUN/phases/S<k>/          a finished phase: model.zip (SB3), normalization.npz, <team>.onnx, episodes.npz
    RUN/phases/S<k>/checkpoint/   the phase in progress: its latest checkpoint, <n>/ (model.zip,
                              normalization.npz, progress.json: `pb_pursuit.training.checkpoints`), and
                              best-<steps>/, its best validated policy (`pb_pursuit.training.validation`)
    RUN/tensorboard/          SB3's TensorBoard logs
    RUN/report.md, *.png      the run's report (`pb_pursuit.training.report`)

A run keeps the recipe it started with, but for when its phases end, where they are scored and the update's
arithmetic: `RunDirectory.amend` changes the sections ``phase``, ``phase_runner`` and ``phase_chaser`` and the
keys of `AMENDABLE_KEYS` for the phases not yet finished (the manifest's ``amendments`` say what changed, from
which phase, and what it replaced), so that a long run whose stop rule proves too eager or too patient, or
which moves to another machine, goes on without training its finished phases again.

Every file is written under a temporary name and renamed (a checkpoint's files together, as one folder), and a
phase counts as finished only once the manifest lists it, which is written last: a kill between any two writes
leaves either the old state or the new one. Statistics are .npz read with ``allow_pickle=False``; models are SB3
zips, whose weights torch reads with ``weights_only``; SB3 unpickles the rest of a zip, so a run only ever loads zips
from its own directory.
"""
from __future__ import annotations

import json
import subprocess
import zipfile
from pathlib import Path

import numpy as np

from pb_pursuit.common.atomic_write import atomic_path, remove_orphans, write_json
from pb_pursuit.common.vocabulary import ROLES
from pb_pursuit.training.recipe import TEAM_PHASES, Recipe, from_dict

MANIFEST = "manifest.json"
MODEL, STATISTICS = "model.zip", "normalization.npz"  # a policy's files in a phase folder or a checkpoint
FORMAT = 1
AMENDABLE = ("phase",) + TEAM_PHASES  # when phases end and what they hand on; not what they learn
# where phases are scored (what they hand on, when the run stops), and the update's arithmetic, which a run moved
# to a machine without bfloat16 instructions must change (`pb_pursuit.training.ppo.check_update_precision`)
AMENDABLE_KEYS = ("schedule.eval_scenario", "ppo.update_precision", "ppo_chaser.update_precision")


def commit() -> str:
    """The checkout's git commit (with "+dirty" when it has changes), or "unknown" outside a checkout."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if rev.returncode != 0:
        return "unknown"
    return rev.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


class RunDirectory:
    """The files of one run (module docstring). ``create`` starts a new one, ``open`` an existing one."""

    def __init__(self, root: Path, manifest: dict):
        self.root = Path(root)
        self.manifest = manifest

    # ------------------------------------------------------------------ life cycle
    @classmethod
    def create(cls, root, recipe: Recipe, environment: dict) -> RunDirectory:
        root = Path(root)
        if (root / MANIFEST).exists():
            raise ValueError(f"{root} already holds a run; continue it with --resume {root}, or pick another --out")
        if root.exists():
            remove_orphans(root / MANIFEST)  # a start killed while it wrote its manifest left only that behind
        if root.exists() and any(root.iterdir()):
            raise ValueError(f"{root} exists and is not empty; pick a new --out directory")
        root.mkdir(parents=True, exist_ok=True)
        manifest = {"format": FORMAT, "recipe": recipe.as_dict(), "recipe_source": recipe.source,
                    "commit": commit(), "environment": environment, "phases": [], "finished": False,
                    "stop": None}
        run = cls(root, manifest)
        run.save_manifest()
        return run

    @classmethod
    def open(cls, root) -> RunDirectory:
        root = Path(root)
        path = root / MANIFEST
        if not path.is_file():
            raise ValueError(f"{root} is not a training run (no {MANIFEST}); start one with --config")
        try:
            manifest = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path} is not a readable manifest: {exc}") from None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise ValueError(f"{path} is not a format-{FORMAT} manifest of pb_pursuit training")
        problem = _layout_problem(manifest)
        if problem:
            raise ValueError(f"{path} is damaged: {problem}; restore it (from version control or a copy of the run)")
        return cls(root, manifest)

    @property
    def recipe(self) -> Recipe:
        try:
            return from_dict(self.manifest["recipe"], source=self.manifest.get("recipe_source", ""))
        except ValueError as exc:
            raise ValueError(f"{self.root / MANIFEST}: its recipe: {exc}") from None

    def amend(self, settings: dict, check=None) -> None:
        """Change ``settings`` ({"phase_runner.window": 3000, ...}, keys of the `AMENDABLE` sections or in
        `AMENDABLE_KEYS`) for the phases not yet finished, the one in progress included; recorded in the manifest's
        ``amendments``. ValueError naming the key, and nothing changed, for another key, a bad value, an amended
        recipe ``check(recipe)`` refuses (this machine's own limits: `pb_pursuit.training.schedule.check_machine`)
        or a finished run."""
        if self.manifest["finished"]:
            raise ValueError(f"the run in {self.root} has finished ({self.manifest['stop']}): nothing left to amend")
        data = json.loads(json.dumps(self.manifest["recipe"]))
        was = {}
        for key, value in settings.items():
            section, _, field = str(key).partition(".")
            if not field or (section not in AMENDABLE and key not in AMENDABLE_KEYS):
                raise ValueError(f"cannot amend {key!r}: a run that has begun changes only when its phases end and "
                                 f"where they are scored, SECTION.KEY with SECTION one of {', '.join(AMENDABLE)}, "
                                 f"or {', '.join(AMENDABLE_KEYS)} (the other settings decide what its finished "
                                 f"phases learnt)")
            values = data.setdefault(section, {})
            was[key] = values.get(field)
            values[field] = value
        try:
            recipe = from_dict(data, source=self.manifest.get("recipe_source", ""))
            if check is not None:
                check(recipe)
        except ValueError as exc:
            raise ValueError(f"cannot amend the run in {self.root}: {exc}") from None
        finished = [p["phase"] for p in self.manifest["phases"]]
        self.manifest["recipe"] = data
        self.manifest.setdefault("amendments", []).append(
            {"after_phase": finished[-1] if finished else None, "set": dict(settings), "was": was,
             "commit": commit()})
        self.save_manifest()

    def save_manifest(self) -> None:
        write_json(self.root / MANIFEST, self.manifest)

    # ------------------------------------------------------------------ phases
    def phase_dir(self, name: str) -> Path:
        return self.root / "phases" / name

    def checkpoint_dir(self, name: str) -> Path:
        return self.phase_dir(name) / "checkpoint"

    def finished(self, name: str) -> dict | None:
        """The manifest's record of phase ``name`` if it has finished."""
        return next((p for p in self.manifest["phases"] if p["phase"] == name), None)

    def last_of(self, team: str) -> dict | None:
        """The record of the last finished phase that trained ``team``."""
        return next((p for p in reversed(self.manifest["phases"]) if p["team"] == team), None)

    def record(self, entry: dict) -> None:
        """Add a finished phase to the manifest (the step that makes it count as finished)."""
        self.manifest["phases"] = [p for p in self.manifest["phases"] if p["phase"] != entry["phase"]] + [entry]
        self.save_manifest()

    def finish(self, stop: str) -> None:
        self.manifest["finished"], self.manifest["stop"] = True, stop
        self.save_manifest()


def save_statistics(path: Path, statistics: dict | None) -> None:
    """Observation and return statistics as .npz (nothing when a recipe does not normalise)."""
    if statistics is None:
        return
    with atomic_path(path) as temporary, open(temporary, "wb") as handle:
        np.savez(handle, **{k: np.asarray(v) for k, v in statistics.items()})


STATISTICS_KEYS = ("mean", "var", "count", "ret_mean", "ret_var", "ret_count")  # VecNormalize's


def load_statistics(path: Path, required: bool = False) -> dict | None:
    """The statistics `save_statistics` wrote to ``path``; None where there are none (a recipe that does not
    normalise), or ValueError naming the file where they are ``required`` (a policy of a normalising recipe would
    otherwise see its observations unscaled) or damaged."""
    if not path.is_file():
        if required:
            raise ValueError(f"{path} is missing: the recipe normalises observations, and the policy beside it was "
                             f"trained on scaled ones; restore it (from a copy of the run)")
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            statistics = {k: (data[k] if data[k].ndim else float(data[k])) for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path} is damaged ({type(exc).__name__}: {exc}); restore it") from None
    missing = [k for k in STATISTICS_KEYS if k not in statistics]
    if missing:
        raise ValueError(f"{path} lacks {missing} of the observation statistics; restore it")
    return statistics


def save_episodes(path: Path, returns, lengths, outcomes) -> None:
    """A phase's episodes in order: return, length [steps] and outcome of each."""
    with atomic_path(path) as temporary, open(temporary, "wb") as handle:
        np.savez(handle, returns=np.asarray(returns, dtype=float), lengths=np.asarray(lengths, dtype=np.int64),
                 outcomes=np.asarray(outcomes, dtype="U16"))


def load_episodes(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as data:
        return {"returns": data["returns"].tolist(), "lengths": data["lengths"].tolist(),
                "outcomes": data["outcomes"].tolist()}


def _layout_problem(manifest: dict) -> str:
    """What is missing or malformed in a manifest's layout (what resuming, reporting and shipping read), or ""."""
    if not isinstance(manifest.get("recipe"), dict):
        return "its recipe is not a mapping"
    if not isinstance(manifest.get("finished"), bool):
        return "its finished is not true or false"
    phases = manifest.get("phases")
    if not isinstance(phases, list):
        return "its phases are not a list"
    for k, phase in enumerate(phases):
        if not isinstance(phase, dict) or not isinstance(phase.get("phase"), str) or phase.get("team") not in ROLES:
            return f"its phase {k} lacks a name or a team (runner or chaser)"
    return ""
