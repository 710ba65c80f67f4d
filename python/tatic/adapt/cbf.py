"""Control-barrier-function velocity filter: keep control points out of keep-out balls.

For control points p_i(q) (hand, wrist, forearm) and a ball (c, R), h_i = |p_i - c| - R must
stay >= 0. The discrete-time CBF condition h_i(q + dq) >= (1 - gamma) h_i(q), linearised, is
n_i^T J_i dq >= -gamma h_i with n_i the outward normal. Outside the ball that damps the
approach (at most gamma h per tick). Inside it (h < 0: the zone was just inflated around the
arm, as a Yield does) the same law would ask for gamma |h| per tick, an exit speed that grows
with the depth; a deep intrusion instead leaves at the faster rate `recover` per tick, capped
at `exit_step` metres per tick, so a Yield clears a 15 cm intrusion in about 0.4 s without
a velocity spike. The filter returns the joint step
closest to the nominal one that satisfies every active condition: a small QP solved exactly
by Hildreth's dual coordinate ascent (a handful of constraints, no solver dependency).
The robot side runs it on its reference at the control rate (the daemon never does).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def barrier_rows(points: Array, jacobians: Array, centre: Array, radius: float,
                 gamma: float, activate: float, recover: float | None = None,
                 exit_step: float | None = None) -> tuple[Array, Array]:
    """Constraint rows A dq >= b for points within `activate` of the ball's surface.

    recover, exit_step: inside the ball the required outward step is min(recover |h|,
    exit_step) (defaults: gamma, no cap), never less than what gamma alone asks."""
    rel = points - centre
    dist = np.linalg.norm(rel, axis=1)
    h = dist - radius
    on = h < activate
    if not np.any(on):
        return np.zeros((0, jacobians.shape[2])), np.zeros(0)
    n = rel[on] / np.maximum(dist[on], 1e-9)[:, None]
    a = np.einsum("ij,ijk->ik", n, jacobians[on])
    b = -gamma * h[on]
    if recover is not None or exit_step is not None:
        inside = h[on] < 0.0
        out = (gamma if recover is None else recover) * -h[on]
        if exit_step is not None:
            out = np.minimum(out, exit_step)
        b = np.where(inside, np.maximum(b, out), b)
    return a, b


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
