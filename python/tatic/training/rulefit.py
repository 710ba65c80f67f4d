"""Fit the rule engine's thresholds on what the daemon measures: estimated features.

    python -m tatic.training.rulefit --data DIR [--test DIR ...] [--out rules.toml]

The daemon's rule engine reads tatic_core's estimates through the pipeline (force, contact
point, link, the frame, d_hw, a_esc, a0, a1, q), not the ground truth the benchmark audit's
rule probe uses. So its thresholds are fitted here on the same streams the daemon sees: each
episode's detected contact segments (`tatic.training.data.contact_sequence`), the engine
stepped on every semantic step, the daemon's commit rule, one decision per episode, scored
as `tatic evaluate` scores a model (misses, early commits and abstentions are errors).
Coordinate descent over a grid per threshold, from the shipped values, two sweeps; the
episode macro-F1 on DATA (whole) is the objective. Simulated data only.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from tatic import config as tconfig
from tatic.errors import run_main
from tatic.features.online import FeatureStep
from tatic.intent.rules import RuleConfig, RuleEngine
from tatic.training.data import Table, contact_sequence
from tatic.training.evaluate import Streamed, decide, macro_f1

GRID: dict[str, tuple[float, ...]] = {
    "min_force": (4.0, 5.0, 6.0, 8.0),
    "oppose_cos": (0.3, 0.45, 0.6, 0.75),
    "stop_force": tuple(float(x) for x in range(10, 31, 2)),
    "near_hw": (0.0, 0.05, 0.1, 0.15, 0.22, 0.3),
    "escape_cos": (0.0, 0.15, 0.3, 0.45, 0.6),
    "goal_cos": (0.2, 0.3, 0.45, 0.6, 0.75),
    "goal_gap": (0.0, 0.15, 0.3, 0.45),
    "oppose_wait_steps": (0.0, 6.0, 12.0, 20.0),
}


def _stream(tab: Table, rules: RuleConfig) -> tuple[list[Streamed], RuleEngine]:
    eng = RuleEngine(rules)
    idx = {n: k for k, n in enumerate(tab.names)}
    order = np.array([idx[n] for n in eng.spec.all_names])
    out = []
    for i in range(len(tab)):
        segs, hit = contact_sequence(tab, i, eng.spec.release_steps)
        base = int(tab.start[i])
        outs = []
        for a, b in segs:
            eng.reset()
            logits = []
            for r in range(base + a, base + b):
                x = tab.x_all[r][order]
                o = eng.step(FeatureStep(x=x, E=tab.E[r], q=0, x_all=x))
                logits.append(np.log(np.maximum(o.probs, 1e-12)))
            outs.append({"op": np.array(logits)})
        h = -1 if hit is None else segs.index((hit.start_step, hit.rows.stop - base))
        out.append(Streamed(i, segs, outs, h))
    return out, eng


def score(tab: Table, rules: RuleConfig) -> tuple[float, np.ndarray]:
    streams, eng = _stream(tab, rules)
    decs = [decide(tab, s, 1.0, eng.decision, eng.spec.semantic_stride) for s in streams]
    pred = np.array([d.pred for d in decs])
    return macro_f1(pred, tab.op), pred


def fit(tab: Table, start: RuleConfig | None = None, sweeps: int = 2,
        log: Any = None) -> tuple[RuleConfig, float]:
    cur = start or RuleConfig()
    best, _ = score(tab, cur)
    for sweep in range(sweeps):
        for name, grid in GRID.items():
            for v in grid:
                cand = replace(cur, **{name: int(v) if name == "oppose_wait_steps" else v})
                f1, _ = score(tab, cand)
                if f1 > best + 1e-9:
                    best, cur = f1, cand
            if log:
                log(f"  sweep {sweep + 1} {name} = {getattr(cur, name)}: {best:.3f}")
    return cur, best


def toml(rules: RuleConfig, note: str) -> str:
    lines = [f"# {note}", "[rule]"]
    for k, v in asdict(rules).items():
        lines.append(f"{k} = {v}")
    return "\n".join(lines) + "\n"


def shipped_rules() -> RuleConfig:
    """The [rule] table the daemon ships (its configs/daemon.toml), read as a file: the
    training layer does not import the daemon."""
    import tatic

    path = Path(tatic.__file__).resolve().parent / "daemon" / "configs" / "daemon.toml"
    return tconfig.from_dict(RuleConfig, tconfig.load_toml(path).get("rule", {}), "rule")


def main(argv: list[str] | None = None) -> int:
    from tatic.features.spec import FeatureSpec
    from tatic.training.cli import _est_config
    from tatic.training.data import load_table

    p = argparse.ArgumentParser(prog="python -m tatic.training.rulefit", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True, type=Path, help="dataset fitted on (whole)")
    p.add_argument("--test", action="append", default=[], type=Path,
                   help="dataset scored with the fitted thresholds (repeat)")
    p.add_argument("--out", type=Path, help="write the [rule] table here")
    p.add_argument("--estimator-config")
    a = p.parse_args(argv)
    est = _est_config(a.estimator_config)
    spec = FeatureSpec()

    def log(m: str) -> None:
        print(m, file=sys.stderr, flush=True)

    shipped = shipped_rules()
    tab = load_table(a.data, spec, est)
    before, _ = score(tab, shipped)
    rules, f1 = fit(tab, shipped, log=log)
    print(f"fitted on {a.data} ({len(tab)} episodes, estimated features): macro-F1 "
          f"{before:.3f} with the shipped thresholds -> {f1:.3f}")
    for t in a.test:
        tt = load_table(t, spec, est)
        b, _ = score(tt, shipped)
        s, _ = score(tt, rules)
        print(f"  {t}: {b:.3f} -> {s:.3f} ({len(tt)} episodes)")
    print(toml(rules, f"fitted by python -m tatic.training.rulefit on {a.data}"))
    if a.out:
        a.out.write_text(toml(rules, f"fitted by python -m tatic.training.rulefit on {a.data} "
                                     "(simulated, estimated features)"))
    return 0


if __name__ == "__main__":
    run_main(main)
