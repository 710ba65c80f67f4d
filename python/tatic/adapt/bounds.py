"""Whatever the model emits, the adaptation layer sees values inside their domains.

`sanitize` turns any output (NaN, Inf, negative or unnormalised probabilities, a zero or
non-finite direction, parameters out of range) into a `Sane` record. An unusable posterior is
marked invalid and acted on as an abstention: the robot keeps its nominal behaviour.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.taxonomy import MAGNITUDE, N_OPERATORS, N_TARGETS, SAFETY_MARGIN, SPEED_SCALE

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Sane:
    valid: bool  # False: the posterior was unusable; treat as abstained
    probs: Array  # (5,) finite, >= 0, sums to 1
    target_probs: Array  # (2,)
    direction: Array  # (3,) unit, canonical frame; zeros if unusable
    magnitude: float  # [0, 1]
    speed_scale: float  # [0, 1] (the adapter clips it to [alpha_min, alpha_max])
    safety_margin: float  # [0, 1]


def _probs(x: Any, n: int) -> tuple[Array, bool]:
    try:
        p = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return np.full(n, 1.0 / n), False
    if p.size != n or not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
        return np.full(n, 1.0 / n), False
    return p / p.sum(), True


def _scalar(x: Any, default: float) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) else default


def sanitize(out: Any) -> Sane:
    probs, ok_p = _probs(getattr(out, "probs", None), N_OPERATORS)
    tprobs, _ = _probs(getattr(out, "target_probs", None), N_TARGETS)
    try:
        d = np.asarray(getattr(out, "direction", np.zeros(3)), float).reshape(-1)
    except (TypeError, ValueError):
        d = np.zeros(3)
    if d.size != 3 or not np.all(np.isfinite(d)) or np.max(np.abs(d)) < 1e-9:
        d = np.zeros(3)
    else:
        d = d / np.max(np.abs(d))  # rescale first: the norm of huge finite values overflows
        d = d / np.linalg.norm(d)
    return Sane(
        valid=ok_p, probs=probs, target_probs=tprobs, direction=d,
        # Unusable values go to the conservative end: no displacement, slowest speed, the
        # largest safety margin.
        magnitude=MAGNITUDE.clip(_scalar(getattr(out, "magnitude", 0.0), 0.0)),
        speed_scale=SPEED_SCALE.clip(_scalar(getattr(out, "speed_scale", 0.0), 0.0)),
        safety_margin=SAFETY_MARGIN.clip(_scalar(getattr(out, "safety_margin", 1.0), 1.0)),
    )
