"""The estimator config: a TOML `[estimator]` table of tatic_core keys (docs/estimator.md).

tatic_core itself checks every key and value (an unknown key is an error that lists all the
known ones), so this module only finds the table and turns tatic_core's ValueError into one
TaticError line.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from tatic.errors import TaticError

ESTIMATOR_CONFIG = Path(__file__).resolve().parent / "estimator.toml"


def load_estimator_config(arg: str | Path | None = None) -> dict[str, Any]:
    """None: the shipped config; else a JSON object literal, or a .json / .toml file (a TOML
    file may hold an `[estimator]` table or the keys at top level). Its `robot` key (the robot
    it was calibrated on) is not a tatic_core key: see `load_estimator_config_robot`."""
    return split_robot(_load(arg))[1]


def load_estimator_config_robot(arg: str | Path | None = None
                                ) -> tuple[str | None, dict[str, Any]]:
    """(the robot the config states it was calibrated on, or None; the tatic_core config)."""
    return split_robot(_load(arg))


def split_robot(cfg: dict[str, Any]) -> tuple[str | None, dict[str, Any]]:
    """A config's `robot` key apart from the tatic_core keys (which reject it)."""
    rest = dict(cfg)
    robot = rest.pop("robot", None)
    if robot is not None and not isinstance(robot, str):
        raise TaticError("estimator config: robot must be a robot name (e.g. \"panda\")")
    return robot, rest


def _load(arg: str | Path | None) -> dict[str, Any]:
    if arg is None:
        return dict(tomllib.loads(ESTIMATOR_CONFIG.read_text())["estimator"])
    text = str(arg).strip()
    try:
        if text.startswith("{"):
            cfg: Any = json.loads(text)
        else:
            path = Path(text)
            if not path.is_file():
                raise TaticError(f"estimator config '{arg}' is neither a JSON object nor a file")
            if path.suffix == ".toml":
                cfg = tomllib.loads(path.read_text())
                cfg = cfg.get("estimator", cfg)
            else:
                cfg = json.loads(path.read_text())
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise TaticError(f"estimator config '{arg}': {exc}") from exc
    if not isinstance(cfg, dict):
        raise TaticError("estimator config must be a JSON object / TOML table")
    return cfg


def config_error(exc: ValueError) -> TaticError:
    """tatic_core's message with "estimator" in front, and "config" said once."""
    msg = str(exc)
    return TaticError("estimator " + msg if msg.startswith("config")
                      else f"estimator config: {msg}")


def make_estimator(robot: Any, config: dict[str, Any]) -> Any:
    """A tatic_core.ContactEstimator, with config errors as one TaticError line."""
    import tatic_core as tc

    try:
        return tc.ContactEstimator(robot, config)
    except ValueError as exc:
        raise config_error(exc) from None
