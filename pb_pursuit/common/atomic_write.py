"""Files that matter are written whole or not at all: to a unique temporary name beside the target, then
renamed onto it, so a reader never sees half a file and a failed write leaves the old file as it was.

`atomic_path` is the one implementation; `write_text`, `write_bytes` and `write_json` are the common cases.
"""
from __future__ import annotations

import contextlib
import glob
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# mkstemp creates its file readable by the owner only; the renamed file gets the mode a plain open() would give.
# The umask is read once here because reading it means setting it, which would race with other threads later.
_FILE_MODE = 0o666 & ~_umask()


def remove_orphans(target: Path) -> list[Path]:
    """Remove the temporary files of ``target`` left by writers that no longer run; returns what was removed."""
    removed = []
    for candidate in target.parent.glob(f"{glob.escape(target.stem)}.*-*.tmp{glob.escape(target.suffix)}"):
        pid = candidate.name[len(target.stem) + 1:].split("-", 1)[0]
        if not pid.isdigit() or _alive(int(pid)):
            continue
        with contextlib.suppress(FileNotFoundError):
            candidate.unlink()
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
    ends without an error the temporary file is renamed onto ``target`` (``os.replace``: atomic within one
    filesystem, replacing an existing file); on any exception it is removed and the exception propagates.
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
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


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
