"""`tatic bench`: tatic_core next to Pinocchio in one process, on the shipped Panda.

Timings are per call from Python (best of several repeats, so scheduler noise inflates
nothing), and every row states its reference and the ratio. Nothing here is a test.
"""

from __future__ import annotations

import json
import platform
import sys
import time
import timeit
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

import tatic_core as tc
from tatic import models


@dataclass
class Row:
    name: str
    tatic_us: float
    reference: str
    reference_us: float | None
    target: str
    met: bool | None

    @property
    def ratio(self) -> float | None:
        if self.reference_us is None:
            return None
        return self.tatic_us / self.reference_us


def _best_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    fn()
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def _signals(n: int, rows: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(rows)[:, None] * 1e-3
    w = rng.uniform(0.5, 2.0, n)
    q = 0.3 * np.sin(w * t) + rng.uniform(-1, 1, n)
    qd = 0.3 * w * np.cos(w * t)
    tau = rng.normal(0, 1, (rows, n))
    return q, qd, tau


PIN_MISSING = ("pinocchio is not installed: the rows that compare with it are skipped "
               "(pip install pin, or pip install 'tatic[test]')")


def _block_rows(robot: tc.Robot, quick: bool, rows: list[Row]) -> None:
    """The streaming API as a daemon uses it: one 20-sample `step_block` per semantic step.
    Free motion (mean) and in contact (every block ends a window: Eq. 5, the fit rule over
    all links, the paper's fit and the surface posterior), with the worst case over many
    calls; p99 is the target's measure, because the maximum on a shared machine measures the
    scheduler as much as the code."""
    from tatic.estimation import load_estimator_config

    q, qd, tau = _signals(robot.dof, 20_000, seed=1)
    base = load_estimator_config(None)
    calls = 300 if quick else 2000
    for name, extra, target, limit in (
        ("free motion", {"threshold": 1e12}, "<= 40 us mean", 40.0),
        ("in contact, posterior + fit rule + fit", {"threshold": 1e-9, "N_on": 1,
                                                     "isolation": "posterior",
                                                     "fit_rule": True},
         "<= 250 us worst (p99)", 250.0),
        ("in contact, posterior + fit (fit_rule off, as shipped)", {"threshold": 1e-9, "N_on": 1,
                                                        "isolation": "posterior",
                                                        "fit_rule": False},
         "<= 250 us worst (p99)", 250.0),
    ):
        est = tc.ContactEstimator(robot, base | extra)
        times = np.empty(calls)
        for i in range(calls):
            k = (i % (len(q) // 20)) * 20
            t0 = time.perf_counter_ns()
            est.step_block(q[k:k + 20], qd[k:k + 20], tau[k:k + 20])
            times[i] = (time.perf_counter_ns() - t0) / 1e3
        mean, p99, worst = float(times.mean()), float(np.percentile(times, 99)), float(times.max())
        label = f"step_block 20 samples, {name} (mean; p99 {p99:.0f}, max {worst:.0f} us)"
        measured = mean if "mean" in target else p99
        rows.append(Row(label, mean, "-", None, target, measured <= limit))


def run_rows(quick: bool = False) -> list[Row]:
    try:
        import pinocchio as pin
    except ImportError:  # pragma: no cover - depends on the install
        pin = None
    urdf = models.urdf_path("panda")
    robot = tc.Robot.from_urdf(urdf)
    n = robot.dof
    number, repeat = (2000, 3) if quick else (20000, 7)
    q, qd, tau = _signals(n, 10_000)
    rows: list[Row] = []
    if pin is None:
        print(PIN_MISSING, file=sys.stderr)
        _estimator_rows(robot, q, qd, tau, None, None, number, repeat, quick, rows)
        _block_rows(robot, quick, rows)
        return rows
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    q0, v0, a0 = q[0].copy(), qd[0].copy(), np.full(n, 0.3)

    def pair(name: str, ours: Callable[[], object], ref: Callable[[], object], target: str,
             limit_ratio: float | None) -> None:
        t_ours = _best_us(ours, number, repeat)
        t_ref = _best_us(ref, number, repeat)
        met = None if limit_ratio is None else t_ours / t_ref <= limit_ratio
        rows.append(Row(name, t_ours, "pinocchio " + name, t_ref, target, met))

    pair("rnea", lambda: robot.rnea(q0, v0, a0), lambda: pin.rnea(model, data, q0, v0, a0),
         "ratio <= 1.0", 1.0)
    pair("mass_matrix (crba)", lambda: robot.mass_matrix(q0), lambda: pin.crba(model, data, q0),
         "", None)
    pair("nonlinear_effects", lambda: robot.nonlinear_effects(q0, v0),
         lambda: pin.nonLinearEffects(model, data, q0, v0), "", None)
    pair("gravity_torque", lambda: robot.gravity_torque(q0),
         lambda: pin.computeGeneralizedGravity(model, data, q0), "", None)
    pair("coriolis_matrix", lambda: robot.coriolis_matrix(q0, v0),
         lambda: pin.computeCoriolisMatrix(model, data, q0, v0), "", None)

    batch = 1000
    qb, vb, ab = q[:batch], qd[:batch], np.full((batch, n), 0.3)

    def pin_loop() -> None:
        for i in range(batch):
            pin.rnea(model, data, qb[i], vb[i], ab[i])

    t_b = _best_us(lambda: robot.rnea(qb, vb, ab), max(number // 1000, 3), repeat) / batch
    t_pb = _best_us(pin_loop, max(number // 2000, 2), repeat) / batch
    rows.append(Row("rnea batched (per sample, N=1000)", t_b, "pinocchio rnea in a Python loop",
                    t_pb, "", None))

    _estimator_rows(robot, q, qd, tau, pin, (model, data), number, repeat, quick, rows)
    _block_rows(robot, quick, rows)

    window_q, window_tau = q[:20], tau[:20]
    t_fit = _best_us(lambda: tc.fit_contact(robot, 5, window_q, window_tau), number // 10, repeat)
    rows.append(Row("fit_contact (20-sample window)", t_fit, "-", None, "<= 30 us", t_fit <= 30))
    t_iso = _best_us(lambda: tc.isolate_contact(robot, window_q, window_tau, start=0),
                     number // 20, repeat)
    rows.append(Row("isolate_contact (7 links, 20 samples)", t_iso, "-", None, "", None))
    return rows


def _estimator_rows(robot: tc.Robot, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                    pin: Any, pm: Any, number: int, repeat: int, quick: bool,
                    rows: list[Row]) -> None:
    n = robot.dof
    model, data = pm if pm is not None else (None, None)
    if pin is not None:
        q0, v0, a0 = q[0].copy(), qd[0].copy(), np.full(n, 0.3)
        t_pin = _best_us(lambda: pin.rnea(model, data, q0, v0, a0), number, repeat)
    # Estimator, one sample per call. The reference computes the same Eq. 3 residual with
    # Pinocchio and numpy in Python, which is what one would write without tatic_core.
    for observer in ("residual", "momentum"):
        # Free motion: the per-sample path (the in-contact cost is in the block rows).
        est = tc.ContactEstimator(robot, {"observer": observer, "threshold": 1e12})
        k = [0]

        def step(est: tc.ContactEstimator = est, k: list[int] = k) -> None:
            i = k[0] % len(q)
            k[0] += 1
            est.step(q[i], qd[i], tau[i])

        t_step = _best_us(step, number, repeat)
        ref_us: float | None = None
        ref_name = "-"
        target = ""
        met: bool | None = None
        if pin is not None:
            rows.append(Row(f"estimator step ({observer}) vs pin.rnea", t_step, "pinocchio rnea",
                            t_pin, "ratio <= 1.5", t_step / t_pin <= 1.5))
        if observer == "residual" and pin is not None:
            prev = [qd[0].copy()]

            def py_step(k: list[int] = k, prev: list[np.ndarray] = prev) -> None:
                i = k[0] % len(q)
                k[0] += 1
                acc = (qd[i] - prev[0]) * 1000.0
                prev[0] = qd[i]
                res = pin.rnea(model, data, q[i], qd[i], acc) - tau[i]
                float(np.linalg.norm(res))

            ref_us = _best_us(py_step, number, repeat)
            ref_name = "Eq. 3 residual with pinocchio + numpy"
            target = "<= 1.5 us per call"
            met = t_step <= 1.5
        rows.append(Row(f"estimator step ({observer})", t_step, ref_name, ref_us, target, met))

        est.reset()
        t_proc = _best_us(lambda est=est: est.process(q, qd, tau), 2 if quick else 5, repeat)
        rate = len(q) / (t_proc * 1e-6)
        rows.append(Row(f"process ({observer}), us per sample", t_proc / len(q), "-", None,
                        ">= 1 M samples/s" if observer == "residual" else "",
                        rate >= 1e6 if observer == "residual" else None))


def render(rows: list[Row]) -> str:
    out = [
        "| operation | tatic_core (us) | reference | reference (us) | ratio | target | met |",
        "|---|---:|---|---:|---:|---|---|",
    ]
    for r in rows:
        ref_us = f"{r.reference_us:.3f}" if r.reference_us is not None else "-"
        ratio = f"{r.ratio:.2f}" if r.ratio is not None else "-"
        met = "-" if r.met is None else ("yes" if r.met else "NO")
        out.append(f"| {r.name} | {r.tatic_us:.3f} | {r.reference} | {ref_us} | {ratio} | "
                   f"{r.target or '-'} | {met} |")
    return "\n".join(out)


def run_suite(out: str | None = None, quick: bool = False) -> int:
    try:
        import pinocchio as pin

        pin_version = pin.__version__
    except ImportError:  # pragma: no cover - depends on the install
        pin_version = "not installed"
    print(f"tatic bench: Panda (7 DoF), Python {platform.python_version()}, "
          f"pinocchio {pin_version}, tatic_core {tc.__version__}, {platform.machine()}",
          file=sys.stderr)
    rows = run_rows(quick=quick)
    table = render(rows)
    print(table)
    # The intent model's streaming latency (a different kind of row: p50/p99, no reference
    # library) is its own table in the same run.
    from tatic.intent import bench as intent_bench

    intent_rows = intent_bench.run(steps=1000 if quick else 3000, windows=20 if quick else 50)
    intent_table = intent_bench.table(intent_rows)
    print()
    print(intent_table)
    if out:
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(table + "\n\n" + intent_table + "\n")
        path.with_suffix(".json").write_text(
            json.dumps({"core": [asdict(r) | {"ratio": r.ratio} for r in rows],
                        "intent": intent_rows}, indent=2) + "\n"
        )
    return 0
