"""`tatic bench`: the estimator, the force fit, the pipeline's feature step, the TCN step and
the daemon end to end in one run, with tatic_core next to Pinocchio in the same process.

Every row is a `tatic.bench.record.Bench`: a stable id, median, p95 and n of its samples, and,
where one exists, the reference it was timed against in the same run (alternating with it,
batch by batch, so both see the same machine load) with the ratio of the medians. A sample of
a call that takes microseconds is the mean of a batch of calls (`calls_per_sample`); slower
calls are timed one by one. `--json` writes the record (tatic.bench.record), `--compare` /
`--baseline` compare two. Nothing here is a test, and no timing gates anything.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import tatic_core as tc
from tatic import models
from tatic.bench.record import Bench, Budget, Stat, sample_us

GROUPS = ("dynamics", "estimator", "fit", "pipeline", "features", "tcn", "daemon")

PIN_MISSING = ("pinocchio is not installed: the rows that compare with it have no reference "
               "(pip install pin, or pip install 'tatic[test]')")


@dataclass(frozen=True)
class Plan:
    """How long each kind of benchmark samples (`--quick`: a few seconds in all)."""

    fast: Budget  # calls of microseconds: batches
    per_call: Budget  # step_block: one call per sample
    process_calls: int  # est.process over 10 000 samples
    cycles: int  # 2 s cycles of tatic.bench.stream for the pipeline and daemon rows
    intent_steps: int
    intent_windows: int
    torch_forward: bool

    @classmethod
    def of(cls, quick: bool) -> Plan:
        if quick:
            return cls(Budget(0.05, 25, 5, 1e-3), Budget(0.2, 200, 30, 0.0), 3, 1, 300, 3,
                       False)
        return cls(Budget(1.0, 200, 20, 2e-3), Budget(4.0, 2000, 300, 0.0), 15, 10, 3000, 50,
                   True)


def _signals(n: int, rows: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(rows)[:, None] * 1e-3
    w = rng.uniform(0.5, 2.0, n)
    q = 0.3 * np.sin(w * t) + rng.uniform(-1, 1, n)
    qd = 0.3 * w * np.cos(w * t)
    tau = rng.normal(0, 1, (rows, n))
    return q, qd, tau


def _pin() -> Any:
    try:
        import pinocchio as pin
    except ImportError:  # pragma: no cover - depends on the install
        return None
    return pin


def _pair(out: list[Bench], bid: str, name: str, group: str, ours: Callable[[], object],
          ref: Callable[[], object] | None, ref_name: str, budget: Budget, target: str = "",
          limit_ratio: float | None = None, scale: float = 1.0) -> None:
    """ours, and ref when there is one, timed alternately; scale: per-call -> per-unit."""
    fns = [ours] + ([ref] if ref is not None else [])
    samples, k = sample_us(fns, budget)
    s = Stat.of(samples[0] * scale)
    r = Stat.of(samples[1] * scale) if ref is not None else None
    b = Bench(bid, name, group, "us", s, k, ref_name if r is not None else None, r, target)
    if limit_ratio is not None and b.ratio is not None:
        b.met = b.ratio <= limit_ratio
    out.append(b)


def dynamics_rows(robot: tc.Robot, plan: Plan) -> list[Bench]:
    pin = _pin()
    if pin is None:
        print(PIN_MISSING, file=sys.stderr)
    n = robot.dof
    q, qd, _ = _signals(n, 1000)
    q0, v0, a0 = q[0].copy(), qd[0].copy(), np.full(n, 0.3)
    model = data = None
    if pin is not None:
        model = pin.buildModelFromUrdf(str(models.urdf_path("panda")))
        data = model.createData()
    out: list[Bench] = []
    pairs: tuple[tuple[str, str, Callable[[], object], Callable[[], object], str, str,
                       float | None], ...] = (
        ("rnea", "rnea", lambda: robot.rnea(q0, v0, a0),
         lambda: pin.rnea(model, data, q0, v0, a0), "pinocchio rnea", "ratio <= 1.0", 1.0),
        ("crba", "mass_matrix (crba)", lambda: robot.mass_matrix(q0),
         lambda: pin.crba(model, data, q0), "pinocchio crba", "", None),
        ("nonlinear_effects", "nonlinear_effects", lambda: robot.nonlinear_effects(q0, v0),
         lambda: pin.nonLinearEffects(model, data, q0, v0), "pinocchio nonLinearEffects", "",
         None),
        ("gravity_torque", "gravity_torque", lambda: robot.gravity_torque(q0),
         lambda: pin.computeGeneralizedGravity(model, data, q0),
         "pinocchio computeGeneralizedGravity", "", None),
        ("coriolis_matrix", "coriolis_matrix", lambda: robot.coriolis_matrix(q0, v0),
         lambda: pin.computeCoriolisMatrix(model, data, q0, v0),
         "pinocchio computeCoriolisMatrix", "", None),
    )
    for bid, name, ours, ref, ref_name, target, limit in pairs:
        _pair(out, f"dynamics.{bid}", name, "dynamics", ours, ref if pin else None, ref_name,
              plan.fast, target, limit)
    batch = 1000
    qb, vb, ab = q[:batch], qd[:batch], np.full((batch, n), 0.3)

    def pin_loop() -> None:
        for i in range(batch):
            pin.rnea(model, data, qb[i], vb[i], ab[i])

    _pair(out, "dynamics.rnea_batched", "rnea batched, per sample (N=1000)", "dynamics",
          lambda: robot.rnea(qb, vb, ab), pin_loop if pin else None,
          "pinocchio rnea in a Python loop", plan.fast, scale=1.0 / batch)
    return out


def estimator_rows(robot: tc.Robot, plan: Plan) -> list[Bench]:
    """One sample per call (free motion: the per-sample path), the whole-recording `process`,
    and the streaming `step_block` a daemon runs per semantic step."""
    pin = _pin()
    n = robot.dof
    q, qd, tau = _signals(n, 10_000)
    out: list[Bench] = []
    model = data = None
    if pin is not None:
        model = pin.buildModelFromUrdf(str(models.urdf_path("panda")))
        data = model.createData()
    q0, v0, a0 = q[0].copy(), qd[0].copy(), np.full(n, 0.3)
    for observer in ("residual", "momentum"):
        est = tc.ContactEstimator(robot, {"observer": observer, "threshold": 1e12})
        k = [0]

        def step(est: tc.ContactEstimator = est, k: list[int] = k) -> None:
            i = k[0] % len(q)
            k[0] += 1
            est.step(q[i], qd[i], tau[i])

        def rnea() -> None:
            pin.rnea(model, data, q0, v0, a0)

        if observer == "residual":
            # The reference: the same Eq. 3 residual with Pinocchio and numpy in Python, what
            # one would write without tatic_core (less work: no detection, no localization).
            prev = [qd[0].copy()]
            kr = [0]

            def py_step(k: list[int] = kr, prev: list[np.ndarray] = prev) -> None:
                i = k[0] % len(q)
                k[0] += 1
                acc = (qd[i] - prev[0]) * 1000.0
                prev[0] = qd[i]
                res = pin.rnea(model, data, q[i], qd[i], acc) - tau[i]
                float(np.linalg.norm(res))

            fns: list[Callable[[], object]] = [step] + ([py_step, rnea] if pin else [])
            samples, kk = sample_us(fns, plan.fast)
            s = Stat.of(samples[0])
            b = Bench("estimator.step.residual", "estimator step (residual), one sample",
                      "estimator", "us", s, kk,
                      "Eq. 3 residual with pinocchio + numpy" if pin else None,
                      Stat.of(samples[1]) if pin else None, "<= 1.5 us per call (median)",
                      s.median <= 1.5)
            out.append(b)
            if pin is not None:
                out.append(Bench("estimator.step.residual.vs_rnea",
                                 "estimator step (residual) vs one pin.rnea", "estimator", "us",
                                 s, kk, "pinocchio rnea", Stat.of(samples[2]), "ratio <= 1.5",
                                 s.median / float(np.median(samples[2])) <= 1.5))
        else:
            _pair(out, "estimator.step.momentum", "estimator step (momentum), one sample",
                  "estimator", step, rnea if pin else None, "pinocchio rnea", plan.fast,
                  "ratio <= 1.5", 1.5)
        est.reset()
        proc, _ = sample_us([lambda est=est: est.process(q, qd, tau)],
                            Budget(60.0, plan.process_calls, plan.process_calls), inner=1)
        s = Stat.of(proc[0] / len(q))
        resid = observer == "residual"
        out.append(Bench(f"estimator.process.{observer}", f"process ({observer}) over 10 000 "
                         "samples, per sample", "estimator", "us", s, 1,
                         target=">= 1 M samples/s (median)" if resid else "",
                         met=s.median <= 1.0 if resid else None))
    out += _block_rows(robot, plan)
    return out


def _block_rows(robot: tc.Robot, plan: Plan) -> list[Bench]:
    """The streaming API as a daemon uses it: one 20-sample `step_block` per semantic step.
    Free motion (mean) and in contact (every block ends a window: Eq. 5, the fit rule over
    all links, the paper's fit and the surface posterior); p99 is the contact target's
    measure, because the maximum on a shared machine measures the scheduler as much as the
    code."""
    from tatic.estimation import load_estimator_config

    q, qd, tau = _signals(robot.dof, 20_000, seed=1)
    base = load_estimator_config(None)
    out = []
    for bid, name, extra, target in (
        ("free", "free motion", {"threshold": 1e12}, "<= 40 us mean"),
        ("contact_fit_rule", "in contact, posterior + fit rule + fit",
         {"threshold": 1e-9, "N_on": 1, "isolation": "posterior", "fit_rule": True},
         "<= 250 us p99"),
        ("contact", "in contact, posterior + fit (fit_rule as shipped)",
         {"threshold": 1e-9, "N_on": 1, "isolation": "posterior"}, "<= 250 us p99"),
    ):
        est = tc.ContactEstimator(robot, base | extra)
        i = [0]

        def blk(est: tc.ContactEstimator = est, i: list[int] = i) -> None:
            k = (i[0] % (len(q) // 20)) * 20
            i[0] += 1
            est.step_block(q[k:k + 20], qd[k:k + 20], tau[k:k + 20])

        samples, _ = sample_us([blk], plan.per_call, inner=1)
        s = Stat.of(samples[0])
        met = s.mean <= 40.0 if "mean" in target else s.p99 <= 250.0
        out.append(Bench(f"estimator.step_block.{bid}", f"step_block, 20 samples, {name}",
                         "estimator", "us", s, 1, target=target, met=met,
                         params={"fit_rule": (base | extra).get("fit_rule")}))
    return out


def fit_rows(robot: tc.Robot, plan: Plan) -> list[Bench]:
    q, _, tau = _signals(robot.dof, 20)
    out: list[Bench] = []
    samples, k = sample_us([lambda: tc.fit_contact(robot, 5, q, tau)], plan.fast)
    s = Stat.of(samples[0])
    out.append(Bench("fit.fit_contact", "fit_contact (Eq. 6-7), one link, 20-sample window",
                     "fit", "us", s, k, target="<= 30 us (median)", met=s.median <= 30.0))
    samples, k = sample_us([lambda: tc.isolate_contact(robot, q, tau, start=0)], plan.fast)
    out.append(Bench("fit.isolate_contact", "isolate_contact (7 candidate links, 20 samples)",
                     "fit", "us", Stat.of(samples[0]), k))
    return out


def tcn_rows(plan: Plan) -> list[Bench]:
    from tatic.bench import intent as intent_bench

    rows = intent_bench.run(steps=plan.intent_steps, windows=plan.intent_windows,
                            torch_forward=plan.torch_forward)
    by_id = {r["id"]: r for r in rows}
    out = []
    for r in rows:
        st = _intent_stat(r)
        ref = by_id.get(r["reference"]) if r.get("reference") else None
        out.append(Bench(r["id"], r["name"], "tcn", "ms", st, 1,
                         ref["name"] if ref else None, _intent_stat(ref) if ref else None,
                         "" if r["target"] == "reference" else r["target"], r["met"],
                         params={"model": r["model"]}))
    return out


def _intent_stat(r: dict[str, Any]) -> Stat:
    return Stat(r["p50_ms"], r["p95_ms"], r["p99_ms"], r["mean_ms"], r["min_ms"], r["max_ms"],
                r["n"])


def stream_rows(plan: Plan, groups: Sequence[str]) -> list[Bench]:
    """The pipeline's steps, the feature step and the daemon end to end on the bench stream."""
    from tatic.bench import daemon, pipeline

    worker, ctx = daemon.worker(plan.cycles)  # also gives the mission's task context
    out: list[Bench] = []
    if "pipeline" in groups or "features" in groups:
        out += [b for b in pipeline.benches(plan.cycles, ctx) if b.group in groups]
    if "daemon" in groups:
        out += worker + daemon.roundtrip(plan.cycles)
    return out


def run_benches(quick: bool = False, groups: Sequence[str] = GROUPS) -> list[Bench]:
    plan = Plan.of(quick)
    robot = tc.Robot.from_urdf(models.urdf_path("panda"))
    out: list[Bench] = []
    if "dynamics" in groups:
        out += dynamics_rows(robot, plan)
    if "estimator" in groups:
        out += estimator_rows(robot, plan)
    if "fit" in groups:
        out += fit_rows(robot, plan)
    if {"pipeline", "features", "daemon"} & set(groups):
        out += stream_rows(plan, groups)
    if "tcn" in groups:
        out += tcn_rows(plan)
    return out


def _f(x: float) -> str:
    return f"{x:.3f}" if x < 100 else f"{x:.1f}"


def render(benches: Sequence[Bench]) -> str:
    out = [
        "| id | operation | unit | median | p95 | n | reference | reference median | ratio | "
        "target | met |",
        "|---|---|---|---:|---:|---:|---|---:|---:|---|---|",
    ]
    for b in benches:
        ref = _f(b.ref.median) if b.ref is not None else "-"
        ratio = f"{b.ratio:.2f}" if b.ratio is not None else "-"
        met = "-" if b.met is None else ("yes" if b.met else "NO")
        out.append(f"| {b.id} | {b.name} | {b.unit} | {_f(b.stat.median)} | {_f(b.stat.p95)} | "
                   f"{b.stat.n} | {b.reference or '-'} | {ref} | {ratio} | {b.target or '-'} | "
                   f"{met} |")
    return "\n".join(out)


def run_suite(out: str | None = None, quick: bool = False, json_path: str | None = None,
              groups: Sequence[str] = GROUPS) -> tuple[int, dict[str, Any]]:
    """Run, print the table, write what was asked; returns (exit code, the record)."""
    from pathlib import Path

    from tatic.bench import record

    started = time.monotonic()
    mach = record.machine()
    print(f"tatic bench{' --quick' if quick else ''}: Panda (7 DoF), Python {mach['python']}, "
          f"pinocchio {mach['pinocchio'] or 'not installed'}, tatic_core {mach['tatic_core']}, "
          f"{mach['cpu_count']} CPUs, load average {mach['load_avg']}", file=sys.stderr)
    benches = run_benches(quick=quick, groups=groups)
    rec = record.make_record(benches, quick, started, mach)
    table = render(benches)
    print(table)
    if out:
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(table + "\n")
        if path.suffix != ".json":
            record.write(rec, path.with_suffix(".json"))
    if json_path:
        record.write(rec, json_path)
    return 0, rec
