"""Query monitor (Sec. IV-E): admissible set, gated softmin, ambiguity U, raw rule, hysteresis.

Eq. 23 (admissible set), Eq. 24 (U = H(pi) / log 2) and Eq. 25 (raw query rule), then the
temporal smoothing and hysteresis that the paper applies to obtain the persistent q[t].
Pure numpy: the daemon runs it on the planner's candidates, the dataset pipeline on the
planner fields stored with every episode.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from tatic.features.spec import QueryParams


def gated_softmin(costs: ArrayLike, admissible: ArrayLike, temperature: float) -> np.ndarray:
    """pi over the two candidates: softmin of the composite costs, zero where inadmissible."""
    c = np.asarray(costs, dtype=float)
    a = np.asarray(admissible, dtype=bool)
    if not a.any():
        return np.full(c.shape, 1.0 / c.size)
    w = np.where(a, np.exp(-(c - c[a].min()) / temperature), 0.0)
    return w / w.sum()


def ambiguity(pi: ArrayLike) -> float:
    """Eq. 24: binary entropy of pi normalised to [0, 1]."""
    p = np.clip(np.asarray(pi, dtype=float), 1e-12, 1.0)
    return float(-(p * np.log(p)).sum() / np.log(2.0))


def raw_query(admissible: ArrayLike, costs: ArrayLike, params: QueryParams) -> int:
    """Eq. 25: 1 when no candidate is admissible, 0 when one is, U >= tau_U when both are."""
    a = np.asarray(admissible, dtype=bool)
    n = int(a.sum())
    if n == 0:
        return 1
    if n == 1:
        return 0
    u = ambiguity(gated_softmin(costs, a, params.softmin_temperature))
    return int(u >= params.tau_u)


class QueryMonitor:
    """Streaming q[t]: EMA of the raw bit with on/off hysteresis, seeded at the first step."""

    def __init__(self, params: QueryParams | None = None) -> None:
        self.p = params or QueryParams()
        self.reset()

    def reset(self) -> None:
        self._y: float | None = None
        self._q = 0

    def step(self, admissible: ArrayLike, costs: ArrayLike) -> int:
        raw = raw_query(admissible, costs, self.p)
        if self._y is None:
            # Seeded from the first raw value, so a constant context gives a constant q.
            self._y = float(raw)
            self._q = raw
            return self._q
        self._y += self.p.smoothing * (raw - self._y)
        if self._q == 0 and self._y >= self.p.on:
            self._q = 1
        elif self._q == 1 and self._y <= self.p.off:
            self._q = 0
        return self._q
