"""Intent model speed: streaming step latency (batch 1, CPU) beside the full-window forward.

    from tatic.intent import bench
    rows = bench.run()          # list of dicts, one per measurement

Uses the shipped model when present (else the same architecture with fresh weights: the
cost does not depend on the weight values). Per-call latencies are timed one call at a time
(perf_counter_ns), so p99 includes the scheduler noise a daemon would see; p50 is the
typical cost. The numpy and the Rust kernel (when tatic_core has it) are timed alternately
on the same inputs, so both see the same machine load. Nothing here is a test.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

TARGET_P99_MS = 0.3
_LABEL = {"numpy": "numpy", "rust": "Rust"}


def _kernel_and_dim() -> tuple[Any, int, str]:
    from tatic.intent.api import load, paths

    wpath, _ = paths(None)
    if wpath.is_file():
        m = load()
        return m, m.spec.dim, m.model_id
    import torch

    from tatic.features.spec import FeatureSpec
    from tatic.intent.api import IntentModel
    from tatic.intent.net import IntentTCN, NetConfig, export_inference

    spec = FeatureSpec()
    net = IntentTCN(NetConfig(d_in=spec.dim)).eval()
    w = {k: v.numpy() for k, v in export_inference(net).items()}
    card = {"feature_spec": spec.to_dict(),
            "architecture": {"kernel": 3, "dilations": net.cfg.dilations},
            "normalization": {"mean": [0.0] * spec.dim, "std": [1.0] * spec.dim},
            "calibration": {"temperature": 1.0}, "decision": {}, "model_id": "untrained"}
    del torch
    return IntentModel(card, w), spec.dim, "untrained (no shipped model)"


def _percentiles(ns: list[int]) -> tuple[float, float]:
    a = np.asarray(ns, dtype=float) / 1e6
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def _interleaved(calls: list[Callable[[np.ndarray], Any]], inputs: list[np.ndarray]
                 ) -> list[list[int]]:
    """Per-call ns of each callable on its own inputs (row t of each: the same step in the
    form that callable takes), alternating them step by step: on a loaded machine every
    variant then sees the same load, so their rows compare."""
    ns: list[list[int]] = [[] for _ in calls]
    for t in range(len(inputs[0])):
        for f, xs, out in zip(calls, inputs, ns, strict=True):
            x = xs[t]
            t0 = time.perf_counter_ns()
            f(x)
            out.append(time.perf_counter_ns() - t0)
    return ns


def run(steps: int = 3000, windows: int = 50, seed: int = 0) -> list[dict[str, Any]]:
    from tatic.intent.stream import rust_available

    model, dim, mid = _kernel_and_dim()
    rng = np.random.default_rng(seed)
    xs = rng.normal(size=(steps, dim)) * model.std + model.mean
    zs = (xs - model.mean) / model.std  # standardized: float32 for numpy, float64 for Rust
    backends = ["numpy"] + (["rust"] if rust_available() else [])
    streams = [model.stream(backend=b) for b in backends]
    kernels = [model.kernel.stream(backend=b) for b in backends]
    raw_steps: list[Callable[[np.ndarray], Any]] = [k.step for k in kernels]
    if rust_available():
        # The bare extension call with a reused output buffer: the floor of the Rust path.
        rust = kernels[-1].rust  # type: ignore[union-attr]
        buf = np.empty(13, np.float32)
        raw_steps[-1] = lambda z: rust.step(z, buf)
    for s in streams:
        for x in xs[:100]:  # warm-up
            s.step(x)
        s.reset()
    rows = []
    for b, ns in zip(backends, _interleaved([s.step for s in streams], [xs] * len(streams)),
                     strict=True):
        p50, p99 = _percentiles(ns)
        rows.append({"name": f"intent stream step ({_LABEL[b]} kernel, batch 1, incl. "
                             "calibration)",
                     "p50_ms": p50, "p99_ms": p99, "target": f"p99 <= {TARGET_P99_MS} ms",
                     "met": p99 <= TARGET_P99_MS, "model": mid})
    raw_in = [zs.astype(np.float32) if b == "numpy" else zs for b in backends]
    for b, ns in zip(backends, _interleaved(raw_steps, raw_in), strict=True):
        p50, p99 = _percentiles(ns)
        what = "Kernel stream" if b == "numpy" else "tatic_core.TcnStream, out= buffer"
        rows.append({"name": f"TCN step alone ({_LABEL[b]}: {what}; standardized input)",
                     "p50_ms": p50, "p99_ms": p99, "target": "reference", "met": None,
                     "model": mid})
    t_win = model.spec.window
    win = xs[:t_win]
    ns = []
    for _ in range(windows):
        t0 = time.perf_counter_ns()
        model.forward(win)
        ns.append(time.perf_counter_ns() - t0)
    p50, p99 = _percentiles(ns)
    rows.append({"name": f"intent full-window forward (numpy, T={t_win})",
                 "p50_ms": p50, "p99_ms": p99, "target": "reference", "met": None,
                 "model": mid})
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is optional at run time
        return rows
    from tatic.intent.net import IntentTCN, NetConfig

    net = IntentTCN(NetConfig(d_in=dim)).eval()
    xt = torch.from_numpy(win[None].astype(np.float32))
    ns = []
    with torch.no_grad():
        net(xt)
        for _ in range(windows):
            t0 = time.perf_counter_ns()
            net(xt)
            ns.append(time.perf_counter_ns() - t0)
    p50, p99 = _percentiles(ns)
    rows.append({"name": f"intent full-window forward (torch eager, T={t_win}, "
                         f"{torch.get_num_threads()} threads)",
                 "p50_ms": p50, "p99_ms": p99, "target": "reference", "met": None,
                 "model": "same architecture"})
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    lines = ["| measurement | p50 ms | p99 ms | target | met |", "|---|---|---|---|---|"]
    for r in rows:
        met = "" if r["met"] is None else ("yes" if r["met"] else "NO")
        lines.append(f"| {r['name']} | {r['p50_ms']:.3f} | {r['p99_ms']:.3f} | {r['target']} "
                     f"| {met} |")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(table(run()))
