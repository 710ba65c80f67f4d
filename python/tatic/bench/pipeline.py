"""The daemon's streaming cost per semantic step: 20 samples in, one Step out.

    python3 -m tatic.bench.pipeline [EPISODE.h5] [--engine rule|model]

`run`: times `Pipeline.push` for a step's 20 samples (the estimator's step_block on the last
one) plus `Pipeline.semantic` (features, segmenter, engine, commit rule) on a recorded
episode, one semantic step at a time (perf_counter_ns), and prints p50 / p99 / mean in ms over
the episode's steps, split into free motion and contact.

`benches` (used by `tatic bench`): the same steps on tatic.bench.stream's synthetic stream
(no simulator, no recording), split into the estimator block, the feature step alone and the
semantic step in a contact episode (features, segmenter, TCN engine, commit rule), each a row
of the bench record. Nothing here is a test.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from tatic.bench.record import Bench, Stat

WARMUP_STEPS = 5  # the first semantic steps of a stream are not timed (first-call costs)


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


def shipped_daemon(engine: str | None = None) -> Any:
    """An in-process Daemon on the shipped config (no Zenoh session), holding the shipped
    scenario's task: its worker path is the real one, its commands go nowhere."""
    from tatic.bench.stream import task_message
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon
    from tatic.planner import Task

    over = {} if engine is None else {"service": {"engine": engine}}
    d = Daemon(load_config(None, over))
    d.task = Task.from_json(task_message())
    return d


def benches(cycles: int, ctx: Any, engine: str | None = None) -> list[Bench]:
    """Per semantic step on `cycles` x 2 s of tatic.bench.stream, through a daemon's own
    Pipeline (shipped config and model). `ctx`: the task context the daemon's mission gives
    (tatic.bench.daemon.worker returns it). Each step times, one after the other on the same
    inputs: the 20 `push` calls (estimator step_block + windows), `OnlineFeatures.step` on a
    second feature state fed the same inputs, and `Pipeline.semantic` (features, segmenter,
    engine, commit rule)."""
    from tatic.bench import stream
    from tatic.features.online import OnlineFeatures

    pipe = shipped_daemon(engine).pipe
    feats = OnlineFeatures(pipe.spec)
    rec = stream.records(cycles)
    mid = pipe.engine.model_id
    block: dict[bool, list[float]] = {False: [], True: []}
    feat: dict[bool, list[float]] = {False: [], True: []}
    sem: list[float] = []
    S = pipe.stride
    if S != stream.STRIDE:
        raise ValueError(f"the model's semantic stride is {S}, the bench stream's "
                         f"{stream.STRIDE}")
    for k in range(rec.shape[0] // S):
        r = rec[k * S:(k + 1) * S]
        t0 = time.perf_counter_ns()
        blk = None
        for i in range(S):
            blk = pipe.push(float(r["stamp"][i]), r["q"][i], r["qd"][i], r["tau"][i],
                            r["v_ref"][i])
        t1 = time.perf_counter_ns()
        assert blk is not None
        feats.step(blk.inp, ctx)
        t2 = time.perf_counter_ns()
        st = pipe.semantic(blk.inp, ctx)
        t3 = time.perf_counter_ns()
        if k < WARMUP_STEPS:
            continue
        push = stream.in_contact(k)
        block[push].append((t1 - t0) / 1e3)
        feat[push].append((t2 - t1) / 1e3)
        if st.out is not None:  # the engine ran: inside a contact episode
            sem.append((t3 - t2) / 1e3)
    p = {"stream_s": 2 * cycles, "engine": mid}
    out = []
    for push, what in ((False, "free"), (True, "push")):
        label = "at rest" if not push else "during a 20 N push"
        out.append(Bench(f"pipeline.block.{what}", f"Pipeline.push x 20 samples (estimator "
                         f"step_block + window), {label}", "pipeline", "us",
                         Stat.of(block[push]), params=p))
    for push, what in ((False, "free"), (True, "push")):
        label = "at rest" if not push else "during a 20 N push"
        out.append(Bench(f"features.step.{what}", f"OnlineFeatures.step (canonical frame, "
                         f"feature blocks, query monitor), {label}", "features", "us",
                         Stat.of(feat[push]), params=p))
    if sem:
        out.append(Bench("pipeline.semantic.episode", "Pipeline.semantic in a contact episode "
                         "(features, segmenter, intent engine, commit rule)", "pipeline", "us",
                         Stat.of(sem), params=p))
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
