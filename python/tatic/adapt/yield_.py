"""Yield (Sec. IV-F, Eq. 31): inflate the human's operation space, lay the path around it.

The operation space S_hw is the ball of radius R_hw about O_hw (the half above the table is
what matters). Its Minkowski sum with B(r_bar) is the ball of radius R_hw + r_bar. That zone
goes two ways: the daemon replans the end-effector path around it (here), and every `path`
command carries it as `keep_out`, so the robot's collision-avoidance layer (a CBF velocity
filter, `tatic.adapt.cbf`) keeps the hand, wrist and forearm out of it as well.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from tatic.adapt.config import AdaptConfig
from tatic.adapt.path import Path, Zone

Array = NDArray[np.float64]


def clipped_radius(r_hat: float, cfg: AdaptConfig) -> float:
    """r_bar in [r_min, r_max] from the normalised margin; unusable input -> r_max."""
    r = float(r_hat)
    if not math.isfinite(r):
        return cfg.r_max
    r = min(max(r, 0.0), 1.0)
    return cfg.r_min + r * (cfg.r_max - cfg.r_min)


def inflate(hw_centre: Array, hw_radius: float, r_hat: float, cfg: AdaptConfig) -> Zone:
    """Eq. 31: S_hw (+) B(r_bar) for a ball-shaped S_hw is a ball of radius R_hw + r_bar."""
    return Zone(np.asarray(hw_centre, float).copy(), float(hw_radius) + clipped_radius(r_hat,
                                                                                      cfg))


def _smoothstep(x: Array) -> Array:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def detour(path: Path, zone: Zone, sigma_now: float, cfg: AdaptConfig) -> float:
    """Push the future path out of `zone` (+ margin), blended in over `yield_lead` of phase
    from the current point and out over the last stretch, so neither the robot's current
    reference nor the goal jumps. Returns the largest displacement applied (m)."""
    want = zone.radius + cfg.yield_margin
    x = path.executed
    sig = path.sigma
    w = _smoothstep((sig - sigma_now) / max(cfg.yield_lead, 1e-6))
    w *= _smoothstep((1.0 - sig) / max(cfg.yield_lead, 1e-6))
    rel = x - zone.centre
    # Push sideways and up, never down into the table: the radial direction with its
    # downward part removed.
    total = np.zeros_like(x)
    for _ in range(4):
        cur = x + total
        rel = cur - zone.centre
        dist = np.linalg.norm(rel, axis=1)
        need = np.clip(want - dist, 0.0, None)
        if not np.any(need[w > 1e-3] > 1e-4):
            break
        u = rel / np.maximum(dist, 1e-9)[:, None]
        u[:, 2] = np.maximum(u[:, 2], 0.0)
        u /= np.maximum(np.linalg.norm(u, axis=1), 1e-9)[:, None]
        # Spread the push along the path (a raised-cosine max filter), so the detour is
        # smooth rather than a dent at each offending waypoint.
        half = max(1, int(0.06 * sig.size))
        offs = np.arange(-half, half + 1)
        ker = 0.5 + 0.5 * np.cos(np.pi * offs / (half + 1))
        idx = np.clip(np.arange(sig.size)[:, None] + offs[None, :], 0, sig.size - 1)
        spread = np.max(need[idx] * ker[None, :], axis=1)
        total += (1.05 * np.maximum(spread, need))[:, None] * u * w[:, None]
    path.deform += total
    return float(np.max(np.linalg.norm(total, axis=1))) if total.size else 0.0
