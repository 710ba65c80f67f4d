"""Guide (Sec. IV-F, Eq. 26-30): a bounded deformation of a finite future path segment."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tatic.adapt.config import AdaptConfig
from tatic.adapt.path import Path

Array = NDArray[np.float64]


def bump(xi: Array) -> Array:
    """b(xi) = 64 xi^3 (1 - xi)^3: 0 with zero slope and curvature at both ends, 1 at 1/2."""
    x = np.clip(xi, 0.0, 1.0)
    return 64.0 * x**3 * (1.0 - x) ** 3


class GuideDeformer:
    """One Guide contact: updates r = 1, 2, ... inject increments of the semantic displacement.

    Eq. 27 dx_sem = m_max m_bar E d_hat; Eq. 28 the increment over the previous update (so a
    sustained push does not keep adding the same displacement); a deadband holds back small
    increments (they are injected once they add up); Eq. 29 the support
    H* = min(beta |dx_sem|, 1 - sigma_r) ends at or before the path's end, so the endpoint is
    preserved; Eq. 30 the increment times the bump over that support.
    """

    def __init__(self, cfg: AdaptConfig) -> None:
        self.cfg = cfg
        self.prev = np.zeros(3)
        self.updates = 0

    def semantic_delta(self, m_bar: float, E: Array, d_hat: Array) -> Array:
        return self.cfg.m_max * float(m_bar) * (np.asarray(E, float) @ np.asarray(d_hat, float))

    def update(self, path: Path, sigma_r: float, m_bar: float, E: Array, d_hat: Array) -> Array:
        """Apply one update to `path` in place; returns the injected increment (world, m)."""
        dx_sem = self.semantic_delta(m_bar, E, d_hat)
        inc = dx_sem - self.prev
        if float(np.linalg.norm(inc)) <= self.cfg.deadband:
            return np.zeros(3)
        sigma_r = float(np.clip(sigma_r, 0.0, 1.0))
        h = min(max(self.cfg.beta * float(np.linalg.norm(dx_sem)), self.cfg.min_horizon),
                1.0 - sigma_r)
        if h <= 1e-6:
            return np.zeros(3)
        self.prev = dx_sem
        self.updates += 1
        xi = (path.sigma - sigma_r) / h
        inside = (xi > 0.0) & (xi < 1.0)
        before = path.guide.copy()
        path.guide[inside] += np.outer(bump(xi[inside]), inc)
        # Increments at different supports can add up; the cumulative Guide bend is clipped
        # to m_max pointwise so no command ever bends the path further than configured. Only
        # the Guide's share is clipped: a Yield detour in `deform` is a safety margin, and
        # clipping the sum once cut a 20 cm detour to m_max and drove the arm into the zone.
        n = np.linalg.norm(path.guide, axis=1)
        over = n > self.cfg.m_max
        path.guide[over] *= (self.cfg.m_max / n[over])[:, None]
        path.deform += path.guide - before
        return inc
