"""The adaptation layer: a committed operator (and its updates) -> bounded robot commands.

`MotionAdapter` holds the current path and the operator state (Guide deformer, Yield zone,
Slow scaler, Stop hold). It returns command bodies (`kind` + fields of tatic.command/1); the
daemon stamps and publishes them. Every number in a returned command is inside AdaptConfig's
bounds whatever the model emitted (see bounds.sanitize and tests/test_adapt_bounds.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.adapt.bounds import Sane
from tatic.adapt.config import AdaptConfig
from tatic.adapt.guide import GuideDeformer
from tatic.adapt.path import Path, Zone
from tatic.adapt.slow import SpeedScaler
from tatic.adapt.stop import Hold, TapConfig
from tatic.adapt.switch import select_goal
from tatic.adapt.yield_ import inflate, lay_around
from tatic.taxonomy import OPERATORS

Array = NDArray[np.float64]
Command = dict[str, Any]


@dataclass
class Effect:
    """What one decision did, for the intent event and the log."""

    commands: list[Command]
    params: dict[str, Any]  # physical parameters acted on (intent event `params`)
    acted: bool  # False: kept nominal behaviour (abstained, refused or nothing to do)
    note: str = ""


class MotionAdapter:
    def __init__(self, cfg: AdaptConfig, tap: TapConfig | None = None,
                 tap_threshold: float = 1.0) -> None:
        self.cfg = cfg
        self.path: Path | None = None
        self.nominal_duration = 0.0  # the current segment's duration before any detour
        self.guide: GuideDeformer | None = None
        self.zone: Zone | None = None
        self.zone_stamp = 0.0  # when the zone was committed (robot clock)
        self.slow = SpeedScaler(cfg)
        self.hold = Hold(tap or TapConfig(), tap_threshold)
        self.base_speed = 1.0  # planner-side scale (e.g. while heading to a neutral waypoint)
        self._sent_speed = 1.0

    # ------------------------------------------------------------------ path ownership
    def new_path(self, path: Path, base_speed: float = 1.0,
                 stamp: float | None = None) -> list[Command]:
        """A new segment from the planner: Slow ends with the subtask; a Yield zone stays
        until the first segment that starts `yield_keep_s` after its commit (`stamp`: the
        robot clock now; None keeps the zone)."""
        if (self.zone is not None and stamp is not None
                and stamp - self.zone_stamp >= self.cfg.yield_keep_s):
            self.zone = None
        self.path = path
        self.nominal_duration = path.duration
        self.guide = None
        self.slow.reset(1.0)
        self.base_speed = float(np.clip(base_speed, self.cfg.alpha_min, 1.0))
        if self.zone is not None:
            path.keep_out = [self.zone]
            lay_around(path, self.zone, 0.0, self.nominal_duration, self.cfg)
        return [path.to_command(), self._speed_command(force=True)]

    def speed(self) -> float:
        return float(min(self.slow.value, self.base_speed))

    def _speed_command(self, force: bool = False) -> Command:
        s = float(np.clip(self.speed(), self.cfg.alpha_min, 1.0))
        self._sent_speed = s
        return {"kind": "speed", "scale": round(s, 6)}

    # ------------------------------------------------------------------ decisions
    def commit(self, op: str, out: Sane, E: Array, sigma: float, stamp: float,
               hw_centre: Array, hw_radius: float, admissible: Array) -> Effect:
        """Act on a committed operator (MAP of a valid posterior above the threshold)."""
        if op not in OPERATORS:
            return Effect([], {}, False, f"unknown operator {op!r}")
        if self.hold.active and op != "stop":
            return Effect([], {}, False, "held: only taps resume")
        if op == "guide":
            return self._guide(out, E, sigma, first=True)
        if op == "yield":
            self.zone = inflate(hw_centre, hw_radius, out.safety_margin, self.cfg)
            self.zone_stamp = float(stamp)
            params = {"safety_radius": round(self.zone.radius - float(hw_radius), 6),
                      "zone": self.zone.to_dict()}
            if self.path is None:
                return Effect([], params, True, "zone kept for the next path")
            self.path.keep_out = [self.zone]
            moved = lay_around(self.path, self.zone, sigma, self.nominal_duration, self.cfg)
            params["detour_m"] = round(moved, 6)
            return Effect([self.path.to_command()], params, True)
        if op == "slow":
            a = self.slow.set_target(out.speed_scale)
            return Effect([], {"speed_scale": round(a, 6)}, True)
        if op == "stop":
            self.hold.engage(stamp)
            return Effect([{"kind": "hold", "reason": "stop"}], {}, True)
        k = select_goal(out.target_probs, admissible)
        if k is None:
            return Effect([], {"target": None}, False, "target inadmissible or unusable")
        return Effect([], {"target": k}, True)

    def update(self, op: str, out: Sane, E: Array, sigma: float) -> Effect:
        """While the committed contact lasts: Guide keeps injecting increments (Eq. 28)."""
        if self.hold.active:
            return Effect([], {}, False)
        if op == "guide" and self.guide is not None:
            return self._guide(out, E, sigma, first=False)
        if op == "slow":
            # The wish firms up as the push does: follow the prediction while the contact
            # lasts (the low-pass in tick() keeps the commanded scale smooth).
            old = self.slow.target
            a = self.slow.set_target(out.speed_scale)
            return Effect([], {"speed_scale": round(a, 6)}, abs(a - old) > 0.01)
        return Effect([], {}, False)

    def revoke(self, op: str) -> None:
        """A decision is being revised away from `op`: what it would go on doing stops (a
        Guide's increments, a Slow's scaling, which ramps back to nominal). What is already
        executed stays, and a Yield's inflated zone is kept: a revision never removes a
        safety margin."""
        if op == "guide":
            self.guide = None
        elif op == "slow":
            self.slow.set_target(1.0)

    def release(self) -> None:
        self.guide = None

    def _guide(self, out: Sane, E: Array, sigma: float, first: bool) -> Effect:
        if self.path is None or not np.any(out.direction):
            return Effect([], {}, False, "no path or no usable direction")
        if first or self.guide is None:
            self.guide = GuideDeformer(self.cfg)
        inc = self.guide.update(self.path, sigma, out.magnitude, E, out.direction)
        if np.any(inc) and self.zone is not None:
            # A Guide bends the path the person's way, but never back into a Yield zone.
            lay_around(self.path, self.zone, sigma, self.nominal_duration, self.cfg)
        d_world = np.asarray(E, float) @ out.direction
        params = {"direction": [round(float(x), 6) for x in d_world],
                  "magnitude": round(self.cfg.m_max * out.magnitude, 6)}
        if not np.any(inc):
            return Effect([], params, False, "inside the deadband")
        return Effect([self.path.to_command()], params, True)

    # ------------------------------------------------------------------ per step
    def tick(self, dt: float) -> list[Command]:
        """Once per semantic step: the Slow low-pass; a speed command when it moved."""
        self.slow.step(dt)
        if abs(self.speed() - self._sent_speed) > 0.004:
            return [self._speed_command()]
        return []

    def sample(self, stamp: float, eta_bar: float) -> list[Command]:
        """Per 1 kHz sample: the tap detector while held. Returns [resume] on a gesture."""
        if self.hold.sample(stamp, eta_bar):
            self.hold.release()
            return [{"kind": "resume", "reason": "taps"}]
        return []
