"""A phase's checkpoints, each written whole or not at all, so that a phase stopped at any moment (a second Ctrl-C,
SIGKILL, a power cut) resumes from a model, observation statistics and progress of one and the same step.

    RUN/phases/S<k>/checkpoint/<n>/           checkpoint n (1, 2, ...): model.zip, normalization.npz, progress.json
    RUN/phases/S<k>/checkpoint/best-<steps>/  a policy the validator kept (`pb_pursuit.training.validation`)

`save` writes a checkpoint into a fresh folder and gives it the next number once all its files are on the disk
(`pb_pursuit.common.atomic_write.atomic_folder`); only then are the older checkpoints, and the kept policies the new
one does not name, removed. Its progress.json holds what the phase had at that step: ``steps``, ``episodes``,
``validations``, ``wall_s``, the kept policy's folder (``best``) and whether its rule had stopped it
(``stopped_by_rule``).

`latest` is the recovery rule of a resume: the highest-numbered checkpoint whose progress agrees with its model (the
same steps), everything else in the folder removed. A half-written checkpoint has no number yet, and the kept policy
is the one the checkpoint names, so that one kept on a path a kill discarded goes with that path. A checkpoint of the
earlier layout (the three files directly in checkpoint/, written one at a time, with best/ beside them) is read when
no numbered one exists, by the same rule: its parts must agree, and its best/ is kept only when it is one of its
validations.
"""
from __future__ import annotations

import json
import logging
import shutil
import zipfile
from pathlib import Path

from pb_pursuit.common.atomic_write import atomic_folder, sync_folder, write_json
from pb_pursuit.training.run_dir import MODEL, STATISTICS
from pb_pursuit.training.validation import BEST, SCORE

log = logging.getLogger(__name__)
PROGRESS = "progress.json"


def save(checkpoint: Path, write, progress: dict) -> Path:
    """A new checkpoint in the folder ``checkpoint``: ``write(folder)`` writes the learner's files into it, then
    ``progress`` (module docstring) is written; returns its folder."""
    checkpoint = Path(checkpoint)
    target = checkpoint / str(max((int(p.name) for p in _numbered(checkpoint)), default=0) + 1)
    with atomic_folder(target) as folder:
        write(folder)
        write_json(folder / PROGRESS, progress)
    _remove_all_but(checkpoint, {target.name, progress.get("best")})
    return target


def latest(checkpoint: Path) -> tuple[Path, dict] | None:
    """(folder, progress) of the checkpoint a resume continues from (module docstring), or None when there is
    none; whatever else ``checkpoint`` holds is removed."""
    checkpoint = Path(checkpoint)
    if not checkpoint.is_dir():
        return None
    numbered = _numbered(checkpoint)
    if numbered:
        problem = _problem(numbered[0])
        if problem:  # written whole and numbered last: only something outside the run can have changed it
            raise ValueError(f"checkpoint {numbered[0]} is damaged ({problem}); restore it from a copy of the run, "
                             f"or remove {checkpoint} to train the phase again from its start")
    for folder in [*numbered, checkpoint]:  # newest first, the earlier layout last
        progress = _agreeing(folder)
        if progress is None:
            continue
        if folder == checkpoint:
            progress["best"] = BEST if _lists_its_best(checkpoint, progress) else None
            keep = {MODEL, STATISTICS, PROGRESS, progress["best"]}
        else:
            keep = {folder.name, progress.get("best")}
        _remove_all_but(checkpoint, keep)
        return folder, progress
    _remove_all_but(checkpoint, set())
    return None


def _numbered(checkpoint: Path) -> list[Path]:
    """The complete checkpoints in ``checkpoint``, newest first."""
    if not checkpoint.is_dir():
        return []
    return sorted((p for p in checkpoint.iterdir() if p.is_dir() and p.name.isdigit()), key=lambda p: -int(p.name))


def _agreeing(folder: Path) -> dict | None:
    """The progress of the checkpoint in ``folder`` when its model is of the same step, else None."""
    problem = _problem(folder)
    if problem:
        log.warning("checkpoint %s: %s: not resumed from", folder, problem)
        return None
    return json.loads((folder / PROGRESS).read_text(encoding="utf-8"))


def _problem(folder: Path) -> str:
    """Why the checkpoint in ``folder`` cannot be resumed from (a file missing or unreadable, a model and a progress
    of different steps), or ""."""
    missing = [name for name in (MODEL, PROGRESS) if not (folder / name).is_file()]
    if missing:
        return f"no {' and no '.join(missing)}"
    try:
        progress = json.loads((folder / PROGRESS).read_text(encoding="utf-8"))
        with zipfile.ZipFile(folder / MODEL) as archive:
            model_steps = json.loads(archive.read("data"))["num_timesteps"]
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as exc:
        return f"not readable: {type(exc).__name__}: {exc}"
    if not isinstance(progress, dict) or progress.get("steps") != model_steps:
        steps = progress.get("steps") if isinstance(progress, dict) else None
        return f"a model of step {model_steps} and the progress of step {steps} (a save cut short)"
    return ""


def _lists_its_best(checkpoint: Path, progress: dict) -> bool:
    """Whether the earlier layout's best/ is a policy of the checkpoint's own path: validated at one of the steps
    its validations list, and not after the checkpoint."""
    path = checkpoint / BEST / SCORE
    if not path.is_file():
        return False
    steps = json.loads(path.read_text(encoding="utf-8"))["steps"]
    return steps <= progress["steps"] and any(at == steps for at, _ in progress.get("validations", []))


def _remove_all_but(checkpoint: Path, keep: set) -> None:
    for entry in checkpoint.iterdir():
        if entry.name in keep:
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink(missing_ok=True)
    sync_folder(checkpoint)
