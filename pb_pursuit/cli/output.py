"""What every subcommand shows and writes: one console, a progress bar for long work, refusals in red with exit
status 2, and the ``--json PATH`` result file."""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.progress import Progress

from pb_pursuit.common.atomic_write import write_json

# Piped or redirected, rich would cut tables to 80 columns and wrap a refusal over several lines: wider there
# (COLUMNS still wins), and a refusal stays the one line it is
console = Console(width=None if sys.stdout.isatty() or "COLUMNS" in os.environ else 160)
errors = Console(stderr=True, soft_wrap=True)


def fail(exc: Exception) -> int:
    """Report a refused command in red on stderr (as written, never as rich markup) and return exit status 2."""
    errors.print(f"[red]{escape(str(exc))}[/red]")
    return 2


@contextlib.contextmanager
def progress(description: str, total: int) -> Iterator[Callable[..., None]]:
    """A transient progress bar of ``total`` steps; yields the function that advances it (by one, or by the
    count it is given)."""
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda steps=1: bar.advance(task, steps)


def write_result(args, data) -> None:
    """Write ``data`` as JSON to ``args.json`` when the subcommand was given ``--json PATH``."""
    if getattr(args, "json", None):
        write_json(args.json, data)


def check_outputs(args, outputs: dict | None = None, inputs: tuple = ()) -> None:
    """ValueError before any work unless every file the command will write can be written without harm:
    ``--json`` and ``outputs`` ({what: path}) must be paths of files (not empty, not folders, not devices,
    pipes or links), in a folder this process can write (or create), not repeat one another nor be one of the
    ``inputs`` the command reads; an existing ``--json`` file must be empty or hold JSON (a result it replaces)."""
    files = dict(outputs or {})
    if getattr(args, "json", None) is not None:
        files["--json"] = args.json
    written = {}
    read = {Path(path).resolve(): path for path in inputs}
    for what, path in files.items():
        try:
            resolved = _writable_file(what, path)
        except OSError as exc:  # a name too long, say
            raise ValueError(f"{what} {path}: {exc.strerror or exc}") from None
        if resolved in read:
            raise ValueError(f"{what} {path} is the input {read[resolved]}: it would be overwritten")
        if resolved in written:
            raise ValueError(f"{what} {path} is also {written[resolved]}: one would overwrite the other")
        if what == "--json" and resolved.is_file() and not _holds_json(resolved):
            raise ValueError(f"--json {path} exists and does not hold JSON: it would be lost; give a new path "
                             f"or remove it")
        written[resolved] = what


def _writable_file(what: str, path) -> Path:
    """The resolved ``path`` of a file ``what`` may be written to (`check_outputs`), else ValueError."""
    text = str(path)
    if not text:
        raise ValueError(f"{what} is empty; give the path of a file")
    if text.endswith(("/", os.sep)):
        raise ValueError(f"{what} {text} names a folder; give the path of a file")
    path = Path(text)
    if path.is_symlink():
        raise ValueError(f"{what} {path} is a symbolic link: writing would replace the link; give the file itself")
    if path.is_dir():
        raise ValueError(f"{what} {path} is a folder; give the path of a file")
    if path.exists() and not path.is_file():
        raise ValueError(f"{what} {path} is not a regular file (a device, a pipe or a socket); give the path of "
                         f"a file")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"{what} {path}: {parent} is a file, not a folder")
            try:  # what the write will do: a temporary file beside it (or in the folder it creates under it)
                tempfile.TemporaryFile(dir=parent).close()
            except OSError as exc:
                raise ValueError(f"{what} {path}: cannot write in {parent} ({exc.strerror or exc})") from None
            break
    return path.resolve()


def _holds_json(path: Path) -> bool:
    import json

    try:
        text = path.read_text(encoding="utf-8")
        if text.strip():  # an empty file (one mktemp made) holds nothing to lose
            json.loads(text)
    except (OSError, ValueError, RecursionError):
        return False
    return True


def policy_files(runner: str, chasers: str) -> tuple:
    """The files the runner's and the chasers' policy specs name (a path, ``mlagents:PATH``, a shipped policy,
    ``released``), which no output may overwrite; a spec that names no file (a built-in, or a bad one, which
    the command refuses later) adds nothing."""
    from pb_pursuit.eval.specs import MLAGENTS_PREFIX, policy_spec

    files = []
    for spec, role in ((runner, "runner"), (chasers, "chaser")):
        if spec.startswith(MLAGENTS_PREFIX):  # a file whatever it holds: not read here
            files.append(spec[len(MLAGENTS_PREFIX):])
            continue
        try:
            files.append(policy_spec(spec, role))
        except (ValueError, FileNotFoundError):
            continue
    return tuple(path for path in files if Path(path).is_file())


def add_json_option(parser, what: str) -> None:
    """The ``--json PATH`` option every subcommand with a numeric result has."""
    parser.add_argument("--json", metavar="PATH", help=f"also write {what} as JSON")
