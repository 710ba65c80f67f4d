"""The symbolic task: components, relations, candidate goals, operation space, history H."""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.errors import TaticError

TASK_SCHEMA = "tatic.task/1"
Array = NDArray[np.float64]


@dataclass(frozen=True)
class Component:
    name: str
    position: tuple[float, float, float]
    yaw: float = 0.0  # orientation on the table, rad; the gripper must match it mod pi


def _vec3(v: Any, where: str) -> tuple[float, float, float]:
    try:
        out = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise TaticError(f"task: {where} must be 3 numbers, got {v!r}") from None
    if len(out) != 3 or not all(np.isfinite(out)):
        raise TaticError(f"task: {where} must be 3 finite numbers, got {v!r}")
    return out  # type: ignore[return-value]


def _pairs(v: Any, n: int, where: str) -> tuple[tuple[int, int], ...]:
    out = []
    for p in v or []:
        if (not isinstance(p, (list, tuple)) or len(p) != 2
                or not all(isinstance(i, int) and 0 <= i < n for i in p)):
            raise TaticError(f"task: {where} entries must be [i, j] component indices < {n}, "
                             f"got {p!r}")
        out.append((int(p[0]), int(p[1])))
    return tuple(out)


@dataclass(frozen=True)
class Task:
    components: tuple[Component, ...]
    goals: tuple[int, int]
    hw_centre: tuple[float, float, float]
    hw_radius: float
    hw_pole: tuple[float, float, float] = (0.0, 0.0, 1.0)
    connected: tuple[tuple[int, int], ...] = ()
    prerequisite: tuple[tuple[int, int], ...] = ()  # (a, b): a must be removed before b
    history: tuple[int, ...] = ()
    current: int | None = None
    meta: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def hand_component(self) -> int | None:
        if self.current is not None:
            return self.current
        return self.history[-1] if self.history else None

    def positions(self) -> Array:
        return np.array([c.position for c in self.components], float)

    def yaws(self) -> Array:
        return np.array([c.yaw for c in self.components], float)

    def after(self, k: int) -> Task:
        """The task once component k is removed: H grows, the hand is at k."""
        return replace(self, history=self.history + (int(k),), current=int(k))

    # ------------------------------------------------------------------ wire format
    def to_dict(self) -> dict[str, Any]:
        return {
            "schema": TASK_SCHEMA,
            "components": [{"name": c.name, "position": list(c.position), "yaw": c.yaw}
                           for c in self.components],
            "relations": {"connected": [list(p) for p in self.connected],
                          "prerequisite": [list(p) for p in self.prerequisite]},
            "goals": list(self.goals),
            "hw": {"centre": list(self.hw_centre), "radius": self.hw_radius,
                   "pole": list(self.hw_pole)},
            "history": list(self.history),
            "current": self.current,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, data: str | bytes | dict[str, Any]) -> Task:
        """Parse and check a `tatic.task/1` message; any problem is one TaticError line."""
        if isinstance(data, (str, bytes)):
            try:
                data = json.loads(data)
            except json.JSONDecodeError as exc:
                raise TaticError(f"task: not valid JSON ({exc.msg})") from None
        if not isinstance(data, dict):
            raise TaticError("task: expected a JSON object")
        if data.get("schema") != TASK_SCHEMA:
            raise TaticError(f"task: expected schema {TASK_SCHEMA!r}, got {data.get('schema')!r}")
        raw = data.get("components")
        if not isinstance(raw, list) or len(raw) < 2:
            raise TaticError("task: 'components' must list at least 2 components")
        comps = []
        for i, c in enumerate(raw):
            if not isinstance(c, dict):
                raise TaticError(f"task: components[{i}] must be an object")
            yaw = c.get("yaw", 0.0)
            if not isinstance(yaw, (int, float)) or not np.isfinite(yaw):
                raise TaticError(f"task: components[{i}].yaw must be a finite number")
            comps.append(Component(str(c.get("name", f"c{i}")),
                                   _vec3(c.get("position"), f"components[{i}].position"),
                                   float(yaw)))
        n = len(comps)
        goals = data.get("goals")
        if (not isinstance(goals, list) or len(goals) != 2
                or not all(isinstance(g, int) and 0 <= g < n for g in goals)
                or goals[0] == goals[1]):
            raise TaticError(f"task: 'goals' must be two different component indices < {n}")
        rel = data.get("relations") or {}
        if not isinstance(rel, dict):
            raise TaticError("task: 'relations' must be an object")
        hw = data.get("hw")
        if not isinstance(hw, dict):
            raise TaticError("task: 'hw' must be an object with centre, radius, pole")
        radius = hw.get("radius")
        if not isinstance(radius, (int, float)) or not radius > 0:
            raise TaticError("task: hw.radius must be a number > 0")
        hist = data.get("history") or []
        if not isinstance(hist, list) or not all(isinstance(k, int) and 0 <= k < n
                                                 for k in hist):
            raise TaticError(f"task: 'history' must list component indices < {n}")
        cur = data.get("current")
        if cur is not None and not (isinstance(cur, int) and 0 <= cur < n):
            raise TaticError(f"task: 'current' must be a component index < {n} or null")
        return cls(components=tuple(comps), goals=(goals[0], goals[1]),
                   hw_centre=_vec3(hw.get("centre"), "hw.centre"), hw_radius=float(radius),
                   hw_pole=_vec3(hw.get("pole", [0.0, 0.0, 1.0]), "hw.pole"),
                   connected=_pairs(rel.get("connected"), n, "relations.connected"),
                   prerequisite=_pairs(rel.get("prerequisite"), n, "relations.prerequisite"),
                   history=tuple(hist), current=cur)
