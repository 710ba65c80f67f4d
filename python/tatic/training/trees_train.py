"""Training the trees engine: gradient-boosted trees on running summaries, at every horizon.

    tatic train --kind trees --data DIR --out FILE [--config FILE]   # [trees] table
    card = train_trees(tab, out, cfg)                                   # from Python

Training rows: for every train episode's detected contact (`data.contact_sequence`) and every
horizon h in `horizons` (2..25 steps by default), the summary of its first min(h, L) steps
(`trees.prefix_summaries`: mean, std, min, max, last of each feature, and the count); rows
whose horizon ends before the true onset are left out (a decision there is early), as in
`study.trees_at_deadline`. Heads (scikit-learn HistGradientBoosting, imported here only):
- op: a multiclass classifier on every row;
- dir: three regressors (the Guide direction's components in the representation's frame at
  the row's last step) on Guide rows; mag on Guide, spd on Slow, saf on Yield rows with a
  ground-truth value; tgt: a binary classifier on Switch rows. A head with too few rows (or
  one Switch target only) is a constant: its training mean / prior, no trees.
Hyper-parameters (learning rate, depth; `grid`) are picked on val macro-F1 of the summaries
at one horizon (as `study.trees_at_deadline`): `select_horizon`, or (0) the median step at
which the first grid point's classifier commits on val under the commit rule, its own
deadline. Then temperature scaling on val rows, the abstain threshold on val episode
macro-F1 (as the TCN), the export (`tatic.intent.trees`, safetensors) and the card.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tatic.config import from_dict, load_toml, to_dict
from tatic.errors import TaticError
from tatic.features.spec import DEFAULT_BLOCKS, FeatureSpec
from tatic.intent.decision import DecisionParams
from tatic.intent.trees import (
    FORMAT,
    KIND,
    N_RAW,
    RAW_COLUMNS,
    SUMMARY_STATS,
    TreesModel,
    heads,
    prefix_summaries,
)
from tatic.taxonomy import GUIDE, N_OPERATORS, SLOW, SWITCH, YIELD
from tatic.training.data import Table, contact_sequence, load_table

MIN_ROWS = 3  # a head with fewer training rows is a constant


@dataclass(frozen=True)
class TreesConfig:
    representation: str = "canonical"
    blocks: tuple[str, ...] = DEFAULT_BLOCKS
    horizons: tuple[int, int] = (2, 25)  # first and last horizon (steps) trained on
    # (learning rate, max depth; 0 = unlimited): baselines.TREE_GRID
    grid: tuple[tuple[float, int], ...] = ((0.05, 3), (0.1, 3), (0.05, 0))
    max_iter: int = 300
    max_leaf_nodes: int = 31
    select_horizon: int = 0  # 0: the first grid point's median commit step on val
    seed: int = 0
    threads: int = 1  # every fit's OpenMP bound (tatic.training.threads; 0: every core)
    tune_threshold: bool = True
    decision: DecisionParams = field(default_factory=DecisionParams)

    def validate(self, where: str = "trees") -> None:
        FeatureSpec(representation=self.representation, blocks=tuple(self.blocks))
        lo, hi = self.horizons
        if not 1 <= lo <= hi:
            raise TaticError(f"config: [{where}] horizons must be 1 <= first <= last, got "
                             f"{list(self.horizons)}")
        if not self.grid:
            raise TaticError(f"config: [{where}] grid is empty")
        if self.max_iter < 1 or self.max_leaf_nodes < 2:
            raise TaticError(f"config: [{where}] needs max_iter >= 1 and max_leaf_nodes >= 2")


def load_trees_config(path: str | Path | None, overrides: dict[str, Any] | None = None
                      ) -> TreesConfig:
    from tatic.config import merge

    data: dict[str, Any] = load_toml(path).get("trees", {}) if path else {}
    if path and not data:
        raise TaticError(f"config {path} has no [trees] table")
    return from_dict(TreesConfig, merge(data, overrides or {}), "trees")


@dataclass
class Rows:
    """Stacked summaries of the first min(h, L) steps of detected contacts, h over horizons."""

    X: np.ndarray  # (R, 5D+1)
    ep: np.ndarray  # (R,) episode of each row
    h: np.ndarray  # (R,) its horizon
    dl: np.ndarray  # (R, 3) direction label in the representation's frame at its last step


def stack(tab: Table, idx: np.ndarray, spec: FeatureSpec, horizons: tuple[int, ...]) -> Rows:
    cols = np.asarray(spec.columns)
    hmax = max(horizons)
    xs, eps, hs, dls = [], [], [], []
    for i in idx:
        i = int(i)
        _, s = contact_sequence(tab, i, spec.release_steps)
        if s is None:
            continue
        length = s.rows.stop - s.rows.start
        S = prefix_summaries(tab.x_all[s.rows][:, cols], upto=hmax)
        for h in horizons:
            n = min(h, length)
            if s.start_step + n - 1 < tab.onset_step[i]:
                continue  # the horizon ends before the true onset: an early decision
            last = s.rows.start + n - 1
            xs.append(S[n - 1])
            eps.append(i)
            hs.append(h)
            dls.append(tab.E[last].T @ tab.direction[i] if spec.representation == "canonical"
                       else tab.direction[i])
    d = len(SUMMARY_STATS) * spec.dim + 1
    return Rows(np.array(xs).reshape(-1, d), np.array(eps, dtype=np.int64),
                np.array(hs, dtype=np.int64), np.array(dls).reshape(-1, 3))


# ---------------------------------------------------------------------- scikit-learn side
def _hgb(classifier: bool, lr: float, depth: int, cfg: TreesConfig) -> Any:
    from sklearn.ensemble import HistGradientBoostingClassifier, HistGradientBoostingRegressor

    cls = HistGradientBoostingClassifier if classifier else HistGradientBoostingRegressor
    return cls(learning_rate=lr, max_depth=depth or None, max_iter=cfg.max_iter,
               max_leaf_nodes=cfg.max_leaf_nodes, early_stopping=False,
               random_state=cfg.seed)


def export_hgb(est: Any, columns: list[int]) -> tuple[np.ndarray, list[tuple[int, Any]]]:
    """A fitted HistGradientBoosting{Classifier,Regressor} as (baseline raw scores (K,),
    [(raw column, TreePredictor.nodes)]) with the k-th tree of each iteration on columns[k]."""
    if getattr(est, "_preprocessor", None) is not None or \
            getattr(est, "is_categorical_", None) is not None:
        raise TaticError("trees export: categorical features are not supported")
    base = np.asarray(est._baseline_prediction, dtype=float).reshape(-1)
    if base.size != len(columns):
        raise TaticError(f"trees export: {base.size} raw scores per row, {len(columns)} "
                         "columns given")
    trees = []
    for iteration in est._predictors:
        for k, pred in enumerate(iteration):
            nodes = pred.nodes
            if np.any(nodes["is_categorical"]):
                raise TaticError("trees export: a categorical split (bitset) is not supported")
            trees.append((columns[k], nodes))
    return base, trees


def pack(baseline: np.ndarray, trees: list[tuple[int, Any]]) -> dict[str, np.ndarray]:
    """Flat safetensors arrays (`tatic.intent.trees` layout) of trees with their columns."""
    nodes = [n for _, n in trees]
    cat = (np.concatenate(nodes) if nodes else None)
    sizes = [len(n) for n in nodes]

    def field_(name: str, dtype: Any) -> np.ndarray:
        return (np.ascontiguousarray(cat[name], dtype=dtype) if cat is not None
                else np.zeros(0, dtype=dtype))

    return {"nodes.feature": field_("feature_idx", np.int32),
            "nodes.threshold": field_("num_threshold", np.float64),
            "nodes.left": field_("left", np.int32), "nodes.right": field_("right", np.int32),
            "nodes.value": field_("value", np.float64),
            "nodes.missing_left": field_("missing_go_to_left", np.uint8),
            "nodes.is_leaf": field_("is_leaf", np.uint8),
            "trees.offset": np.concatenate([[0], np.cumsum(sizes)]).astype(np.int32),
            "trees.output": np.array([c for c, _ in trees], dtype=np.int32),
            "baseline": np.asarray(baseline, dtype=np.float64)}


def _log_probs(clf: Any, S: np.ndarray) -> np.ndarray:
    """(n, 5) log posteriors of a fitted classifier; -inf for a class it never saw."""
    out = np.full((S.shape[0], N_OPERATORS), -np.inf)
    with np.errstate(divide="ignore"):
        out[:, clf.classes_.astype(int)] = np.log(clf.predict_proba(S))
    return out


# ---------------------------------------------------------------------- decisions on val
def _streams(logp: Callable[[np.ndarray], np.ndarray], tab: Table, idx: np.ndarray,
             spec: FeatureSpec, upto: int) -> list[Any]:
    """What `evaluate.stream_episodes` gives, op only, each contact's first `upto` steps (the
    commit rule has decided by max_steps, so later steps cannot change the decision)."""
    from tatic.training.evaluate import Streamed

    cols = np.asarray(spec.columns)
    res = []
    for i in idx:
        segs, hit = contact_sequence(tab, int(i), spec.release_steps)
        base = int(tab.start[i])
        outs = [{"op": logp(prefix_summaries(tab.x_all[base + a:base + b][:, cols], upto))}
                for a, b in segs]
        h = -1 if hit is None else segs.index((hit.start_step, hit.rows.stop - base))
        res.append(Streamed(int(i), segs, outs, h))
    return res


def _decisions(streams: list[Any], tab: Table, temperature: float, params: DecisionParams,
               stride: int) -> list[Any]:
    from tatic.training.evaluate import decide

    return [decide(tab, s, temperature, params, stride) for s in streams]


def tune_threshold(streams: list[Any], tab: Table, idx: np.ndarray, temperature: float,
                   params: DecisionParams, stride: int) -> tuple[float, list[dict[str, float]]]:
    """The abstain threshold maximising val episode macro-F1 (train.THRESHOLDS, as the TCN)."""
    from dataclasses import replace

    from tatic.training.evaluate import macro_f1
    from tatic.training.train import THRESHOLDS

    rows = []
    for th in THRESHOLDS:
        ds = _decisions(streams, tab, temperature, replace(params, threshold=th), stride)
        rows.append({"threshold": th, "val_episode_macro_f1":
                     macro_f1(np.array([d.pred for d in ds]), tab.op[idx])})
    best = max(rows, key=lambda r: (r["val_episode_macro_f1"], r["threshold"]))
    return float(best["threshold"]), rows


# ---------------------------------------------------------------------- training
def train_trees(tab: Table, out: str | Path, cfg: TreesConfig | None = None,
                est_config: dict[str, Any] | None = None, log: Any = None) -> dict[str, Any]:
    """Fit, calibrate, export and write `out` (.safetensors + .json card, kind "trees") from
    a Table with train and val parts. Returns the card."""
    from tatic.features.estimated import config_fingerprint, default_estimator_config
    from tatic.training.baselines import summaries
    from tatic.training.evaluate import ERROR, macro_f1
    from tatic.training.threads import limited
    from tatic.training.train import fit_temperature

    t0 = time.time()
    cfg = cfg or TreesConfig()
    cfg.validate()
    log = log or (lambda msg: None)
    est_config = est_config or default_estimator_config()
    spec = FeatureSpec(representation=cfg.representation, blocks=tuple(cfg.blocks))
    if list(tab.names) != list(spec.all_names) or \
            tab.meta.get("representation", spec.representation) != spec.representation:
        raise TaticError("train_trees: the table's features are not the config's feature "
                         f"spec ({spec.representation}, {list(spec.blocks)})")
    tr, va = np.flatnonzero(tab.part == "train"), np.flatnonzero(tab.part == "val")
    if tr.size == 0 or va.size == 0:
        raise TaticError(f"trees training needs train and val episodes; the table has "
                         f"{tr.size} train and {va.size} val")
    horizons = tuple(range(cfg.horizons[0], cfg.horizons[1] + 1))
    rows = stack(tab, tr, spec, horizons)
    y = tab.op[rows.ep]
    if np.unique(y).size < 3:
        raise TaticError(f"trees training: the train rows hold {np.unique(y).size} "
                         "operator(s); need at least 3")
    log(f"  trees: {rows.X.shape[0]} train rows ({tr.size} episodes x horizons "
        f"{horizons[0]}..{horizons[-1]}), {rows.X.shape[1]} summary features")
    stride = spec.semantic_stride
    upto = cfg.decision.max_steps + 1
    with limited(cfg.threads):  # HistGradientBoosting's OpenMP threads, bounded
        fitted = []
        for lr, depth in cfg.grid:
            fitted.append(_hgb(True, lr, depth, cfg).fit(rows.X, y))
            log(f"  op classifier lr {lr} depth {depth or 'unlimited'} fitted "
                f"[{time.time() - t0:.0f} s]")
        h_sel = cfg.select_horizon
        how = "config"
        if not h_sel:
            st = _streams(lambda S: _log_probs(fitted[0], S), tab, va, spec, upto)
            steps = np.array([d.step + 1 for d in _decisions(st, tab, 1.0, cfg.decision, stride)
                              if d.outcome in ("correct", "wrong")])
            h_sel = int(np.median(steps)) if steps.size else (horizons[0] + horizons[-1]) // 2
            how = "median commit step on val of the first grid point"
        h_sel = int(np.clip(h_sel, horizons[0], horizons[-1]))
        s_va = summaries(tab, va, spec, h_sel)
        grid_rows = []
        for (lr, depth), m in zip(cfg.grid, fitted, strict=True):
            pred = np.where(s_va.ok, m.predict(s_va.X), ERROR)
            grid_rows.append({"learning_rate": lr, "max_depth": depth,
                              "val_macro_f1_at_horizon": macro_f1(pred, tab.op[va])})
        k_best = int(np.argmax([r["val_macro_f1_at_horizon"] for r in grid_rows]))
        lr, depth = cfg.grid[k_best]
        clf = fitted[k_best]
        log(f"  chosen lr {lr} depth {depth or 'unlimited'} (val macro-F1 "
            f"{grid_rows[k_best]['val_macro_f1_at_horizon']:.3f} at {h_sel} steps, {how})")
        base = np.zeros(N_RAW)
        trees: list[tuple[int, Any]] = []
        b, t = export_hgb(clf, [int(c) for c in clf.classes_])
        base[:N_OPERATORS] = -np.inf  # a class the trees never saw
        base[clf.classes_.astype(int)] = b
        trees += t
        counts = {"op": int(rows.X.shape[0])}
        heads_info: dict[str, Any] = {"op": {"trees": len(t), "classes": clf.classes_.tolist()}}

        def regress(name: str, col: int, mask: np.ndarray, target: np.ndarray,
                    default: float) -> None:
            counts[name] = int(mask.sum())
            if mask.sum() < MIN_ROWS:
                base[col] = float(np.mean(target[mask])) if mask.any() else default
                heads_info[f"{name}[{col}]" if name == "dir" else name] = {"constant": base[col]}
                return
            r = _hgb(False, lr, depth, cfg).fit(rows.X[mask], target[mask])
            bb, tt = export_hgb(r, [col])
            base[col] = bb[0]
            trees.extend(tt)
            heads_info[f"{name}[{col}]" if name == "dir" else name] = {"trees": len(tt)}

        op = y
        guide = (op == GUIDE) & np.isfinite(rows.dl).all(axis=1)  # imported: no direction
        for j in range(3):
            regress("dir", RAW_COLUMNS["dir"][0] + j, guide, rows.dl[:, j], 1.0 if j == 0 else 0)
        for name, opc, values in (("mag", GUIDE, tab.magnitude), ("spd", SLOW, tab.speed),
                                  ("saf", YIELD, tab.safety)):
            v = values[rows.ep]
            regress(name, RAW_COLUMNS[name][0], (op == opc) & np.isfinite(v), v, 0.5)
        sw = op == SWITCH
        tgt = tab.target[rows.ep]
        col = RAW_COLUMNS["tgt"][0]
        counts["tgt"] = int(sw.sum())
        if sw.sum() >= MIN_ROWS and np.unique(tgt[sw]).size == 2:
            c = _hgb(True, lr, depth, cfg).fit(rows.X[sw], tgt[sw])
            bb, tt = export_hgb(c, [col])
            base[col] = bb[0]
            trees += tt
            heads_info["tgt"] = {"trees": len(tt)}
        else:  # one target only (or none): its log-odds, clipped
            p = float(np.clip(np.mean(tgt[sw]) if sw.any() else 0.5, 0.01, 0.99))
            base[col] = float(np.log(p / (1 - p)))
            heads_info["tgt"] = {"constant": base[col]}
    weights = pack(base, trees)
    card: dict[str, Any] = {
        "schema": "tatic.intent-model/1", "kind": KIND, "model_id": "training",
        "feature_spec": spec.to_dict(),
        "summary": {"stats": list(SUMMARY_STATS), "columns": list(spec.names), "count": True,
                    "definition": "per feature of the spec: mean, population std, min, max "
                    "and last value over the first n steps of the detected contact episode, "
                    "then n (the same as tatic.training.baselines.summaries)"},
        "horizons": list(horizons),
        "calibration": {"temperature": 1.0, "fitted_on": "val"},
        "decision": to_dict(cfg.decision)}
    model = TreesModel(card, weights)
    # Temperature on val rows (every horizon), on the exported model's own log posteriors.
    vrows = stack(tab, va, spec, horizons)
    if vrows.X.shape[0]:
        z = np.maximum(heads(model.raw(vrows.X))["op"], -50.0)
        card["calibration"]["temperature"] = fit_temperature(z, tab.op[vrows.ep])
    temperature = float(card["calibration"]["temperature"])
    streams = _streams(lambda S: heads(model.raw(S))["op"], tab, va, spec, upto)
    if cfg.tune_threshold:
        th, table = tune_threshold(streams, tab, va, temperature, cfg.decision, stride)
        card["decision"]["threshold"] = th
        card["calibration"]["threshold_tuning"] = table
    dp = DecisionParams(**card["decision"])
    val_f1 = macro_f1(np.array([d.pred for d in _decisions(streams, tab, temperature, dp,
                                                               stride)]), tab.op[va])
    return write_model(out, card, weights, model, cfg, spec, est_config,
                       config_fingerprint(est_config), tab, {
                           "train_seconds": time.time() - t0,
                           "selection": {"horizon": h_sel, "how": how, "grid": grid_rows,
                                         "chosen": {"learning_rate": lr, "max_depth": depth}},
                           "rows": counts, "heads": heads_info},
                       {"val_episode_macro_f1": val_f1,
                        "val_macro_f1_at_selection_horizon":
                            grid_rows[k_best]["val_macro_f1_at_horizon"]}, log)


def write_model(out: str | Path, card: dict[str, Any], weights: dict[str, np.ndarray],
                model: TreesModel, cfg: TreesConfig, spec: FeatureSpec,
                est_config: dict[str, Any], est_fp: str, tab: Table,
                training: dict[str, Any], metrics: dict[str, Any], log: Any
                ) -> dict[str, Any]:
    import sklearn
    from safetensors.numpy import save_file

    import tatic_core
    from tatic import __version__
    from tatic.features.estimated import default_robot
    from tatic.intent.api import CARD_SCHEMA, paths, sha256

    wpath, cpath = paths(out)
    wpath.parent.mkdir(parents=True, exist_ok=True)
    save_file(weights, str(wpath), metadata={"format": FORMAT})
    wpath.chmod(0o644)  # safetensors writes 0600; a shipped artifact must be world-readable
    digest = sha256(wpath)
    f = model.forest
    card = {
        "schema": CARD_SCHEMA, "kind": KIND, "model_id": f"trees-{digest[:12]}",
        "created_by": f"tatic {__version__}",
        "architecture": {
            "kind": "gradient-boosted trees on running summaries",
            "trained_with": f"scikit-learn {sklearn.__version__} HistGradientBoosting "
                            "(exported; not needed at run time)",
            "evaluator": "numpy (tatic.intent.trees)", "trees": f.n_trees,
            "nodes": int(weights["nodes.value"].size), "max_depth": f.depth,
            "raw_columns": {k: list(v) for k, v in RAW_COLUMNS.items()},
            "max_iter": cfg.max_iter, "max_leaf_nodes": cfg.max_leaf_nodes},
        **{k: card[k] for k in ("feature_spec", "summary", "horizons")},
        "robot": default_robot().name,
        "calibration": card["calibration"], "decision": card["decision"],
        "estimator": {"config": est_config, "fingerprint": est_fp,
                      "tatic_core_version": tatic_core.__version__},
        "training": {"config": to_dict(cfg), "data": tab.meta,
                     "data_fingerprint": hashlib.sha256(
                         json.dumps(tab.meta, sort_keys=True, default=str).encode()
                     ).hexdigest()[:16]} | training,
        "weights": {"file": wpath.name, "sha256": digest, "tensors": sorted(weights),
                    "format": FORMAT},
        "metrics": metrics,
        # What this engine was compared with (filled by the study that picks the default).
        "compared": {},
    }
    cpath.write_text(json.dumps(card, indent=1, default=float) + "\n")
    log(f"  wrote {wpath.name} ({f.n_trees} trees, depth {f.depth}); val episode macro-F1 "
        f"{metrics['val_episode_macro_f1']:.3f}, threshold {card['decision']['threshold']}, "
        f"T = {card['calibration']['temperature']:.3f}")
    return card


def fit_trees(tab: Table, spec: FeatureSpec, seed: int = 0, out: str | Path | None = None,
              cfg: TreesConfig | None = None, est_config: dict[str, Any] | None = None
              ) -> Path:
    """`train_trees` for a spec and seed; returns the model path (FILE, without suffix:
    `tatic.intent.load(path)` takes it). Without `out`, a fresh temporary directory."""
    import dataclasses
    import tempfile

    base = cfg or TreesConfig()
    cfg = dataclasses.replace(base, representation=spec.representation,
                              blocks=tuple(spec.blocks), seed=seed)
    path = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="tatic-trees-")) / \
        "trees"
    train_trees(tab, path, cfg, est_config)
    return path


def train_from_data(data: str | Path, out: str | Path, cfg: TreesConfig,
                    est_config: dict[str, Any], progress: bool = True) -> dict[str, Any]:
    """`tatic train --kind trees`: the dataset's features (cached), then `train_trees`."""
    log = (lambda m: print(m, file=sys.stderr, flush=True)) if progress else None
    spec = FeatureSpec(representation=cfg.representation, blocks=tuple(cfg.blocks))
    tab = load_table(data, spec, est_config, progress=progress)
    return train_trees(tab, out, cfg, est_config, log)
