"""The ``tatic`` command line: one subcommand per job, each in the module that owns it."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from tatic.errors import TaticError

Handler = Callable[[argparse.Namespace], int]

# Each module owns its subcommands and exposes `register(subparsers)`; the names it registers
# are stated here too, so that a module that cannot be imported still shows its subcommands
# (and says why they cannot run) instead of vanishing from `tatic --help`.
SUBCOMMANDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("tatic.bench.cli", ("bench",)),
    ("tatic.sim.cli", ("dataset",)),  # dataset generate / evaluate / calibrate / audit / import
    ("tatic.training.cli", ("train", "evaluate", "reproduce")),
    ("tatic.daemon.cli", ("daemon", "demo")),
    ("tatic.record.cli", ("record", "replay")),
    ("tatic.sim.robot.cli", ("sim",)),  # the MuJoCo robot process
    ("tatic.drivers.cli", ("driver",)),  # driver franka (a real arm)
)

# The second-level subcommands, by name (`tatic dataset import`, `tatic driver franka`): the
# module that registers the first level must register exactly these below it.
NESTED: dict[str, tuple[str, ...]] = {
    "dataset": ("generate", "evaluate", "calibrate", "audit", "import"),
    "driver": ("franka",),
}


def nested(parser: argparse.ArgumentParser) -> set[str]:
    """The names of a (sub)parser's own subcommands."""
    return {name for a in parser._actions if isinstance(a, argparse._SubParsersAction)
            for name in a.choices}


def _unavailable(line: str) -> Handler:
    def run(args: argparse.Namespace) -> int:
        print(f"tatic {args.command}: error: {line}", file=sys.stderr)
        return 2

    return run


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tatic",
        description="Task-level intent from brief physical corrections (TATIC).",
    )
    from tatic import __version__

    parser.add_argument("--version", action="version", version=f"tatic {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    import importlib

    from tatic.extras import explain

    for name, commands in SUBCOMMANDS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            # Only a missing optional extra (tatic.extras) is expected here: its subcommands
            # stay listed and fail, when used, with the one line naming the extra. Any other
            # missing module is a broken install or a bug, and surfaces.
            lines = {c: explain(exc, c) for c in commands}
            if any(line is None for line in lines.values()):
                raise
            for command, line in lines.items():
                p = sub.add_parser(command, add_help=False, help=f"unavailable: {line}")
                p.set_defaults(handler=_unavailable(str(line)), any_args=True)
            continue
        before = set(sub.choices)
        module.register(sub)
        added = set(sub.choices) - before
        if added != set(commands):
            raise RuntimeError(f"{name} registered {sorted(added)}, the switchboard lists "
                               f"{sorted(commands)}: update tatic.cli.SUBCOMMANDS")
        for command in commands:
            below = nested(sub.choices[command])
            if below != set(NESTED.get(command, ())):
                raise RuntimeError(f"{name} registered {command} {sorted(below)}, the "
                                   f"switchboard lists {sorted(NESTED.get(command, ()))}: "
                                   "update tatic.cli.NESTED")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = _build_parser()
    args, rest = parser.parse_known_args(argv)
    # An unavailable subcommand takes any arguments (even --help) and says what it needs.
    if rest and not getattr(args, "any_args", False):
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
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
