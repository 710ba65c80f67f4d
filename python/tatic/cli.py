"""The ``tatic`` command line: one subcommand per job, each in the module that owns it."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from tatic.errors import TaticError

Handler = Callable[[argparse.Namespace], int]


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tatic",
        description="Task-level intent from brief physical corrections (TATIC).",
    )
    from tatic import __version__

    parser.add_argument("--version", action="version", version=f"tatic {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    # Each owning module registers its own subcommands, so this file stays a switchboard.
    from tatic import bench_cli
    from tatic.sim import cli as sim_cli

    bench_cli.register(sub)
    sim_cli.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = _build_parser()
    args = parser.parse_args(argv)
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    try:
        return handler(args)
    except TaticError as exc:
        print(f"tatic {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tatic {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
