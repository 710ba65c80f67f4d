"""The ``tatic`` command line: one subcommand per job, each in the module that owns it."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from tatic.errors import TaticError

Handler = Callable[[argparse.Namespace], int]

# Each module owns its subcommands and exposes `register(subparsers)`.
_SUBCOMMAND_MODULES = (
    "tatic.bench.cli",  # bench
    "tatic.sim.cli",  # dataset generate / evaluate / calibrate / audit, sim
    "tatic.intent.cli",  # train / evaluate / reproduce
    "tatic.daemon.cli",  # daemon / demo
    "tatic.record.cli",  # record / replay
    "tatic.sim.robot.cli",  # sim (the MuJoCo robot process)
    "tatic.drivers.cli",  # driver franka (a real arm)
)


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tatic",
        description="Task-level intent from brief physical corrections (TATIC).",
    )
    from tatic import __version__

    parser.add_argument("--version", action="version", version=f"tatic {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    # Each owning module registers its own subcommands, so this file stays a switchboard.
    import importlib

    for name in _SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            # An area still being built (or an optional extra not installed) must not take the
            # whole CLI down; anything else is a real bug and should surface.
            if exc.name is not None and (exc.name == name or name.startswith(exc.name + ".")):
                continue
            raise
        module.register(sub)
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
    except ModuleNotFoundError as exc:
        from tatic.extras import explain

        line = explain(exc, args.command)
        if line is None:
            raise
        print(f"tatic {args.command}: error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tatic {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
