"""`tatic train`, `tatic evaluate`, `tatic reproduce`."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from tatic.errors import TaticError


def _est_config(arg: str | None) -> dict:
    from tatic.features.estimated import default_estimator_config

    if arg is None:
        return default_estimator_config()
    import tomllib

    p = Path(arg)
    if not p.is_file():
        raise TaticError(f"estimator config file not found: {p}")
    try:
        d = tomllib.loads(p.read_text()) if p.suffix == ".toml" else json.loads(p.read_text())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise TaticError(f"estimator config {p}: {exc}") from None
    from tatic.estimation.config import split_robot

    return split_robot(dict(d.get("estimator", d)))[1]  # `robot` is not a tatic_core key


def _check_data(path: str) -> Path:
    d = Path(path)
    if not (d / "manifest.json").is_file():
        raise TaticError(f"{d} is not a dataset (no manifest.json); make one with "
                         "`tatic dataset generate`")
    return d


def _train_trees(args: argparse.Namespace) -> int:
    from tatic.training.trees_train import load_trees_config, train_from_data

    if args.epochs is not None:
        raise TaticError("--epochs is a TCN option; a trees model has no epochs ([trees] "
                         "max_iter sets its boosting rounds)")
    cfg = load_trees_config(args.config, {"seed": args.seed} if args.seed is not None else {})
    card = train_from_data(_check_data(args.data), args.out, cfg,
                           _est_config(args.estimator_config), progress=not args.quiet)
    a = card["architecture"]
    print(f"wrote {card['weights']['file']} + card ({card['model_id']}, {a['trees']:,} trees, "
          f"{a['nodes']:,} nodes, {card['training']['train_seconds']:.0f} s)")
    return 0


def _train(args: argparse.Namespace) -> int:
    from tatic.training.train import load_config, train

    if args.kind == "trees":
        return _train_trees(args)
    overrides = {}
    if args.epochs is not None:
        overrides["epochs"] = args.epochs
    if args.seed is not None:
        overrides["seed"] = args.seed
    cfg = load_config(args.config, overrides)
    card = train(_check_data(args.data), args.out, cfg, _est_config(args.estimator_config),
                 progress=not args.quiet)
    print(f"wrote {card['weights']['file']} + card ({card['model_id']}, "
          f"{card['architecture']['parameters']:,} parameters, "
          f"{card['training']['train_seconds']:.0f} s)")
    return 0


def _revise_params(arg: str | None) -> Any:
    """The [revise] table of a daemon config, enabled (None without --revise)."""
    if arg is None:
        return None
    import dataclasses
    import tomllib

    from tatic.config import from_dict
    from tatic.intent.decision import ReviseParams

    # Read as data: the daemon package sits above training in the layer order.
    p = (Path(__file__).resolve().parents[1] / "daemon" / "configs" / "daemon.toml"
         if arg == "default" else Path(arg))
    if not p.is_file():
        raise TaticError(f"--revise: daemon config not found: {p}")
    try:
        table = tomllib.loads(p.read_text()).get("revise")
    except tomllib.TOMLDecodeError as exc:
        raise TaticError(f"--revise: {p}: {exc}") from None
    if not isinstance(table, dict):
        raise TaticError(f"--revise: {p} has no [revise] table")
    params = from_dict(ReviseParams, table, "revise")
    # `tatic evaluate` scores a model: a table whose rule the daemon would not apply to a
    # model's commits must not be run as if it did.
    if "model" not in params.engines:
        raise TaticError(f"--revise: {p}: [revise] engines = {list(params.engines)} does not "
                         "include \"model\"; the daemon would not revise a model's commits")
    return dataclasses.replace(params, enabled=True)


def _evaluate(args: argparse.Namespace) -> int:
    from tatic.intent.api import load
    from tatic.training.evaluate import evaluate, summary_text, write_outputs

    est = _est_config(args.estimator_config)
    model = load(args.model, estimator_config=est)
    res = evaluate(model, _check_data(args.data), est, subset=args.subset,
                   progress=not args.quiet, revise=_revise_params(args.revise))
    write_outputs(res, Path(args.out))
    print(summary_text(res))
    print(f"wrote {Path(args.out) / 'metrics.json'} and plots")
    return 0


def _named_dirs(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        name, sep, d = item.partition("=")
        if not sep or not name or not d:
            raise TaticError(f"--extra-data wants NAME=DIR, got {item!r}")
        if not (Path(d) / "manifest.json").is_file():
            raise TaticError(f"--extra-data {name}: {d} is not a dataset (no manifest.json)")
        out[name] = d
    return out


def _reproduce(args: argparse.Namespace) -> int:
    from tatic.training.reproduce import reproduce
    from tatic.training.train import load_config

    cfg = load_config(args.config) if args.config else None
    reproduce(Path(args.out), id_data=args.id_data, ood_data=args.ood_data,
              persons_data=args.persons_data, quick=args.quick, seeds=args.seeds,
              est_config=_est_config(args.estimator_config), train_config=cfg,
              jobs=args.jobs if args.jobs is not None else min(2, os.cpu_count() or 1),
              extra_data=_named_dirs(args.extra_data or []))
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("train", help="train the intent TCN (or trees) on a dataset's train "
                       "split")
    p.add_argument("--data", required=True, help="dataset directory (train + val parts)")
    p.add_argument("--out", required=True, help="model path (writes FILE.safetensors + .json)")
    p.add_argument("--kind", choices=("tcn", "trees"), default="tcn",
                   help="tcn (default): the causal TCN; trees: gradient-boosted trees on "
                   "running summaries (needs scikit-learn to train, numpy to run)")
    p.add_argument("--config", help="TOML with a [train] table (tatic.training.train."
                   "TrainConfig keys), or [trees] with --kind trees (tatic.training.trees_train."
                   "TreesConfig keys)")
    p.add_argument("--estimator-config", help="estimator TOML/JSON (default: shipped)")
    p.add_argument("--epochs", type=int, help="override [train] epochs")
    p.add_argument("--seed", type=int, help="override [train] seed")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(handler=_train)

    p = sub.add_parser("evaluate", help="episode- and window-level metrics of a model")
    p.add_argument("--model", help="model path (default: the shipped model)")
    p.add_argument("--data", required=True, help="dataset directory")
    p.add_argument("--out", required=True, help="output directory (metrics.json, PNGs)")
    p.add_argument("--subset", default="test",
                   help="manifest part to score: test (default), val, train or all")
    p.add_argument("--estimator-config", help="estimator TOML/JSON (default: shipped)")
    p.add_argument("--revise", metavar="TOML",
                   help="also run the daemon's revise rule after each commit: the [revise] "
                        "table of this daemon config ('default': the shipped daemon.toml's), "
                        "enabled; the final decisions are reported beside the commits")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(handler=_evaluate)

    p = sub.add_parser("reproduce", help="the paper's tables (I-IV) on tatic's simulated data")
    p.add_argument("--out", default="reproduce", help="output directory")
    p.add_argument("--id-data", help="ID dataset (default: generated into OUT/data)")
    p.add_argument("--ood-data", help="OOD dataset (default: generated into OUT/data)")
    p.add_argument("--persons-data", help="new-persons dataset (optional)")
    p.add_argument("--quick", action="store_true", help="one seed, fewer epochs (<= 10 min)")
    p.add_argument("--seeds", type=int, default=3, help="seeds per configuration (full mode)")
    p.add_argument("--extra-data", action="append", metavar="NAME=DIR",
                   help="one more dataset every model is scored on (all its episodes), e.g. "
                   "fresh_id=F/id; repeatable")
    p.add_argument("--jobs", type=int, help="trainings run in parallel processes, one thread "
                   "each (default: min(2, CPU count))")
    p.add_argument("--config", help="TOML [train] table for every model (replaces the "
                   "quick-mode settings)")
    p.add_argument("--estimator-config", help="estimator TOML/JSON (default: shipped)")
    p.set_defaults(handler=_reproduce)


def main() -> int:  # pragma: no cover - convenience
    parser = argparse.ArgumentParser(prog="tatic")
    register(parser.add_subparsers())
    args = parser.parse_args()
    return int(args.handler(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
