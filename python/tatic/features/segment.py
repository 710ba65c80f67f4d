"""Contact episodes at the semantic rate, shared by the features, the evaluation and the daemon.

A detected contact episode starts at the first semantic step whose window the detector flags,
and ends after `release_steps` steps without detection (so a Stop's preparatory taps, or a
flicker of the detector, stay one episode).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

ONSET, ACTIVE, RELEASE, IDLE = "onset", "active", "release", "idle"


class ContactSegmenter:
    """Detected contact flag per semantic step -> onset / active / release / idle events."""

    def __init__(self, release_steps: int = 10) -> None:
        self.release_steps = release_steps
        self.reset()

    def reset(self) -> None:
        self.active = False
        self._quiet = 0

    def step(self, contact: bool) -> str:
        if not self.active:
            if contact:
                self.active, self._quiet = True, 0
                return ONSET
            return IDLE
        self._quiet = 0 if contact else self._quiet + 1
        if self._quiet >= self.release_steps:
            self.active = False
            return RELEASE
        return ACTIVE


def segments(contact: ArrayLike, release_steps: int) -> list[tuple[int, int]]:
    """Contact episodes of a whole recording as [start, end) semantic-step ranges.

    `end` is the step at which the segmenter reports the release (exclusive), or the
    recording's length if it is still in contact at the end.
    """
    seg = ContactSegmenter(release_steps)
    out: list[tuple[int, int]] = []
    start = -1
    c = np.asarray(contact, dtype=bool)
    for t, flag in enumerate(c):
        ev = seg.step(bool(flag))
        if ev == ONSET:
            start = t
        elif ev == RELEASE:
            out.append((start, t))
            start = -1
    if start >= 0:
        out.append((start, c.size))
    return out
