"""The rule baseline: a transparent physics reading of one push, not a trained model.

A force against the motion is Slow or Stop (by its peak), a lateral push escaping the nearby
human space is Yield, a push aligned with one candidate goal at an ambiguous planner state is
Switch, anything else is Guide. It consumes the same streaming features as the trained
engines and emits the same output record, so the daemon runs end to end without a model, and
it is the floor a trained model must beat. It sits in the intent layer (below the pipeline
and the training tools) so that `tatic.training.rulefit` can fit its thresholds on datasets
without importing the daemon.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tatic.features.online import FeatureStep
from tatic.features.spec import FeatureSpec
from tatic.intent.decision import DecisionParams
from tatic.taxonomy import GUIDE, N_OPERATORS, SLOW, STOP, SWITCH, YIELD

__all__ = ["Output", "RuleConfig", "RuleEngine"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RuleConfig:
    """The rule baseline (used when no trained model is available; see docs/daemon.md)."""

    min_force: float = 6.0  # N: no decision before the push is this firm
    oppose_cos: float = 0.6  # force against the motion (cos to -e1) above this: Slow/Stop
    stop_force: float = 22.0  # N peak: Stop above, Slow below
    near_hw: float = 0.22  # m outside R_hw within which a lateral push escaping O_hw is Yield
    escape_cos: float = 0.3
    goal_cos: float = 0.6  # alignment with a candidate goal (at an ambiguous state): Switch
    goal_gap: float = 0.3
    oppose_wait_steps: int = 12  # semantic steps an opposing push may rise before Slow vs Stop


@dataclass
class Output:
    probs: Array
    target_probs: Array
    direction: Array
    magnitude: float
    speed_scale: float
    safety_margin: float


class RuleEngine:
    model_id = "rule-baseline/1"

    def __init__(self, cfg: RuleConfig, speed_range: tuple[float, float] = (0.2, 0.8)) -> None:
        self.cfg = cfg
        self.spec = FeatureSpec()
        self.decision = DecisionParams(threshold=0.6, smoothing=0.5, min_steps=6, max_steps=50)
        names = self.spec.all_names
        self._i = {n: names.index(n) for n in names}
        self.speed_range = speed_range
        self.reset()

    def reset(self) -> None:
        self.peak = 0.0
        self.recent: list[float] = []
        self.dir_sum = np.zeros(3)
        self.steps = 0  # semantic steps since the push became firm (>= min_force)
        self.rising = 0  # consecutive steps in which the peak grew

    def step(self, fs: FeatureStep) -> Output:
        x, i, c = fs.x_all, self._i, self.cfg
        f = float(x[i["f_norm"]])
        d = np.array([x[i["f_loc_x"]], x[i["f_loc_y"]], x[i["f_loc_z"]]])
        # The median of the last three steps: a single-window fit at detection or at release,
        # on a not yet (or no longer) isolated link, can be far off.
        self.recent = (self.recent + [f])[-3:]
        last = self.peak
        self.peak = max(self.peak, float(np.median(self.recent)) if len(self.recent) == 3
                        else 0.0)
        self.rising = self.rising + 1 if self.peak > 1.02 * last else 0
        self.steps += int(self.peak >= c.min_force)
        # The direction is read where the push is firm (>= 70 % of its peak so far): at low
        # force the fit's direction is mostly model error (the unknown payload reads as a
        # vertical force), which also rules out the fading end of a push.
        if c.min_force <= f <= 1.5 * max(self.peak, c.min_force) and f >= 0.7 * self.peak:
            self.dir_sum = 0.5 * self.dir_sum + f * d
        n = float(np.linalg.norm(self.dir_sum)) if self.peak >= c.min_force else 0.0
        u = self.dir_sum / n if n > 1e-9 else np.zeros(3)
        probs = np.full(N_OPERATORS, 0.05)
        tprobs = np.array([0.5, 0.5])
        a0, a1 = float(x[i["a_0"]]), float(x[i["a_1"]])
        lo, hi = self.speed_range
        alpha = hi - (hi - lo) * np.clip((self.peak - 5.0) / 12.0, 0.0, 1.0)
        if n <= 1e-9:
            probs[:] = 0.2
        elif -u[0] >= c.oppose_cos:
            if self.peak < c.stop_force and self.rising and self.steps < c.oppose_wait_steps:
                # Against the motion and still rising below the Stop force: Slow or Stop is
                # not yet known. Say so (below any commit threshold) until the push levels off
                # or the wait runs out, so a firm push is not committed as Slow on its rise.
                probs[SLOW] = probs[STOP] = 0.4
            else:
                probs[STOP if self.peak >= c.stop_force else SLOW] = 0.8
        elif (x[i["q"]] > 0.5 and max(a0, a1) >= c.goal_cos
              and abs(a0 - a1) >= c.goal_gap):
            probs[SWITCH] = 0.8
            tprobs = np.array([0.9, 0.1]) if a0 > a1 else np.array([0.1, 0.9])
        elif x[i["d_hw"]] > -c.near_hw and x[i["a_esc"]] >= c.escape_cos:
            probs[YIELD] = 0.8
        else:
            probs[GUIDE] = 0.8
        return Output(probs=probs / probs.sum(), target_probs=tprobs, direction=u,
                      magnitude=float(np.clip((self.peak - 6.0) / 20.0, 0.0, 1.0)),
                      speed_scale=float(alpha),
                      safety_margin=float(np.clip((self.peak - 10.0) / 16.0, 0.0, 1.0)))
