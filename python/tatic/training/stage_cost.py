"""What each stage of the estimator costs the intent model, on a simulated benchmark.

For each feature source (the estimator; the estimator with one stage replaced by the
simulator's truth, `tatic.pipeline.oracle`'s partial oracles; all truth) the same learner is
trained and scored: gradient-boosted trees on per-episode summaries of the detected contact,
cut at a fixed time after the **true** onset (`deadline` semantic steps). Cutting at the true
onset rather than at the detection makes the sources comparable: a detector that fires late
has seen less of the push by the deadline, and an episode it has not detected by then is an
error. Hyper-parameters are picked on val at one deadline; tests are only scored.

    python -m tatic.training.stage_cost --train data/train2k --val data/s231/id \\
        --test id232=data/s232/id --test id233=data/s233/id --out R/stage_cost

Simulated datasets only (the oracles need the simulator's truth).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from tatic.features.spec import FeatureSpec
from tatic.training.data import Table, contact_sequence, load_table
from tatic.training.threads import limited

TRAIN_DEADLINES = (5, 8, 10, 12, 15, 20, 30)  # steps of 20 ms after the true onset
TEST_DEADLINES = (8, 12, 15, 25)
VAL_DEADLINE = 12
SOURCES = ("estimated", "detect", "link", "force", "link+force", "truth")


def source_config(name: str, est: dict[str, Any]) -> dict[str, Any]:
    """The estimator config of a feature source: `est` itself, a partial oracle over it, or
    the full oracle."""
    if name == "estimated":
        return dict(est)
    if name == "truth":
        return {"oracle": "truth"}
    return {**est, "oracle": "truth", "truth": name.split("+")}


def summaries_at(tab: Table, spec: FeatureSpec, deadline: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per episode: the summary (mean, std, min, max, last of every feature, the number of
    steps, the deadline) of its detected contact up to `deadline` steps after the true onset
    or the push's release (`cut_step`, as training cuts: after it a Stop episode shows the
    hold the daemon's Stop would cause), and whether there is one (detected by then, and not
    only before the onset)."""
    cols = np.asarray(spec.columns)
    width = 5 * len(cols) + 2
    X, ok = np.zeros((len(tab), width)), np.zeros(len(tab), bool)
    for i in range(len(tab)):
        _, s = contact_sequence(tab, i, spec.release_steps)
        if s is None:
            continue
        n = min(int(tab.onset_step[i]) + deadline - s.start_step + 1,
                s.rows.stop - s.rows.start, int(tab.cut_step[i]) - s.start_step + 1)
        if n <= 0:
            continue
        seq = tab.x_all[s.rows.start:s.rows.start + n][:, cols]
        X[i] = np.concatenate([seq.mean(0), seq.std(0), seq.min(0), seq.max(0), seq[-1],
                               [n, deadline]])
        ok[i] = s.start_step + n - 1 >= tab.onset_step[i]
    return X, ok


def score_source(train: Table, val: Table, tests: dict[str, Table], spec: FeatureSpec,
                 seed: int = 0, threads: int = 1) -> dict[str, Any]:
    from tatic.training.baselines import TREE_GRID, _classifier
    from tatic.training.evaluate import ERROR
    from tatic.training.study import macro_f1, per_class

    xs, ys = [], []
    for k in TRAIN_DEADLINES:
        X, ok = summaries_at(train, spec, k)
        xs.append(X[ok])
        ys.append(train.op[ok])
    x_tr, y_tr = np.concatenate(xs), np.concatenate(ys)
    x_va, ok_va = summaries_at(val, spec, VAL_DEADLINE)
    best: tuple[float, Any, dict[str, Any]] = (-1.0, None, {})
    with limited(threads):
        for hp in TREE_GRID:
            m = _classifier("trees", seed, **hp).fit(x_tr, y_tr)
            f1 = macro_f1(np.where(ok_va, m.predict(x_va), ERROR), val.op)
            if f1 > best[0]:
                best = (f1, m, hp)
    model = best[1]
    out: dict[str, Any] = {"val_macro_f1": best[0], "val_deadline_steps": VAL_DEADLINE,
                           "trees": best[2], "tests": {}}
    for name, tab in tests.items():
        rows = {}
        for k in TEST_DEADLINES:
            X, ok = summaries_at(tab, spec, k)
            with limited(threads):
                pred = np.where(ok, model.predict(X), ERROR)
            rows[str(k)] = {"deadline_ms": k * spec.semantic_stride,
                            "macro_f1": macro_f1(pred, tab.op),
                            "per_class": per_class(pred, tab.op),
                            "detected_by_deadline": float(ok.mean())}
        out["tests"][name] = rows
    return out


def run(train_dir: Path, val_dir: Path, tests: dict[str, Path], out: Path,
        sources: tuple[str, ...] = SOURCES, est_config: dict[str, Any] | None = None,
        threads: int = 1, workers: int | None = None) -> dict[str, Any]:
    from tatic.estimation import load_estimator_config

    est = load_estimator_config() if est_config is None else est_config
    spec = FeatureSpec()
    out.mkdir(parents=True, exist_ok=True)
    res: dict[str, Any] = {"schema": "tatic.stage_cost/1", "simulated": True,
                           "train": str(train_dir), "val": str(val_dir),
                           "tests": {k: str(v) for k, v in tests.items()}, "sources": {}}
    for src in sources:
        t0 = time.time()
        cfg = source_config(src, est)
        tr = load_table(train_dir, spec, cfg, workers=workers)
        va = load_table(val_dir, spec, cfg, workers=workers)
        tt = {k: load_table(p, spec, cfg, workers=workers) for k, p in tests.items()}
        res["sources"][src] = score_source(tr, va, tt, spec, threads=threads)
        res["sources"][src]["wall_s"] = round(time.time() - t0, 1)
        line = "  ".join(f"{k}: " + " / ".join(f"{v['macro_f1']:.3f}" for v in r.values())
                         for k, r in res["sources"][src]["tests"].items())
        print(f"stage_cost {src}: {line} ({time.time() - t0:.0f} s)", file=sys.stderr,
              flush=True)
        (out / "stage_cost.json").write_text(json.dumps(res, indent=1))
    (out / "stage_cost.md").write_text(markdown(res))
    return res


def markdown(res: dict[str, Any]) -> str:
    names = list(res["tests"])
    ks = [str(k) for k in TEST_DEADLINES]
    head = " | ".join(f"{int(k) * 20} ms" for k in ks)
    lines = ["Macro-F1 of trees cut at a time after the true onset (simulated; tests "
             + ", ".join(names) + " per cell).", "",
             f"| features | {head} | detected by {ks[0]} / {ks[-2]} steps |",
             "|---|" + "---|" * (len(ks) + 1)]
    for src, r in res["sources"].items():
        cells = [" / ".join(f"{r['tests'][n][k]['macro_f1']:.3f}" for n in names) for k in ks]
        det = r["tests"][names[0]]
        lines.append(f"| {src} | " + " | ".join(cells)
                     + f" | {det[ks[0]]['detected_by_deadline']:.2f} / "
                     f"{det[ks[-2]]['detected_by_deadline']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tatic.training.stage_cost",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--train", required=True)
    ap.add_argument("--val", required=True)
    ap.add_argument("--test", action="append", required=True, metavar="NAME=DIR")
    ap.add_argument("--out", required=True)
    ap.add_argument("--sources", nargs="+", choices=SOURCES, default=list(SOURCES))
    ap.add_argument("--estimator-config", help="the estimator config the partial oracles "
                    "keep (default: the shipped one)")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    from tatic.estimation import load_estimator_config

    tests = {}
    for item in a.test:
        name, sep, path = item.partition("=")
        if not sep:
            ap.error(f"--test {item}: expected NAME=DIR")
        tests[name] = Path(path)
    run(Path(a.train), Path(a.val), tests, Path(a.out), tuple(a.sources),
        load_estimator_config(a.estimator_config), a.threads)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
