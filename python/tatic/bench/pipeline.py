"""The daemon's streaming cost per semantic step: 20 samples in, one Step out.

    python3 -m tatic.bench.pipeline [EPISODE.h5] [--engine rule|model]

Times `Pipeline.push` for a step's 20 samples (the estimator's step_block on the last one)
plus `Pipeline.semantic` (features, segmenter, engine, commit rule) on a recorded episode,
one semantic step at a time (perf_counter_ns), and prints p50 / p99 / mean in ms over the
episode's steps, split into free motion and contact. Nothing here is a test.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np


def run(path: str, engine: str = "rule", repeat: int = 3) -> dict[str, Any]:
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon
    from tatic.pipeline import read_recording

    pipe = Daemon(load_config(None, {"service": {"engine": engine}})).pipe
    rec = read_recording(path)
    ns: list[int] = []
    contact: list[bool] = []
    for _ in range(repeat):
        pipe.reset()
        t0 = time.perf_counter_ns()
        for k in range(rec.q.shape[0]):
            blk = pipe.push(float(rec.t[k]), rec.q[k], rec.qd[k], rec.tau[k], rec.v_ref[k])
            if blk is None:
                continue
            pipe.semantic(blk.inp, rec.ctx)
            t1 = time.perf_counter_ns()
            ns.append(t1 - t0)
            contact.append(blk.inp.contact)
            t0 = time.perf_counter_ns()
    a, c = np.asarray(ns, float) / 1e6, np.asarray(contact)
    out: dict[str, Any] = {"engine": pipe.engine.model_id, "steps": int(a.size)}
    for name, sel in (("all", np.ones_like(c)), ("free", ~c), ("contact", c)):
        if sel.any():
            x = a[sel]
            out[name] = {"n": int(x.size), "p50_ms": float(np.percentile(x, 50)),
                         "p99_ms": float(np.percentile(x, 99)), "mean_ms": float(x.mean())}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python3 -m tatic.bench.pipeline")
    p.add_argument("episode", help="a recorded episode (.h5) of `tatic dataset generate`")
    p.add_argument("--engine", choices=("rule", "model"), default="rule")
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args(argv)
    res = run(a.episode, a.engine, a.repeat)
    print(f"pipeline step (20 samples in, one semantic step out), engine {res['engine']}:")
    for k in ("all", "free", "contact"):
        if k in res:
            r = res[k]
            print(f"  {k:8s} n={r['n']:5d}  p50 {r['p50_ms']:.3f} ms  p99 {r['p99_ms']:.3f} ms"
                  f"  mean {r['mean_ms']:.3f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
