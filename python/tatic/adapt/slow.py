"""Slow (Sec. IV-F, Eq. 32): the clipped speed scale, low-passed to respect acceleration."""

from __future__ import annotations

import math

from tatic.adapt.config import AdaptConfig


class SpeedScaler:
    def __init__(self, cfg: AdaptConfig) -> None:
        self.cfg = cfg
        self.target = 1.0
        self.value = 1.0

    def clip(self, alpha_hat: float) -> float:
        a = float(alpha_hat)
        if not math.isfinite(a):
            return self.cfg.alpha_min  # an unusable prediction slows down, never speeds up
        return min(max(a, self.cfg.alpha_min), self.cfg.alpha_max)

    def set_target(self, alpha_hat: float) -> float:
        self.target = self.clip(alpha_hat)
        return self.target

    def reset(self, value: float = 1.0) -> None:
        self.target = value
        self.value = value

    def step(self, dt: float) -> float:
        """Advance the first-order filter by dt seconds; returns the commanded scale."""
        tau = self.cfg.slow_tau
        a = 1.0 if tau <= 0 else 1.0 - math.exp(-max(dt, 0.0) / tau)
        self.value += a * (self.target - self.value)
        self.value = min(max(self.value, self.cfg.alpha_min), 1.0)
        return self.value
