"""`tatic bench --json`: the machine-readable record of one bench run, and the comparison of two.

A record (schema `tatic.bench/1`, python/tatic/protocol/schemas/bench.schema.json) holds the
git commit, the machine and every benchmark of the run: a stable `id` (what `--compare` matches
on), its unit, median, p95 and n, and, where one exists, the reference it was timed against in
the same run, with the ratio median / reference median. Timings are evidence, never a gate:
`compare` flags a regression, and only `--fail-on-regression` makes it an exit code.
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
import timeit
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from tatic.errors import TaticError
from tatic.provenance import git_commit

SCHEMA = "tatic.bench/1"
SCHEMA_PATH = Path(__file__).resolve().parents[1] / "protocol" / "schemas" / "bench.schema.json"
DEFAULT_THRESHOLD = 1.25
UNITS = {"ns": 1e-3, "us": 1.0, "ms": 1e3, "s": 1e6}  # in us
METRICS = ("median", "p95", "ref")
NOISY = 3.0  # p95 / median above this: a row whose samples the scheduler spread


# ---------------------------------------------------------------------------- statistics
@dataclass(frozen=True)
class Stat:
    """Summary of one benchmark's samples (each sample: one call, or the mean of a batch)."""

    median: float
    p95: float
    p99: float
    mean: float
    min: float
    max: float
    n: int

    @classmethod
    def of(cls, samples: Sequence[float] | np.ndarray) -> Stat:
        a = np.asarray(samples, dtype=float)
        if a.size == 0 or not np.all(np.isfinite(a)):
            raise ValueError("a benchmark needs at least one finite sample")
        p50, p95, p99 = np.percentile(a, [50, 95, 99])
        return cls(float(p50), float(p95), float(p99), float(a.mean()), float(a.min()),
                   float(a.max()), int(a.size))


@dataclass
class Bench:
    """One benchmark of a run. `id` is stable between commits (`name` is for people)."""

    id: str
    name: str
    group: str  # dynamics | estimator | fit | pipeline | features | tcn | daemon
    unit: str  # us | ms
    stat: Stat
    calls_per_sample: int = 1
    reference: str | None = None  # what it is compared against, timed in the same run
    ref: Stat | None = None
    target: str = ""
    met: bool | None = None
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def ratio(self) -> float | None:
        if self.ref is None:
            return None
        return self.stat.median / self.ref.median

    def to_json(self) -> dict[str, Any]:
        s = self.stat
        ref = None if self.ref is None else {
            "name": self.reference or "reference", "median": self.ref.median,
            "p95": self.ref.p95, "n": self.ref.n}
        return {"id": self.id, "name": self.name, "group": self.group, "unit": self.unit,
                "median": s.median, "p95": s.p95, "p99": s.p99, "mean": s.mean, "min": s.min,
                "max": s.max, "n": s.n, "calls_per_sample": self.calls_per_sample,
                "reference": ref, "ratio": self.ratio, "target": self.target or None,
                "met": self.met, "params": self.params}


# ---------------------------------------------------------------------------- sampling
@dataclass(frozen=True)
class Budget:
    """How much one benchmark may sample: at most `n_max` samples, and no more once `seconds`
    have passed and `n_min` are in (so `--quick` is bounded in time on a loaded machine)."""

    seconds: float
    n_max: int
    n_min: int = 5
    batch_s: float = 2e-3  # a sample of a fast call is the mean of a batch this long

    def scaled(self, k: float) -> Budget:
        return Budget(self.seconds * k, max(self.n_min, int(self.n_max * k)), self.n_min,
                      self.batch_s)


def _inner(fn: Callable[[], object], batch_s: float) -> int:
    t = timeit.Timer(fn).timeit(3) / 3
    return max(1, min(100_000, int(batch_s / max(t, 1e-9))))


def sample_us(fns: Sequence[Callable[[], object]], budget: Budget, inner: int | None = None
              ) -> tuple[list[np.ndarray], int]:
    """Per-call time in us of each callable, batch by batch and alternating between them (so
    a benchmark and its reference see the same machine load). One sample is the mean of
    `inner` calls (calibrated to `budget.batch_s` from the first callable when not given)."""
    for f in fns:
        f()  # warm-up
    k = inner if inner is not None else _inner(fns[0], budget.batch_s)
    timers = [timeit.Timer(f) for f in fns]
    out: list[list[float]] = [[] for _ in fns]
    deadline = time.perf_counter() + budget.seconds
    while len(out[0]) < budget.n_max and (len(out[0]) < budget.n_min
                                          or time.perf_counter() < deadline):
        for t, o in zip(timers, out, strict=True):
            o.append(t.timeit(k) / k * 1e6)
    return [np.asarray(o) for o in out], k


# ---------------------------------------------------------------------------- the record


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def build() -> dict[str, Any]:
    """Which tatic_core binary ran: the git commit names the Python tree, not the extension,
    so a stale build (Rust changed, not rebuilt) shows as an unchanged hash."""
    import hashlib

    import tatic_core as tc

    ext = getattr(tc, "tatic_core", tc)  # the compiled module inside the package
    path = Path(getattr(ext, "__file__", None) or "")
    try:
        digest: str | None = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    except OSError:
        digest = None
    return {"tatic_core_file": str(path), "tatic_core_sha256": digest}


def machine() -> dict[str, Any]:
    import tatic_core as tc

    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        usable = os.cpu_count()
    try:
        nice = os.getpriority(os.PRIO_PROCESS, 0)
    except (AttributeError, OSError):  # pragma: no cover - not on POSIX
        nice = None
    return {"cpu_count": os.cpu_count(), "cpu_usable": usable, "cpu_model": _cpu_model(),
            "arch": platform.machine(), "platform": platform.platform(),
            "python": platform.python_version(),
            "python_implementation": platform.python_implementation(),
            "numpy": np.__version__, "torch": _version("torch"),
            "pinocchio": _version("pin"), "tatic": _version("tatic"),
            "tatic_core": getattr(tc, "__version__", None),
            "load_avg": _load(), "nice": nice}


def _load() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover
        return None


def make_record(benches: Sequence[Bench], quick: bool, started: float,
                mach: dict[str, Any] | None = None) -> dict[str, Any]:
    ids = [b.id for b in benches]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ValueError(f"benchmark ids must be unique in a run: {dup}")
    m = mach or machine()
    m["load_avg_end"] = _load()
    return {"schema": SCHEMA, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "git": git_commit(), "build": build(), "machine": m, "quick": quick,
            "duration_s": round(time.monotonic() - started, 3),
            "benchmarks": [b.to_json() for b in benches]}


def write(record: dict[str, Any], path: str | Path) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(record, indent=2, allow_nan=False) + "\n")


def load(path: str | Path) -> dict[str, Any]:
    """A record from disk, checked enough to compare (the full check is the JSON Schema)."""
    try:
        rec = json.loads(Path(path).read_text())
    except OSError as exc:
        raise TaticError(f"cannot read the bench record {path}: {exc.strerror}") from None
    except ValueError as exc:
        raise TaticError(f"{path} is not JSON: {exc}") from None
    if not isinstance(rec, dict) or rec.get("schema") != SCHEMA:
        got = rec.get("schema") if isinstance(rec, dict) else type(rec).__name__
        raise TaticError(f"{path} is not a {SCHEMA} record (schema: {got!r}); write one with "
                         "`tatic bench --json FILE`")
    benches = rec.get("benchmarks")
    if not isinstance(benches, list):
        raise TaticError(f"{path}: 'benchmarks' must be a list")
    for b in benches:
        if not isinstance(b, dict) or not isinstance(b.get("id"), str) \
                or b.get("unit") not in UNITS or not _positive(b.get("median")) \
                or not _positive(b.get("p95")):
            raise TaticError(f"{path}: a benchmark lacks a valid id, unit, median or p95: "
                             f"{json.dumps(b)[:200]}")
    return rec


def _positive(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) and x > 0


# ---------------------------------------------------------------------------- comparison
@dataclass
class Change:
    id: str
    unit: str
    old: float | None  # the metric, in `unit` (for "ref": the ratio to the reference)
    new: float | None
    status: str  # regression | improved | same | new | gone | no reference
    noisy: bool = False  # p95 > NOISY x median in either run: the median moves with the load

    @property
    def ratio(self) -> float | None:
        if self.old is None or self.new is None:
            return None
        return self.new / self.old


def _metric(b: dict[str, Any], metric: str, unit: str) -> float | None:
    if metric == "ref":
        r = b.get("ratio")
        return float(r) if _positive(r) else None
    return float(b[metric]) * UNITS[b["unit"]] / UNITS[unit]


def check_options(threshold: float, metric: str) -> None:
    if not (math.isfinite(threshold) and threshold > 1.0):
        raise TaticError(f"the regression threshold must be a number > 1 (got {threshold})")
    if metric not in METRICS:
        raise TaticError(f"unknown metric {metric!r}: one of {', '.join(METRICS)}")


def compare(old: dict[str, Any], new: dict[str, Any], threshold: float = DEFAULT_THRESHOLD,
            metric: str = "median") -> list[Change]:
    """new / old per benchmark id, in new's order (then the ones only old has). A ratio above
    `threshold` is a regression, below 1 / threshold an improvement. metric: median, p95, or
    ref (the ratio to the same-run reference: machine load cancels, where a row has one)."""
    check_options(threshold, metric)
    olds = {b["id"]: b for b in old["benchmarks"]}
    out: list[Change] = []
    seen = set()
    for b in new["benchmarks"]:
        seen.add(b["id"])
        unit = "ratio" if metric == "ref" else b["unit"]
        o = olds.get(b["id"])
        nv = _metric(b, metric, b["unit"])
        if o is None:
            out.append(Change(b["id"], unit, None, nv, "new"))
            continue
        ov = _metric(o, metric, b["unit"])
        if ov is None or nv is None:
            out.append(Change(b["id"], unit, ov, nv, "no reference"))
            continue
        r = nv / ov
        status = "regression" if r > threshold else "improved" if r < 1.0 / threshold else "same"
        noisy = max(x["p95"] / x["median"] for x in (o, b)) > NOISY
        out.append(Change(b["id"], unit, ov, nv, status, noisy))
    for b in old["benchmarks"]:
        if b["id"] not in seen:
            out.append(Change(b["id"], "ratio" if metric == "ref" else b["unit"],
                              _metric(b, metric, b["unit"]), None, "gone"))
    return out


def _describe(rec: dict[str, Any]) -> str:
    g = rec.get("git") or {}
    m = rec.get("machine") or {}
    commit = (g.get("commit") or "?")[:12] + (" (dirty)" if g.get("dirty") else "")
    so = (rec.get("build") or {}).get("tatic_core_sha256") or "?"
    return (f"{commit}, tatic_core {so}, {rec.get('created', '?')}, "
            f"{'quick' if rec.get('quick') else 'full'}, "
            f"{m.get('cpu_count', '?')} CPUs {m.get('cpu_model') or ''}, python "
            f"{m.get('python', '?')}, load {m.get('load_avg')}")


def warnings(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """Why the two records may not compare (printed above the table, never an error)."""
    w = []
    mo, mn = old.get("machine") or {}, new.get("machine") or {}
    for k in ("cpu_model", "cpu_count", "arch", "python", "numpy", "torch", "pinocchio"):
        if mo.get(k) != mn.get(k):
            w.append(f"{k} differs: {mo.get(k)} -> {mn.get(k)}")
    go, gn = old.get("git") or {}, new.get("git") or {}
    so = (old.get("build") or {}).get("tatic_core_sha256")
    if go.get("commit") and go.get("commit") != gn.get("commit") and so is not None \
            and so == (new.get("build") or {}).get("tatic_core_sha256"):
        w.append("the same tatic_core binary ran both: if the Rust code differs between the "
                 "commits, rebuild it for each (docs/benchmarks.md)")
    if bool(old.get("quick")) != bool(new.get("quick")):
        w.append("one record is --quick, the other is not (fewer samples, other inputs)")
    for name, m in (("old", mo), ("new", mn)):
        la, n = m.get("load_avg"), m.get("cpu_count") or 1
        if isinstance(la, list) and la and la[0] > 0.5 * n:
            w.append(f"the {name} run started under load (load average {la[0]} on {n} CPUs): "
                     "its times are inflated")
    params_o = {b["id"]: b.get("params") for b in old["benchmarks"]}
    for b in new["benchmarks"]:
        po = params_o.get(b["id"])
        if po is not None and b.get("params") is not None and po != b.get("params"):
            w.append(f"{b['id']}: parameters differ ({po} -> {b.get('params')})")
    return w


def render_compare(old: dict[str, Any], new: dict[str, Any], changes: Sequence[Change],
                   threshold: float, metric: str = "median") -> str:
    def fmt(x: float | None) -> str:
        return "-" if x is None else f"{x:.4g}"

    what = {"median": "median", "p95": "p95", "ref": "ratio to the same-run reference"}[metric]
    lines = [f"old: {_describe(old)}", f"new: {_describe(new)}"]
    lines += [f"warning: {w}" for w in warnings(old, new)]
    lines += ["", f"{what}, new / old; regression above {threshold:g}x, improvement below "
              f"{1 / threshold:.3g}x", "",
              "| benchmark | unit | old | new | new/old | |", "|---|---|---:|---:|---:|---|"]
    for c in changes:
        flag = {"regression": "REGRESSION", "improved": "faster", "same": ""}.get(c.status,
                                                                                 c.status)
        if c.noisy:
            flag = f"{flag} (noisy)".strip()
        lines.append(f"| {c.id} | {c.unit} | {fmt(c.old)} | {fmt(c.new)} | "
                     f"{'-' if c.ratio is None else f'{c.ratio:.2f}'} | {flag} |")
    reg = [c for c in changes if c.status == "regression"]
    lines += ["", f"{len(reg)} regression(s) beyond {threshold:g}x"
              + (f": {', '.join(c.id for c in reg)}" if reg else "")]
    if any(c.noisy for c in changes):
        lines.append(f"(noisy: p95 > {NOISY:g} x median in a run; the machine's load moved "
                     "these samples, so their medians say little: rerun on a quiet machine)")
    return "\n".join(lines)
