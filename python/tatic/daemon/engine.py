"""Intent engines: the shipped TCN (tatic.intent) or, when none is available, a rule baseline.

Both consume the same streaming features (tatic.features.online) and emit the same output
record (probs, target_probs, direction, magnitude, speed_scale, safety_margin), so the daemon
does not care which one runs; `status` and every summary name the engine's `model_id`.

The rule baseline is a transparent physics reading of one push, not a trained model: a force
against the motion is Slow or Stop (by its peak), a lateral push escaping the nearby human
space is Yield, a push aligned with one candidate goal at an ambiguous planner state is
Switch, anything else is Guide. It exists so the system runs end to end before (or without)
a trained model, and as the floor a trained model must beat.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from tatic.daemon.config import DaemonConfig, RuleConfig
from tatic.errors import TaticError
from tatic.features.online import FeatureStep
from tatic.features.spec import FeatureSpec
from tatic.intent.decision import DecisionParams
from tatic.taxonomy import GUIDE, N_OPERATORS, SLOW, STOP, SWITCH, YIELD

Array = NDArray[np.float64]


@dataclass
class Output:
    probs: Array
    target_probs: Array
    direction: Array
    magnitude: float
    speed_scale: float
    safety_margin: float


class Engine(Protocol):
    model_id: str
    spec: FeatureSpec
    decision: DecisionParams

    def reset(self) -> None: ...
    def step(self, fs: FeatureStep) -> Any: ...


class ModelEngine:
    def __init__(self, path: str | None, est_config: dict[str, Any] | None) -> None:
        from tatic.intent import load

        try:
            self.model = load(path or None, estimator_config=est_config)
        except TaticError:
            raise
        except Exception as exc:  # a card or weights file that is damaged in a way load()
            # did not foresee: still one clear line, never a traceback
            raise TaticError(f"cannot load the intent model {path or '(shipped)'}: "
                             f"{type(exc).__name__}: {exc}") from None
        self.model_id = self.model.model_id
        self.spec = self.model.spec
        self.decision = self.model.decision
        self._stream = self.model.stream()

    def reset(self) -> None:
        self._stream.reset()

    def step(self, fs: FeatureStep) -> Any:
        return self._stream.step(fs.x)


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


def model_estimator_config(engine: Any) -> dict[str, Any] | None:
    """The estimator config a model's training features came from (its card), if any."""
    model = getattr(engine, "model", None)
    card = getattr(model, "card", None) or {}
    est = card.get("estimator", {}).get("config")
    return dict(est) if isinstance(est, dict) and est else None


def make_engine(cfg: DaemonConfig, est_config: dict[str, Any] | None
                ) -> tuple[Any, list[str]]:
    """The configured engine and the degraded reasons it implies (empty when nominal).

    No silent fallback on an explicit choice: a model the user named (`model`), or
    `engine = "model"`, that cannot load is an error. Only `engine = "auto"` with the shipped
    model falls back to the rule baseline, and that is reported as degraded.
    """
    s = cfg.service
    if s.engine == "rule":
        return RuleEngine(cfg.rule), []
    try:
        return ModelEngine(s.model or None, est_config), []
    except TaticError as exc:
        if s.engine == "model" or s.model:
            raise
        return RuleEngine(cfg.rule), [f"intent model unavailable ({exc}); rule baseline in use"]
