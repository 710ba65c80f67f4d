"""Scenario files (TOML): the cell's task, and the corrections a simulated person makes.

The `[task]` table is what the cell's perception would report (published by `tatic sim` as
tatic.task/1); the daemon never reads the rest. Each `[[correction]]` says when the person
acts (after the robot has reached `after_arrivals` targets, once the current segment passes
`at_sigma`), where (`link` 1-based panda_linkN, `s` along its contact segment), which way
(`direction`: left, right, up, down, oppose, away_from_hw, toward:<component>), how hard, and
what they mean by it (operator and intended parameters, used only to judge the outcome).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tatic import config as tconfig
from tatic.errors import TaticError
from tatic.taxonomy import OPERATORS

DIRECTIONS = ("left", "right", "up", "down", "oppose", "away_from_hw")


@dataclass(frozen=True)
class Correction:
    operator: str
    after_arrivals: int = 0
    at_sigma: float = 0.3
    link: int = 6  # 1-based panda_linkN
    s: float = 0.5
    direction: str = "left"
    elevation_deg: float = 0.0  # tilt the direction up (towards e3 / world up) by this angle
    force: float = 15.0  # N peak
    rise_s: float = 0.12
    duration_s: float = 1.2  # hold at peak (Guide: at most; it ends once the path moved)
    release_s: float = 0.12
    end_moved: float = 0.03  # Guide: the person lets go once the path moved this far (m)
    # Intended parameters (judging only): Slow's speed ratio, Switch's component.
    speed_scale: float = 0.5
    target: str = ""
    # Stop: the resume gesture.
    taps: int = 3
    tap_force: float = 14.0
    tap_s: float = 0.08
    tap_gap_s: float = 0.16
    tap_delay_s: float = 0.6  # after the arm is still
    tap_link: int = 7
    # The person's aim: the applied direction is the intended one turned by this angle about a
    # random perpendicular axis (0: exact), drawn with aim_seed.
    aim_deg: float = 0.0
    aim_seed: int = 0

    def validate(self, where: str) -> None:
        if self.operator not in OPERATORS:
            raise TaticError(f"scenario: {where}.operator must be one of {', '.join(OPERATORS)}")
        if not (self.direction in DIRECTIONS or self.direction.startswith("toward:")):
            raise TaticError(f"scenario: {where}.direction {self.direction!r} unknown")
        if not 1 <= self.link <= 7 or not 1 <= self.tap_link <= 7:
            raise TaticError(f"scenario: {where}.link must be 1..7")
        if not 0.0 <= self.at_sigma < 1.0 or not 0.0 <= self.s <= 1.0:
            raise TaticError(f"scenario: {where} at_sigma in [0, 1), s in [0, 1]")


@dataclass(frozen=True)
class ScenarioMeta:
    name: str = "scenario"
    description: str = ""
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
        if c.direction.startswith("toward:"):
            sc.component_position(c.direction.split(":", 1)[1])
        if c.target:
            sc.component_position(c.target)
    return sc


def _person(seed: int) -> Any:
    """One person of the benchmark's cast (tatic.sim.human.make_persons, the dataset's trait
    distributions), drawn by the seed; None if that API is unavailable."""
    try:
        from tatic.sim.config import load_config
        from tatic.sim.human import make_persons

        hcfg = load_config().human
        cast = make_persons(hcfg)
        return cast[int(np.random.default_rng(seed).integers(len(cast)))], tuple(hcfg.links)
    except (ImportError, AttributeError, TypeError):
        return None


def randomize(sc: Scenario, seed: int) -> Scenario:
    """The same script, performed by one person of the benchmark's cast drawn by the seed
    (strength, abruptness, pace, aim error and link preference, as the dataset's simulated
    people), with the spot, phase and intended Slow ratio drawn afresh per correction. The
    push still follows from the intent (Slow's force from its ratio as in the benchmark)."""
    rng = np.random.default_rng(seed)
    got = _person(seed)
    strength, abrupt, pace, aim, weights, links = 1.0, 1.0, 1.0, 8.0, None, (5, 6, 7)
    if got is not None:
        p, links = got
        strength = float(getattr(p, "strength", 1.0))
        abrupt = float(getattr(p, "abruptness", 1.0))
        pace = float(getattr(p, "pace", 1.0))
        aim = float(getattr(p, "aim_error_deg", 8.0))
        weights = np.asarray(getattr(p, "link_weights", np.ones(len(links))), float)
    # The scenario's corrections happen on the forearm and wrist (links 5-7): the person's
    # preference is used among those.
    cand = [k for k in links if k in (5, 6, 7)] or [5, 6, 7]
    w = np.array([weights[list(links).index(k)] if weights is not None else 1.0 for k in cand])
    w = w / w.sum()
    out = []
    for i, c in enumerate(sc.correction):
        ch: dict[str, Any] = {
            "at_sigma": float(np.clip(c.at_sigma + rng.uniform(-0.05, 0.05), 0.1, 0.8)),
            "s": float(np.clip(rng.normal(0.5, 0.15), 0.15, 0.85)),
            "force": c.force * strength * float(rng.uniform(0.9, 1.1)),
            "rise_s": max(0.04, c.rise_s * abrupt),
            "release_s": max(0.04, c.release_s * abrupt),
            "duration_s": c.duration_s * pace * float(rng.uniform(0.9, 1.1)),
            "aim_deg": float(abs(rng.normal(0.0, aim))),
            "aim_seed": int(seed * 1000 + i),
        }
        if c.operator in ("guide", "yield", "switch"):
            ch["link"] = int(rng.choice(cand, p=w))
        if c.operator == "slow":
            a = float(rng.uniform(0.3, 0.7))
            ch["speed_scale"] = a
            ch["force"] = (5.0 + 12.0 * (0.8 - a) / 0.6) * strength
        if c.operator == "stop":
            ch["force"] = float(rng.uniform(25.0, 32.0)) * min(strength, 1.1)
            ch["tap_force"] = float(rng.uniform(12.0, 18.0))
        out.append(dataclasses.replace(c, **ch))
    meta = dataclasses.replace(sc.scenario, name=f"{sc.scenario.name}-seed{seed}")
    return dataclasses.replace(sc, scenario=meta, correction=tuple(out))
