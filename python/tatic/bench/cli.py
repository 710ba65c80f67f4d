"""`tatic bench`: the benchmark suite (tatic_core next to Pinocchio), one table."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("bench", help="run the benchmark suite and print one table")
    p.add_argument("--out", help="also write the table (Markdown) and raw numbers (JSON) here")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from tatic.bench.suite import run_suite

    return run_suite(out=args.out, quick=args.quick)
