"""Which robot the daemon runs, and which robot its estimator config and intent model were
made for (docs/real-arms.md).

The estimator's detection thresholds (`tau_th`, `threshold`, `W_tau`) and friction are one
arm's: on another arm a phantom contact can move the robot and a real push can go unseen, so
a mismatch there is refused unless the config says `allow_robot_mismatch`. The intent model
only chooses among bounded adaptations ([adapt]) and its figures are the training robot's: a
mismatch there runs, reported as degraded.
"""

from __future__ import annotations

from typing import Any

from tatic.errors import TaticError

# Model cards written before they named their robot: all trained on the simulated Panda.
LEGACY_MODEL_ROBOT = "panda"


def model_robot(engine: Any) -> str | None:
    """The robot an engine's model was trained on; None for the rule baseline (no training)."""
    card = getattr(getattr(engine, "model", None), "card", None)
    if not isinstance(card, dict):
        return None
    robot = card.get("robot")
    return robot if isinstance(robot, str) and robot else LEGACY_MODEL_ROBOT


def check_robots(running: str, estimator: str, model: str | None,
                 allow_mismatch: bool) -> dict[str, str]:
    """The degraded reasons (key -> text) a robot mismatch implies; TaticError to refuse."""
    reasons: dict[str, str] = {}
    if estimator != running:
        why = (f"the estimator config was calibrated on the {estimator}, the daemon runs the "
               f"{running}: its detection thresholds and friction are the {estimator}'s")
        if not allow_mismatch:
            raise TaticError(
                f"{why}, so a phantom contact could move this arm and a real push go unseen; "
                f"calibrate an estimator config for the {running} (docs/real-arms.md) and "
                "pass it as [estimator] with robot = \"" + running + "\", or set [service] "
                "allow_robot_mismatch = true")
        reasons["robot_estimator"] = why
    if model is not None and model != running:
        reasons["robot_model"] = (f"the intent model was trained on the {model}, the daemon "
                                  f"runs the {running}: its accuracy figures do not hold here")
    return reasons
