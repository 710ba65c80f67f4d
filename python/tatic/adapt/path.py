"""The end-effector path the daemon owns: nominal geometry x_d(sigma), deformation d(sigma).

A path is sampled on a uniform phase grid sigma_i in [0, 1]; the executed path is
x_d + d (Eq. 26). The time law is minimum jerk over the nominal duration, so `t` maps each
waypoint to its time from the segment start at speed scale 1; the robot warps time by the
speed scale (Eq. 32) and holds by stopping the warp.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tatic.adapt.config import AdaptConfig

Array = NDArray[np.float64]

_TAU = np.linspace(0.0, 1.0, 2001)
_S = _TAU**3 * (10 - 15 * _TAU + 6 * _TAU**2)


def min_jerk_time(sigma: Array) -> Array:
    """Normalised time tau in [0, 1] at which the min-jerk phase reaches sigma."""
    return np.interp(np.clip(sigma, 0.0, 1.0), _S, _TAU)


@dataclass
class Zone:
    """A keep-out ball: the inflated operation space S_hw (+) B(r_bar) of Eq. 31."""

    centre: Array
    radius: float

    def to_dict(self) -> dict[str, object]:
        return {"centre": [float(x) for x in self.centre], "radius": float(self.radius)}


@dataclass
class Path:
    segment: int
    sigma: Array  # (N,)
    nominal: Array  # (N, 3)
    quat: Array  # (4,) w-x-y-z, held along the segment
    duration: float  # s at speed scale 1
    goal: int  # component index this segment ends at (-1: the neutral waypoint)
    deform: Array = field(default=None)  # type: ignore[assignment]
    keep_out: list[Zone] = field(default_factory=list)
    # The Guide's own share of `deform` (the rest is the Yield detour): its bound m_max
    # applies to this part only, so a Guide can never shrink a safety detour.
    guide: Array = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.deform is None:
            self.deform = np.zeros_like(self.nominal)
        if self.guide is None:
            self.guide = np.zeros_like(self.nominal)

    @property
    def executed(self) -> Array:
        return self.nominal + self.deform

    @property
    def times(self) -> Array:
        return self.duration * min_jerk_time(self.sigma)

    def at(self, sigma: float) -> Array:
        x = self.executed
        return np.array([np.interp(sigma, self.sigma, x[:, i]) for i in range(3)])

    def to_command(self) -> dict[str, object]:
        """The `path` command body (tatic.command/1): waypoints keyed by sigma and time."""
        return {
            "kind": "path",
            "segment": int(self.segment),
            "goal": int(self.goal),
            "sigma": np.round(self.sigma, 6).tolist(),
            "t": np.round(self.times, 6).tolist(),
            "p": np.round(self.executed, 6).tolist(),
            "quat": [float(x) for x in self.quat],
            "keep_out": [z.to_dict() for z in self.keep_out],
        }


def arc_path(segment: int, p0: Array, p1: Array, quat: Array, goal: int, cfg: AdaptConfig,
             arch: float | None = None) -> Path:
    """Lift-transit-descend arc from p0 to p1 (both hover points), min-jerk time law."""
    sg = np.linspace(0.0, 1.0, cfg.waypoints)
    p0 = np.asarray(p0, float)
    p1 = np.asarray(p1, float)
    a = cfg.arch_height if arch is None else arch
    pts = p0 + np.outer(sg, p1 - p0)
    pts[:, 2] += 4.0 * a * sg * (1.0 - sg)
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    dur = max(cfg.min_motion_s, length / cfg.mean_speed)
    return Path(segment=segment, sigma=sg, nominal=pts, quat=np.asarray(quat, float),
                duration=dur, goal=goal)
