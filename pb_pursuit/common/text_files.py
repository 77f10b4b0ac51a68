"""Reading a text file the user gave: UTF-8 (a byte-order mark, as Windows editors write, is dropped), no larger
than a bound, and a ValueError that names the file when it is not such a file."""
from __future__ import annotations

from pathlib import Path


def read_text(path: str | Path, what: str, max_bytes: int | None = None) -> str:
    """The text of ``path`` (``what`` names it in errors: "randomization file", "results file"); ValueError when
    it does not exist, is larger than ``max_bytes`` or is not UTF-8."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} {path} does not exist")
    if max_bytes is not None and path.stat().st_size > max_bytes:
        raise ValueError(f"{what} {path} is larger than {max_bytes // 2**20} MiB: not such a file")
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what} {path} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
