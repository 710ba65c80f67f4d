"""Why a demo correction succeeded or failed, as far as the recorded data says.

Per scored correction (`tatic.daemon.judge`): what the daemon read at its decision (the
posterior, the estimated force and link, the query bit), what the robot then did (from its
1 kHz log, whatever was committed), and where a miss came from:

- `estimate`: the contact estimate was off (a link more than one away from the pushed one,
  force direction > 45 deg from the person's, or magnitude off by more than half), or no
  contact was reported at all;
- `model`: the estimate was right but the model picked another operator, abstained, or
  never decided;
- `adaptation`: the right operator was committed but the executed motion missed the
  criterion.

The attribution is a reading of the records, not a counterfactual: a wrong operator read
from a good estimate is charged to the model even if a better estimate would not have saved
it. Truth (the force the person applied, the link pushed) is the simulator's.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tatic.daemon.judge import JudgeParams, Log, nominal_at

FORCE_COS = 0.707  # estimate direction within 45 deg of the applied force
FORCE_REL = 0.5  # estimate magnitude within 50 % of the applied one


def _decision(events: list[dict[str, Any]], corr: dict[str, Any],
              jp: JudgeParams) -> dict[str, Any] | None:
    t_on = float(corr["t_on"])
    t_off = float(corr.get("t_off", t_on))
    return next((e for e in events if e["phase"] in ("commit", "uncertain")
                 and t_on - jp.match_before_s <= float(e.get("onset_stamp", e["stamp"]))
                 <= t_off + jp.match_after_s), None)


def _read(ev: dict[str, Any], log: Log, corr: dict[str, Any]) -> dict[str, Any]:
    """What the daemon read at its decision, beside the simulator's truth at that instant."""
    c = ev.get("contact") or {}
    f_est = np.asarray(c.get("force") or [0.0, 0.0, 0.0], float)
    f_true = log.vec("force")[log.at(float(ev["stamp"]))]
    n_e, n_t = float(np.linalg.norm(f_est)), float(np.linalg.norm(f_true))
    cos = float(f_est @ f_true / (n_e * n_t)) if n_e > 1e-9 and n_t > 1e-9 else None
    probs = ev.get("probs") or {}
    top = sorted(probs.items(), key=lambda kv: -kv[1])[:3]
    return {"posterior": {k: round(float(v), 2) for k, v in top},
            "confidence": ev.get("confidence"),
            "force_est_n": round(n_e, 1), "force_true_n": round(n_t, 1),
            "force_cos": None if cos is None else round(cos, 2),
            "link": c.get("link"), "link_true": corr.get("link_name"),
            "s": c.get("s"), "query": ev.get("query")}


def _link_gap(r: dict[str, Any]) -> int:
    """How many links apart the estimated and the pushed link are (0: same or unknown)."""
    a, b = r["link"], r["link_true"]
    if not a or not b or a == b:
        return 0
    try:
        return abs(int(str(a).rsplit("link", 1)[1]) - int(str(b).rsplit("link", 1)[1]))
    except (IndexError, ValueError):
        return 99  # names that do not compare: count it as wrong


def _estimate_off(r: dict[str, Any]) -> list[str]:
    why = []
    if _link_gap(r) > 1:
        why.append(f"link {r['link']} (pushed {r['link_true']})")
    if r["force_cos"] is not None and r["force_cos"] < FORCE_COS:
        why.append(f"force direction off (cos {r['force_cos']:.2f})")
    if r["force_true_n"] > 1e-6 and abs(r["force_est_n"] - r["force_true_n"]) > \
            FORCE_REL * r["force_true_n"]:
        why.append(f"force {r['force_est_n']:.0f} N (applied {r['force_true_n']:.0f} N)")
    return why


def _param_off(ev: dict[str, Any], corr: dict[str, Any], jp: JudgeParams,
               names: list[str]) -> str:
    """The right operator with a wrong parameter is the model's miss, not the adaptation's."""
    p = ev.get("params") or {}
    if corr["operator"] == "slow" and p.get("speed_scale") is not None:
        got, want = float(p["speed_scale"]), float(corr["speed_scale"])
        if abs(got - want) > jp.slow_tol:
            return f"committed Slow at ratio {got:.2f}, the person wanted {want:.2f}"
    if corr["operator"] == "switch" and corr.get("target") and p.get("target") is not None:
        got = p["target"]
        if isinstance(got, int) and 0 <= got < len(names):
            got = names[got]  # the event names a component by its index in the task
        if str(got) != str(corr["target"]):
            return f"committed Switch to {got}, the person wanted {corr['target']}"
    return ""


def _did(sim: dict[str, Any], log: Log, t0: float, t_off: float) -> str:
    """What the robot's log shows after time t0, whatever was (or was not) committed."""
    a, b = log.at(t0), log.at(t0 + 1.0)
    ks = np.arange(a, max(a + 1, b))
    parts = []
    if np.any(log.col("hold")[ks] > 0.5):
        parts.append("held")
    parts.append(f"speed scale {float(log.col('speed')[b]):.2f} at +1 s")
    seg_col = log.col("segment")
    seg = int(seg_col[a])
    kk = np.arange(a, log.at(max(t0, t_off) + 3.0))
    kk = kk[seg_col[kk] == seg]
    nom = nominal_at(sim, seg, log.col("sigma")[kk]) if kk.size else None
    if nom is not None:
        dev = float(np.max(np.linalg.norm(log.vec("xdes")[kk] - nom, axis=1)))
        parts.append(f"path moved {100 * dev:.1f} cm from nominal")
    g0, g1 = int(log.col("goal")[a]), int(log.col("goal")[min(b, log.t.size - 1)])
    if g0 != g1:
        parts.append(f"goal {g0} -> {g1}")
    return ", ".join(parts)


def explain(sim: dict[str, Any], log: Log, events: list[dict[str, Any]],
            contacts: list[dict[str, Any]], res: dict[str, Any],
            params: JudgeParams | None = None) -> dict[int, dict[str, Any]]:
    """Per correction index: `read` (dict or None), `did` (text), `miss` (None, `estimate`,
    `model`, `adaptation` or `not performed`) and `why` (text)."""
    jp = params or JudgeParams()
    by_idx = {int(c["index"]): c for c in sim["corrections"]}
    names = [str(c.get("name")) for c in sim["task"]["components"]]
    out: dict[int, dict[str, Any]] = {}
    for r in res["corrections"]:
        corr = by_idx.get(int(r["index"]))
        if corr is None or r["t_on"] is None:
            out[r["index"]] = {"read": None, "did": "-", "miss": "not performed",
                               "why": "the run ended before the person made it"}
            continue
        ev = _decision(events, corr, jp)
        t_on, t_off = float(r["t_on"]), float(r["t_off"])
        if ev is None:
            seen = [c for c in contacts
                    if t_on - jp.match_before_s <= float(c["stamp"]) <= t_off + jp.match_after_s]
            out[r["index"]] = {
                "read": None, "did": _did(sim, log, t_on, t_off),
                "miss": "model" if seen else "estimate",
                "why": (f"{len(seen)} contact estimates but no decision" if seen else
                        "no contact reported during the push")}
            continue
        read = _read(ev, log, corr)
        did = _did(sim, log, float(ev["stamp"]), t_off)
        off = _estimate_off(read)
        if r["success"]:
            miss, why = None, "committed right and adapted"
        elif r["correct"]:
            bad = _param_off(ev, corr, jp, names)
            miss = "model" if bad else "adaptation"
            why = bad or "committed right; the executed motion missed the criterion"
        elif off:
            miss, why = "estimate", "; ".join(off)
        else:
            miss = "model"
            why = ("abstained (uncertain) on a good estimate" if ev["phase"] == "uncertain"
                   else f"read {ev['operator']} from a good estimate")
            if _link_gap(read) == 1:
                # Neighbouring links meet at a joint: a push near it is ambiguous, so a link
                # off by one is reported, not charged to the estimate.
                why += f" (link off by one: {read['link']}, pushed {read['link_true']})"
        out[r["index"]] = {"read": read, "did": did, "miss": miss, "why": why}
    return out
