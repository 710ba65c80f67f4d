"""Stop (Sec. IV-F): a software hold with the controller active, resumed by repeated taps.

The tap detector reads the estimator's per-sample contact statistic eta_bar (Eq. 4), not the
detector's contact flag: the flag's N_off persistence (50 ms) would merge taps that follow each
other closely. A tap is a short excursion of eta_bar above the threshold; `taps` of them
inside `window_s` make a resume. It is armed only once the Stop push itself has ended and the
contact has stayed clear for `arm_after_s`, so the push that asked for the hold can never
count as its own resume.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TapConfig:
    taps: int = 2  # excursions needed to resume
    min_s: float = 0.015  # shorter is noise
    max_s: float = 0.30  # longer is a push, not a tap (and disarms)
    window_s: float = 1.5  # all taps of a gesture fall inside this span
    arm_after_s: float = 0.3  # quiet time after the Stop push before taps count
    threshold_scale: float = 1.0  # x the estimator's threshold theta_tau


class TapDetector:
    """Feed one sample at a time: `step(stamp, eta_bar)` returns True on a detected gesture."""

    def __init__(self, cfg: TapConfig, threshold: float) -> None:
        self.cfg = cfg
        self.threshold = threshold * cfg.threshold_scale
        self.reset()

    def reset(self) -> None:
        self.armed = False
        self.quiet_since: float | None = None
        self.above_since: float | None = None
        self.taps: list[float] = []
        self.detected = 0

    def step(self, stamp: float, eta_bar: float) -> bool:
        c = self.cfg
        above = eta_bar > self.threshold
        if not self.armed:
            if above:
                self.quiet_since = None
            elif self.quiet_since is None:
                self.quiet_since = stamp
            elif stamp - self.quiet_since >= c.arm_after_s:
                self.armed = True
            return False
        if above:
            if self.above_since is None:
                self.above_since = stamp
            elif stamp - self.above_since > c.max_s:
                # A sustained push: not a tap gesture; wait for quiet again.
                self.armed = False
                self.quiet_since = None
                self.above_since = None
                self.taps.clear()
            return False
        if self.above_since is not None:
            dur = stamp - self.above_since
            self.above_since = None
            if dur >= c.min_s:
                self.taps = [t for t in self.taps if stamp - t <= c.window_s] + [stamp]
                if len(self.taps) >= c.taps:
                    self.detected += 1
                    self.taps.clear()
                    return True
        return False


class Hold:
    """The Stop hold: set on a Stop commit, cleared by a tap gesture (or an explicit resume)."""

    def __init__(self, tap: TapConfig, threshold: float) -> None:
        self.active = False
        self.since: float | None = None
        self.taps = TapDetector(tap, threshold)

    def engage(self, stamp: float) -> None:
        self.active = True
        self.since = stamp
        self.taps.reset()

    def release(self) -> None:
        self.active = False
        self.since = None

    def sample(self, stamp: float, eta_bar: float) -> bool:
        """Per 1 kHz sample while held; True when the taps ask to resume."""
        if not self.active:
            return False
        return self.taps.step(stamp, eta_bar)
