"""Files that matter are written whole or not at all: to a unique temporary name beside the target, then
renamed onto it, so a reader never sees half a file and a failed write leaves the old file as it was. The file is
flushed to the disk before the rename and its folder after it, so that a power cut cannot leave the new name on
an empty or half-written file, nor lose a write that had finished.

`atomic_path` is the one implementation for files; `write_text`, `write_bytes` and `write_json` are the common
cases. `atomic_folder` does the same for a new folder of several files that belong together (a training
checkpoint): they appear under its name all at once or not at all.
"""
from __future__ import annotations

import contextlib
import glob
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# mkstemp creates its file readable by the owner only; the renamed file gets the mode a plain open() would give.
# The umask is read once here because reading it means setting it, which would race with other threads later.
_UMASK = _umask()
_FILE_MODE = 0o666 & ~_UMASK
_FOLDER_MODE = 0o777 & ~_UMASK  # mkdtemp's folders too are the owner's alone


def remove_orphans(target: Path) -> list[Path]:
    """Remove the temporary files (or folders) of ``target`` left by writers that no longer run; returns what was
    removed."""
    removed = []
    for candidate in target.parent.glob(f"{glob.escape(target.stem)}.*-*.tmp{glob.escape(target.suffix)}"):
        pid = candidate.name[len(target.stem) + 1:].split("-", 1)[0]
        if not pid.isdigit() or _alive(int(pid)):
            continue
        with contextlib.suppress(FileNotFoundError):
            shutil.rmtree(candidate) if candidate.is_dir() else candidate.unlink()
            removed.append(candidate)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh temporary path in ``target``'s folder (created if missing) to write the file to.

    The name is unique (tempfile), so concurrent writers of one target never share a temporary file, and it ends
    in the target's suffix, so writers that pick the format by suffix (matplotlib ``savefig``,
    ``cv2.VideoWriter``) still work: ``tello.png`` is written as ``tello.<pid>-<random>.tmp.png``. A writer
    killed outright (SIGKILL, a power cut) cannot remove its temporary file: the next write of the same target
    removes those whose process is gone (`remove_orphans`). When the block
    ends without an error the temporary file is flushed to the disk (fsync) and renamed onto ``target``
    (``os.replace``: atomic within one filesystem, replacing an existing file), and the folder is flushed so that
    the rename itself survives a power cut (`sync_folder`); on any exception the temporary file is removed and the
    exception propagates.
    """
    if not isinstance(target, (str, os.PathLike)):
        raise TypeError(f"target must be a str or os.PathLike file path, got {target!r}")
    target = Path(target)
    if target.is_dir() or not target.name:
        raise ValueError(f"target must be a file path, got the folder {str(target)!r}")
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_orphans(target)
    handle, name = tempfile.mkstemp(dir=target.parent, prefix=f"{target.stem}.{os.getpid()}-",
                                    suffix=".tmp" + target.suffix)
    os.close(handle)
    temporary = Path(name)
    try:
        yield temporary
        os.chmod(temporary, _FILE_MODE)
        _sync_file(temporary)
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    sync_folder(target.parent)


@contextlib.contextmanager
def atomic_folder(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh temporary folder beside ``target`` (a folder that must not exist yet) to write files into.

    When the block ends without an error the temporary folder is flushed and renamed to ``target``, and the parent
    folder flushed: ``target`` appears with every file in it, or not at all. Files written into it through
    `atomic_path` are flushed as they are written. On any exception the temporary folder is removed; one left by
    a writer killed outright is removed by the next write of the same target (`remove_orphans`), or by its
    owner, which knows that only complete folders carry their real names.
    """
    target = Path(target)
    if target.exists():
        raise FileExistsError(f"{target} exists: a folder is written whole under a name that is new")
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_orphans(target)
    temporary = Path(tempfile.mkdtemp(dir=target.parent, prefix=f"{target.stem}.{os.getpid()}-",
                                      suffix=".tmp" + target.suffix))
    try:
        os.chmod(temporary, _FOLDER_MODE)
        yield temporary
        sync_folder(temporary)
        os.rename(temporary, target)
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise
    sync_folder(target.parent)


def _sync_file(path: Path) -> None:
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


def sync_folder(folder: str | os.PathLike) -> None:
    """Flush ``folder``'s entries (the names that renames and removals changed) to the disk. Where a folder cannot
    be opened to flush it (Windows), the filesystem keeps its entries itself and nothing is done."""
    try:
        handle = os.open(folder, os.O_RDONLY)
    except (PermissionError, IsADirectoryError):
        return
    try:
        os.fsync(handle)
    finally:
        os.close(handle)


def write_bytes(target: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``target`` through `atomic_path`; returns the target as a Path."""
    with atomic_path(target) as temporary:
        temporary.write_bytes(data)
    return Path(target)


def write_text(target: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``target`` through `atomic_path`; returns the target as a Path."""
    with atomic_path(target) as temporary:
        temporary.write_text(text, encoding=encoding)
    return Path(target)


def write_json(target: str | os.PathLike, data, indent: int = 2) -> Path:
    """Write ``data`` as indented JSON to ``target`` through `atomic_path`; returns the target as a Path. Data
    JSON cannot encode raises TypeError before any file is touched."""
    return write_text(target, json.dumps(data, indent=indent))


def save_figure(fig, target: str | os.PathLike, **savefig_kwargs) -> Path:
    """Save a matplotlib figure to ``target`` atomically (the format from its suffix) and close the figure,
    even when saving fails; returns the target path."""
    import matplotlib.pyplot as plt

    try:
        with atomic_path(target) as temporary:
            fig.savefig(temporary, **savefig_kwargs)
    finally:
        plt.close(fig)
    return Path(target)
