"""The Stop-resume tap detector on real simulated contact: MuJoCo arm at rest in a hold, a
person's taps, sensors, tatic_core's estimator, and the detector reading its eta_bar."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import tatic_core as tc
from tatic import models
from tatic.adapt import TapConfig, TapDetector
from tatic.features.estimated import default_estimator_config
from tatic.sim.config import load_config
from tatic.sim.episode import measure, simulate
from tatic.sim.human import envelope, scripted_push
from tatic.sim.scene import READY_Q, build_scene
from tatic.sim.trajectory import Reference

DT = 0.001


@pytest.fixture(scope="module")
def rig():
    cfg = load_config()
    scene = build_scene(cfg)
    est_cfg = default_estimator_config()
    robot = tc.Robot.from_urdf(models.urdf_path("panda"))
    return cfg, scene, est_cfg, robot


def _held(n: int) -> Reference:
    q = np.tile(READY_Q, (n, 1))
    z3 = np.zeros((n, 3))
    return Reference(t=np.arange(n) * DT, sigma=np.zeros(n), x_ref=z3, quat_ref=np.zeros((n, 4)),
                     v_ref=z3, q_ref=q, qd_ref=np.zeros((n, 7)), motion=(0, n), length=0.0)


def _run(rig, rng, taps: int, tap_s: float, gap_s: float, tap_f: float, link: int,
         second_push: bool = False) -> bool:
    cfg, scene, est_cfg, robot = rig
    n = 3200
    ref = _held(n)
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    plan = scripted_push(scene, ref, link, 0.5, 25.0 * d, 100, 3.0, DT)
    # The Stop push (0.5 s), quiet while the arm is held, then the person's gesture.
    prof = np.zeros(n - 100)
    prof[:500] = envelope(500, DT, 0.05, 0.08)
    k = 1300
    if second_push:
        prof[k:k + 600] = 0.6 * envelope(600, DT, 0.1, 0.1)  # a long push, not taps
    for _ in range(taps):
        m = int(tap_s / DT)
        prof[k:k + m] = (tap_f / 25.0) * np.sin(np.pi * np.arange(m) / m)
        k += m + int(gap_s / DT)
    plan = dataclasses.replace(plan, force=np.outer(prof, 25.0 * d)[: plan.k_off - plan.k_on])
    rec = simulate(scene, ref, plan)
    meas = measure(rec, cfg.sensors, DT, rng)
    out = tc.ContactEstimator(robot, est_cfg).process(meas.q, meas.qd, meas.tau)
    det = TapDetector(TapConfig(), float(est_cfg["threshold"]))
    hits = [det.step(i * DT, float(e)) for i, e in enumerate(out["eta_bar"][600:], start=600)]
    return any(hits)


def test_resume_taps_are_detected_and_nothing_else_resumes(rig):
    rng = np.random.default_rng(7)
    found = []
    for _ in range(20):
        found.append(_run(rig, rng, taps=int(rng.integers(2, 4)),
                          tap_s=float(rng.uniform(0.06, 0.12)),
                          gap_s=float(rng.uniform(0.12, 0.22)),
                          tap_f=float(rng.uniform(10.0, 18.0)), link=int(rng.integers(4, 7))))
    rate = float(np.mean(found))
    assert rate >= 0.95, f"tap sequences detected: {rate:.2f}"
    false = [_run(rig, rng, taps=t, tap_s=0.08, gap_s=0.16, tap_f=14.0,
                  link=int(rng.integers(4, 7)), second_push=(t == 0)) for t in (0, 1, 0, 1)]
    assert not any(false), "a push or a single tap resumed the hold"
