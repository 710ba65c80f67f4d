"""The model study on benchmark v3: the TCN against tuned gradient-boosted trees, on the same
estimated features, at the same decision deadline, with a learning curve.

    python -m tatic.training.study --train DIR --val DIR --test NAME=DIR ... --out DIR

- **Data.** `--train` is a `tatic dataset generate --split train` directory (every episode is
  training data; `--sizes` takes its first N episodes), `--val` a fresh-seed ID split used
  whole for early stopping, temperature scaling, the abstain threshold and the trees'
  hyper-parameters. Each `--test` is scored whole; none is seen before scoring.
- **TCN.** `tatic train`'s sequence training (`tatic.training.train`), scored end to end by the
  streaming decision rule (`tatic.training.evaluate`): one decision per contact episode;
  misses, early commits and abstentions are errors.
- **Trees, tuned.** `tatic.training.baselines` (per-episode summaries of the first h steps of
  the detected contact, h and the trees' depth and rate picked on val): what a non-temporal
  learner gets when it may wait up to 1 s.
- **Trees at the TCN's deadline.** The same summaries, but each test episode's horizon is the
  step at which the TCN committed on it (the TCN's own deadline, episode by episode), and
  the trees are trained on summaries at every horizon from 2 to 25 steps, so they know how
  much they have seen (the summary holds its step count).
- **Paired bootstrap** over trajectories of macro-F1(TCN) - macro-F1(trees): its 95 % interval.

Simulated data (tatic's MuJoCo benchmark): say so wherever a figure from here appears.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from tatic.errors import TaticError, run_main
from tatic.features.spec import FeatureSpec
from tatic.taxonomy import OPERATORS
from tatic.training.data import Table, concat, load_table, select
from tatic.training.threads import limited

DEADLINE_HORIZONS = tuple(range(2, 26))  # steps of 20 ms the deadline-matched trees train on
BOOT = 1000


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def macro_f1(pred: np.ndarray, true: np.ndarray) -> float:
    from tatic.training.evaluate import macro_f1 as mf

    return float(mf(pred, true))


def paired_bootstrap(p_a: np.ndarray, p_b: np.ndarray, true: np.ndarray, groups: np.ndarray,
                     n: int = BOOT, seed: int = 0) -> dict[str, float]:
    """macro-F1(a) - macro-F1(b) and its 95 % interval, resampling whole trajectories (the
    episodes of one layout are not independent)."""
    rng = np.random.default_rng(seed)
    g = np.unique(groups)
    members = [np.flatnonzero(groups == x) for x in g]
    diffs = np.empty(n)
    for k in range(n):
        idx = np.concatenate([members[j] for j in rng.integers(0, g.size, g.size)])
        diffs[k] = macro_f1(p_a[idx], true[idx]) - macro_f1(p_b[idx], true[idx])
    return {"diff": macro_f1(p_a, true) - macro_f1(p_b, true),
            "lo": float(np.percentile(diffs, 2.5)), "hi": float(np.percentile(diffs, 97.5))}


def per_class(pred: np.ndarray, true: np.ndarray) -> list[float]:
    from tatic.training.evaluate import per_class as pc

    rows = pc(pred, true)["per_class"]
    return [float(rows[o]["f1"]) for o in OPERATORS]


def tcn_decisions(model: Any, tab: Table) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per episode: the committed operator (ERROR otherwise), the steps from the detected
    onset to the decision (the TCN's deadline; -1 without one) and the latency (ms)."""
    from tatic.training.evaluate import decide, stream_episodes

    idx = np.arange(len(tab))
    streams = stream_episodes(model, tab, idx)
    decs = [decide(tab, s, model.temperature, model.decision, model.spec.semantic_stride)
            for s in streams]
    pred = np.array([d.pred for d in decs])
    steps = np.array([d.step + 1 if d.seg >= 0 else -1 for d in decs])
    lat = np.array([d.latency_ms for d in decs])
    return pred, steps, lat


def _stack(tab: Table, idx: np.ndarray, spec: FeatureSpec, horizons: tuple[int, ...]
           ) -> tuple[np.ndarray, np.ndarray]:
    from tatic.training.baselines import summaries

    xs, ys = [], []
    for h in horizons:
        s = summaries(tab, idx, spec, h)
        xs.append(s.X[s.ok])
        ys.append(tab.op[idx][s.ok])
    return np.concatenate(xs), np.concatenate(ys)


def fit_deadline_trees(tab: Table, spec: FeatureSpec, med: int, seed: int = 0,
                       threads: int | None = None) -> tuple[Any, dict[str, Any]]:
    """Trees trained on summaries at every horizon in DEADLINE_HORIZONS, hyper-parameters
    picked on val at horizon `med` (the TCN's median decision step on val)."""
    from tatic.training.baselines import TREE_GRID, _classifier, summaries
    from tatic.training.evaluate import ERROR

    tr, va = np.flatnonzero(tab.part == "train"), np.flatnonzero(tab.part == "val")
    x_tr, y_tr = _stack(tab, tr, spec, DEADLINE_HORIZONS)
    s_va = summaries(tab, va, spec, med)
    best: tuple[float, Any, dict[str, Any]] = (-1.0, None, {})
    with limited(threads):
        for hp in TREE_GRID:
            m = _classifier("trees", seed, **hp).fit(x_tr, y_tr)
            f1 = macro_f1(np.where(s_va.ok, m.predict(s_va.X), ERROR), tab.op[va])
            if f1 > best[0]:
                best = (f1, m, hp)
    return best[1], {"val_macro_f1_at_median": best[0], "median_steps": med, **best[2]}


def trees_at_deadline(model: Any, info: dict[str, Any], spec: FeatureSpec, test: Table,
                      steps: np.ndarray, threads: int | None = None
                      ) -> tuple[np.ndarray, dict[str, Any]]:
    """Each test episode summarised up to the step the TCN decided at (the val median where
    the TCN made no decision), classified by `fit_deadline_trees`' model."""
    from tatic.training.baselines import summaries
    from tatic.training.evaluate import ERROR

    med = int(info["median_steps"])
    pred = np.full(len(test), ERROR)
    for h in np.unique(np.where(steps > 0, steps, med)):
        sel = np.flatnonzero(np.where(steps > 0, steps, med) == h)
        s = summaries(test, sel, spec, int(h))
        with limited(threads):
            pred[sel] = np.where(s.ok, model.predict(s.X), ERROR)
    return pred, info


def run(train_dir: Path | list[Path], val_dir: Path, tests: dict[str, Path], out: Path,
        sizes: tuple[int, ...], cfg: Any, est_config: dict[str, Any],
        threads: int | None = None, trees_engine: bool = True,
        tcn: Path | None = None) -> dict[str, Any]:
    """The learning curve; every scikit-learn fit runs on `threads` threads (None: the TCN
    config's `threads`; 0: every core). `tcn`: an already-trained TCN (for example the shipped
    one) scored instead of training one; only with a single size, which must be the number
    of episodes it was trained on, so that its trees are trained on the same episodes."""
    from tatic.intent import api
    from tatic.pipeline.oracle import is_oracle
    from tatic.training.baselines import classify, fit_classifier
    from tatic.training.train import train

    out.mkdir(parents=True, exist_ok=True)
    threads = cfg.threads if threads is None else threads
    spec = FeatureSpec(representation=cfg.representation, blocks=tuple(cfg.blocks))
    t0 = time.time()
    # Several training splits (other generator seeds of the same config) are read as one;
    # "the first N episodes" then runs through them in the order given.
    train_dirs = [train_dir] if isinstance(train_dir, Path) else list(train_dir)
    big = concat([load_table(d, spec, est_config) for d in train_dirs])
    val_full = load_table(val_dir, spec, est_config)
    val = select(val_full, np.arange(len(val_full)), "val")
    test_tabs = {k: load_table(p, spec, est_config) for k, p in tests.items()}
    _log(f"study: features ready in {time.time() - t0:.0f} s "
         f"({len(big)} train, {len(val)} val, "
         + ", ".join(f"{k} {len(t)}" for k, t in test_tabs.items()) + ")")
    res: dict[str, Any] = {
        "schema": "tatic.study/1", "simulated": True,
        "features": "ground truth" if is_oracle(est_config) else "estimated",
        "train": [str(d) for d in train_dirs], "val": str(val_dir),
        "tests": {k: str(p) for k, p in tests.items()}, "rows": []}
    if tcn is not None and len(sizes) != 1:
        raise TaticError("study: --tcn scores one trained model; give a single --sizes")
    for n in sizes:
        n_eff = min(n, len(big))
        tab = concat([select(big, np.arange(n_eff), "train"), val])
        row: dict[str, Any] = {"train_episodes": n_eff}
        if tcn is None:
            t1 = time.time()
            path = out / f"tcn_{n_eff}"
            card = train(None, path, cfg, est_config=est_config, tab=tab,
                         log=lambda m, n=n_eff: _log(f"  [n={n}] {m}"))
            row["tcn_train_s"] = time.time() - t1
            row["tcn_card"] = {k: card.get(k) for k in
                               ("epochs_run", "best_epoch", "temperature") if k in card}
        else:
            path = tcn
            card = json.loads(api.paths(tcn)[1].read_text())
            trained_on = card.get("training", {}).get("data", {}).get("episodes")
            # The card counts its validation split too: training episodes = that - len(val).
            if trained_on is not None and int(trained_on) - len(val) != n_eff:
                raise TaticError(f"study: --tcn {tcn} was trained on "
                                 f"{int(trained_on) - len(val)} episodes (its card), not the "
                                 f"{n_eff} given here; the trees must see the same ones")
            row["tcn_given"] = str(tcn)
            row["tcn_card"] = {"model_id": card.get("model_id"),
                               "best_epoch": card.get("training", {}).get("best_epoch")}
        model = api.load(path, estimator_config=est_config)
        t2 = time.time()
        trees, horizon, info = fit_classifier(tab, spec, "trees", seed=cfg.seed,
                                              threads=threads)
        row["trees_fit_s"] = time.time() - t2
        row["trees"] = {"horizon_steps": int(horizon), **{k: v for k, v in info.items()
                                                           if k != "horizon"}}
        row["scores"] = {}
        _, v_steps, _ = tcn_decisions(model, val)
        med = int(np.median(v_steps[v_steps > 0])) if (v_steps > 0).any() else 10
        t3 = time.time()
        dl_model, dl_fit = fit_deadline_trees(tab, spec, med, seed=cfg.seed, threads=threads)
        row["deadline_trees_fit_s"] = time.time() - t3
        engine = None
        if trees_engine:
            # The candidate default engine: the streaming trees model `tatic train --kind
            # trees` ships, on the same table, with its own commit rule, scored exactly as
            # the TCN is (end to end, one decision per contact episode).
            from tatic.training.trees_train import TreesConfig, train_trees

            t4 = time.time()
            tpath = out / f"trees_{n_eff}"
            train_trees(tab, tpath, TreesConfig(seed=cfg.seed, threads=threads or 1),
                        est_config=est_config, log=lambda m, n=n_eff: _log(f"  [n={n}] {m}"))
            row["trees_engine_fit_s"] = time.time() - t4
            engine = api.load(tpath, estimator_config=est_config)
        for name, tt in test_tabs.items():
            true = tt.op
            p_tcn, steps, lat = tcn_decisions(model, tt)
            p_trees = classify(tt, np.arange(len(tt)), spec, trees, horizon, threads=threads)
            p_dl, dl_info = trees_at_deadline(dl_model, dl_fit, spec, tt, steps, threads)
            fin = lat[np.isfinite(lat)]
            row["scores"][name] = {
                "episodes": len(tt),
                "tcn": {"macro_f1": macro_f1(p_tcn, true), "per_class": per_class(p_tcn, true),
                        "latency_ms_p50": float(np.median(fin)) if fin.size else None,
                        "latency_ms_p95": float(np.percentile(fin, 95)) if fin.size else None,
                        "committed": float(np.mean(steps > 0))},
                "trees_tuned": {"macro_f1": macro_f1(p_trees, true),
                                "per_class": per_class(p_trees, true)},
                "trees_at_tcn_deadline": {"macro_f1": macro_f1(p_dl, true),
                                          "per_class": per_class(p_dl, true), **dl_info},
                "tcn_minus_trees_at_deadline": paired_bootstrap(p_tcn, p_dl, true,
                                                                tt.trajectory),
                "tcn_minus_trees_tuned": paired_bootstrap(p_tcn, p_trees, true, tt.trajectory),
            }
            if engine is not None:
                p_eng, _, e_lat = tcn_decisions(engine, tt)
                e_fin = e_lat[np.isfinite(e_lat)]
                row["scores"][name]["trees_engine"] = {
                    "macro_f1": macro_f1(p_eng, true), "per_class": per_class(p_eng, true),
                    "latency_ms_p50": float(np.median(e_fin)) if e_fin.size else None,
                    "latency_ms_p95": float(np.percentile(e_fin, 95)) if e_fin.size else None}
                row["scores"][name]["tcn_minus_trees_engine"] = paired_bootstrap(
                    p_tcn, p_eng, true, tt.trajectory)
            s = row["scores"][name]
            _log(f"  [n={n_eff}] {name}: TCN {s['tcn']['macro_f1']:.3f}  trees@deadline "
                 f"{s['trees_at_tcn_deadline']['macro_f1']:.3f}  trees tuned "
                 f"{s['trees_tuned']['macro_f1']:.3f} (h={horizon})")
        res["rows"].append(row)
        (out / "study.json").write_text(json.dumps(res, indent=1))
        (out / "study.md").write_text(markdown(res))
    return res


def markdown(res: dict[str, Any]) -> str:
    lines = [f"Simulated data (tatic's MuJoCo benchmark v3); {res.get('features', 'estimated')} "
             "features; one decision per "
             "contact episode (misses, early commits and abstentions are errors). Macro-F1; "
             "Δ = TCN − trees with its 95 % paired-bootstrap interval over trajectories.", "",
             "| train episodes | test | TCN | trees at the TCN's deadline | Δ [95 % CI] | "
             "trees, tuned horizon | TCN p95 latency (ms) |", "|---|---|---|---|---|---|---|"]
    for row in res["rows"]:
        for name, s in row["scores"].items():
            d = s["tcn_minus_trees_at_deadline"]
            lines.append(
                f"| {row['train_episodes']} | {name} | {s['tcn']['macro_f1']:.3f} | "
                f"{s['trees_at_tcn_deadline']['macro_f1']:.3f} | {d['diff']:+.3f} "
                f"[{d['lo']:+.3f}, {d['hi']:+.3f}] | {s['trees_tuned']['macro_f1']:.3f} "
                f"(h = {row['trees']['horizon_steps']}) | "
                f"{s['tcn']['latency_ms_p95'] or float('nan'):.0f} |")
    eng = [(row, name, s) for row in res["rows"] for name, s in row["scores"].items()
           if "trees_engine" in s]
    if eng:
        lines += ["", "The default-engine question, end to end: the streaming trees engine "
                  "(`tatic train --kind trees`, its own commit rule) against the TCN on the "
                  "same table.", "",
                  "| train episodes | test | TCN | trees engine | Δ [95 % CI] | trees engine "
                  "p95 latency (ms) |", "|---|---|---|---|---|---|"]
        for row, name, s in eng:
            d = s["tcn_minus_trees_engine"]
            lines.append(
                f"| {row['train_episodes']} | {name} | {s['tcn']['macro_f1']:.3f} | "
                f"{s['trees_engine']['macro_f1']:.3f} | {d['diff']:+.3f} "
                f"[{d['lo']:+.3f}, {d['hi']:+.3f}] | "
                f"{s['trees_engine']['latency_ms_p95'] or float('nan'):.0f} |")
    lines += ["", "Per class (guide / yield / slow / stop / switch), largest training set:", ""]
    if res["rows"]:
        last = res["rows"][-1]
        lines += ["| test | TCN | trees at deadline | trees engine |", "|---|---|---|---|"]
        for name, s in last["scores"].items():
            te = s.get("trees_engine")
            lines.append(f"| {name} | " + ", ".join(f"{x:.2f}" for x in s["tcn"]["per_class"])
                         + " | " + ", ".join(f"{x:.2f}"
                                             for x in s["trees_at_tcn_deadline"]["per_class"])
                         + " | " + (", ".join(f"{x:.2f}" for x in te["per_class"]) if te
                                    else "") + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    from tatic.training.cli import _est_config
    from tatic.training.train import load_config

    p = argparse.ArgumentParser(prog="python -m tatic.training.study", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--train", required=True, type=Path, nargs="+",
                   help="--split train directories (several are read as one, in order)")
    p.add_argument("--val", required=True, type=Path, help="a fresh-seed ID split (whole)")
    p.add_argument("--test", action="append", default=[], metavar="NAME=DIR",
                   help="a split scored whole (repeat)")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--sizes", default="350,1400,all",
                   help="training-set sizes of the learning curve (comma list; 'all')")
    p.add_argument("--config", help="TOML with a [train] table for the TCN")
    p.add_argument("--epochs", type=int)
    p.add_argument("--estimator-config")
    p.add_argument("--no-trees-engine", action="store_true",
                   help="skip training and scoring the streaming trees engine")
    p.add_argument("--tcn", type=Path, help="score this trained TCN (a model path as `tatic "
                   "evaluate --model` takes) instead of training one; one --sizes only")
    p.add_argument("--threads", type=int, help="threads of every scikit-learn fit (default: "
                   "the [train] config's threads, 1; 0: every core)")
    a = p.parse_args(argv)
    tests = {}
    for t in a.test:
        name, _, d = t.partition("=")
        if not d:
            raise TaticError(f"--test wants NAME=DIR, got {t!r}")
        tests[name] = Path(d)
    if not tests:
        raise TaticError("give at least one --test NAME=DIR")
    sizes = tuple(10**9 if s.strip() == "all" else int(s) for s in a.sizes.split(","))
    cfg = load_config(a.config, {"epochs": a.epochs} if a.epochs else None)
    res = run(a.train, a.val, tests, a.out, sizes, cfg, _est_config(a.estimator_config),
              threads=a.threads, trees_engine=not a.no_trees_engine, tcn=a.tcn)
    print(markdown(res))
    return 0


if __name__ == "__main__":
    run_main(main)
