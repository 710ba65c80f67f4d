"""Scenario files (TOML): the cell's task, and the corrections a simulated person makes.

The `[task]` table is what the cell's perception would report (published by `tatic sim` as
tatic.task/1); the daemon never reads the rest. A scenario pins only what it wants of each
`[[correction]]`: the operator, when the person acts (after the robot has reached
`after_arrivals` targets, once the current segment passes `at_sigma`), and optionally where
(`link` 1-based panda_linkN, `s` along its contact segment), which person of the benchmark's
cast (`person`, or `[scenario] person` for all), Slow's wished ratio (`speed_scale`) and
Switch's target component. Everything else (force, timing, direction given the task context,
aim, tremor, where the hand lands, the resume taps) is drawn by the benchmark's person
(`tatic.sim.person`) from the scenario seed (`tatic sim --seed`, `tatic demo --seed`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tatic import config as tconfig
from tatic.errors import TaticError
from tatic.taxonomy import OPERATORS


@dataclass(frozen=True)
class Correction:
    operator: str
    after_arrivals: int = 0
    at_sigma: float = 0.3
    link: int = 0  # 1-based panda_linkN; 0: the person's own preference
    s: float = -1.0  # along the link's contact segment; < 0: where the hand lands on the link
    person: int = -1  # which person of the cast; -1: the scenario's
    speed_scale: float = -1.0  # Slow: the wished speed ratio; < 0: drawn as in the benchmark
    target: str = ""  # Switch: the component the person wants next
    end_moved: float = 0.03  # Guide, Yield: let go once the path moved this far (m)

    def validate(self, where: str) -> None:
        if self.operator not in OPERATORS:
            raise TaticError(f"scenario: {where}.operator must be one of {', '.join(OPERATORS)}")
        if not 0 <= self.link <= 7:
            raise TaticError(f"scenario: {where}.link must be 1..7 (or 0: the person's choice)")
        if not 0.0 <= self.at_sigma < 1.0 or self.s > 1.0:
            raise TaticError(f"scenario: {where} at_sigma in [0, 1), s in [0, 1] (or < 0)")
        if self.operator == "switch" and not self.target:
            raise TaticError(f"scenario: {where}: a Switch needs its target component")


@dataclass(frozen=True)
class ScenarioMeta:
    name: str = "scenario"
    description: str = ""
    person: int = -1  # which person of the benchmark's cast; -1: drawn by the seed
    max_time_s: float = 90.0
    tail_s: float = 1.5  # keep simulating this long after the mission is done


@dataclass(frozen=True)
class Scenario:
    scenario: ScenarioMeta = field(default_factory=ScenarioMeta)
    task: dict[str, Any] = field(default_factory=dict)
    correction: tuple[Correction, ...] = ()

    def task_message(self) -> dict[str, Any]:
        """The tatic.task/1 message: component names may be used in relations and goals."""
        t = dict(self.task)
        comps = t.get("components", [])
        names = [c.get("name") for c in comps]

        def idx(v: Any) -> Any:
            return names.index(v) if isinstance(v, str) and v in names else v

        rel = t.get("relations", {})
        msg = {
            "schema": "tatic.task/1",
            "components": comps,
            "relations": {k: [[idx(a), idx(b)] for a, b in rel.get(k, [])]
                          for k in ("connected", "prerequisite")},
            "goals": [idx(g) for g in t.get("goals", [])],
            "hw": t.get("hw", {}),
            "history": [idx(h) for h in t.get("history", [])],
            "current": idx(t.get("current")),
        }
        return msg

    def component_position(self, name: str) -> np.ndarray:
        for c in self.task.get("components", []):
            if c.get("name") == name:
                return np.asarray(c["position"], float)
        raise TaticError(f"scenario: no component named {name!r}")


def default_scenario_path() -> Path:
    return Path(__file__).resolve().parents[1] / "scenarios" / "default.toml"


def load_scenario(path: str | Path | None = None) -> Scenario:
    p = Path(path) if path else default_scenario_path()
    data = tconfig.load_toml(p)
    sc = tconfig.from_dict(Scenario, data)
    from tatic.planner import Task

    Task.from_json(sc.task_message())  # the task must be a valid tatic.task/1
    for c in sc.correction:
        if c.target:
            sc.component_position(c.target)
    return sc
