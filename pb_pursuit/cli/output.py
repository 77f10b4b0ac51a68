"""What every subcommand shows and writes: one console, a progress bar for long work, refusals in red with exit
status 2, and the ``--json PATH`` result file."""
from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

from rich.console import Console
from rich.markup import escape
from rich.progress import Progress

from pb_pursuit.common.atomic_write import write_json

console = Console()


def fail(exc: Exception) -> int:
    """Report a refused command in red (as written, never as rich markup) and return exit status 2."""
    console.print(f"[red]{escape(str(exc))}[/red]")
    return 2


@contextlib.contextmanager
def progress(description: str, total: int) -> Iterator[Callable[[], None]]:
    """A transient progress bar of ``total`` steps; yields the function that advances it by one."""
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda: bar.advance(task)


def write_result(args, data) -> None:
    """Write ``data`` as JSON to ``args.json`` when the subcommand was given ``--json PATH``."""
    if getattr(args, "json", None):
        write_json(args.json, data)


def add_json_option(parser, what: str) -> None:
    """The ``--json PATH`` option every subcommand with a numeric result has."""
    parser.add_argument("--json", metavar="PATH", help=f"also write {what} as JSON")
