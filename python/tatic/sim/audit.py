"""`tatic dataset audit`: a benchmark card for a generated dataset.

It asks of the data what an outside reviewer would: with ground-truth features, one decision
per contact episode and a strong non-temporal learner, how separable are the operators, which
single cue gives a class away, how much does each feature block (Eq. 17: kinematic, workspace,
alignment, context, localization) add, does the canonical frame (Eq. 11-14) matter out of
distribution, and can a trivial rule name the Switch target? A benchmark that a threshold on
one cue solves says nothing about a method; this command is how the simulator is kept honest.

Features are episode summaries of the truth arrays (docs/benchmark-card.md lists them), or with
`features="estimated"` the same summaries of what the robot measures, through the runtime's
estimator (`tatic.pipeline`, the shipped estimator config): the detected contact episode that
overlaps the true push, its estimated force and point, the link posterior's argmax. Labels
always come from the truth. The learner is scikit-learn's HistGradientBoostingClassifier (an
optional extra, imported lazily); every fit runs under
`tatic.training.threads.limited(threads)` (`--threads`, default 1).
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
FEATURES = ("truth", "estimated")
FEATURE_LABEL = {"truth": "ground-truth features",
                 "estimated": "estimated features (tatic_core estimator, shipped config)"}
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


# What a reacting robot (`--robot daemon`) did while the push lasted: never among the blocks
# above, reported apart (`robot_audit`), since a learner that reads them reads the engine's
# decision, not the person.
ROBOT_CUES = ("robot_speed_min", "robot_speed_release", "robot_held", "robot_goal_changed",
              "robot_path_updates")


def robot_cues(f: h5py.File, on: int, off: int) -> dict[str, Any]:
    """The robot's reaction during the push [on, off): its lowest and last speed scale, the
    fraction of the push it held, whether a path command changed its goal, and how many
    path commands (detours, deformations, a replan) it took. {} for a recorded episode."""
    if "robot" not in f:
        return {}
    dt = float(f.attrs["dt"])
    sp = f["robot/speed"][on:off].astype(float)
    hold = f["robot/hold"][on:off].astype(float)
    cmds = json.loads(f["robot"].attrs["commands"])
    t_on, t_off = on * dt, off * dt
    before = [c for c in cmds if c["kind"] == "path" and c["t"] < t_on]
    goal0 = before[-1].get("goal") if before else None
    during = [c for c in cmds if c["kind"] == "path" and t_on <= c["t"] < t_off]
    return {"robot_speed_min": float(sp.min()) if sp.size else 1.0,
            "robot_speed_release": float(sp[-1]) if sp.size else 1.0,
            "robot_held": float(hold.mean()) if hold.size else 0.0,
            "robot_goal_changed": float(any(c.get("goal") != goal0 for c in during)),
            "robot_path_updates": float(len(during)),
            "robot_committed": str(f["robot"].attrs["committed"]),
            "robot_engine": str(f["robot"].attrs["model_id"])}


def episode_features(path: Path) -> dict[str, Any]:
    with h5py.File(path, "r") as f:
        tr = f["truth"]
        on, off = int(tr.attrs["onset"]), int(tr.attrs["offset"])
        idx = f["canonical/index"][:]
        pl = dict(f["planner"].attrs)
        meta = _meta(f, pl)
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
        row.update(robot_cues(f, on, off))
        return row


class _Estimator:
    """The runtime's estimator, built once per process: the shipped estimator config on the
    robot it names, in the pipeline (no engine)."""

    _pipe: Any = None

    @classmethod
    def pipeline(cls) -> Any:
        if cls._pipe is None:
            from tatic.estimation.config import load_estimator_config_robot
            from tatic.features.estimated import load_robot
            from tatic.features.spec import FeatureSpec
            from tatic.pipeline import Pipeline

            robot_name, cfg = load_estimator_config_robot(None)
            cls._pipe = Pipeline.from_config(load_robot(robot_name or "panda"), cfg,
                                             FeatureSpec())
        return cls._pipe


def estimator_info() -> dict[str, Any]:
    from tatic.estimation.config import ESTIMATOR_CONFIG, load_estimator_config_robot
    from tatic.features.estimated import config_fingerprint

    robot_name, cfg = load_estimator_config_robot(None)
    return {"config": str(ESTIMATOR_CONFIG.name), "fingerprint": config_fingerprint(cfg),
            "robot": robot_name or "panda"}


def estimated_features(path: Path) -> dict[str, Any]:
    """The cues of `episode_features`, from the estimator's output (50 Hz semantic steps):
    the detected contact episode overlapping the true push (the detector's onset and last
    flagged step, not the truth's), its estimated force and point, and the link posterior's
    argmax at the episode's last estimate (s of that estimate) for the loc block. The context
    (reference velocity, measured TCP, canonical frames, goals, O_hw, planner q and phase at
    the detected onset) is the same as the truth path's. A push the detector misses, or never
    localizes, is a row with `missed` set and no cues: an error for every learner."""
    from tatic.features.segment import segments
    from tatic.pipeline import read_recording
    from tatic.training.data import WARMUP_STEPS  # detections while the filters settle: ignored

    pipe = _Estimator.pipeline()
    rec = read_recording(path)
    inputs = pipe.inputs(rec.t, rec.q, rec.qd, rec.tau, rec.v_ref)
    S = pipe.stride
    with h5py.File(path, "r") as f:
        tr = f["truth"]
        on, off = int(tr.attrs["onset"]), int(tr.attrs["offset"])
        pl = dict(f["planner"].attrs)
        meta = _meta(f, pl)
        dt = float(f.attrs["dt"]) * S
        frames_s = f["canonical/E"][:]
        idx = f["canonical/index"][:]
        cs = int(idx[1]) if idx.shape[0] > 1 else 20
        sigma = f["reference/sigma"][:]
        q_pl = f["planner/q"][:] if "planner/q" in f else None
        goals, o_hw = f["layout/goals"][:], f["layout/hw_centre"][:]
        r_hw = float(f["layout"].attrs["hw_radius"])
        true_peak = float(np.linalg.norm(tr["force"][on:off].astype(float), axis=1).max())
        meta.update(robot_cues(f, on, off))  # the robot did what it did, detected or not
    meta.update({"true_link": meta["link"], "true_s": meta["s"], "true_peak": true_peak})
    contact = np.array([i.contact for i in inputs], dtype=bool)
    # The detected episode that overlaps the true push: steps [a, b) with the window of step
    # a ending before the push is released and b after the window the push starts in.
    first, last = on // S, (off - 1) // S
    hit = None
    for a, b in segments(contact, pipe.spec.release_steps):
        if a >= WARMUP_STEPS and a <= last and b > first:
            hit = (a, b)
            break
    if hit is None:
        return {**meta, "missed": True, "miss": "undetected",
                "early": {**meta, "missed": True, "miss": "undetected"}}
    a, b = hit
    e = a + 1 + int(np.flatnonzero(contact[a:b])[-1])  # the detector's last flagged step + 1
    steps = range(a, e)
    force = np.array([inputs[k].force for k in steps], float)
    if not (np.linalg.norm(force, axis=1) > 0).any():
        return {**meta, "missed": True, "miss": "unlocalized",
                "early": {**meta, "missed": True, "miss": "unlocalized"}}
    arrays = {"force": force,
              "point": np.array([inputs[k].point for k in steps], float),
              "v_ref": np.array([inputs[k].v_ref for k in steps], float),
              "ee": np.array([inputs[k].p_ee for k in steps], float),
              "active": contact[a:e].astype(np.uint8)}
    s_last = (np.arange(a, e) + 1) * S - 1  # each step's last sample
    on_s = int(s_last[0])
    common = dict(dt=dt, sigma_on=float(sigma[on_s]),
                  frames=frames_s[np.minimum(s_last // cs, frames_s.shape[0] - 1)], stride=1,
                  onset=0, goals=goals, o_hw=o_hw, r_hw=r_hw,
                  q=int(q_pl[on_s]) if q_pl is not None else int(pl["query"]))
    # The estimator's own estimate of the push's start: the detection less its rise (the
    # time the residual had been building up before the detector fired). Timing cues count
    # from there, as the truth path's count from the true onset.
    lead = float(inputs[a].rise)
    det = {"onset_lag_s": (a - first) * dt, "detected_duration_s": (e - a) * dt,
           "onset_backdated_lag_s": (a - first) * dt - lead}

    def row_of(n: int) -> dict[str, Any]:
        lk = [k for k in range(a, a + n) if inputs[k].link_posterior is not None]
        m = dict(meta, missed=False, **det)
        if lk:
            est = inputs[lk[-1]]
            m["link"] = int(np.argmax(np.asarray(est.link_posterior)))
            m["s"] = float(est.s)
        else:  # not yet localized within the first n steps: no link
            m["link"], m["s"] = -1, 0.0
        return features_from_arrays(m, **{k: v[:n] for k, v in arrays.items()}, **common,
                                    lead=lead)

    row = row_of(e - a)
    row["early"] = row_of(min(e - a, max(2, round(EARLY_S / dt))))
    return row


def _meta(f: h5py.File, pl: dict[str, Any]) -> dict[str, Any]:
    tr = f["truth"]
    return {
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


def features_from_arrays(meta: dict[str, Any], *, force: Array, point: Array, dt: float,
                         v_ref: Array, sigma_on: float, ee: Array, frames: Array, stride: int,
                         onset: int, goals: Array, o_hw: Array, r_hw: float, q: int,
                         active: NDArray[np.uint8], lead: float = 0.0) -> dict[str, Any]:
    """The episode-level cues of one push (arrays cover the push, onset..offset). `lead` (s):
    how long before the arrays' first sample the push started, as far as it is known (the
    estimator's rise; 0 on the truth path, whose arrays start at the true onset)."""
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
        "rise50": float(lead + above[0] * dt), "t_peak": float(lead + kp * dt),
        "fall50": float((fn.size - 1 - above[-1]) * dt), "duration": float(lead + fn.size * dt),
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


def load_split(data: Path, limit: int | None = None, workers: int = 1,
               features: str = "truth") -> list[dict[str, Any]]:
    if features not in FEATURES:
        raise TaticError(f"audit features must be one of {', '.join(FEATURES)}, not {features!r}")
    fn = episode_features if features == "truth" else estimated_features
    man = _manifest(data)
    paths = []
    for ep in man["episodes"][:limit]:
        p = data / ep["file"]
        if not p.is_file():
            if p.with_suffix(".dropped").is_file():
                continue  # a reacting-robot episode whose correction was never made
            raise TaticError(f"{data}: episode {ep['file']} listed in the manifest is missing")
        paths.append(p)
    if not paths:
        raise TaticError(f"{data}: the manifest lists no episodes")
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as pool:
            return list(pool.map(fn, paths, chunksize=32))
    return [fn(p) for p in paths]


def scaling(train: Path, test: Path, sizes: tuple[int, ...] = (500, 1000, 2000, 4000, 8000),
            seed: int = 0, workers: int = 1, threads: int | None = 1,
            features: str = "truth") -> dict[str, Any]:
    """The full-feature learner trained on the first N episodes of a training split, scored
    on one fixed test split (a fresh seed): is the ceiling the data's, or the sample size's?"""
    _learner(seed)  # fail early, with the install hint, if scikit-learn is missing
    rows = load_split(Path(train), max(sizes), workers, features)
    test_rows = load_split(Path(test), None, workers, features)
    cols = block_columns(("kin", "ws", "alg", "ctx", "loc"), "canonical")
    yt = np.array([OPERATORS.index(r["operator"]) for r in test_rows])
    xt = _matrix(test_rows, cols)
    out = []
    fit = [n for n in sizes if n <= len(rows)] or [len(rows)]
    for n in fit:
        sub = rows[:n]
        y = np.array([OPERATORS.index(r["operator"]) for r in sub])
        ok = _detected(sub)
        with limited(threads):
            model = _learner(seed).fit(_matrix(sub, cols)[ok], y[ok])
            f1, per = _macro_f1(yt, _predict(model, xt, _detected(test_rows)))
        out.append({"episodes": n, "f1": f1, "per_class": per})
    return {"train": str(train), "test": str(test), "test_episodes": len(test_rows),
            "features": features, "rows": out}


def _matrix(rows: list[dict[str, Any]], cols: tuple[str, ...]) -> Array:
    """Rows x cues; a missed push (estimated features) is a row of NaN, never fitted."""
    nan = [float("nan")] * len(cols)
    return np.array([nan if r.get("missed") else [r[c] for c in cols] for r in rows], float)


def _detected(rows: list[dict[str, Any]]) -> NDArray[np.bool_]:
    """Which rows have cues: all with ground-truth features; with estimated ones, the pushes
    the detector found (and the estimator localized)."""
    return np.array([not r.get("missed", False) for r in rows], dtype=bool)


def _predict(model: Any, x: Array, ok: NDArray[np.bool_]) -> NDArray[np.int64]:
    """A model's classes for the rows with cues; -1 (no class: an error for the true class,
    a false positive of none) for a missed push."""
    p = np.full(x.shape[0], -1, np.int64)
    if ok.any():
        p[ok] = model.predict(x[ok])
    return p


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
                seed: int, learner: Any = None, ok: NDArray[np.bool_] | None = None
                ) -> NDArray[np.int64]:
    """Trajectory-grouped CV predictions; rows outside `ok` (missed pushes) are never fitted
    and predicted -1. The folds do not depend on `ok`."""
    from sklearn.base import clone

    ok = np.ones(y.size, bool) if ok is None else ok
    uniq = np.unique(groups)
    perm = np.random.default_rng(seed).permutation(uniq)
    fold_of = {int(g): i % folds for i, g in enumerate(perm)}
    fid = np.array([fold_of[int(g)] for g in groups])
    pred = np.full_like(y, -1)
    for k in range(folds):
        tr, te = (fid != k) & ok, (fid == k) & ok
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
    ok = _detected(rows)
    out = []
    for frame in ("canonical", "world"):
        for blocks in ABLATION:
            cols = block_columns(blocks, frame)
            x = _matrix(rows, cols)
            pred = _cv_predict(x, y, g, folds, seed, ok=ok)
            f1, per = _macro_f1(y, pred)
            res: dict[str, Any] = {"frame": frame, "blocks": "+".join(blocks), "id_cv_f1": f1,
                                   "id_per_class": per,
                                   "id_confusion": _confusion(y, pred)}
            if ood:
                model = _learner(seed).fit(x[ok], y[ok])
                po = _predict(model, _matrix(ood, cols), _detected(ood))
                res["ood_f1"], res["ood_per_class"] = _macro_f1(yo, po)  # type: ignore[arg-type]
            out.append(res)
    return out


def _cv_f1(rows: list[dict[str, Any]], cols: tuple[str, ...], folds: int, seed: int,
           learner: Any = None) -> tuple[float, list[float]]:
    y = np.array([OPERATORS.index(r["operator"]) for r in rows])
    g = np.array([r["trajectory"] for r in rows])
    pred = _cv_predict(_matrix(rows, cols), y, g, folds, seed, learner, _detected(rows))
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
        if r.get("missed"):
            out[i] = -1  # a push the detector missed: no decision
            continue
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
    over RULE_GRID, from the shipped defaults (three sweeps). Missed pushes (estimated
    features) are errors whatever the thresholds: they are left out of the fit."""
    rows = [r for r in rows if not r.get("missed")]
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
        ok = _detected(rows)
        model = _learner(seed).fit(_matrix(rows, full)[ok], y[ok])
        out["persons_f1"], out["persons_per_class"] = _macro_f1(
            yp, _predict(model, _matrix(persons, full), _detected(persons)))
    # World-frame directions between two lateral classes (ID layouts keep their orientation,
    # so a world cue that separates them would be a shortcut the canonical frame hides).
    # Cue statistics from here on: the rows with cues.
    rows = [r for r in rows if not r.get("missed")]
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
        if b >= 0:  # a missed push (-1) has no predicted column: the header counts them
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


def robot_audit(rows: list[dict[str, Any]], folds: int, seed: int) -> dict[str, Any] | None:
    """Episodes with a reacting robot: what its reaction tells a learner, apart from the
    person's push. Per class the cues' means; per class pair the best single robot cue's
    AUC; the learner on the robot's cues alone and on the full features plus them (against
    the full features alone, the same folds); and how often the driving engine's commit was
    the person's operator (what the robot's reaction encodes). None for recorded splits."""
    rr = [r for r in rows if "robot_held" in r]
    if not rr:
        return None
    det = [r for r in rr if not r.get("missed")]
    ops = np.array([r["operator"] for r in det])
    pairs = []
    for i, a in enumerate(OPERATORS):
        for b in OPERATORS[i + 1:]:
            sel = (ops == a) | (ops == b)
            if not sel.any() or (ops[sel] == a).all() or (ops[sel] == b).all():
                continue
            y = ops[sel] == a
            best = max(((c, auc(np.array([r[c] for r, t in zip(det, sel, strict=True) if t]),
                                y)) for c in ROBOT_CUES), key=lambda kv: np.nan_to_num(kv[1]))
            pairs.append({"pair": f"{a}-{b}", "best_cue": best[0], "auc": best[1]})
    full = block_columns(("kin", "ws", "alg", "ctx", "loc"), "canonical")
    out: dict[str, Any] = {
        "episodes": len(rr),
        "engines": sorted({str(r["robot_engine"]) for r in rr}),
        "engine_commit_accuracy": float(np.mean([r["robot_committed"] == r["operator"]
                                                 for r in rr])),
        "cues": {c: {op: float(np.mean([r[c] for r in det if r["operator"] == op]))
                     if any(r["operator"] == op for r in det) else float("nan")
                     for op in OPERATORS} for c in ROBOT_CUES},
        "pairwise": pairs,
    }
    if len({r["trajectory"] for r in rr}) >= folds:
        out["robot_only_f1"] = _cv_f1(rr, ROBOT_CUES, folds, seed)[0]
        out["full_f1"] = _cv_f1(rr, full, folds, seed)[0]
        out["full_plus_robot_f1"] = _cv_f1(rr, full + ROBOT_CUES, folds, seed)[0]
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
    """Benchmark v3's targets (issue: benchmark v3, section 4), set for ground-truth features;
    the same rows on estimated ones, so that the two audits can be put side by side."""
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


def detection(rows: list[dict[str, Any]], tol: float = 0.25) -> dict[str, Any]:
    """How the estimated rows compare with the truth: pushes missed (never detected, or
    detected and never localized), and of the others the link agreement, the peak force
    within `tol` of the true peak, and the detected onset's lag."""
    ok = [r for r in rows if not r.get("missed")]
    n = len(rows)
    out: dict[str, Any] = {
        "pushes": n, "missed": n - len(ok), "miss_rate": (n - len(ok)) / max(n, 1),
        "undetected": sum(r.get("miss") == "undetected" for r in rows),
        "unlocalized": sum(r.get("miss") == "unlocalized" for r in rows),
        "missed_per_class": {op: sum(r.get("missed", False) and r["operator"] == op
                                     for r in rows) for op in OPERATORS},
        "peak_tolerance": tol}
    if ok:
        ratio = np.array([r["peak_force"] / max(r["true_peak"], 1e-9) for r in ok])
        lag = np.array([r["onset_lag_s"] for r in ok])
        back = np.array([r.get("onset_backdated_lag_s", np.nan) for r in ok])
        out.update({
            "onset_backdated_lag_s_median": float(np.median(back)),
            "onset_backdated_lag_s_p95": float(np.percentile(back, 95)),
            "link_agreement": float(np.mean([r["link"] == r["true_link"] for r in ok])),
            "peak_within_tol": float(np.mean(np.abs(ratio - 1.0) <= tol)),
            "peak_ratio_median": float(np.median(ratio)),
            "onset_lag_s_median": float(np.median(lag)),
            "onset_lag_s_p95": float(np.percentile(lag, 95))})
    return out


def audit(data: Path, ood: Path | None = None, folds: int = 5, seed: int = 0,
          persons: Path | None = None, features: str = "truth", workers: int = 1,
          threads: int | None = 1) -> dict[str, Any]:
    """The audit of one ID split (and its OOD / persons splits), on ground-truth or estimated
    features. With estimated features, a push the detector missed is an error for every
    learner; the cue statistics (per-class cues, pairwise AUCs, Switch rules) are over the
    detected pushes. Every scikit-learn fit runs on `threads` threads (small fits: more
    OpenMP threads only contend, and spin, on a shared machine)."""
    rows = load_split(Path(data), None, workers, features)
    orows = load_split(Path(ood), None, workers, features) if ood else None
    prows = load_split(Path(persons), None, workers, features) if persons else None
    _learner(seed)  # fail early, with the install hint, if scikit-learn is missing
    gaps = np.array([r["capsule_gap"] for r in rows])
    det = [r for r in rows if not r.get("missed")]
    with limited(threads):
        abl = ablation(rows, orows, folds, seed)
        prb = probes(rows, prows, folds, seed)
    res: dict[str, Any] = {
        "data": str(data), "config_hash": config_hash(Path(data)),
        "ood": str(ood) if ood else None, "episodes": len(rows),
        "ood_episodes": len(orows) if orows else 0, "folds": folds,
        "features": features, "feature_source": FEATURE_LABEL[features],
        "note": f"simulated data (tatic's MuJoCo benchmark), {FEATURE_LABEL[features]}",
        "counts": {op: sum(r["operator"] == op for r in rows) for op in OPERATORS},
        "cues": cue_table(det), "pairwise": pairwise(det),
        "ablation": abl,
        "switch_rules": switch_rules(det),
        "probes": prb,
        "persons": str(persons) if persons else None,
        "capsule_gap_m": {"mean": float(np.nanmean(gaps)), "p5": float(np.nanpercentile(gaps, 5)),
                          "p95": float(np.nanpercentile(gaps, 95)),
                          "abs_max": float(np.nanmax(np.abs(gaps)))},
    }
    if features == "estimated":
        res["estimator"] = estimator_info()
        res["detection"] = detection(rows)
        if orows:
            res["ood_detection"] = detection(orows)
        if prows:
            res["persons_detection"] = detection(prows)
    if orows:
        res["ood_switch_rules"] = switch_rules([r for r in orows if not r.get("missed")])
    with limited(threads):
        robot = robot_audit(rows, folds, seed)
    if robot is not None:
        res["robot"] = robot
    res["targets"] = targets(res)
    return res


def _f(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:.3f}"
    if isinstance(x, list):
        return ", ".join(_f(v) for v in x)
    return str(x)


def _source(res: dict[str, Any]) -> str:
    return str(res.get("feature_source", FEATURE_LABEL["truth"]))


def _detection_line(res: dict[str, Any]) -> str:
    est, d = res["estimator"], res["detection"]
    text = (f"Estimator: `{est['config']}` (fingerprint `{est['fingerprint']}`, robot "
            f"{est['robot']}), the daemon's pipeline at 50 Hz. Missed pushes: {d['missed']} of "
            f"{d['pushes']} ({100 * d['miss_rate']:.1f} %: {d['undetected']} never detected, "
            f"{d['unlocalized']} never localized; per class "
            + ", ".join(f"{o} {d['missed_per_class'][o]}" for o in OPERATORS)
            + "), each an error for every learner.")
    if "link_agreement" in d:
        text += (f" Detected pushes: estimated link = true link in "
                 f"{100 * d['link_agreement']:.1f} %, peak force within "
                 f"{100 * d['peak_tolerance']:.0f} % of the true peak in "
                 f"{100 * d['peak_within_tol']:.1f} % (median ratio "
                 f"{d['peak_ratio_median']:.2f}), detected onset "
                 f"{1000 * d['onset_lag_s_median']:.0f} ms after the true one (median; p95 "
                 f"{1000 * d['onset_lag_s_p95']:.0f} ms); less the estimator's rise, "
                 f"{1000 * d['onset_backdated_lag_s_median']:.0f} ms (p95 "
                 f"{1000 * d['onset_backdated_lag_s_p95']:.0f} ms).")
    for k, name in (("ood_detection", "OOD"), ("persons_detection", "new persons")):
        if res.get(k):
            text += (f" {name}: {res[k]['missed']} of {res[k]['pushes']} missed"
                     + (f", link agreement {100 * res[k]['link_agreement']:.1f} %"
                        if "link_agreement" in res[k] else "") + ".")
    return text


def markdown(res: dict[str, Any]) -> str:
    ops = OPERATORS
    lines = [f"Audit of `{res['data']}`" + (f" (OOD: `{res['ood']}`)" if res["ood"] else "")
             + f": {res['episodes']} episodes" + (f", {res['ood_episodes']} OOD"
                                                  if res["ood"] else "")
             + f". Simulated data; {_source(res)}; one decision per contact episode."
             + (f" Generator config `{res['config_hash']}`." if res.get("config_hash") else ""),
             ""]
    if res.get("detection"):
        lines += [_detection_line(res), ""]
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
    missed = (f"; the {res['detection']['missed']} missed pushes are not in it"
              if res.get("detection") else "")
    lines += ["", "Confusion of the full canonical model (rows truth, columns predicted, "
              + ", ".join(ops) + missed + "):", ""]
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
    rb = res.get("robot")
    if rb:
        lines += ["", f"**Robot-reaction cues, apart** ({rb['episodes']} episodes with a "
                  f"reacting robot, engine {', '.join(rb['engines'])}; the engine's commit was "
                  f"the person's operator in {rb['engine_commit_accuracy']:.3f}): these cues "
                  "read the engine's decision, not the person.", ""]
        if "robot_only_f1" in rb:
            lines += [f"Learner on the robot's cues alone {rb['robot_only_f1']:.3f}; full "
                      f"features {rb['full_f1']:.3f}; full + robot "
                      f"{rb['full_plus_robot_f1']:.3f} (same folds).", ""]
        lines += ["| cue | " + " | ".join(ops) + " |", "|---" * (len(ops) + 1) + "|"]
        for c, per in rb["cues"].items():
            lines.append(f"| {c} | " + " | ".join(f"{per[o]:.3f}" for o in ops) + " |")
        lines += ["", "| pair | best robot cue | AUC |", "|---|---|---|"]
        lines += [f"| {p['pair']} | {p['best_cue']} | {p['auc']:.3f} |" for p in rb["pairwise"]]
    return "\n".join(lines)


def report(results: list[dict[str, Any]]) -> str:
    """One audit's tables, or for several (e.g. generator seeds) a summary of the targets over
    all of them first, then each one's tables."""
    if len(results) == 1:
        return markdown(results[0])
    sources = ", ".join(dict.fromkeys(_source(r) for r in results))
    lines = [f"Targets over {len(results)} datasets (" + ", ".join(
        f"`{r['data']}`" for r in results) + f"), {sources}:", "",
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
             f"fresh generator seed). Simulated data; "
             f"{FEATURE_LABEL[sc.get('features', 'truth')]}.", "",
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
