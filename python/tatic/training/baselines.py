"""Non-temporal baselines on per-episode summaries of the same estimated features.

For each episode's detected contact (the same stream the TCN sees), the summary of its
first n steps (n = the horizon, tuned on val) is: mean, std, min, max and last value of every
feature, plus the number of steps. Models (scikit-learn, imported lazily):
- trees: gradient-boosted trees (HistGradientBoosting), learning rate and depth tuned on val;
- mlp: a two-layer perceptron; lin: logistic / ridge regression; mean: the training mean
  (regression) or the majority class.
Episodes without a detection are errors (as for the TCN); a horizon ending before the true
onset is an early decision, also an error. Baselines always commit (coverage 1). Every fit
and prediction runs under `tatic.training.threads.limited(threads)` (default 1 thread).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tatic.features.spec import FeatureSpec
from tatic.taxonomy import GUIDE, SLOW, SWITCH, YIELD
from tatic.training.data import Table, contact_sequence
from tatic.training.evaluate import ERROR, macro_f1
from tatic.training.threads import limited

HORIZONS = (10, 20, 30, 50)


@dataclass
class Summaries:
    X: np.ndarray  # (E, F) NaN-free
    ok: np.ndarray  # (E,) detected and horizon not before the onset
    status: list[str]
    dir_label: np.ndarray  # (E, 3) direction in the representation's frame at the last step


def summaries(tab: Table, idx: np.ndarray, spec: FeatureSpec, horizon: int) -> Summaries:
    cols = np.asarray(spec.columns)
    rows, ok, status, dl = [], [], [], []
    d_all = len(cols)
    for i in idx:
        _, s = contact_sequence(tab, int(i), spec.release_steps)
        if s is None:
            rows.append(np.zeros(5 * d_all + 1))
            ok.append(False)
            status.append("missed")
            dl.append(tab.direction[i])
            continue
        n = min(horizon, s.rows.stop - s.rows.start)
        seq = tab.x_all[s.rows.start:s.rows.start + n][:, cols]
        last = s.rows.start + n - 1
        early = s.start_step + n - 1 < tab.onset_step[i]
        rows.append(np.concatenate([seq.mean(0), seq.std(0), seq.min(0), seq.max(0), seq[-1],
                                    [n]]))
        ok.append(not early)
        status.append("early" if early else "ok")
        dl.append(tab.E[last].T @ tab.direction[i] if spec.representation == "canonical"
                  else tab.direction[i])
    return Summaries(np.array(rows), np.array(ok), status, np.array(dl))


def _classifier(kind: str, seed: int, **hp: Any) -> Any:
    from sklearn.ensemble import HistGradientBoostingClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.neural_network import MLPClassifier
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    if kind == "trees":
        return HistGradientBoostingClassifier(random_state=seed, max_iter=300,
                                              early_stopping=False, **hp)
    if kind == "mlp":
        return make_pipeline(StandardScaler(), MLPClassifier(
            hidden_layer_sizes=(128, 64), max_iter=800, alpha=1e-3, random_state=seed))
    if kind == "lin":
        return make_pipeline(StandardScaler(), LogisticRegression(max_iter=3000, C=1.0))
    raise ValueError(kind)


def _regressor(kind: str, seed: int, **hp: Any) -> Any:
    from sklearn.dummy import DummyRegressor
    from sklearn.ensemble import HistGradientBoostingRegressor
    from sklearn.linear_model import Ridge
    from sklearn.neural_network import MLPRegressor
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    if kind == "trees":
        return HistGradientBoostingRegressor(random_state=seed, max_iter=300,
                                             early_stopping=False, **hp)
    if kind == "mlp":
        return make_pipeline(StandardScaler(), MLPRegressor(
            hidden_layer_sizes=(128, 64), max_iter=1500, alpha=1e-3, random_state=seed))
    if kind == "lin":
        return make_pipeline(StandardScaler(), Ridge(alpha=1.0))
    if kind == "mean":
        return DummyRegressor()
    raise ValueError(kind)


TREE_GRID = ({"learning_rate": 0.05, "max_depth": 3}, {"learning_rate": 0.1, "max_depth": 3},
             {"learning_rate": 0.05, "max_depth": None})


def _episode_preds(model: Any, s: Summaries) -> np.ndarray:
    pred = model.predict(s.X).astype(int)
    return np.where(s.ok, pred, ERROR)


def fit_classifier(tab: Table, spec: FeatureSpec, kind: str, seed: int = 0,
                   threads: int | None = None) -> tuple[Any, int, dict[str, Any]]:
    """Fit on train, pick horizon (and tree hyper-parameters) on val macro-F1."""
    tr, va = np.flatnonzero(tab.part == "train"), np.flatnonzero(tab.part == "val")
    best: tuple[float, Any, int, dict[str, Any]] = (-1.0, None, HORIZONS[0], {})
    grid = TREE_GRID if kind == "trees" else ({},)
    with limited(threads):
        for h in HORIZONS:
            s_tr, s_va = summaries(tab, tr, spec, h), summaries(tab, va, spec, h)
            for hp in grid:
                if kind == "majority":
                    from sklearn.dummy import DummyClassifier

                    m = DummyClassifier(strategy="most_frequent")
                else:
                    m = _classifier(kind, seed, **hp)
                m.fit(s_tr.X[s_tr.ok], tab.op[tr][s_tr.ok])
                f1 = macro_f1(_episode_preds(m, s_va), tab.op[va])
                if f1 > best[0]:
                    best = (f1, m, h, hp)
    return best[1], best[2], {"val_macro_f1": best[0], "horizon": best[2], **best[3]}


def classify(tab: Table, idx: np.ndarray, spec: FeatureSpec, model: Any, horizon: int,
             threads: int | None = None) -> np.ndarray:
    s = summaries(tab, idx, spec, horizon)
    with limited(threads):
        return _episode_preds(model, s)


def regression_table(tab: Table, spec: FeatureSpec, horizon: int, test_idx: np.ndarray,
                     kinds: tuple[str, ...] = ("mean", "lin", "mlp", "trees"), seed: int = 0,
                     threads: int | None = None) -> dict[str, dict[str, float | None]]:
    """Table IV's non-temporal columns: per target, fitted on train episodes of that operator
    (ground-truth operator, like GT-filtered), scored on test episodes of it."""
    tr = np.flatnonzero(tab.part == "train")
    s_tr, s_te = summaries(tab, tr, spec, horizon), summaries(tab, test_idx, spec, horizon)
    with limited(threads):
        return _regression_rows(tab, tr, test_idx, s_tr, s_te, kinds, seed)


def _regression_rows(tab: Table, tr: np.ndarray, test_idx: np.ndarray, s_tr: Summaries,
                     s_te: Summaries, kinds: tuple[str, ...], seed: int
                     ) -> dict[str, dict[str, float | None]]:
    out: dict[str, dict[str, float | None]] = {}
    for kind in kinds:
        row: dict[str, float | None] = {}
        for name, op, values in (("guide_magnitude_rmse", GUIDE, tab.magnitude),
                                 ("slow_speed_rmse", SLOW, tab.speed),
                                 ("yield_safety_rmse", YIELD, tab.safety)):
            mtr = s_tr.ok & (tab.op[tr] == op) & np.isfinite(values[tr])
            mte = s_te.ok & (tab.op[test_idx] == op) & np.isfinite(values[test_idx])
            if mtr.sum() < 3 or mte.sum() == 0:
                row[name] = None
                continue
            r = _regressor(kind, seed).fit(s_tr.X[mtr], values[tr][mtr])
            pred = np.clip(r.predict(s_te.X[mte]), 0, 1)
            row[name] = float(np.sqrt(np.mean((pred - values[test_idx][mte]) ** 2)))
        mtr = s_tr.ok & (tab.op[tr] == GUIDE)
        mte = s_te.ok & (tab.op[test_idx] == GUIDE)
        if mtr.sum() >= 3 and mte.sum():
            comps = [_regressor(kind, seed).fit(s_tr.X[mtr], s_tr.dir_label[mtr][:, j])
                     .predict(s_te.X[mte]) for j in range(3)]
            d = np.stack(comps, 1)
            d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
            row["guide_direction_cos"] = float(np.mean(np.sum(d * s_te.dir_label[mte], 1)))
        mtr = s_tr.ok & (tab.op[tr] == SWITCH)
        mte = s_te.ok & (tab.op[test_idx] == SWITCH)
        if mtr.sum() >= 3 and mte.sum():
            y = tab.target[tr][mtr]
            if kind == "mean" or np.unique(y).size < 2:
                p = np.full(mte.sum(), np.bincount(y, minlength=2).argmax())
            else:
                p = _classifier(kind, seed).fit(s_tr.X[mtr], y).predict(s_te.X[mte])
            t = tab.target[test_idx][mte]
            f1s = [2 * np.sum((p == c) & (t == c)) / max(np.sum(p == c) + np.sum(t == c), 1)
                   for c in (0, 1)]
            row["switch_target_f1"] = float(np.mean(f1s))
        out[kind] = row
    return out
