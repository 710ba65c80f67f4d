"""`tatic dataset audit`: a benchmark card for a generated dataset.

It asks of the data what an outside reviewer would: with ground-truth features, one decision
per contact episode and a strong non-temporal learner, how separable are the operators, which
single cue gives a class away, how much does each feature block (Eq. 17: kinematic, workspace,
alignment, context, localization) add, does the canonical frame (Eq. 11-14) matter out of
distribution, and can a trivial rule name the Switch target? A benchmark that a threshold on
one cue solves says nothing about a method; this command is how the simulator is kept honest.

Features are episode summaries of the truth arrays (docs/benchmark-card.md lists them). The
learner is scikit-learn's HistGradientBoostingClassifier (an optional extra, imported lazily);
every fit runs under `tatic.training.threads.limited(threads)` (`--threads`, default 1).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import NDArray

from tatic.errors import TaticError
from tatic.taxonomy import OPERATORS
from tatic.training.threads import limited

Array = NDArray[np.float64]
BLOCKS = ("kin", "ws", "alg", "ctx", "loc")
EARLY_S = 0.3  # the early-decision window of the Slow / Stop target
# Context alone, with no push at all: where and when the arm is touched and the task state.
CONTEXT_ONLY = ("d_hw", "q", "u", "n_adm", "phase_onset", "v_onset") + tuple(
    f"link{j}" for j in range(7)) + ("s",)
WORLD_DIRS = ("f_w_x", "f_w_y", "f_w_z", "v_w_x", "v_w_y", "v_w_z")
KIN = ("v_onset", "v_peak", "f_loc_x", "f_loc_y", "f_loc_z", "peak_force", "mean_force",
       "rise50", "t_peak", "fall50", "duration")
KIN_WORLD = ("v_onset", "v_peak", "f_w_x", "f_w_y", "f_w_z", "v_w_x", "v_w_y", "v_w_z",
             "peak_force", "mean_force", "rise50", "t_peak", "fall50", "duration")
WS = ("d_hw",)
ALG = ("a_esc", "a0", "a1", "da")
CTX = ("q",)
LOC = tuple(f"link{j}" for j in range(7)) + ("s",)
# Cues reported but not given to the learner (not in the paper's feature vector).
EXTRA = ("phase_onset", "taps_in_push", "link_index")
CUE_BLOCK = {**{k: "kin" for k in KIN + KIN_WORLD + ("phase_onset", "taps_in_push")},
             **{k: "ws" for k in WS}, **{k: "alg" for k in ALG}, **{k: "ctx" for k in CTX},
             **{k: "loc" for k in LOC + ("link_index",)}}
# The direction-versus-motion angle defines {Guide, Yield, Switch} against {Slow, Stop}.
# In ID, where layouts keep their orientation, the world-frame force components carry that
# same angle, so they are exempt for those pairs too.
EXEMPT_CUES = ("f_loc_x", "f_w_x", "f_w_y", "f_w_z")
LATERAL = {"guide", "yield", "switch"}
OPPOSING = {"slow", "stop"}


def _unit(v: Array) -> Array:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _cos(a: Array, b: Array) -> float:
    return float(_unit(a) @ _unit(b))


def episode_features(path: Path) -> dict[str, Any]:
    with h5py.File(path, "r") as f:
        tr = f["truth"]
        on, off = int(tr.attrs["onset"]), int(tr.attrs["offset"])
        idx = f["canonical/index"][:]
        pl = dict(f["planner"].attrs)
        meta = {
            "name": str(f.attrs["name"]), "trajectory": int(f.attrs["trajectory"]),
            "u": float(pl.get("ambiguity", 0.0)),
            "n_adm": float(sum(int(a) for a in pl.get("admissible", [1, 1]))),
            "context_near": int(tr.attrs.get("context_near", -1)),
            "context_late": int(tr.attrs.get("context_late", -1)),
            "operator": str(tr.attrs["operator"]), "target": int(tr.attrs["target"]),
            "link": int(tr.attrs["link"]), "s": float(tr.attrs["s"]),
            "person": int(tr.attrs["person"]),
            "preferred": int(pl.get("preferred", pl.get("committed", 0))),
            "capsule_gap": float(tr.attrs.get("capsule_gap", float("nan"))),
        }
        dt = float(f.attrs["dt"])
        arrays = {"force": tr["force"][on:off].astype(float),
                  "point": tr["point"][on:off].astype(float),
                  "v_ref": f["reference/v_ref"][on:off].astype(float),
                  "ee": f["ee/pos"][on:off].astype(float),
                  "active": tr["force_active"][on:off]}
        common = dict(dt=dt, sigma_on=float(f["reference/sigma"][on]),
                      frames=f["canonical/E"][:], stride=int(idx[1]) if idx.shape[0] > 1 else 20,
                      onset=on, goals=f["layout/goals"][:], o_hw=f["layout/hw_centre"][:],
                      r_hw=float(f["layout"].attrs["hw_radius"]),
                      q=int(f["planner/q"][on]) if "planner/q" in f else int(pl["query"]))
        row = features_from_arrays(meta, **arrays, **common)
        # The same cues from the first EARLY_S of the push only: what a decision that must be
        # taken early (a Stop) can see.
        k = max(2, round(EARLY_S / dt))
        row["early"] = features_from_arrays(dict(meta), **{a: v[:k] for a, v in arrays.items()},
                                            **common)
        return row


def features_from_arrays(meta: dict[str, Any], *, force: Array, point: Array, dt: float,
                         v_ref: Array, sigma_on: float, ee: Array, frames: Array, stride: int,
                         onset: int, goals: Array, o_hw: Array, r_hw: float, q: int,
                         active: NDArray[np.uint8]) -> dict[str, Any]:
    """The episode-level cues of one push (arrays cover the push, onset..offset)."""
    row = dict(meta)
    fn = np.linalg.norm(force, axis=1)
    kp = int(np.argmax(fn))
    peak = float(fn[kp])
    above = np.flatnonzero(fn >= 0.5 * peak)
    fm = _unit(force.sum(axis=0))
    e = frames[min((onset + kp) // stride, frames.shape[0] - 1)]
    f_loc = e.T @ fm
    v_dir = _unit(v_ref[kp]) if np.linalg.norm(v_ref[kp]) > 1e-6 else e[:, 0]
    pc = point[kp]
    gaps = np.diff(active.astype(int))
    row.update({
        "v_onset": float(np.linalg.norm(v_ref[0])), "v_peak": float(np.linalg.norm(v_ref[kp])),
        "f_loc_x": float(f_loc[0]), "f_loc_y": float(f_loc[1]), "f_loc_z": float(f_loc[2]),
        "f_w_x": float(fm[0]), "f_w_y": float(fm[1]), "f_w_z": float(fm[2]),
        "v_w_x": float(v_dir[0]), "v_w_y": float(v_dir[1]), "v_w_z": float(v_dir[2]),
        "peak_force": peak, "mean_force": float(fn.mean()),
        "rise50": float(above[0] * dt), "t_peak": float(kp * dt),
        "fall50": float((fn.size - 1 - above[-1]) * dt), "duration": float(fn.size * dt),
        "d_hw": float(r_hw - np.linalg.norm(pc - o_hw)),
        "a_esc": _cos(fm, pc - o_hw),
        "a0": _cos(fm, goals[0] - ee[kp]), "a1": _cos(fm, goals[1] - ee[kp]),
        "q": float(q), "phase_onset": sigma_on,
        # Force gaps inside the push (rising edges after the first).
        "taps_in_push": float(max(int((gaps > 0).sum()) - 1, 0)),
        "link_index": float(row["link"]),
        # For the Switch-target rules: the goal the path was heading to at onset.
        "heading": int(np.argmax([_cos(v_dir, g - ee[0]) for g in goals])),
    })
    row["da"] = row["a0"] - row["a1"]
    for j in range(7):
        row[f"link{j}"] = float(row["link"] == j)
    return row


def _manifest(data: Path) -> dict[str, Any]:
    man_path = data / "manifest.json"
    if not man_path.is_file():
        raise TaticError(f"{data}: no manifest.json (not a `tatic dataset generate` directory)")
    return json.loads(man_path.read_text())


def config_hash(data: Path) -> str:
    """The generator config's fingerprint (sha256 of its canonical JSON, 16 hex digits)."""
    cfg = dict(_manifest(Path(data))["generator_config"])
    cfg.get("dataset", {}).pop("seed", None)  # the seed is chosen after the config is frozen
    return hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:16]


def load_split(data: Path, limit: int | None = None, workers: int = 1) -> list[dict[str, Any]]:
    man = _manifest(data)
    paths = []
    for ep in man["episodes"][:limit]:
        p = data / ep["file"]
        if not p.is_file():
            raise TaticError(f"{data}: episode {ep['file']} listed in the manifest is missing")
        paths.append(p)
    if not paths:
        raise TaticError(f"{data}: the manifest lists no episodes")
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as pool:
            return list(pool.map(episode_features, paths, chunksize=32))
    return [episode_features(p) for p in paths]


def scaling(train: Path, test: Path, sizes: tuple[int, ...] = (500, 1000, 2000, 4000, 8000),
            seed: int = 0, workers: int = 1, threads: int | None = 1) -> dict[str, Any]:
    """The full-feature learner trained on the first N episodes of a training split, scored
    on one fixed test split (a fresh seed): is the ceiling the data's, or the sample size's?"""
    _learner(seed)  # fail early, with the install hint, if scikit-learn is missing
    rows = load_split(Path(train), max(sizes), workers)
    test_rows = load_split(Path(test), None, workers)
    cols = block_columns(("kin", "ws", "alg", "ctx", "loc"), "canonical")
    yt = np.array([OPERATORS.index(r["operator"]) for r in test_rows])
    xt = _matrix(test_rows, cols)
    out = []
    fit = [n for n in sizes if n <= len(rows)] or [len(rows)]
    for n in fit:
        sub = rows[:n]
        y = np.array([OPERATORS.index(r["operator"]) for r in sub])
        with limited(threads):
            model = _learner(seed).fit(_matrix(sub, cols), y)
            f1, per = _macro_f1(yt, model.predict(xt))
        out.append({"episodes": n, "f1": f1, "per_class": per})
    return {"train": str(train), "test": str(test), "test_episodes": len(test_rows),
            "rows": out}


def _matrix(rows: list[dict[str, Any]], cols: tuple[str, ...]) -> Array:
    return np.array([[r[c] for c in cols] for r in rows], float)


def block_columns(blocks: tuple[str, ...], frame: str) -> tuple[str, ...]:
    parts = {"kin": KIN if frame == "canonical" else KIN_WORLD, "ws": WS, "alg": ALG,
             "ctx": CTX, "loc": LOC}
    return tuple(c for b in blocks for c in parts[b])


def auc(x: Array, y: NDArray[np.bool_]) -> float:
    """Rank AUC of score x for positives y, folded to >= 0.5 (either direction separates)."""
    from scipy.stats import rankdata

    pos, neg = int(y.sum()), int((~y).sum())
    if pos == 0 or neg == 0:
        return float("nan")
    r = rankdata(x)
    a = (r[y].sum() - pos * (pos + 1) / 2) / (pos * neg)
    return float(max(a, 1 - a))


def _learner(seed: int) -> Any:
    try:
        from sklearn.ensemble import HistGradientBoostingClassifier
    except ImportError:
        raise TaticError("tatic dataset audit needs scikit-learn: pip install 'tatic[baselines]' "
                         "(or pip install scikit-learn)") from None
    return HistGradientBoostingClassifier(max_iter=150, learning_rate=0.1, max_leaf_nodes=15,
                                          early_stopping=False, random_state=seed)


def _macro_f1(y: NDArray[np.int64], p: NDArray[np.int64]) -> tuple[float, list[float]]:
    per = []
    for c in range(len(OPERATORS)):
        tp = int(((p == c) & (y == c)).sum())
        fp = int(((p == c) & (y != c)).sum())
        fn = int(((p != c) & (y == c)).sum())
        per.append(2 * tp / (2 * tp + fp + fn) if tp + fp + fn else float("nan"))
    return float(np.nanmean(per)), per


def _cv_predict(x: Array, y: NDArray[np.int64], groups: NDArray[np.int64], folds: int,
                seed: int, learner: Any = None) -> NDArray[np.int64]:
    from sklearn.base import clone

    uniq = np.unique(groups)
    perm = np.random.default_rng(seed).permutation(uniq)
    fold_of = {int(g): i % folds for i, g in enumerate(perm)}
    fid = np.array([fold_of[int(g)] for g in groups])
    pred = np.empty_like(y)
    for k in range(folds):
        tr, te = fid != k, fid == k
        if not te.any():
            continue
        est = _learner(seed) if learner is None else clone(learner)
        pred[te] = est.fit(x[tr], y[tr]).predict(x[te])
    return pred


ABLATION = (("kin",), ("kin", "ws"), ("kin", "ws", "alg"), ("kin", "ws", "alg", "ctx", "loc"),
            ("kin", "ws", "alg", "ctx"), ("kin", "ws", "alg", "loc"))


def ablation(rows: list[dict[str, Any]], ood: list[dict[str, Any]] | None, folds: int,
             seed: int) -> list[dict[str, Any]]:
    y = np.array([OPERATORS.index(r["operator"]) for r in rows])
    g = np.array([r["trajectory"] for r in rows])
    yo = np.array([OPERATORS.index(r["operator"]) for r in ood]) if ood else None
    out = []
    for frame in ("canonical", "world"):
        for blocks in ABLATION:
            cols = block_columns(blocks, frame)
            x = _matrix(rows, cols)
            pred = _cv_predict(x, y, g, folds, seed)
            f1, per = _macro_f1(y, pred)
            res: dict[str, Any] = {"frame": frame, "blocks": "+".join(blocks), "id_cv_f1": f1,
                                   "id_per_class": per,
                                   "id_confusion": _confusion(y, pred)}
            if ood:
                model = _learner(seed).fit(x, y)
                po = model.predict(_matrix(ood, cols))
                res["ood_f1"], res["ood_per_class"] = _macro_f1(yo, po)  # type: ignore[arg-type]
            out.append(res)
    return out


def _cv_f1(rows: list[dict[str, Any]], cols: tuple[str, ...], folds: int, seed: int,
           learner: Any = None) -> tuple[float, list[float]]:
    y = np.array([OPERATORS.index(r["operator"]) for r in rows])
    g = np.array([r["trajectory"] for r in rows])
    pred = _cv_predict(_matrix(rows, cols), y, g, folds, seed, learner)
    return _macro_f1(y, pred)


RULE_GRID = {
    "oppose_cos": (0.3, 0.45, 0.6, 0.75),
    "stop_force": tuple(float(x) for x in range(10, 31, 2)),
    "near_hw": (0.0, 0.05, 0.1, 0.15, 0.22, 0.3),
    "escape_cos": (0.0, 0.15, 0.3, 0.45, 0.6),
    "goal_cos": (0.3, 0.45, 0.6, 0.75),
    "goal_gap": (0.0, 0.15, 0.3, 0.45),
}


def rule_predict(rows: list[dict[str, Any]], th: dict[str, float]) -> NDArray[np.int64]:
    """The daemon's rule engine (tatic.intent.rules.RuleEngine) on episode cues: against the
    motion is Slow or Stop by peak force; else aligned with one goal at an undecided planner
    is Switch; else escaping O_hw nearby is Yield; else Guide."""
    out = np.empty(len(rows), np.int64)
    for i, r in enumerate(rows):
        if -r["f_loc_x"] >= th["oppose_cos"]:
            op = "stop" if r["peak_force"] >= th["stop_force"] else "slow"
        elif (r["q"] > 0.5 and max(r["a0"], r["a1"]) >= th["goal_cos"]
              and abs(r["da"]) >= th["goal_gap"]):
            op = "switch"
        elif r["d_hw"] > -th["near_hw"] and r["a_esc"] >= th["escape_cos"]:
            op = "yield"
        else:
            op = "guide"
        out[i] = OPERATORS.index(op)
    return out


def fit_rules(rows: list[dict[str, Any]]) -> dict[str, float]:
    """The rule engine's thresholds fitted on labelled episodes: coordinate ascent on macro-F1
    over RULE_GRID, from the shipped defaults (three sweeps)."""
    y = np.array([OPERATORS.index(r["operator"]) for r in rows])
    th = {"oppose_cos": 0.6, "stop_force": 22.0, "near_hw": 0.22, "escape_cos": 0.3,
          "goal_cos": 0.6, "goal_gap": 0.3}
    best = _macro_f1(y, rule_predict(rows, th))[0]
    for _ in range(3):
        for k, grid in RULE_GRID.items():
            for v in grid:
                cand = {**th, k: float(v)}
                f = _macro_f1(y, rule_predict(rows, cand))[0]
                if f > best + 1e-12:
                    best, th = f, cand
    return th


def rule_cv(rows: list[dict[str, Any]], folds: int, seed: int
            ) -> tuple[float, list[float], dict[str, float]]:
    """Rules refitted per fold (trajectory-grouped CV), and the thresholds fitted on all."""
    y = np.array([OPERATORS.index(r["operator"]) for r in rows])
    g = np.array([r["trajectory"] for r in rows])
    perm = np.random.default_rng(seed).permutation(np.unique(g))
    fold_of = {int(t): i % folds for i, t in enumerate(perm)}
    fid = np.array([fold_of[int(t)] for t in g])
    pred = np.empty_like(y)
    for k in range(folds):
        tr = [r for r, f in zip(rows, fid, strict=True) if f != k]
        te = [r for r, f in zip(rows, fid, strict=True) if f == k]
        if te:
            pred[fid == k] = rule_predict(te, fit_rules(tr))
    f1, per = _macro_f1(y, pred)
    return f1, per, fit_rules(rows)


def probes(rows: list[dict[str, Any]], persons: list[dict[str, Any]] | None, folds: int,
           seed: int) -> dict[str, Any]:
    """v3's shortcut and early-decision probes (trajectory-grouped CV on ID unless named):
    context alone with no push; a depth-3 decision tree on the full features; the full
    features from the first EARLY_S of the push only (Slow and Stop must be told apart
    early); and the model trained on all of ID tested on persons it never saw."""
    from sklearn.tree import DecisionTreeClassifier

    full = block_columns(("kin", "ws", "alg", "ctx", "loc"), "canonical")
    out: dict[str, Any] = {}
    out["context_only_f1"], out["context_only_per_class"] = _cv_f1(rows, CONTEXT_ONLY, folds,
                                                                   seed)
    out["tree3_f1"], out["tree3_per_class"] = _cv_f1(
        rows, full, folds, seed, DecisionTreeClassifier(max_depth=3, random_state=seed))
    out["rules_f1"], out["rules_per_class"], out["rules_fit"] = rule_cv(rows, folds, seed)
    early = [r["early"] for r in rows]
    out["early_f1"], out["early_per_class"] = _cv_f1(early, full, folds, seed)
    if persons:
        y = np.array([OPERATORS.index(r["operator"]) for r in rows])
        yp = np.array([OPERATORS.index(r["operator"]) for r in persons])
        model = _learner(seed).fit(_matrix(rows, full), y)
        out["persons_f1"], out["persons_per_class"] = _macro_f1(
            yp, model.predict(_matrix(persons, full)))
    # World-frame directions between two lateral classes (ID layouts keep their orientation,
    # so a world cue that separates them would be a shortcut the canonical frame hides).
    ops = np.array([r["operator"] for r in rows])
    worst = ("", "", 0.5)
    lat = [o for o in OPERATORS if o in LATERAL]
    for i, a in enumerate(lat):
        for b in lat[i + 1:]:
            sel = (ops == a) | (ops == b)
            for c in WORLD_DIRS:
                v = auc(np.array([r[c] for r, m in zip(rows, sel, strict=True) if m]),
                        ops[sel] == a)
                if np.isfinite(v) and v > worst[2]:
                    worst = (f"{a}-{b}", c, v)
    out["world_lateral_auc"] = list(worst)
    # What the context table does in the data: P(operator | near, undecided).
    table: dict[str, dict[str, float]] = {}
    for r in rows:
        if r["context_near"] < 0:
            continue
        key = f"{'near' if r['context_near'] else 'far'}/" \
              f"{'undecided' if r['q'] > 0.5 else 'committed'}"
        table.setdefault(key, dict.fromkeys(OPERATORS, 0.0))[r["operator"]] += 1
    out["context_table"] = {k: {o: n / max(sum(v.values()), 1) for o, n in v.items()}
                            for k, v in sorted(table.items())}
    out["context_counts"] = {k: int(sum(v.values())) for k, v in sorted(table.items())}
    return out


def _confusion(y: NDArray[np.int64], p: NDArray[np.int64]) -> list[list[int]]:
    n = len(OPERATORS)
    m = np.zeros((n, n), int)
    for a, b in zip(y, p, strict=True):
        m[a, b] += 1
    return m.tolist()


def cue_table(rows: list[dict[str, Any]]) -> dict[str, dict[str, list[float]]]:
    cues = KIN + KIN_WORLD[2:8] + WS + ALG + CTX + ("s", "phase_onset", "taps_in_push",
                                                    "link_index")
    out: dict[str, dict[str, list[float]]] = {}
    for c in dict.fromkeys(cues):
        out[c] = {}
        for op in OPERATORS:
            v = np.array([r[c] for r in rows if r["operator"] == op], float)
            out[c][op] = [float(v.mean()), float(v.std())] if v.size else [float("nan")] * 2
    return out


def pairwise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    cues = tuple(dict.fromkeys(KIN + KIN_WORLD[2:8] + WS + ALG + CTX + LOC + EXTRA))
    ops = np.array([r["operator"] for r in rows])
    out = []
    for i, a in enumerate(OPERATORS):
        for b in OPERATORS[i + 1:]:
            sel = (ops == a) | (ops == b)
            y = ops[sel] == a
            best: dict[str, tuple[str, float]] = {}
            for c in cues:
                if c in EXEMPT_CUES and ({a, b} & LATERAL) and ({a, b} & OPPOSING):
                    continue
                v = auc(np.array([r[c] for r, s in zip(rows, sel, strict=True) if s]), y)
                blk = CUE_BLOCK[c]
                if np.isfinite(v) and (blk not in best or v > best[blk][1]):
                    best[blk] = (c, v)
            top = max(best.items(), key=lambda kv: kv[1][1])
            out.append({"pair": f"{a}-{b}", "best_cue": top[1][0], "block": top[0],
                        "auc": top[1][1],
                        "per_block": {k: {"cue": v[0], "auc": v[1]} for k, v in best.items()}})
    return out


def switch_rules(rows: list[dict[str, Any]]) -> dict[str, float]:
    sw = [r for r in rows if r["operator"] == "switch" and r["target"] >= 0]
    if not sw:
        return {}
    t = np.array([r["target"] for r in sw])
    heading = np.array([r["heading"] for r in sw])
    return {
        "n": float(len(sw)),
        "heading": float((heading == t).mean()),
        "preferred": float((np.array([r["preferred"] for r in sw]) == t).mean()),
        "other": float(((1 - heading) == t).mean()),
        "best_aligned": float((np.array([int(r["a1"] > r["a0"]) for r in sw]) == t).mean()),
    }


def targets(res: dict[str, Any]) -> list[dict[str, Any]]:
    """Benchmark v3's targets (issue: benchmark v3, section 4), on ground-truth features."""
    ab = {(r["frame"], r["blocks"]): r for r in res["ablation"]}
    kin_r = ab[("canonical", "kin")]
    kin = kin_r["id_cv_f1"]
    ws = ab[("canonical", "kin+ws")]["id_cv_f1"]
    alg = ab[("canonical", "kin+ws+alg")]["id_cv_f1"]
    full_r = ab[("canonical", "kin+ws+alg+ctx+loc")]
    full = full_r["id_cv_f1"]
    lat_kin = [kin_r["id_per_class"][OPERATORS.index(o)] for o in ("guide", "yield", "switch")]
    out = [
        {"target": "kinematic-only macro-F1 in [0.55, 0.68]", "value": kin,
         "pass": 0.55 <= kin <= 0.68},
        {"target": "kinematic-only Guide, Yield, Switch each <= 0.60", "value": lat_kin,
         "pass": max(lat_kin) <= 0.60},
        {"target": "+workspace >= kinematic + 0.06", "value": ws - kin, "pass": ws - kin >= 0.06},
        {"target": "+alignment >= +workspace + 0.06", "value": alg - ws,
         "pass": alg - ws >= 0.06},
        {"target": "full >= +alignment + 0.03", "value": full - alg, "pass": full - alg >= 0.03},
        {"target": "full in [0.90, 0.97]", "value": full, "pass": 0.90 <= full <= 0.97},
        {"target": "full: every class >= 0.85", "value": min(full_r["id_per_class"]),
         "pass": min(full_r["id_per_class"]) >= 0.85},
    ]
    pr = res["probes"]
    early = [pr["early_per_class"][OPERATORS.index(o)] for o in ("slow", "stop")]
    out.append({"target": f"Slow and Stop from the first {int(EARLY_S * 1000)} ms >= 0.85",
                "value": early, "pass": min(early) >= 0.85})
    if "ood_f1" in full_r:
        c = full_r["ood_f1"]
        w = ab[("world", "kin+ws+alg+ctx+loc")]["ood_f1"]
        out.append({"target": "OOD canonical full >= 0.85", "value": c, "pass": c >= 0.85})
        out.append({"target": "OOD world <= canonical - 0.20", "value": c - w,
                    "pass": c - w >= 0.20})
    worst = max(res["pairwise"], key=lambda p: p["auc"])
    out.append({"target": "no single cue AUC > 0.90 (angle exempt for lateral vs opposing)",
                "value": [worst["pair"], worst["best_cue"], worst["auc"]],
                "pass": worst["auc"] <= 0.90})
    wl = pr["world_lateral_auc"]
    out.append({"target": "ID: no world-frame direction separates two lateral classes, AUC "
                "<= 0.70", "value": wl, "pass": wl[2] <= 0.70})
    out.append({"target": "context alone (no push) <= 0.45", "value": pr["context_only_f1"],
                "pass": pr["context_only_f1"] <= 0.45})
    out.append({"target": "depth-3 decision tree on the full features <= 0.80",
                "value": pr["tree3_f1"], "pass": pr["tree3_f1"] <= 0.80})
    out.append({"target": "rule engine refitted on this data <= 0.80",
                "value": pr["rules_f1"], "pass": pr["rules_f1"] <= 0.80})
    sr = res["switch_rules"]
    if sr:
        m = max(sr["heading"], sr["preferred"], sr["other"])
        out.append({"target": "Switch rules heading / preferred / other each <= 0.65",
                    "value": [sr["heading"], sr["preferred"], sr["other"]], "pass": m <= 0.65})
    if "persons_f1" in pr:
        out.append({"target": "new persons, full features >= 0.85", "value": pr["persons_f1"],
                    "pass": pr["persons_f1"] >= 0.85})
    return out


def audit(data: Path, ood: Path | None = None, folds: int = 5, seed: int = 0,
          persons: Path | None = None, threads: int | None = 1) -> dict[str, Any]:
    """The card's numbers for one split; every scikit-learn fit runs on `threads` threads
    (small fits: more OpenMP threads only contend, and spin, on a shared machine)."""
    rows = load_split(Path(data))
    orows = load_split(Path(ood)) if ood else None
    prows = load_split(Path(persons)) if persons else None
    _learner(seed)  # fail early, with the install hint, if scikit-learn is missing
    gaps = np.array([r["capsule_gap"] for r in rows])
    with limited(threads):
        abl = ablation(rows, orows, folds, seed)
        prb = probes(rows, prows, folds, seed)
    res: dict[str, Any] = {
        "data": str(data), "config_hash": config_hash(Path(data)),
        "ood": str(ood) if ood else None, "episodes": len(rows),
        "ood_episodes": len(orows) if orows else 0, "folds": folds,
        "note": "simulated data (tatic's MuJoCo benchmark), ground-truth features",
        "counts": {op: sum(r["operator"] == op for r in rows) for op in OPERATORS},
        "cues": cue_table(rows), "pairwise": pairwise(rows),
        "ablation": abl,
        "switch_rules": switch_rules(rows),
        "probes": prb,
        "persons": str(persons) if persons else None,
        "capsule_gap_m": {"mean": float(np.nanmean(gaps)), "p5": float(np.nanpercentile(gaps, 5)),
                          "p95": float(np.nanpercentile(gaps, 95)),
                          "abs_max": float(np.nanmax(np.abs(gaps)))},
    }
    if orows:
        res["ood_switch_rules"] = switch_rules(orows)
    res["targets"] = targets(res)
    return res


def _f(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:.3f}"
    if isinstance(x, list):
        return ", ".join(_f(v) for v in x)
    return str(x)


def markdown(res: dict[str, Any]) -> str:
    ops = OPERATORS
    lines = [f"Audit of `{res['data']}`" + (f" (OOD: `{res['ood']}`)" if res["ood"] else "")
             + f": {res['episodes']} episodes" + (f", {res['ood_episodes']} OOD"
                                                  if res["ood"] else "")
             + ". Simulated data; ground-truth features; one decision per contact episode."
             + (f" Generator config `{res['config_hash']}`." if res.get("config_hash") else ""),
             ""]
    lines += ["| target | value | met |", "|---|---|---|"]
    for t in res["targets"]:
        lines.append(f"| {t['target']} | {_f(t['value'])} | {'yes' if t['pass'] else 'NO'} |")
    lines += ["", f"Ablation (HistGradientBoosting, trajectory-grouped {res.get('folds', 5)}-fold "
              "CV on ID; trained on all ID for OOD), macro-F1:", "",
              "| frame | blocks | ID CV | OOD | per-class ID (" + " / ".join(ops) + ") |",
              "|---|---|---|---|---|"]
    for r in res["ablation"]:
        lines.append(f"| {r['frame']} | {r['blocks']} | {r['id_cv_f1']:.3f} | "
                     f"{_f(r.get('ood_f1', float('nan')))} | {_f(r['id_per_class'])} |")
    pr = res.get("probes")
    if pr:
        lines += ["", "Shortcut and early-decision probes (macro-F1; per class " + " / ".join(ops)
                  + "):", "",
                  "| probe | macro-F1 | per class |", "|---|---|---|",
                  f"| context alone, no push ({', '.join(CONTEXT_ONLY[:6])}, link, s) | "
                  f"{pr['context_only_f1']:.3f} | {_f(pr['context_only_per_class'])} |",
                  f"| depth-3 decision tree, full features | {pr['tree3_f1']:.3f} | "
                  f"{_f(pr['tree3_per_class'])} |",
                  f"| the daemon's rule engine, thresholds refitted per fold | "
                  f"{pr['rules_f1']:.3f} | {_f(pr['rules_per_class'])} |",
                  f"| full features, first {int(EARLY_S * 1000)} ms of the push | "
                  f"{pr['early_f1']:.3f} | {_f(pr['early_per_class'])} |"]
        if "persons_f1" in pr:
            lines.append(f"| trained on ID, tested on new persons (`{res['persons']}`) | "
                         f"{pr['persons_f1']:.3f} | {_f(pr['persons_per_class'])} |")
        if pr.get("context_table"):
            lines += ["", "P(operator | context) as drawn (rows: state, episodes):", "",
                      "| state | n | " + " | ".join(ops) + " |", "|---" * (len(ops) + 2) + "|"]
            for k, v in pr["context_table"].items():
                lines.append(f"| {k} | {pr['context_counts'][k]} | "
                             + " | ".join(f"{v[o]:.2f}" for o in ops) + " |")
    full = next(r for r in res["ablation"]
                if r["frame"] == "canonical" and r["blocks"] == "kin+ws+alg+ctx+loc")
    lines += ["", "Confusion of the full canonical model (rows truth, columns predicted, "
              + ", ".join(ops) + "):", ""]
    lines += ["| | " + " | ".join(ops) + " |", "|---" * (len(ops) + 1) + "|"]
    for op, row in zip(ops, full["id_confusion"], strict=True):
        lines.append(f"| {op} | " + " | ".join(str(v) for v in row) + " |")
    lines += ["", "Best single cue per class pair (folded AUC; per block in brackets):", "",
              "| pair | best cue | AUC | kin | ws | alg | ctx | loc |",
              "|---|---|---|---|---|---|---|---|"]
    for p in res["pairwise"]:
        cells = []
        for b in BLOCKS:
            v = p["per_block"].get(b)
            cells.append(f"{v['cue']} {v['auc']:.2f}" if v else "")
        lines.append(f"| {p['pair']} | {p['best_cue']} | {p['auc']:.3f} | " + " | ".join(cells)
                     + " |")
    sr = res["switch_rules"]
    if sr:
        lines += ["", f"Switch-target rules on ID ({int(sr['n'])} Switches), accuracy: heading "
                  f"{sr['heading']:.3f}, planner-preferred {sr['preferred']:.3f}, other goal "
                  f"{sr['other']:.3f}, best-aligned {sr['best_aligned']:.3f}."]
    lines += ["", "Per-class cues, mean ± std:", "",
              "| cue | " + " | ".join(ops) + " |", "|---" * (len(ops) + 1) + "|"]
    for c, per in res["cues"].items():
        lines.append(f"| {c} | " + " | ".join(f"{per[o][0]:.3f} ± {per[o][1]:.3f}" for o in ops)
                     + " |")
    g = res["capsule_gap_m"]
    lines += ["", f"Contact point vs. the estimator's capsule (distance outside it, m): mean "
              f"{g['mean']:.4f}, 5-95 % [{g['p5']:.4f}, {g['p95']:.4f}], max |.| "
              f"{g['abs_max']:.4f}."]
    return "\n".join(lines)


def report(results: list[dict[str, Any]]) -> str:
    """One audit's tables, or for several (e.g. generator seeds) a summary of the targets over
    all of them first, then each one's tables."""
    if len(results) == 1:
        return markdown(results[0])
    lines = [f"Targets over {len(results)} datasets (" + ", ".join(
        f"`{r['data']}`" for r in results) + "):", "",
             "| target | " + " | ".join(f"set {i}" for i in range(len(results)))
             + " | met in all |", "|---" * (len(results) + 2) + "|"]
    for i, t in enumerate(results[0]["targets"]):
        vals = [r["targets"][i] for r in results]
        lines.append(f"| {t['target']} | " + " | ".join(_f(v["value"]) for v in vals)
                     + f" | {'yes' if all(v['pass'] for v in vals) else 'NO'} |")
    for i, r in enumerate(results):
        lines += ["", f"### Set {i}", "", markdown(r)]
    return "\n".join(lines)


def scaling_markdown(sc: dict[str, Any]) -> str:
    lines = [f"Scaling row: the full-feature learner trained on the first N episodes of "
             f"`{sc['train']}`, scored on `{sc['test']}` ({sc['test_episodes']} episodes, a "
             "fresh generator seed). Simulated data; ground-truth features.", "",
             "| training episodes | macro-F1 | per class (" + " / ".join(OPERATORS) + ") |",
             "|---|---|---|"]
    for r in sc["rows"]:
        lines.append(f"| {r['episodes']} | {r['f1']:.3f} | {_f(r['per_class'])} |")
    return "\n".join(lines)


CARD_BEGIN = "<!-- audit:begin -->"
CARD_END = "<!-- audit:end -->"


def write_card(path: Path, text: str) -> None:
    """Replace the generated section of a card file (between the markers), keep the prose."""
    p = Path(path)
    old = p.read_text() if p.is_file() else f"{CARD_BEGIN}\n{CARD_END}\n"
    if CARD_BEGIN not in old or CARD_END not in old:
        old = old.rstrip("\n") + f"\n\n{CARD_BEGIN}\n{CARD_END}\n"
    head, rest = old.split(CARD_BEGIN, 1)
    _, tail = rest.split(CARD_END, 1)
    p.write_text(f"{head}{CARD_BEGIN}\n{text}\n{CARD_END}{tail}")
