"""Helpers around tatic_core for the features: the robot, the TCP pose, the estimator config.

The semantic windows themselves (tatic_core's estimate per window) are `tatic.pipeline.windows`;
nothing here fits a contact: tatic_core fits each window once, with its own config.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
TCP_OFFSET = 0.1034  # m along the Panda hand's z axis (the TCP the planner references)
HAND_FRAME = "panda_hand"


def default_estimator_config() -> dict[str, Any]:
    """The shipped estimator config (tatic.estimation), the one the shipped model used."""
    from tatic.estimation import load_estimator_config

    return dict(load_estimator_config(None))


def config_fingerprint(cfg: dict[str, Any]) -> str:
    text = json.dumps(cfg, sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def default_robot() -> Any:
    return load_robot("panda")


def load_robot(robot: str = "panda") -> Any:
    """A tatic_core.Robot: a shipped robot by name (models/robots/NAME), or a path to a URDF
    (its `<stem>.tatic.json` next to it). Its `.name` is the robot file's `robot`."""
    import tatic_core as tc
    from tatic import models
    from tatic.errors import TaticError

    if robot.endswith(".urdf") or "/" in robot:
        path = Path(robot)
        if not path.is_file():
            raise TaticError(f"robot URDF not found: {robot}")
    else:
        path = models.urdf_path(robot)
    try:
        return tc.Robot.from_urdf(str(path))
    except (ValueError, OSError) as exc:
        raise TaticError(f"cannot load robot {robot}: {exc}") from None


def hand_frame(robot: Any) -> str:
    """The hand frame the TCP hangs off: `{name}_hand` (panda_hand, fr3_hand), if the robot
    has it, else the Panda's name (an error from link_pose then names the robot's frames)."""
    name = f"{robot.name}_hand"
    return name if name in robot.frame_names else HAND_FRAME


def tcp_pose(robot: Any, q: Array) -> tuple[Array, Array]:
    """TCP orientation and position from the measured joints (forward kinematics). The
    Panda's and the FR3's hands both put the TCP 0.1034 m along the hand's z axis."""
    r, p = robot.link_pose(q, hand_frame(robot))
    return np.asarray(r), np.asarray(p) + TCP_OFFSET * np.asarray(r)[:, 2]
