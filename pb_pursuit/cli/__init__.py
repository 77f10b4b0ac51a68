"""The `pb-pursuit` command line: one entry point, one module per subcommand (each with ``register``, which adds
its parser, and ``run``), one console, progress bar and ``--json`` helper for all (`pb_pursuit.cli.output`).

Each subcommand module imports the simulator only inside the work it does, so that ``pb-pursuit --help``, and
later the flight-day commands, start without PyBullet or numba.
"""
from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS = ("demo", "view", "eval", "report", "train", "ship", "bench", "calibrate", "released", "fly", "twin")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pb-pursuit", description="PyBullet Tello gym for multi-pursuit evasion "
                                                                    "(AMS-DRL) with a Sim2Real pipeline")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in SUBCOMMANDS:
        importlib.import_module(f"pb_pursuit.cli.{name}").register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # argparse takes "--opt=--" for an empty list, whatever the option's type: refuse it like any bad value
    command = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[args.command]
    for action in command._actions:
        if action.nargs is None and not isinstance(action.default, list) and getattr(args, action.dest, None) == []:
            from pb_pursuit.cli.output import fail

            return fail(ValueError(f"{'/'.join(action.option_strings)} needs a value, got none"))
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
