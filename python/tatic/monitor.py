"""The query monitor (Sec. IV-E, Eq. 23-25): is the next task target uniquely defined?

Pure numpy, no state outside `QueryMonitor`. API:

    admissible_set(chi)                  -> K (Eq. 23), indices i with chi_i = 1
    softmin(costs, chi, temperature)     -> pi: admissibility-gated softmin, sums to 1 over K
                                            (all zeros when K is empty)
    ambiguity(pi)                        -> U in [0, 1]: binary entropy / log 2 (Eq. 24)
    raw_query(chi, u, tau_u)             -> q~ in {0, 1} (Eq. 25)
    evaluate(chi, costs, params)         -> MonitorOutput(pi, u, q_raw) for one step
    QueryMonitor(params).step(chi, costs) -> q[t], the smoothed, hysteretic label
    query_sequence(chi (T,2), costs (T,2), params) -> q (T,) int8, == stepping QueryMonitor

Smoothing: s[t] = s[t-1] + lambda_q (q~[t] - s[t-1]) with s[-1] = q~[0]; q[t] turns on when
s >= on, off when s <= off and otherwise keeps q[t-1]. With constant inputs q = q~ from the
first step, so a recording whose planner state never changes carries q = q~ throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MonitorParams:
    temperature: float = 0.1  # softmin temperature, in cost units
    tau_u: float = 0.9  # query threshold on U (Eq. 25)
    smoothing: float = 0.3  # lambda_q of the exponential smoother, (0, 1]; 1 = none
    on: float = 0.7  # hysteresis: s >= on switches q to 1
    off: float = 0.3  # s <= off switches q to 0

    def __post_init__(self) -> None:
        if not self.temperature > 0:
            raise ValueError("monitor temperature must be > 0")
        if not 0.0 <= self.tau_u <= 1.0:
            raise ValueError("monitor tau_u must be in [0, 1]")
        if not 0.0 < self.smoothing <= 1.0:
            raise ValueError("monitor smoothing must be in (0, 1]")
        if not 0.0 <= self.off < self.on <= 1.0:
            raise ValueError("monitor hysteresis needs 0 <= off < on <= 1")


@dataclass(frozen=True)
class MonitorOutput:
    pi: Array  # (2,)
    u: float
    q_raw: int


def _chi(chi: ArrayLike) -> NDArray[np.bool_]:
    a = np.asarray(chi).astype(bool).reshape(-1)
    if a.shape != (2,):
        raise ValueError(f"admissibility must have 2 entries, got shape {np.shape(chi)}")
    return a


def admissible_set(chi: ArrayLike) -> tuple[int, ...]:
    """K[t] of Eq. 23."""
    return tuple(int(i) for i in np.flatnonzero(_chi(chi)))


def softmin(costs: ArrayLike, chi: ArrayLike, temperature: float) -> Array:
    """Admissibility-gated softmin of the composite costs, normalized over K."""
    c = np.asarray(costs, float).reshape(-1)
    a = _chi(chi)
    if c.shape != (2,) or not np.all(np.isfinite(c[a])):
        raise ValueError("costs must be 2 finite numbers (where admissible)")
    if not a.any():
        return np.zeros(2)
    z = np.where(a, -(c - c[a].min()) / temperature, -np.inf)
    w = np.exp(z)
    return w / w.sum()


def ambiguity(pi: ArrayLike) -> float:
    """U = H(pi) / log 2 (Eq. 24); 0 log 0 = 0."""
    p = np.asarray(pi, float)
    nz = p[p > 0]
    return float(-(nz * np.log(nz)).sum() / np.log(2.0))


def raw_query(chi: ArrayLike, u: float, tau_u: float) -> int:
    """q~ of Eq. 25: 1 when no candidate is admissible, 0 when one is, U >= tau_U when two."""
    n = len(admissible_set(chi))
    if n == 0:
        return 1
    if n == 1:
        return 0
    return int(u >= tau_u)


def evaluate(chi: ArrayLike, costs: ArrayLike, params: MonitorParams) -> MonitorOutput:
    pi = softmin(costs, chi, params.temperature)
    u = ambiguity(pi) if len(admissible_set(chi)) == 2 else 0.0
    return MonitorOutput(pi=pi, u=u, q_raw=raw_query(chi, u, params.tau_u))


class QueryMonitor:
    """Streaming q[t]: exponential smoothing of q~ plus hysteresis (text after Eq. 25)."""

    def __init__(self, params: MonitorParams | None = None) -> None:
        self.params = params or MonitorParams()
        self.reset()

    def reset(self) -> None:
        self._s: float | None = None
        self._q = 0

    def step(self, chi: ArrayLike, costs: ArrayLike) -> int:
        p = self.params
        q_raw = evaluate(chi, costs, p).q_raw
        if self._s is None:
            self._s = float(q_raw)
            self._q = q_raw
            return self._q
        self._s += p.smoothing * (q_raw - self._s)
        if self._s >= p.on:
            self._q = 1
        elif self._s <= p.off:
            self._q = 0
        return self._q


def query_sequence(chi: ArrayLike, costs: ArrayLike,
                   params: MonitorParams | None = None) -> NDArray[np.int8]:
    """q[t] for a whole recording: (T,2) admissibility and costs -> (T,) int8."""
    a = np.asarray(chi)
    c = np.asarray(costs, float)
    if a.ndim != 2 or a.shape[1] != 2 or c.shape != a.shape:
        raise ValueError("query_sequence needs (T, 2) admissibility and (T, 2) costs")
    p = params or MonitorParams()
    n = a.shape[0]
    out = np.empty(n, np.int8)
    if n == 0:
        return out
    # The planner state changes rarely, so q~ is evaluated once per run of identical rows;
    # only the scalar smoother runs per sample (the same arithmetic as QueryMonitor.step).
    change = np.flatnonzero(np.any(a[1:] != a[:-1], axis=1) | np.any(c[1:] != c[:-1], axis=1))
    starts = np.concatenate(([0], change + 1))
    q_raw = np.empty(n, np.int8)
    for i, k in enumerate(starts):
        end = starts[i + 1] if i + 1 < starts.size else n
        q_raw[k:end] = evaluate(a[k], c[k], p).q_raw
    # On Python scalars: a dataset episode runs this over every 1 kHz sample, where numpy's
    # per-element indexing would cost more than the arithmetic.
    raw = q_raw.tolist()
    smoothing, on, off = float(p.smoothing), p.on, p.off
    s, q = float(raw[0]), raw[0]
    seq = [q] * n
    for t in range(1, n):
        s += smoothing * (raw[t] - s)
        if s >= on:
            q = 1
        elif s <= off:
            q = 0
        seq[t] = q
    out[:] = seq
    return out
