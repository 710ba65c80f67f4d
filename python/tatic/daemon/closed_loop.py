"""`tatic demo --seeds N`: the closed-loop evaluation, many demos pooled into one figure.

Each seed is one full `tatic demo` (the daemon and `tatic sim` as processes on loopback, the
scenario's script performed by the person that seed draws, the same judge); the corrections
of all runs are pooled: success (committed right and adapted within the judge's tolerance),
commit accuracy and per-operator accuracy, each with a 95 % Wilson interval, the intended x
committed confusion, and onset-to-commit latency. Seeds are run one after another, so the
figure is the same on a loaded machine (lockstep). Simulated data: the report says so.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from tatic.daemon.judge import revision_counts
from tatic.taxonomy import OPERATORS

Z95 = 1.959963984540054


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion (exact at k = 0 and k = n too,
    where the normal interval collapses to a point)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def _rate(k: int, n: int) -> dict[str, Any]:
    lo, hi = wilson(k, n)
    return {"k": k, "n": n, "rate": (k / n) if n else None, "ci95": [lo, hi]}


def pool(summaries: list[dict[str, Any]]) -> dict[str, Any]:
    """The pooled figures of several demo summaries (`summary.json`)."""
    rows = [r for s in summaries for r in s["corrections"]]
    n = len(rows)
    conf = {a: {b: 0 for b in (*OPERATORS, "none")} for a in OPERATORS}
    for r in rows:
        if r["intended"] in conf:
            conf[r["intended"]][r.get("committed") or "none"] += 1
    per_op = {}
    for op in OPERATORS:
        sub = [r for r in rows if r["intended"] == op]
        per_op[op] = {"commit": _rate(sum(r["correct"] for r in sub), len(sub)),
                      "success": _rate(sum(r["success"] for r in sub), len(sub))}
    lat = sorted(1000.0 * r["latency_s"] for r in rows
                 if r.get("latency_s") is not None and r["correct"])

    def pct(q: float) -> float | None:
        return None if not lat else lat[min(len(lat) - 1, int(round(q * (len(lat) - 1))))]

    return {
        "runs": len(summaries), "corrections": n,
        "success": _rate(sum(r["success"] for r in rows), n),
        "commit_accuracy": _rate(sum(r["correct"] for r in rows), n),
        "final_accuracy": _rate(sum(r.get("final") == r["intended"] for r in rows), n),
        # Success of the decision each push ended with (after a revision): a Stop revised from
        # a Slow succeeds if the arm then held in time. `success` stays scored on the commit.
        "final_success": _rate(sum(bool(r.get("final_success", r["success"])) for r in rows),
                               n),
        "revisions": revision_counts(rows),
        "not_performed": sum(not (r.get("detail") or {}).get("performed", True) for r in rows),
        "per_operator": per_op, "confusion": conf,
        "onset_to_commit_ms": {"p50": pct(0.5), "p95": pct(0.95), "n": len(lat)},
        "per_seed": [{"seed": s.get("seed"), "success_rate": s["success_rate"],
                      "commit_accuracy": s["commit_accuracy"]} for s in summaries],
    }


def markdown(res: dict[str, Any]) -> str:
    def ci(x: dict[str, Any]) -> str:
        if x["rate"] is None:
            return "-"
        return f"{x['rate']:.3f} [{x['ci95'][0]:.3f}, {x['ci95'][1]:.3f}] ({x['k']}/{x['n']})"

    lines = [f"Closed loop, simulated (tatic sim's MuJoCo Panda and the benchmark's person): "
             f"{res['runs']} runs of `{res['scenario']}`, seeds {res['seeds'][0]}-"
             f"{res['seeds'][-1]}, engine `{res['engine']}` ({res['model_id']}). 95 % Wilson "
             "intervals.", "",
             "| measure | value |", "|---|---|",
             f"| success (committed right and adapted) | {ci(res['success'])} |",
             f"| commit accuracy | {ci(res['commit_accuracy'])} |",
             f"| final decision accuracy | {ci(res['final_accuracy'])} |",
             f"| success of the final decision (after revisions) | "
             f"{ci(res['final_success'])} |",
             f"| revisions: fixed a wrong commit / broke a right one / all | "
             f"{res['revisions']['fixed']} / {res['revisions']['broke']} / "
             f"{res['revisions']['n']} |",
             *[f"| ... by the {k} rule: fixed / broke / all | {v['fixed']} / {v['broke']} / "
               f"{v['n']} |" for k, v in res["revisions"].get("by_reason", {}).items()],
             f"| corrections never performed (run ended) | {res['not_performed']} |"]
    lat = res["onset_to_commit_ms"]
    if lat["p50"] is not None:
        lines.append(f"| onset to commit p50 / p95 (ms, right commits) | {lat['p50']:.0f} / "
                     f"{lat['p95']:.0f} |")
    lines += ["", "| intended | commit accuracy | success | " + " | ".join(
        (*OPERATORS, "none")) + " |", "|---|---|---|" + "---|" * (len(OPERATORS) + 1)]
    for op in OPERATORS:
        p = res["per_operator"][op]
        lines.append(f"| {op} | {ci(p['commit'])} | {ci(p['success'])} | " + " | ".join(
            str(res["confusion"][op][b]) for b in (*OPERATORS, "none")) + " |")
    return "\n".join(lines) + "\n"


def _provenance(scenario: str | None, engine: str, model: str | None, robot: str,
                seed: int, config: str | None = None) -> dict[str, Any]:
    """What one run of the evaluation was made by: a resumed evaluation reuses a run only
    if all of it matches (another commit, engine, model or scenario is another figure)."""
    import tatic
    from tatic.provenance import git_commit

    g = git_commit()
    # The daemon config by content: the same path edited between runs is another figure.
    cfg = (hashlib.sha256(Path(config).read_bytes()).hexdigest()[:16] if config else None)
    return {"seed": seed, "config": cfg,
            "scenario": str(Path(scenario).resolve()) if scenario else None,
            "engine": engine, "model": str(Path(model).resolve()) if model else None,
            "robot": robot, "tatic": getattr(tatic, "__version__", None),
            "commit": g.get("commit") if g else None, "dirty": g.get("dirty") if g else None}


def _reusable(d: Path, prov: dict[str, Any]) -> bool:
    try:
        old = json.loads((d / "run.json").read_text())
        json.loads((d / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    # A checkout with uncommitted changes never vouches for an earlier run (an installed
    # copy has no commit: its version names it).
    return bool(old == prov and not prov["dirty"])


def run(first_seed: int, n_seeds: int, out: str, scenario: str | None = None,
        engine: str = "model", model: str | None = None, robot: str = "sim",
        resume: bool = False, config: str | None = None) -> int:
    """Run `n_seeds` demos (seeds first_seed ...), each in OUT/seed-S, then pool them into
    OUT/closed_loop.{json,md}. A run that fails is reported and stops the evaluation (a
    closed-loop figure with runs silently missing would be wrong). `resume`: a seed whose
    run in OUT was made by the same commit (clean checkout), engine, model, scenario, robot
    and daemon config (`config`, by content) is reused, so an interrupted evaluation goes on
    where it stopped."""
    from tatic.daemon.demo import demo

    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    seeds = list(range(first_seed, first_seed + n_seeds))
    summaries: list[dict[str, Any]] = []
    t0 = time.monotonic()
    reused = 0
    for i, s in enumerate(seeds):
        d = root / f"seed-{s}"
        prov = _provenance(scenario, engine, model, robot, s, config)
        again = resume and _reusable(d, prov)
        if again:
            reused += 1
        else:
            code = demo(scenario, s, str(d), quiet=True, engine=engine, model=model,
                        robot=robot, config=config)
            if code != 0:
                print(f"tatic demo --seeds: seed {s} failed (exit {code}); see {d}",
                      file=sys.stderr)
                return code
            (d / "run.json").write_text(json.dumps(prov, indent=1))
        summ = json.loads((d / "summary.json").read_text())
        summ["seed"] = s
        summaries.append(summ)
        ok = sum(r["success"] for x in summaries for r in x["corrections"])
        tot = sum(len(x["corrections"]) for x in summaries)
        el = time.monotonic() - t0
        ran = i + 1 - reused
        left = el / ran * (len(seeds) - i - 1) if ran else 0.0
        print(f"tatic demo --seeds: {i + 1}/{len(seeds)} seed {s}{' (reused)' if again else ''}"
              f": success {summ['success_rate']:.2f}; pooled {ok}/{tot}; {el:.0f} s, about "
              f"{left:.0f} s left", file=sys.stderr, flush=True)
    res = pool(summaries)
    res.update(scenario=scenario or "the shipped scenario", seeds=seeds, engine=engine,
               daemon_config=str(Path(config).resolve()) if config else None,
               reused_runs=reused,
               model_id=summaries[0].get("model_id") if summaries else None,
               wall_s=round(time.monotonic() - t0, 1),
               note="simulated: tatic sim's MuJoCo Panda, the benchmark's simulated person")
    (root / "closed_loop.json").write_text(json.dumps(res, indent=1))
    text = markdown(res)
    (root / "closed_loop.md").write_text(text)
    print(text)
    return 0
