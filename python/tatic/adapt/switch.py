"""Switch (Sec. IV-F, Eq. 33): commit the selected candidate goal g* = g_k."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def select_goal(target_probs: ArrayLike, admissible: ArrayLike) -> int | None:
    """k_hat = MAP over the two candidates, or None when it names an inadmissible goal or the
    posterior is unusable (then the robot keeps its nominal plan and says so)."""
    p = np.asarray(target_probs, float).reshape(-1)
    a = np.asarray(admissible, bool).reshape(-1)
    if p.size != 2 or a.size != 2 or not np.all(np.isfinite(p)):
        return None
    k = int(np.argmax(p))
    return k if a[k] else None
