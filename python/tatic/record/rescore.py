"""Re-read the pushes of recorded closed-loop runs with another engine or model.

`tatic demo --seeds N` keeps, per run, the recording (`demo.mcap`: every state message the
daemon saw) and the scripted corrections (`sim.json`: when each push happened and what the
person meant). Replaying a recording through the daemon's pipeline with another model gives
that model's reading of the very same pushes, offline, in seconds rather than a closed loop's
minutes; the recorded engine's own reading comes from the recording's intent events, so the
two are paired push by push.

What it measures is the commit: which operator each push is read as, scored as the closed
loop's judge scores it (`tatic.daemon.judge.decision_for`). It does not measure adaptation:
the robot's motion in the recording is the recorded engine's, so what the other model would
have made the robot do (and how the person would have reacted) is not in it. Simulated:
the recordings are of tatic sim and the benchmark's person.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tatic.daemon.closed_loop import wilson
from tatic.daemon.judge import JudgeParams, decision_for, revision_counts, revisions_of
from tatic.errors import TaticError
from tatic.taxonomy import OPERATORS

NOT_SCORED = "the robot's motion in a recording is the recorded engine's"


def run_dirs(paths: list[str]) -> list[Path]:
    """Each path: a run directory (demo.mcap + sim.json), a closed-loop evaluation's output
    (its seed-*/ runs) or a demo.mcap."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_file() and p.suffix == ".mcap":
            p = p.parent
        if (p / "demo.mcap").is_file():
            out.append(p)
            continue
        runs = sorted(d for d in p.glob("seed-*") if (d / "demo.mcap").is_file())
        if not runs:
            raise TaticError(f"{p}: no demo.mcap here or in its seed-*/ runs")
        out += runs
    for d in out:
        if not (d / "sim.json").is_file():
            raise TaticError(f"{d}: no sim.json beside demo.mcap (not a tatic demo run)")
    return out


def _read(ev: dict[str, Any] | None) -> str:
    if ev is None:
        return "none"
    return str(ev["operator"]) if ev["phase"] == "commit" else "uncertain"


def _final(ev: dict[str, Any] | None, events: list[dict[str, Any]]) -> str:
    """The decision a push ended with: its commit's last revision, as the judge reads it."""
    if ev is None or ev["phase"] != "commit":
        return _read(ev)
    revs = revisions_of(ev, events)
    return str(revs[-1]["operator"]) if revs else str(ev["operator"])


def rescore(paths: list[str], config: str | None = None, engine: str | None = None,
            model: str | None = None) -> dict[str, Any]:
    from tatic.record.replay import replay

    jp = JudgeParams()
    rows: list[dict[str, Any]] = []
    model_id = recorded_id = None
    for d in run_dirs(paths):
        sim = json.loads((d / "sim.json").read_text())
        r = replay(d / "demo.mcap", config, engine, model)
        model_id = r.model_id
        summ = d / "summary.json"  # the demo's report names the engine it ran
        recorded_id = (json.loads(summ.read_text()).get("model_id") if summ.is_file()
                       else None) or recorded_id
        for corr in sim["corrections"]:
            new = decision_for(corr, r.replayed, jp)
            old = decision_for(corr, r.recorded, jp)
            rows.append({"run": d.name, "index": corr["index"], "intended": corr["operator"],
                         "recorded": _read(old), "replayed": _read(new),
                         "replayed_final": _final(new, r.replayed)})
    n = len(rows)
    if n == 0:
        raise TaticError("no scripted corrections in these runs")
    k_new = sum(r["replayed"] == r["intended"] for r in rows)
    k_old = sum(r["recorded"] == r["intended"] for r in rows)
    k_fin = sum(r["replayed_final"] == r["intended"] for r in rows)
    per_op = {}
    for op in OPERATORS:
        rs = [r for r in rows if r["intended"] == op]
        if rs:
            per_op[op] = {"n": len(rs),
                          "replayed": sum(r["replayed"] == op for r in rs),
                          "recorded": sum(r["recorded"] == op for r in rs),
                          "replayed_as": {o: sum(r["replayed"] == o for r in rs)
                                          for o in sorted({r["replayed"] for r in rs})}}
    return {
        "schema": "tatic.rescore/1", "simulated": True, "runs": len({r["run"] for r in rows}),
        "corrections": n, "model_id": model_id, "recorded_engine": recorded_id,
        "commit_accuracy": {"value": k_new / n, "ci95": wilson(k_new, n), "k": k_new},
        "recorded_commit_accuracy": {"value": k_old / n, "ci95": wilson(k_old, n), "k": k_old},
        # With a daemon config whose [revise] rule is on: the decision each push ended with,
        # and how often a revision fixed a wrong commit or broke a right one (paired).
        "final_accuracy": {"value": k_fin / n, "ci95": wilson(k_fin, n), "k": k_fin},
        "revisions": revision_counts([
            {"revised": r["replayed_final"] != r["replayed"], "final": r["replayed_final"],
             "correct": r["replayed"] == r["intended"], "intended": r["intended"]}
            for r in rows]),
        # Paired over the same pushes: where only one of the two reads them right.
        "only_replayed_right": sum(r["replayed"] == r["intended"] != r["recorded"]
                                   for r in rows),
        "only_recorded_right": sum(r["recorded"] == r["intended"] != r["replayed"]
                                   for r in rows),
        "per_operator": per_op, "rows": rows,
        "note": "commit accuracy on the recorded pushes (offline); adaptation is not scored: "
                + NOT_SCORED,
    }


def markdown(res: dict[str, Any]) -> str:
    a, b = res["commit_accuracy"], res["recorded_commit_accuracy"]
    n = res["corrections"]
    lines = [
        f"Re-read of {n} recorded pushes ({res['runs']} closed-loop runs; simulated) by "
        f"`{res['model_id']}`, beside the recording's own engine (`{res['recorded_engine']}`). "
        f"Commit accuracy only: {NOT_SCORED}.",
        "",
        "| | commit accuracy | 95 % Wilson |",
        "|---|---|---|",
        f"| replayed (`{res['model_id']}`) | {a['value']:.3f} ({a['k']}/{n}) "
        f"| [{a['ci95'][0]:.3f}, {a['ci95'][1]:.3f}] |",
        f"| recorded (`{res['recorded_engine']}`) | {b['value']:.3f} ({b['k']}/{n}) "
        f"| [{b['ci95'][0]:.3f}, {b['ci95'][1]:.3f}] |",
        "",
        f"Replayed, the decision each push ended with (after revisions): "
        f"{res['final_accuracy']['value']:.3f} ({res['final_accuracy']['k']}/{n}); "
        f"{res['revisions']['n']} revised, {res['revisions']['fixed']} fixed a wrong commit, "
        f"{res['revisions']['broke']} broke a right one.",
        "",
        f"Paired: {res['only_replayed_right']} pushes read right only by the replayed engine, "
        f"{res['only_recorded_right']} only by the recorded one.",
        "",
        "| intended | n | replayed right | recorded right | replayed read as |",
        "|---|---|---|---|---|",
    ]
    for op, r in res["per_operator"].items():
        as_ = ", ".join(f"{o} {c}" for o, c in r["replayed_as"].items())
        lines.append(f"| {op} | {r['n']} | {r['replayed']} | {r['recorded']} | {as_} |")
    return "\n".join(lines) + "\n"
