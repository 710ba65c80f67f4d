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

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from tatic.daemon.config import DaemonConfig
from tatic.errors import TaticError
from tatic.features.online import FeatureStep
from tatic.features.spec import FeatureSpec
from tatic.intent.decision import DecisionParams
from tatic.intent.rules import RuleEngine

Array = NDArray[np.float64]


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
