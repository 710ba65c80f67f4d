"""Control-barrier-function velocity filter: keep control points out of keep-out balls.

For control points p_i(q) (hand, wrist, forearm) and a ball (c, R), h_i = |p_i - c| - R must
stay >= 0. The discrete-time CBF condition h_i(q + dq) >= (1 - gamma) h_i(q), linearised, is
n_i^T J_i dq >= -gamma h_i with n_i the outward normal. The filter returns the joint step
closest to the nominal one that satisfies every active condition: a small QP solved exactly
by Hildreth's dual coordinate ascent (a handful of constraints, no solver dependency).
The robot side runs it on its reference at the control rate (the daemon never does).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def barrier_rows(points: Array, jacobians: Array, centre: Array, radius: float,
                 gamma: float, activate: float) -> tuple[Array, Array]:
    """Constraint rows A dq >= b for points within `activate` of the ball's surface."""
    rel = points - centre
    dist = np.linalg.norm(rel, axis=1)
    h = dist - radius
    on = h < activate
    if not np.any(on):
        return np.zeros((0, jacobians.shape[2])), np.zeros(0)
    n = rel[on] / np.maximum(dist[on], 1e-9)[:, None]
    a = np.einsum("ij,ijk->ik", n, jacobians[on])
    return a, -gamma * h[on]


def filter_step(dq_nom: Array, a: Array, b: Array, iters: int = 50) -> Array:
    """argmin |dq - dq_nom|^2 s.t. a dq >= b (Hildreth)."""
    if a.shape[0] == 0:
        return dq_nom
    dq = dq_nom.copy()
    lam = np.zeros(a.shape[0])
    norms = np.einsum("ij,ij->i", a, a)
    for _ in range(iters):
        changed = 0.0
        for i in range(a.shape[0]):
            if norms[i] < 1e-12:
                continue
            viol = b[i] - a[i] @ dq
            new = max(0.0, lam[i] + viol / norms[i])
            step = new - lam[i]
            if step != 0.0:
                dq += step * a[i]
                lam[i] = new
                changed = max(changed, abs(step))
        if changed < 1e-10:
            break
    return dq
