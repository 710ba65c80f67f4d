"""Closed-loop scoring: what the intent stream said and what the robot actually did.

Inputs are records, not the script's claims: the intent events as received over Zenoh, the
simulated robot's executed trajectory (1 kHz log), and per scripted correction only *when*
the person pushed and what they meant (operator, direction, speed ratio, target), which is
the ground truth a result is compared with. A correction succeeds when the contact episode it
caused was committed to the intended operator *and* the executed motion shows the adaptation:

- Guide: the path the robot executes (its own reference, which a push cannot bend: only a
  new path command can) is displaced from the segment's nominal by >= `guide_min_m`, in a
  direction within 45 deg of the intended one;
- Yield: from `yield_settle_s` after the commit to the end of that segment, every control
  point (hand, wrist, forearm; body radius subtracted) stays >= R_hw + r from O_hw, r being the
  committed safety radius;
- Slow: the speed scale the robot executes, 1 s after the commit, is within 15 % of the
  intended ratio;
- Stop: the reference speed is zero within 100 ms of the commit, the hand is below 5 mm/s
  300 ms after the push is released, and a `resume` event follows after which it moves again;
- Switch: at onset the robot had not committed (heading to the neutral waypoint), and the
  segment that follows the commit ends within 3 cm (horizontally) of the intended component.
A robot that ignores commands still moves compliantly under a push; none of these criteria can
be met by that motion alone (each reads the robot's executed reference path, its pose after
the push was released, or its own speed scale).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class JudgeParams:
    match_before_s: float = 0.05  # a contact episode belongs to a correction if it started
    match_after_s: float = 0.3  # between t_on - before and t_off + after
    guide_min_m: float = 0.01
    guide_cos: float = 0.707
    yield_settle_s: float = 0.5
    yield_tol_m: float = 0.005
    slow_tol: float = 0.15  # absolute, in speed-ratio units (the intent-model issue's bound)
    stop_ref_s: float = 0.1
    stop_hand_s: float = 0.3
    stop_hand_mps: float = 0.005
    switch_tol_m: float = 0.03


class Log:
    """Column access to the sim's 1 kHz log."""

    def __init__(self, rows: Array, columns: list[str]) -> None:
        self.r = rows.astype(np.float64)
        self.c = {n: i for i, n in enumerate(columns)}
        self.t = self.r[:, self.c["t"]]

    def col(self, name: str) -> Array:
        return self.r[:, self.c[name]]

    def vec(self, prefix: str) -> Array:
        return self.r[:, [self.c[f"{prefix}_{a}"] for a in "xyz"]]

    def at(self, t: float) -> int:
        return int(min(np.searchsorted(self.t, t), self.t.size - 1))


def _first(events: list[dict[str, Any]], phase: str, after: float) -> dict[str, Any] | None:
    for e in events:
        if e["phase"] == phase and e["stamp"] >= after:
            return e
    return None


def nominal_at(sim: dict[str, Any], seg: int, sigma: Array) -> Array | None:
    p = sim["first_paths"].get(str(seg))
    if p is None:
        return None
    p = np.asarray(p, float)
    sg = np.asarray(sim["first_sigma"][str(seg)], float)
    return np.stack([np.interp(sigma, sg, p[:, i]) for i in range(3)], axis=-1)


def decision_for(corr: dict[str, Any], decisions: list[dict[str, Any]],
                 jp: JudgeParams | None = None) -> dict[str, Any] | None:
    """The decision event (commit or uncertain) of the contact episode a scripted correction
    caused: the first whose episode started between t_on - match_before_s and
    t_off + match_after_s."""
    jp = jp or JudgeParams()
    t_on = float(corr["t_on"])
    t_off = float(corr.get("t_off", t_on))
    return next((e for e in decisions
                 if e["phase"] in ("commit", "uncertain")
                 and t_on - jp.match_before_s <= float(e.get("onset_stamp", e["stamp"]))
                 <= t_off + jp.match_after_s), None)


def _adapted(op: str, ev: dict[str, Any], corr: dict[str, Any], sim: dict[str, Any],
             log: Log, events: list[dict[str, Any]], jp: JudgeParams,
             det: dict[str, Any]) -> bool:
    """Whether the arm did what the person meant after decision event `ev` (a commit, or the
    revision a push ended with), with what was measured in `det`."""
    t_on = float(corr["t_on"])
    t_off = float(corr.get("t_off", t_on))
    hw = sim["task"]["hw"]
    o_hw, r_hw = np.asarray(hw["centre"], float), float(hw["radius"])
    comps = {c["name"]: np.asarray(c["position"], float) for c in sim["task"]["components"]}
    radii = [cp["radius"] for cp in sim["control_points"]]
    ee = log.vec("ee")
    vref = log.vec("vref")
    seg_col = log.col("segment")
    adapted = False
    tc = float(ev["stamp"])
    k_c = log.at(tc)
    seg = int(seg_col[k_c])
    seg_end = log.t[np.flatnonzero(seg_col == seg)[-1]]
    if op == "guide":
        a, b = log.at(tc), log.at(min(t_off + 3.0, seg_end))
        ks = np.arange(a, max(a + 1, b))
        ks = ks[seg_col[ks] == seg]
        nom = nominal_at(sim, seg, log.col("sigma")[ks]) if ks.size else None
        if nom is not None:
            dev = log.vec("xdes")[ks] - nom
            d = np.asarray(corr["direction"], float)
            j = int(np.argmax(dev @ d))
            mag = float(np.linalg.norm(dev[j]))
            cos = float(dev[j] @ d / max(mag, 1e-12))
            det.update(displacement_m=round(mag, 4), cos_to_intended=round(cos, 3))
            adapted = mag >= jp.guide_min_m and cos >= jp.guide_cos
    elif op == "yield":
        r = ev["params"].get("safety_radius") or 0.0
        a = log.at(tc + jp.yield_settle_s)
        ks = np.arange(a, log.at(seg_end) + 1)
        pts = np.stack([log.vec(f"cp{i}")[ks] for i in range(len(radii))], axis=1)
        clear = np.linalg.norm(pts - o_hw, axis=2) - np.asarray(radii)[None, :]
        need = r_hw + float(r)
        det.update(min_clearance_m=round(float(clear.min()), 4),
                   required_m=round(need, 4))
        adapted = bool(ks.size) and float(clear.min()) >= need - jp.yield_tol_m
    elif op == "slow":
        k = log.at(tc + 1.0)
        ratio = float(log.col("speed")[k])
        want = float(corr["speed_scale"])
        det.update(executed_ratio=round(ratio, 3), intended_ratio=round(want, 3))
        adapted = abs(ratio - want) <= jp.slow_tol
    elif op == "stop":
        ks = np.arange(k_c, log.at(tc + 1.0))
        v = np.linalg.norm(vref[ks], axis=1)
        still = np.flatnonzero(v < 1e-3)
        t_zero = float(log.t[ks[still[0]]] - tc) if still.size else None
        kh = log.at(t_off + jp.stop_hand_s)
        hand = float(np.linalg.norm(ee[kh] - ee[kh - 20]) / (log.t[kh] - log.t[kh - 20]))
        res_ev = _first(events, "resume", t_off)
        moved_after = False
        if res_ev is not None:
            kr = np.arange(log.at(float(res_ev["stamp"])),
                           log.at(float(res_ev["stamp"]) + 1.0))
            moved_after = bool(np.any(np.linalg.norm(vref[kr], axis=1) > 0.005))
        det.update(ref_zero_after_s=t_zero, hand_speed_mps=round(hand, 5),
                   resumed=res_ev is not None, moved_after_resume=moved_after,
                   taps=len(corr.get("taps", [])), tap_attempts=corr.get("attempts"))
        adapted = (t_zero is not None and t_zero <= jp.stop_ref_s
                   and hand < jp.stop_hand_mps and moved_after)
    elif op == "switch":
        k_on = log.at(t_on)
        uncommitted = int(log.col("goal")[k_on]) == -1
        target = comps.get(corr.get("target") or "")
        arr = log.col("arrivals")
        n0 = arr[k_c]
        done = np.flatnonzero(arr > n0)
        if target is not None and done.size:
            end = ee[done[0]]
            dist = float(np.linalg.norm((end - target)[:2]))
        else:
            dist = float("inf")
        det.update(uncommitted_at_onset=uncommitted, end_to_target_m=round(dist, 4),
                   target=corr.get("target"), committed_target=ev["params"]["target"])
        adapted = uncommitted and dist <= jp.switch_tol_m
    return bool(adapted)


def revisions_of(ev: dict[str, Any], events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The revise events of decision `ev`'s contact episode, in order (the last one is the
    decision the push ended with)."""
    return [e for e in events if e["phase"] == "revise"
            and e.get("onset_stamp") == ev.get("onset_stamp")]


def revision_counts(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Of judged corrections: how many were revised, and how many revisions fixed a wrong
    commit or broke a right one."""
    rev = [r for r in rows if r.get("revised")]

    def count(rs: list[dict[str, Any]]) -> dict[str, int]:
        return {"n": len(rs),
                "fixed": sum(not r["correct"] and r.get("final") == r["intended"] for r in rs),
                "broke": sum(r["correct"] and r.get("final") != r["intended"] for r in rs)}
    out: dict[str, Any] = count(rev)
    reasons = sorted({r["revised_by"] for r in rev if r.get("revised_by")})
    if reasons:  # what moved them (events of daemons before 18 Dec 2026 do not say)
        out["by_reason"] = {k: count([r for r in rev if r.get("revised_by") == k])
                            for k in reasons}
    return out


def judge(sim: dict[str, Any], log: Log, events: list[dict[str, Any]],
          params: JudgeParams | None = None) -> dict[str, Any]:
    jp = params or JudgeParams()
    decisions = [e for e in events if e["phase"] in ("commit", "uncertain")]
    out = []
    for corr in sim["corrections"]:
        t_on = float(corr["t_on"])
        t_off = float(corr.get("t_off", t_on))
        op = corr["operator"]
        ev = decision_for(corr, decisions, jp)
        res: dict[str, Any] = {"index": corr["index"], "intended": op, "t_on": t_on,
                               "t_off": t_off, "committed": None, "phase": None,
                               "correct": False, "adapted": False, "detail": {}}
        revs: list[dict[str, Any]] = []
        if ev is not None:
            res["committed"] = ev["operator"]
            res["phase"] = ev["phase"]
            res["latency_s"] = float(ev["stamp"]) - t_on
            res["correct"] = ev["phase"] == "commit" and ev["operator"] == op
            # Scored on the commit; the decision the push ended with is reported beside it.
            revs = revisions_of(ev, events)
            res["final"] = revs[-1]["operator"] if revs else ev["operator"]
            res["revised"] = bool(revs)
            if revs:  # "posterior" or "push_on" (older daemons did not say)
                res["revised_by"] = revs[-1].get("reason")
        if "insisted_at" in corr:  # the person pushed on against a wrong answer
            res["insisted"] = True
        det = res["detail"]
        if res["correct"]:
            res["adapted"] = _adapted(op, ev, corr, sim, log, events, jp, det)
        # The decision the push ended with, scored the same way: a revision that fixed a wrong
        # commit succeeds if the arm then did what was meant (a Stop revised from a Slow that
        # holds in time); one that broke a right commit fails.
        if not res.get("revised"):
            res["final_success"] = bool(res["correct"] and res["adapted"])
        elif res["final"] == op and not res["correct"]:
            det["scored_on"] = "revise"
            res["final_success"] = _adapted(op, revs[-1], corr, sim, log, events, jp, det)
        else:
            res["final_success"] = bool(res["final"] == op and res["adapted"])
        res["success"] = bool(res["correct"] and res["adapted"])
        out.append(res)
    # Corrections the person never got to make (the run ended first) count as failures.
    done = {r["index"] for r in out}
    for i, op in enumerate(sim.get("scripted", [])):
        if i not in done:
            out.append({"index": i, "intended": op, "t_on": None, "t_off": None,
                        "committed": None, "phase": None, "correct": False, "adapted": False,
                        "success": False, "detail": {"performed": False}})
    taps = [tuple(tp) for c in sim["corrections"] + sim.get("recoveries", [])
            for tp in c.get("taps", [])]
    n = len(out)
    lat = [r["latency_s"] for r in out if r.get("latency_s") is not None and r["correct"]]
    return {
        "corrections": out,
        "success_rate": (sum(r["success"] for r in out) / n) if n else None,
        "commit_accuracy": (sum(r["correct"] for r in out) / n) if n else None,
        "final_accuracy": (sum(r.get("final") == r["intended"] for r in out) / n) if n else None,
        "final_success_rate": (sum(bool(r.get("final_success")) for r in out) / n) if n
        else None,
        "revisions": revision_counts(out),
        "onset_to_commit_ms": None if not lat else {
            "p50": round(1e3 * float(np.percentile(lat, 50)), 1),
            "p95": round(1e3 * float(np.percentile(lat, 95)), 1), "n": len(lat)},
        # A resume is false unless the person was tapping just before it (a scripted Stop's
        # taps, or taps to restart an arm that held although nobody asked it to stop).
        "false_resumes": sum(1 for e in events if e["phase"] == "resume"
                             and not any(a - 0.05 <= e["stamp"] <= b + 0.6 for a, b in taps)),
        "recoveries": len(sim.get("recoveries", [])),
    }
