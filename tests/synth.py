"""Joint signals synthesized from tatic_core's own dynamics and a known contact, so the
estimator can be checked against ground truth without a simulator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import tatic_core as tc


@dataclass
class Recording:
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    tau_ext: np.ndarray
    contact: np.ndarray


def smooth_motion(robot: tc.Robot, samples: int, dt: float, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    n = robot.dof
    t = np.arange(samples)[:, None] * dt
    q0 = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.8, 0.8])[:n] + rng.uniform(-0.3, 0.3, n)
    amp = rng.uniform(0.1, 0.3, n)
    w = rng.uniform(0.5, 1.5, n) * 2 * np.pi * 0.3
    ph = rng.uniform(0, 2 * np.pi, n)
    q = q0 + amp * np.sin(w * t + ph)
    qd = amp * w * np.cos(w * t + ph)
    qdd = -amp * w * w * np.sin(w * t + ph)
    return q, qd, qdd


def contact_torque(
    robot: tc.Robot, q: np.ndarray, link: int, s: float, f: np.ndarray
) -> np.ndarray:
    a, b, _ = robot.contact_segment(link)
    point = a + s * (b - a)
    return robot.point_jacobian(q, link, point).T @ f


def record(
    robot: tc.Robot,
    link: int,
    s: float,
    force: np.ndarray,
    onset: int,
    offset: int,
    samples: int = 1500,
    dt: float = 1e-3,
    seed: int = 0,
) -> Recording:
    q, qd, qdd = smooth_motion(robot, samples, dt, seed)
    tau = robot.rnea(q, qd, qdd) + np.array([robot.friction_torque(v) for v in qd])
    tau_ext = np.zeros_like(tau)
    contact = np.zeros(samples, dtype=bool)
    for k in range(onset, offset):
        tau_ext[k] = contact_torque(robot, q[k], link, s, force)
        contact[k] = True
    return Recording(q, qd, qdd, tau - tau_ext, tau_ext, contact)
