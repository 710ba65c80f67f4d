"""Accuracy of link isolation and the force / position fit under sensor noise, per link.

    python -m tatic.bench.estimator_study [--trials 200] [--sigma 0.1] [--out FILE.json]

Synthetic: tau_ext = J_c(q, s)^T f on the shipped Panda over 20-sample windows of a smooth
random motion, plus i.i.d. Gaussian noise of `sigma` Nm per joint and sample (the level of
the residual's noise floor in tatic's MuJoCo sensor model). No simulator; the MuJoCo-based
figures are in docs/sim-benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import tatic_core as tc
from tatic import models

WINDOW = 20


def _motion(rng: np.random.Generator, n: int) -> np.ndarray:
    t = np.arange(WINDOW)[:, None] * 1e-3
    q0 = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.8, 0.8]) + rng.uniform(-0.6, 0.6, n)
    w = rng.uniform(1.0, 4.0, n)
    return q0 + rng.uniform(0.0, 0.5, n) * np.sin(w * t)


def run(trials: int, sigma: float, seed: int = 0) -> dict[str, object]:
    robot = tc.Robot.from_urdf(models.urdf_path("panda"))
    n = robot.dof
    rng = np.random.default_rng(seed)
    tau_th = 3.0 * sigma / np.sqrt(WINDOW)  # 3 sigma of the window mean
    per_link = []
    for link in range(n):
        a, b, _ = robot.contact_segment(link)
        rule_ok = fit_ok = 0
        pos_err, f_err, f_rel = [], [], []
        for _ in range(trials):
            q = _motion(rng, n)
            s = rng.uniform(0.05, 0.95)
            direction = rng.normal(size=3)
            f = direction / np.linalg.norm(direction) * rng.uniform(5.0, 30.0)
            local = a + s * (b - a)
            clean = np.array([robot.point_jacobian(qk, link, local).T @ f for qk in q])
            tau = clean + rng.normal(0.0, sigma, clean.shape)
            mean = np.abs(tau.mean(axis=0))
            active = np.nonzero(mean > tau_th)[0]
            rule = int(active.max()) if active.size else -1
            rule_ok += rule == link
            iso = tc.isolate_contact(robot, q, tau, start=max(rule, 0))
            fit_ok += iso["link"] == link
            fit = tc.fit_contact(robot, link, q, tau)
            rot, pos = robot.link_pose(q[-1], link)
            true_point = rot @ local + pos
            pos_err.append(float(np.linalg.norm(fit["point"] - true_point)))
            err = float(np.linalg.norm(fit["f"] - f))
            f_err.append(err)
            f_rel.append(err / float(np.linalg.norm(f)))
        per_link.append(
            {
                "link": robot.link_names[link],
                "rule_accuracy": rule_ok / trials,
                "fit_accuracy": fit_ok / trials,
                "position_error_cm_median": 100 * float(np.median(pos_err)),
                "position_error_cm_mean": 100 * float(np.mean(pos_err)),
                "force_error_N_median": float(np.median(f_err)),
                "force_error_pct_median": 100 * float(np.median(f_rel)),
            }
        )
    return {"trials_per_link": trials, "sigma_Nm": sigma, "window": WINDOW,
            "force_N": [5.0, 30.0], "per_link": per_link}


def render(result: dict[str, object]) -> str:
    lines = [
        f"Synthetic, sigma = {result['sigma_Nm']} Nm, {result['trials_per_link']} windows per "
        f"link of {result['window']} samples, |f| in U(5, 30) N:",
        "",
        "| link | Eq. 5 rule | fit isolation | position err median (cm) | mean (cm) | "
        "force err median (N) | (%) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in result["per_link"]:  # type: ignore[union-attr]
        lines.append(
            f"| {r['link']} | {r['rule_accuracy']:.2f} | {r['fit_accuracy']:.2f} | "
            f"{r['position_error_cm_median']:.1f} | {r['position_error_cm_mean']:.1f} | "
            f"{r['force_error_N_median']:.1f} | {r['force_error_pct_median']:.0f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tatic.bench.estimator_study", description=__doc__)
    p.add_argument("--trials", type=int, default=200)
    p.add_argument("--sigma", type=float, default=0.1, help="noise on tau_ext, Nm")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path)
    args = p.parse_args(argv)
    result = run(args.trials, args.sigma, args.seed)
    print(render(result))
    if args.out:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
