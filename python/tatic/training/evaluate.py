"""End-to-end evaluation: what the daemon would decide on each episode, and per window.

    tatic evaluate --model FILE --data DIR --out DIR [--subset test]

The model sees only estimated features on the *detected* contact stream: the features of
`tatic.pipeline`'s batch path (the daemon's own code) and its commit rule. Per episode, every
detected contact episode that starts before the true offset is streamed through the model and
the commit rule (`tatic.intent.decision`); the first commit is the episode's decision.
Outcomes: correct; wrong (another operator); early (committed before the true onset: an
error whatever the operator); uncertain (abstained: an error in macro-F1, reported apart in
the risk-coverage curve); missed (no detection overlapping the contact: an error).
With a revise rule (`--revise`, the daemon's `[revise]`), the rest of the committed contact
episode runs through `tatic.intent.decision.ReviseRule` as in the daemon: accuracy stays
scored on the commit; the final decision is reported beside it, with how many revisions fixed
a wrong commit and how many broke a right one.

metrics.json (schema "tatic.intent-metrics/1"), stable keys, documented in docs/intent.md.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from tatic.intent.api import IntentModel
from tatic.intent.decision import (
    COMMIT,
    DecisionParams,
    ReviseParams,
    ReviseRule,
    decide_sequence,
)
from tatic.taxonomy import GUIDE, N_OPERATORS, OPERATORS, SLOW, SWITCH, YIELD
from tatic.training.data import Table, contact_sequence, load_table

ECE_BINS = 15
BOOTSTRAP = 1000
ERROR = -1  # prediction code of an episode that is wrong by rule (early / uncertain / missed)
RC_THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 0.98)


def softmax(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


@dataclass
class Streamed:
    """One episode's detected contact episodes, run through the model."""

    episode: int
    segs: list[tuple[int, int]]  # semantic-step ranges
    outs: list[dict[str, np.ndarray]]  # raw per-step model outputs per segment
    hit: int  # index into segs of the segment overlapping the true contact, -1 missed


def stream_episodes(model: IntentModel, tab: Table, idx: np.ndarray) -> list[Streamed]:
    cols = np.asarray(model.spec.columns)
    res = []
    for i in idx:
        segs, hit = contact_sequence(tab, int(i), model.spec.release_steps)
        base = int(tab.start[i])
        outs = [model.forward(tab.x_all[base + a:base + b][:, cols]) for a, b in segs]
        h = -1 if hit is None else segs.index((hit.start_step, hit.rows.stop - base))
        res.append(Streamed(int(i), segs, outs, h))
    return res


@dataclass
class EpisodeDecision:
    outcome: str  # correct / wrong / early / uncertain / missed
    pred: int  # committed operator (ERROR for early / uncertain / missed)
    guess: int  # the operator the model leaned to (best guess when abstaining), -1 missed
    seg: int  # segment of the decision, -1 none
    step: int  # step within that segment
    latency_ms: float  # from the true onset to the commit (nan unless committed)
    confidence: float
    final: int = ERROR  # the decision when the contact episode ended (revisions applied)




def _force_link(tab: Table, row: int, n: int) -> list[tuple[float | None, int]] | None:
    """Per step of the n from `row`: |f| and the link as the daemon gives them to the push-on
    rule (None, -1 where no contact was isolated); None if the features lack them."""
    links = [j for j, name in enumerate(tab.names) if name.startswith("link_")]
    if "f_norm" not in tab.names or not links:
        return None
    fn = tab.x_all[row:row + n, tab.names.index("f_norm")]
    lk = tab.x_all[row:row + n, links]
    return [(float(f), int(np.argmax(k))) if f > 0.0 and k.max() > 0 else (None, -1)
            for f, k in zip(fn, lk, strict=True)]


def decide(tab: Table, s: Streamed, temperature: float, params: DecisionParams,
           stride: int, revise: ReviseParams | None = None) -> EpisodeDecision:
    i = s.episode
    onset_sample = int(tab.onset_step[i]) * stride  # onset within this step's window
    last: tuple[int, Any] | None = None
    for k, ((a, _), out) in enumerate(zip(s.segs, s.outs, strict=True)):
        # The daemon's commit rule (tatic.pipeline), on this segment's calibrated posteriors.
        probs = softmax(out["op"] / temperature)
        d = decide_sequence(probs, params)
        if d is None:
            continue
        if d.kind == COMMIT:
            step_abs = a + d.step
            early = step_abs < tab.onset_step[i]
            lat = ((step_abs + 1) * stride - 1 - onset_sample) if not early else np.nan
            true = int(tab.op[i])
            outcome = "early" if early else ("correct" if d.operator == true else "wrong")
            pred = d.operator if outcome != "early" else ERROR
            final = pred
            if revise is not None and revise.enabled and pred != ERROR:
                # The rule's p_bar starts from the commit's smoothed posterior, as the daemon's.
                rule = ReviseRule(revise, OPERATORS, d.operator, d.probs)
                force = (_force_link(tab, int(tab.start[i]) + a, len(probs))
                         if revise.push_on > 0 else None)
                for j, p in enumerate(probs[d.step + 1:], start=d.step + 1):
                    r = rule.step(p, *(force[j] if force is not None else (None, -1)))
                    final = r if r is not None else final
            return EpisodeDecision(outcome, pred, d.operator, k, d.step,
                                   float(lat) if not early else float("nan"), d.confidence,
                                   final)
        if k == s.hit:
            last = (k, d)
    if s.hit < 0:
        return EpisodeDecision("missed", ERROR, -1, -1, -1, float("nan"), 0.0)
    if last is None:  # the overlapping segment had no step (cannot happen) -> uncertain
        return EpisodeDecision("uncertain", ERROR, -1, s.hit, 0, float("nan"), 0.0)
    k, d = last
    return EpisodeDecision("uncertain", ERROR, d.operator, k, d.step, float("nan"),
                           d.confidence)


def per_class(pred: np.ndarray, true: np.ndarray) -> dict[str, Any]:
    rows = {}
    p_, r_, f_ = [], [], []
    for c in range(N_OPERATORS):
        tp = int(np.sum((pred == c) & (true == c)))
        fp = int(np.sum((pred == c) & (true != c)))
        fn = int(np.sum((pred != c) & (true == c)))
        prec = tp / (tp + fp) if tp + fp else 0.0
        rec = tp / (tp + fn) if tp + fn else 0.0
        f1 = 2 * tp / (2 * tp + fp + fn) if tp + fp + fn else 0.0
        rows[OPERATORS[c]] = {"precision": prec, "recall": rec, "f1": f1,
                              "support": int(np.sum(true == c))}
        p_.append(prec)
        r_.append(rec)
        f_.append(f1)
    return {"per_class": rows, "macro_precision": float(np.mean(p_)),
            "macro_recall": float(np.mean(r_)), "macro_f1": float(np.mean(f_)),
            "accuracy": float(np.mean(pred == true)) if true.size else 0.0}


def macro_f1(pred: np.ndarray, true: np.ndarray) -> float:
    return float(per_class(pred, true)["macro_f1"])


def ece(conf: np.ndarray, correct: np.ndarray, bins: int = ECE_BINS) -> tuple[float, list]:
    """Expected calibration error, equal-width bins; and the per-bin table for the diagram."""
    edges = np.linspace(0.0, 1.0, bins + 1)
    total, table = 0.0, []
    for b in range(bins):
        m = (conf > edges[b]) & (conf <= edges[b + 1]) if b else (conf <= edges[1])
        if not m.any():
            table.append([float(edges[b]), float(edges[b + 1]), 0, None, None])
            continue
        acc, cf = float(correct[m].mean()), float(conf[m].mean())
        total += m.sum() / conf.size * abs(acc - cf)
        table.append([float(edges[b]), float(edges[b + 1]), int(m.sum()), acc, cf])
    return float(total), table


def bootstrap_ci(pred: np.ndarray, true: np.ndarray, groups: np.ndarray, n: int = BOOTSTRAP,
                 seed: int = 0) -> list[float]:
    """Trajectory-level bootstrap 95 % CI of macro-F1 (resampling whole trajectories)."""
    rng = np.random.default_rng(seed)
    uniq = np.unique(groups)
    members = [np.flatnonzero(groups == g) for g in uniq]
    vals = []
    for _ in range(n):
        pick = rng.integers(0, uniq.size, uniq.size)
        idx = np.concatenate([members[j] for j in pick])
        vals.append(macro_f1(pred[idx], true[idx]))
    return [float(np.percentile(vals, 2.5)), float(np.percentile(vals, 97.5))]


def _cos(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-9))


def params_metrics(tab: Table, streams: list[Streamed], decs: list[EpisodeDecision],
                   rep: str, e2e: bool) -> dict[str, Any]:
    """Parameter accuracy at the decision step. GT-filtered: every true-class episode with a
    detected contact (the operator is taken as known); E2E: only correct commits.

    `*_final`: the Guide direction and magnitude and the Slow speed scale read at the last
    step of the contact episode on which the detector still flags the push. The daemon's
    adaptation follows these heads while the push lasts (`tatic.adapt.layer.update`), so
    that is the value the robot ends on; a Yield margin and a Switch target are taken once,
    at the commit."""
    acc: dict[str, list[Any]] = {"dir": [], "mag": [], "spd": [], "saf": [], "tgt": [],
                                 "dir_f": [], "mag_f": [], "spd_f": []}
    for s, d in zip(streams, decs, strict=True):
        i = s.episode
        if d.seg < 0 or (e2e and d.outcome != "correct"):
            continue
        a, _ = s.segs[d.seg]
        out = s.outs[d.seg]
        t = d.step
        op = int(tab.op[i])
        step_abs = int(tab.start[i]) + a + t
        n_out = len(out["op"])
        flagged = np.flatnonzero(tab.contact[int(tab.start[i]) + a:int(tab.start[i]) + a + n_out])
        t_f = max(t, int(flagged[-1])) if flagged.size else t
        if op == GUIDE:
            dt = tab.E[step_abs].T @ tab.direction[i] if rep == "canonical" else tab.direction[i]
            acc["dir"].append(_cos(out["dir"][t], dt))
            # The frame moves on with the path: the truth in the frame of the final step.
            s_f = int(tab.start[i]) + a + t_f
            dt_f = tab.E[s_f].T @ tab.direction[i] if rep == "canonical" else tab.direction[i]
            acc["dir_f"].append(_cos(out["dir"][t_f], dt_f))
            if np.isfinite(tab.magnitude[i]):
                acc["mag"].append((float(out["mag"][t]) - tab.magnitude[i]) ** 2)
                acc["mag_f"].append((float(out["mag"][t_f]) - tab.magnitude[i]) ** 2)
        elif op == SLOW and np.isfinite(tab.speed[i]):
            acc["spd"].append((float(out["spd"][t]) - tab.speed[i]) ** 2)
            acc["spd_f"].append((float(out["spd"][t_f]) - tab.speed[i]) ** 2)
        elif op == YIELD and np.isfinite(tab.safety[i]):
            acc["saf"].append((float(out["saf"][t]) - tab.safety[i]) ** 2)
        elif op == SWITCH:
            acc["tgt"].append((int(np.argmax(out["tgt"][t])), int(tab.target[i])))

    def rmse(v: list[float]) -> float | None:
        return float(np.sqrt(np.mean(v))) if v else None

    tgt_f1 = None
    if acc["tgt"]:
        p, tr = np.array(acc["tgt"]).T
        f1s = [2 * np.sum((p == c) & (tr == c)) / max(np.sum(p == c) + np.sum(tr == c), 1)
               for c in (0, 1)]
        tgt_f1 = float(np.mean(f1s))
    return {"guide_direction_cos": float(np.mean(acc["dir"])) if acc["dir"] else None,
            "guide_magnitude_rmse": rmse(acc["mag"]), "slow_speed_rmse": rmse(acc["spd"]),
            "yield_safety_rmse": rmse(acc["saf"]), "switch_target_f1": tgt_f1,
            "guide_direction_cos_final": float(np.mean(acc["dir_f"])) if acc["dir_f"] else None,
            "guide_magnitude_rmse_final": rmse(acc["mag_f"]),
            "slow_speed_rmse_final": rmse(acc["spd_f"]),
            "counts": {k: len(v) for k, v in acc.items() if not k.endswith("_f")}}


def window_level(tab: Table, streams: list[Streamed], temperature: float,
                 rep: str) -> dict[str, Any]:
    """Every labelled step of the detected stream overlapping the contact (until release)."""
    logits, labels = [], []
    for s in streams:
        if s.hit < 0:
            continue
        a, b = s.segs[s.hit]
        i = s.episode
        label_from = max(int(tab.onset_step[i]) - a, 0)
        z = s.outs[s.hit]["op"][label_from:]
        logits.append(z)
        labels.append(np.full(z.shape[0], int(tab.op[i])))
    if not logits:
        return {"steps": 0}
    z = np.concatenate(logits).astype(float)
    y = np.concatenate(labels)
    p1, pt = softmax(z), softmax(z / temperature)
    e_before, _ = ece(p1.max(1), p1.argmax(1) == y)
    e_after, table = ece(pt.max(1), pt.argmax(1) == y)
    pc = per_class(pt.argmax(1), y)
    return {"steps": int(y.size), **pc, "ece_before": e_before, "ece_after": e_after,
            "reliability": table,
            "reliability_before": ece(p1.max(1), p1.argmax(1) == y)[1]}


def evaluate(model: IntentModel, data: Path | str | None, est_config: dict[str, Any],
             subset: str = "test", progress: bool = True, tab: Table | None = None,
             revise: ReviseParams | None = None) -> dict[str, Any]:
    tab = tab if tab is not None else load_table(data, model.spec, est_config,
                                                 progress=progress)
    parts = np.asarray(tab.part)
    if subset == "all":
        idx = np.arange(len(tab))
    else:
        idx = np.flatnonzero(parts == subset)
        if idx.size == 0 and subset == "test":
            idx = np.arange(len(tab))
    if idx.size == 0:
        from tatic.errors import TaticError

        raise TaticError(f"no '{subset}' episodes in {data}")
    streams = stream_episodes(model, tab, idx)
    stride = model.spec.semantic_stride
    decs = [decide(tab, s, model.temperature, model.decision, stride, revise) for s in streams]
    true = tab.op[idx]
    pred = np.array([d.pred for d in decs])
    outcomes = {k: int(sum(d.outcome == k for d in decs))
                for k in ("correct", "wrong", "early", "uncertain", "missed")}
    lat = np.array([d.latency_ms for d in decs if np.isfinite(d.latency_ms)])
    # Free motion watched before each push (the stream starts with the episode; 1 kHz samples,
    # `stride` per semantic step): a commit there is an "early" outcome, a false commit.
    free_s = float(np.sum(tab.onset_step[idx])) * stride / 1000.0
    conf_labels = list(OPERATORS) + ["error"]
    cm = np.zeros((N_OPERATORS, N_OPERATORS + 1), int)
    for t_, d in zip(true, decs, strict=True):
        cm[t_, d.pred if d.pred >= 0 else N_OPERATORS] += 1
    committed = [d for d in decs if d.outcome in ("correct", "wrong")]
    rc = []
    for th in RC_THRESHOLDS:
        dp = replace(model.decision, threshold=th)
        ds = [decide(tab, s, model.temperature, dp, stride) for s in streams]
        com = [d for d in ds if d.outcome in ("correct", "wrong", "early")]
        ok = sum(d.outcome == "correct" for d in com)
        rc.append({"threshold": th, "coverage": len(com) / len(ds),
                   "accuracy": ok / len(com) if com else None,
                   "risk": 1 - ok / len(com) if com else None,
                   "macro_f1": macro_f1(np.array([d.pred for d in ds]), true)})
    ep = per_class(pred, true)
    truth = bool(tab.meta.get("ground_truth", True))
    label_source = str(tab.meta.get("label_source", "simulation"))
    notes = [] if truth else [
        f"labels from {label_source} (an imported recording), not ground truth"
        + (": the daemon's own decisions, so this measures agreement with that daemon"
           if label_source == "daemon" else ""),
        "skipped (need ground truth): parameter accuracy (params), per-person accuracy; "
        "the CI resamples contacts (one episode each)"]
    res = {
        "schema": "tatic.intent-metrics/1",
        "model_id": model.model_id,
        "data": str(data) if data is not None else tab.meta.get("data"),
        "data_fingerprint": tab.meta.get("fingerprint"),
        "subset": subset,
        "episodes": int(idx.size),
        "simulated": bool(tab.meta.get("simulated", True)),
        "ground_truth": truth,
        "label_source": label_source,
        "notes": notes,
        "representation": model.spec.representation,
        "episode": {
            **ep,
            "macro_f1_ci95": bootstrap_ci(pred, true, tab.trajectory[idx]),
            "outcomes": outcomes,
            "coverage": (outcomes["correct"] + outcomes["wrong"] + outcomes["early"]) / idx.size,
            "free_motion_s": free_s,
            "false_commits_per_hour": (outcomes["early"] / (free_s / 3600.0)
                                       if free_s > 0 else None),
            "committed_accuracy": (outcomes["correct"] / len(committed)) if committed else None,
            "latency_ms": {"median": float(np.median(lat)) if lat.size else None,
                           "p95": float(np.percentile(lat, 95)) if lat.size else None,
                           "mean": float(np.mean(lat)) if lat.size else None},
            "confusion": cm.tolist(), "confusion_labels": conf_labels,
        },
        "window": window_level(tab, streams, model.temperature, model.spec.representation),
        "calibration": {"temperature": model.temperature, "ece_bins": ECE_BINS},
        "decision": {"threshold": model.decision.threshold,
                     "smoothing": model.decision.smoothing,
                     "min_steps": model.decision.min_steps,
                     "max_steps": model.decision.max_steps},
        "params": {"gt_filtered": params_metrics(tab, streams, decs, model.spec.representation,
                                                 e2e=False),
                   "e2e": params_metrics(tab, streams, decs, model.spec.representation,
                                         e2e=True)} if truth else
        {"skipped": "no ground-truth parameters in an imported recording"},
        "risk_coverage": rc,
        "revision": revision_metrics(decs, true, revise),
        "per_person": _per_person(tab, idx, pred, true) if truth else
        {"skipped": "no persons in an imported recording"},
    }
    res["calibration"]["ece_before"] = res["window"].get("ece_before")
    res["calibration"]["ece_after"] = res["window"].get("ece_after")
    if progress:
        print(f"  evaluated {idx.size} episodes", file=sys.stderr)
    return res


def revision_metrics(decs: list[EpisodeDecision], true: np.ndarray,
                     revise: ReviseParams | None) -> dict[str, Any]:
    """The final decisions beside the commits: how often a revision fixed a wrong commit and
    how often it broke a right one (scored apart; accuracy stays on the commit)."""
    if revise is None or not revise.enabled:
        return {"enabled": False}
    pred = np.array([d.pred for d in decs])
    final = np.array([d.final for d in decs])
    changed = final != pred
    return {"enabled": True, "params": {k: getattr(revise, k) for k in (
                "threshold", "margin", "steps", "smoothing", "max_revisions", "push_on",
                "push_on_n", "settle_spread")}
            | {"into": list(revise.into), "push_on_links": list(revise.push_on_links)},
            "revised": int(changed.sum()),
            # committed -> final, with how many of each were right after (true == final)
            "moves": {f"{OPERATORS[a]}->{OPERATORS[b]}": {
                "n": int(np.sum(changed & (pred == a) & (final == b))),
                "right_after": int(np.sum(changed & (pred == a) & (final == b) & (true == b)))}
                for a, b in sorted({(int(x), int(y)) for x, y in zip(pred[changed],
                                                                     final[changed],
                                                                     strict=True)})},
            "fixed": int(np.sum(changed & (pred != true) & (final == true))),
            "broke": int(np.sum(changed & (pred == true) & (final != true))),
            "final_macro_f1": macro_f1(final, true),
            "final_per_class": per_class(final, true)["per_class"]}


def _per_person(tab: Table, idx: np.ndarray, pred: np.ndarray, true: np.ndarray
                ) -> dict[str, Any]:
    out = {}
    for p in np.unique(tab.person[idx]):
        m = tab.person[idx] == p
        out[str(int(p))] = {"episodes": int(m.sum()),
                            "accuracy": float(np.mean(pred[m] == true[m]))}
    return out


def summary_text(res: dict[str, Any]) -> str:
    e, w = res["episode"], res["window"]
    lo, hi = e["macro_f1_ci95"]
    if res.get("ground_truth", True):
        what = "simulated benchmark"
    else:
        what = (f"imported recording, labels: {res.get('label_source')}"
                + (" = the daemon's own decisions, not ground truth"
                   if res.get("label_source") == "daemon" else ", not ground truth"))
    lines = [
        f"tatic evaluate on {res['episodes']} episodes of {res['data']} ({res['subset']}; "
        f"{what})",
        f"  episode macro-F1 {e['macro_f1']:.3f} [95% CI {lo:.3f}, {hi:.3f}]  "
        f"accuracy {e['accuracy']:.3f}  coverage {e['coverage']:.3f}",
        f"  outcomes {e['outcomes']}; false commits in free motion "
        f"{e['outcomes']['early']} in {e.get('free_motion_s', 0.0) / 60:.1f} min",
        f"  latency from onset: median {e['latency_ms']['median']} ms, "
        f"p95 {e['latency_ms']['p95']} ms",
        f"  window macro-F1 {w.get('macro_f1', float('nan')):.3f} over {w.get('steps')} steps; "
        f"ECE {w.get('ece_before', float('nan')):.3f} -> {w.get('ece_after', float('nan')):.3f}"
        f" (T = {res['calibration']['temperature']:.2f})",
    ]
    for k in ("gt_filtered", "e2e"):
        if k not in res["params"]:
            continue
        p = res["params"][k]
        lines.append(f"  params ({k}): " + ", ".join(
            f"{n} {v:.3f}" for n, v in p.items() if isinstance(v, float)))
    rv = res.get("revision", {})
    if rv.get("enabled"):
        lines.append(f"  revisions: {rv['revised']} ({rv['fixed']} fixed a wrong commit, "
                     f"{rv['broke']} broke a right one); final macro-F1 "
                     f"{rv['final_macro_f1']:.3f}")
    lines += [f"  note: {n}" for n in res.get("notes", [])]
    lines.append("  | operator | precision | recall | F1 | support |")
    for op, r in e["per_class"].items():
        lines.append(f"  | {op} | {r['precision']:.3f} | {r['recall']:.3f} | {r['f1']:.3f} "
                     f"| {r['support']} |")
    return "\n".join(lines)


def write_outputs(res: dict[str, Any], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(res, indent=1, default=float) + "\n")
    plot_confusion(res, out / "confusion.png")
    plot_reliability(res, out / "reliability.png")


def _tag(res: dict[str, Any]) -> str:
    """What the labels are, for plot titles."""
    if res.get("ground_truth", True):
        return "simulated"
    return f"recording, {res.get('label_source')} labels"


def plot_confusion(res: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cm = np.array(res["episode"]["confusion"])
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    ax.imshow(cm, cmap="Blues")
    for (r, c), v in np.ndenumerate(cm):
        ax.text(c, r, str(v), ha="center", va="center",
                color="white" if v > cm.max() / 2 else "black")
    ax.set_xticks(range(cm.shape[1]), res["episode"]["confusion_labels"], rotation=30)
    ax.set_yticks(range(cm.shape[0]), OPERATORS)
    ax.set_xlabel("committed decision ('error': early / uncertain / missed)")
    ax.set_ylabel("true operator")
    ax.set_title(f"episode level, macro-F1 {res['episode']['macro_f1']:.3f} ({_tag(res)})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_reliability(res: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = res["window"]
    fig, ax = plt.subplots(figsize=(4.5, 4.2))
    ax.plot([0, 1], [0, 1], "k--", lw=1)
    for key, label in (("reliability_before", f"T = 1 (ECE {w.get('ece_before', 0):.3f})"),
                       ("reliability", f"T = {res['calibration']['temperature']:.2f} "
                                       f"(ECE {w.get('ece_after', 0):.3f})")):
        rows = [r for r in w.get(key, []) if r[2]]
        if rows:
            ax.plot([r[4] for r in rows], [r[3] for r in rows], "o-", label=label)
    ax.set_xlabel("confidence")
    ax.set_ylabel("accuracy")
    ax.set_title(f"window-level reliability ({_tag(res)})")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
