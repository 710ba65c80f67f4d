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
    reference nor the goal jumps. Returns the largest displacement applied (m).

    The displacement each waypoint needs (radially out of the ball, never down into the
    table) is smoothed along the path with a Gaussian and scaled until every waypoint is
    clear: one wide, smooth detour rather than a dent per offending waypoint."""
    want = zone.radius + cfg.yield_margin
    sig = path.sigma
    n = sig.size
    w = _smoothstep((sig - sigma_now) / max(cfg.yield_lead, 1e-6))
    w *= _smoothstep((1.0 - sig) / max(cfg.yield_lead, 1e-6))
    half = max(2, int(0.08 * n))
    offs = np.arange(-2 * half, 2 * half + 1)
    ker = np.exp(-0.5 * (offs / half) ** 2)
    total = np.zeros_like(path.nominal)
    for _ in range(6):
        cur = path.executed + total
        rel = cur - zone.centre
        dist = np.linalg.norm(rel, axis=1)
        need = np.clip(want - dist, 0.0, None) * (w > 1e-3)
        if not np.any(need > 1e-4):
            break
        u = rel / np.maximum(dist, 1e-9)[:, None]
        u[:, 2] = np.maximum(u[:, 2], 0.0)
        u /= np.maximum(np.linalg.norm(u, axis=1), 1e-9)[:, None]
        # Where going round the zone's side would take the hand over the robot's own base
        # (a zone reaching to within a few cm of the base axis; the IK then ran the arm into
        # its joint limits there), go over the zone instead.
        ahead = cur + (need + 0.05)[:, None] * u
        over = (need > 1e-4) & (np.linalg.norm(ahead[:, :2], axis=1) < cfg.base_clearance)
        u[over] = (0.0, 0.0, 1.0)
        field = need[:, None] * u
        pad = np.pad(field, ((2 * half, 2 * half), (0, 0)), mode="edge")
        smooth = np.stack([np.convolve(pad[:, i], ker, mode="valid") for i in range(3)],
                          axis=1) / ker.sum()
        smooth *= w[:, None]
        gain = np.einsum("ij,ij->i", smooth, u)
        # Scale so the worst waypoint clears, judged only where the detour is fully blended
        # in (near "now" and the goal the blend, not the scale, decides).
        hit = (need > 1e-4) & (w > 0.5)
        if not np.any(hit):
            break
        scale = float(np.max(need[hit] / np.maximum(gain[hit], 1e-3 * need[hit])))
        total += min(scale, 4.0) * 1.02 * smooth
        # Never more than it takes to clear a waypoint at the zone's centre.
        norm = np.linalg.norm(total, axis=1)
        over = norm > want
        total[over] *= (want / norm[over])[:, None]
    # Slope limit at the anchors: the detour may grow by at most yield_max_step per waypoint
    # away from "now" and from the goal, so a zone covering most of the path cannot make it
    # jump (the ends then stay inside; the robot-side CBF keeps the arm out there).
    i_now = int(np.searchsorted(sig, sigma_now))
    idx = np.arange(n)
    cap = cfg.yield_max_step * np.maximum(np.minimum(idx - i_now, n - 1 - idx), 0)
    norm = np.linalg.norm(total, axis=1)
    over = norm > cap
    total[over] *= (cap[over] / np.maximum(norm[over], 1e-12))[:, None]
    path.deform += total
    return float(np.max(np.linalg.norm(total, axis=1))) if total.size else 0.0


MAX_STRETCH = 3.0


def _arc(x: Array) -> float:
    return float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1))) if len(x) > 1 else 0.0


def keep_pace(path: Path, nominal_duration: float, sigma_now: float) -> float:
    """Stretch the segment's duration so the rest of the path, detour included, is run at
    the nominal path's mean Cartesian speed: a detour lengthens the path, and on the
    nominal time law the arm had to run it up to twice as fast (0.6 m/s where the task runs
    at 0.3), which the contact detector read as a push. Returns the stretch factor (>= 1)."""
    k = int(np.searchsorted(path.sigma, sigma_now))
    nom, exe = _arc(path.nominal[k:]), _arc(path.executed[k:])
    # At most 3x: near a segment's end the nominal remainder can be a few mm, and the arm
    # must not crawl there (the robot-side CBF keeps it out of the zone meanwhile).
    factor = min(max(1.0, exe / nom), MAX_STRETCH) if nom > 1e-9 else 1.0
    path.duration = float(nominal_duration) * factor
    return factor


def lay_around(path: Path, zone: Zone, sigma_now: float, nominal_duration: float,
               cfg: AdaptConfig) -> float:
    """The path laid around `zone` from `sigma_now` on, at the nominal pace (detour, then
    keep_pace): what every caller that keeps a zone does. Returns the detour's size (m)."""
    moved = detour(path, zone, sigma_now, cfg)
    keep_pace(path, nominal_duration, sigma_now)
    return moved
