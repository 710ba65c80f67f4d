"""Intent model speed: streaming step latency (batch 1, CPU) beside the full-window forward.

    from tatic.bench import intent as bench
    rows = bench.run()          # list of dicts, one per measurement

Uses the shipped TCN when present (else the same architecture with fresh weights: the cost
does not depend on the weight values), and the shipped trees engine beside it. Per-call
latencies are timed one call at a time (perf_counter_ns), so p99 includes the scheduler
noise a daemon would see; p50 is the typical cost. The numpy and the Rust kernel (when
tatic_core has it) are timed alternately on the same inputs, so both see the same machine
load. Beside the model's own Rust rows, the same model with the other convolution storage
(float16 <-> float32, `tatic.training.half`) is timed in alternation with them: what the
storage alone is worth on this machine. Nothing here is a test.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

TARGET_P99_MS = 0.2  # the intent-model issue's target for the streaming step, calibration incl.
_LABEL = {"numpy": "numpy", "rust": "Rust", "rust_f16": "Rust", "rust_f32": "Rust"}


def _kernel_and_dim() -> tuple[Any, int, str]:
    from tatic.intent.api import SHIPPED_TCN, load, shipped_path

    wpath, _ = shipped_path(SHIPPED_TCN)
    if wpath.is_file():
        m = load(shipped_path(SHIPPED_TCN)[0])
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


def _storage(model: Any) -> str:
    return "float16 convolutions" if model.kernel.half else "float32"


def _twin(model: Any) -> Any:
    """The model with the other convolution storage: a float32 model's convolutions rounded to
    float16, or a float16 model's values held as float32 (then the outputs are the same)."""
    import copy

    from tatic.intent.stream import Kernel

    k = model.kernel
    twin = copy.copy(model)
    twin.kernel = Kernel(k.w, k.k, k.dilations, half=not k.half)
    return twin


def _stats(ns: list[int]) -> dict[str, Any]:
    """p50 / p99 (the table's), and p95, mean, min, max, n (tatic bench --json), in ms."""
    a = np.asarray(ns, dtype=float) / 1e6
    p50, p95, p99 = (float(x) for x in np.percentile(a, [50, 95, 99]))
    return {"p50_ms": p50, "p99_ms": p99, "p95_ms": p95, "mean_ms": float(a.mean()),
            "min_ms": float(a.min()), "max_ms": float(a.max()), "n": int(a.size)}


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


def run(steps: int = 3000, windows: int = 50, seed: int = 0, torch_forward: bool = True
        ) -> list[dict[str, Any]]:
    """One dict per measurement: `id` (stable, tatic bench --json), `name`, the stats of
    `_stats`, `target`, `met`, `model`; a Rust row also names the numpy row it is compared
    with (`reference`), timed alternately with it. torch_forward: also time torch's eager
    full-window forward (imports torch)."""
    from tatic.intent.stream import rust_available

    model, dim, mid = _kernel_and_dim()
    rng = np.random.default_rng(seed)
    xs = rng.normal(size=(steps, dim)) * model.std + model.mean
    zs = (xs - model.mean) / model.std  # standardized: float32 for numpy, float64 for Rust
    variants = [("numpy", model)]
    if rust_available():
        twin = _twin(model)
        variants += [("rust", model), ("rust_" + ("f32" if model.kernel.half else "f16"), twin)]
    backends = [b for b, _ in variants]
    streams = [m.stream(backend="numpy" if b == "numpy" else "rust") for b, m in variants]
    kernels = [m.kernel.stream(backend="numpy" if b == "numpy" else "rust")
               for b, m in variants]
    raw_steps: list[Callable[[np.ndarray], Any]] = [k.step for k in kernels]
    for i, b in enumerate(backends):
        if b.startswith("rust"):
            # The bare extension call with a reused output buffer: the floor of the Rust path.
            rust = kernels[i].rust  # type: ignore[union-attr]
            buf = np.empty(13, np.float32)
            raw_steps[i] = lambda z, r=rust, o=buf: r.step(z, o)
    for s in streams:
        for x in xs[:100]:  # warm-up
            s.step(x)
        s.reset()
    rows = []

    def ref(b: str, kind: str) -> str | None:
        return None if b == "numpy" else (f"tcn.{kind}.numpy" if b == "rust"
                                          else f"tcn.{kind}.rust")

    for (b, m), ns in zip(variants, _interleaved([s.step for s in streams],
                                                 [xs] * len(streams)), strict=True):
        st = _stats(ns)
        own = b in ("numpy", "rust")
        rows.append({"id": f"tcn.stream_step.{b}",
                     "name": f"intent stream step ({_LABEL[b]} kernel, {_storage(m)}, "
                             "batch 1, incl. calibration)",
                     **st, "target": f"p99 <= {TARGET_P99_MS} ms" if own else "reference",
                     "met": st["p99_ms"] <= TARGET_P99_MS if own else None,
                     "model": mid if own else f"{mid}, other storage",
                     "reference": ref(b, "stream_step")})
    raw_in = [zs.astype(np.float32) if b == "numpy" else zs for b in backends]
    for (b, m), ns in zip(variants, _interleaved(raw_steps, raw_in), strict=True):
        what = "Kernel stream" if b == "numpy" else "tatic_core.TcnStream, out= buffer"
        rows.append({"id": f"tcn.step_alone.{b}",
                     "name": f"TCN step alone ({_LABEL[b]}: {what}, {_storage(m)}; "
                             "standardized input)",
                     **_stats(ns), "target": "reference", "met": None,
                     "model": mid if b in ("numpy", "rust") else f"{mid}, other storage",
                     "reference": ref(b, "step_alone")})
    t_win = model.spec.window
    win = xs[:t_win]
    ns = []
    for _ in range(windows):
        t0 = time.perf_counter_ns()
        model.forward(win)
        ns.append(time.perf_counter_ns() - t0)
    rows.append({"id": "tcn.window_forward.numpy",
                 "name": f"intent full-window forward (numpy, T={t_win})",
                 **_stats(ns), "target": "reference", "met": None, "model": mid,
                 "reference": None})
    rows += trees_rows(steps, seed, like=model)
    if not torch_forward:
        return rows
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
    rows.append({"id": "tcn.window_forward.torch",
                 "name": f"intent full-window forward (torch eager, T={t_win}, "
                         f"{torch.get_num_threads()} threads)",
                 **_stats(ns), "target": "reference", "met": None,
                 "model": "same architecture", "reference": "tcn.window_forward.numpy"})
    return rows


def trees_rows(steps: int = 3000, seed: int = 0, contact_steps: int = 50,
               like: Any = None) -> list[dict[str, Any]]:
    """The shipped trees engine's stream step, Rust evaluator and numpy reference, one after
    the other on the same inputs (none when no trees model ships). The stream is reset
    every `contact_steps` steps, a contact episode's length at most (the decision's
    max_steps), so the summaries it reads are those of real episodes' lengths. Inputs: the
    TCN's normalisation moments (`like`: the same features from the same data) when given,
    else standard normal."""
    from tatic.intent.api import SHIPPED_TREES, load, shipped_path
    from tatic.intent.trees import RustForest

    wpath, _ = shipped_path(SHIPPED_TREES)
    if not wpath.is_file():
        return []
    model = load(wpath)
    d = model.spec.dim
    rng = np.random.default_rng(seed)
    xs = rng.normal(size=(steps, d))
    if like is not None and list(like.spec.names) == list(model.spec.names):
        xs = xs * like.std + like.mean
    backends = ["numpy"] + (["rust"] if RustForest is not None else [])
    streams = [model.stream(b) for b in backends]

    def stepper(s: Any) -> Callable[[np.ndarray], Any]:
        def f(x: np.ndarray) -> Any:
            if s.steps >= contact_steps:
                s.reset()
            return s.step(x)
        return f

    # One after the other, not alternating: the numpy reference reads every node each step
    # (~5 MB), which would evict the forest the Rust step reads next; a daemon runs one.
    timed = []
    for s in streams:
        for x in xs[:100]:  # warm-up
            stepper(s)(x)
        s.reset()
        timed.append(_interleaved([stepper(s)], [xs])[0])
    rows = []
    for b, ns in zip(backends, timed, strict=True):
        st = _stats(ns)
        own = b == backends[-1]
        f = model.forest
        rows.append({"id": f"trees.stream_step.{b}",
                     "name": f"trees engine stream step ({_LABEL[b]} evaluator, {f.n_trees} "
                             f"trees, batch 1, incl. summary and calibration)",
                     **st, "target": f"p99 <= {TARGET_P99_MS} ms" if own else "reference",
                     "met": st["p99_ms"] <= TARGET_P99_MS if own else None,
                     "model": model.model_id,
                     "reference": "trees.stream_step.numpy" if b == "rust" else None})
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
