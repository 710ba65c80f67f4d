"""`tatic bench`: the benchmark suite in one table; `--json` its record, `--compare` two records.

    tatic bench [--quick] [--out TABLE.md] [--json NEW.json] [--baseline OLD.json]
    tatic bench --compare OLD.json NEW.json [--threshold 1.25] [--metric median|p95|ref]

A regression (new / old above the threshold) is flagged in the table; the exit code is 0
unless `--fail-on-regression` is given (then 1). Timings never gate CI.
"""

from __future__ import annotations

import argparse
from typing import Any

from tatic.errors import TaticError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from tatic.bench.record import DEFAULT_THRESHOLD, METRICS
    from tatic.bench.suite import GROUPS

    p = sub.add_parser("bench", help="run the benchmark suite and print one table; "
                                     "--json writes its record, --compare compares two")
    p.add_argument("--out", help="also write the table (Markdown) here, and the record (JSON) "
                                 "beside it with the suffix .json")
    p.add_argument("--quick", action="store_true",
                   help="a few seconds: fewer samples, no torch (for tests; noisier)")
    p.add_argument("--json", metavar="OUT.json", help="write the machine-readable record here")
    p.add_argument("--baseline", metavar="OLD.json",
                   help="after the run, compare it with this record (as --compare does)")
    p.add_argument("--compare", nargs=2, metavar=("OLD.json", "NEW.json"),
                   help="compare two records (no benchmark runs) and print new / old")
    p.add_argument("--threshold", type=float, default=DEFAULT_THRESHOLD,
                   help=f"new / old above this is a regression (default {DEFAULT_THRESHOLD})")
    p.add_argument("--metric", choices=METRICS, default="median",
                   help="what to compare: the median, the p95, or ref: each row's ratio to "
                        "its same-run reference (cancels machine load; rows with one only)")
    p.add_argument("--fail-on-regression", action="store_true",
                   help="exit 1 when a regression is flagged (default: always 0)")
    p.add_argument("--groups", default=",".join(GROUPS),
                   help=f"comma-separated subset of {','.join(GROUPS)}")
    p.set_defaults(handler=_run)


def compare_files(old_path: str, new_path: str, threshold: float, metric: str,
                  fail_on_regression: bool) -> int:
    from tatic.bench import record

    old, new = record.load(old_path), record.load(new_path)
    return _report(old, new, threshold, metric, fail_on_regression)


def _report(old: dict[str, Any], new: dict[str, Any], threshold: float, metric: str,
            fail_on_regression: bool) -> int:
    from tatic.bench import record

    changes = record.compare(old, new, threshold, metric)
    print(record.render_compare(old, new, changes, threshold, metric))
    regressed = any(c.status == "regression" for c in changes)
    return 1 if regressed and fail_on_regression else 0


def _run(args: argparse.Namespace) -> int:
    from tatic.bench import record
    from tatic.bench.suite import GROUPS, run_suite

    if args.compare:
        if args.json or args.baseline or args.quick or args.out:
            raise TaticError("--compare reads two records and runs nothing: it takes no "
                             "--json, --baseline, --quick or --out")
        return compare_files(args.compare[0], args.compare[1], args.threshold, args.metric,
                             args.fail_on_regression)
    groups = [g.strip() for g in args.groups.split(",") if g.strip()]
    bad = sorted(set(groups) - set(GROUPS))
    if bad or not groups:
        raise TaticError(f"unknown bench group(s) {bad}: choose from {', '.join(GROUPS)}")
    base = record.load(args.baseline) if args.baseline else None  # fail before the run
    record.check_options(args.threshold, args.metric)
    rc, rec = run_suite(out=args.out, quick=args.quick, json_path=args.json, groups=groups)
    if base is not None:
        print()
        rc = max(rc, _report(base, rec, args.threshold, args.metric, args.fail_on_regression))
    return rc
