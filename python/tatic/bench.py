"""`tatic bench`: tatic_core next to Pinocchio in one process, on the shipped Panda.

Timings are per call from Python (best of several repeats, so scheduler noise inflates
nothing), and every row states its reference and the ratio. Nothing here is a test.
"""

from __future__ import annotations

import json
import platform
import sys
import timeit
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

import tatic_core as tc
from tatic import models
from tatic.errors import TaticError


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


def run_rows(quick: bool = False) -> list[Row]:
    try:
        import pinocchio as pin
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise TaticError("the benchmark needs Pinocchio: pip install pin") from exc
    urdf = models.urdf_path("panda")
    robot = tc.Robot.from_urdf(urdf)
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    n = robot.dof
    number, repeat = (2000, 3) if quick else (20000, 7)
    q, qd, tau = _signals(n, 10_000)
    q0, v0, a0 = q[0].copy(), qd[0].copy(), np.full(n, 0.3)
    rows: list[Row] = []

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

    # Estimator, one sample per call. The reference computes the same Eq. 3 residual with
    # Pinocchio and numpy in Python, which is what one would write without tatic_core.
    for observer in ("residual", "momentum"):
        est = tc.ContactEstimator(robot, {"observer": observer})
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
        if observer == "residual":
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

    window_q, window_tau = q[:20], tau[:20]
    t_fit = _best_us(lambda: tc.fit_contact(robot, 5, window_q, window_tau), number // 10, repeat)
    rows.append(Row("fit_contact (20-sample window)", t_fit, "-", None, "<= 30 us", t_fit <= 30))
    t_iso = _best_us(lambda: tc.isolate_contact(robot, window_q, window_tau, start=0),
                     number // 20, repeat)
    rows.append(Row("isolate_contact (7 links, 20 samples)", t_iso, "-", None, "", None))
    return rows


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
    import pinocchio as pin

    print(f"tatic bench: Panda (7 DoF), Python {platform.python_version()}, "
          f"pinocchio {pin.__version__}, tatic_core {tc.__version__}, {platform.machine()}",
          file=sys.stderr)
    rows = run_rows(quick=quick)
    table = render(rows)
    print(table)
    if out:
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(table + "\n")
        path.with_suffix(".json").write_text(
            json.dumps([asdict(r) | {"ratio": r.ratio} for r in rows], indent=2) + "\n"
        )
    return 0
