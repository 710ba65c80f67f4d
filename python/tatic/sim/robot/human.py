"""The closed-loop simulated person of a scenario: scripted intent, reactive timing.

What is scripted is the intent (operator, where and roughly how hard); when the person lets
go follows what the robot does, as a person watching the arm would:
- a push rises, is held, and is released after its duration; a Guide push is released as soon
  as the robot's path has moved `end_moved` away from where it was heading;
- after a Stop push, once the arm has come to rest, the person taps the arm to resume it and
  taps again if it does not start moving within 1.5 s (at most 3 tries).
The force acts at a point fixed on the touched link, entering its contact surface.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from tatic.sim.robot.executor import Executor
from tatic.sim.robot.scenario import Correction, Scenario
from tatic.sim.robot_files import ARM_LINKS
from tatic.sim.scene import Scene

Array = NDArray[np.float64]
Z = np.array([0.0, 0.0, 1.0])


def _unit(v: Array) -> Array:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _cos_env(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


@dataclass
class Act:
    idx: int
    corr: Correction
    t_on: float
    body: int
    point_local: Array
    direction: Array
    phase: str = "push"  # push -> release -> (stop: still -> taps -> check) -> done
    t_release: float | None = None
    t_off: float | None = None
    t_still: float | None = None
    taps: list[list[float]] = field(default_factory=list)
    tap_t0: float | None = None
    attempts: int = 0
    log: dict[str, Any] = field(default_factory=dict)


class ScenarioHuman:
    def __init__(self, scene: Scene, scenario: Scenario, dt: float) -> None:
        self.scene = scene
        self.sc = scenario
        self.dt = dt
        self.pending = list(enumerate(scenario.correction))
        self.act: Act | None = None
        self.log: list[dict[str, Any]] = []
        self.hw = np.asarray(scenario.task.get("hw", {}).get("centre", [0, 0, 0]), float)

        self.recoveries: list[dict[str, Any]] = []
        self._held_since: float | None = None

    @property
    def done(self) -> bool:
        return not self.pending and self.act is None and not self._stuck

    @property
    def _stuck(self) -> bool:
        return self._held_since is not None

    def _recover(self, t: float, d: mujoco.MjData, ex: Executor) -> None:
        """The robot holds although this person never asked it to stop (a Stop misread):
        once it has stood still for 1 s they tap it to go on, as they would a stopped arm."""
        if not ex.hold:
            self._held_since = None
            return
        self._held_since = self._held_since if self._held_since is not None else t
        if t - self._held_since < 1.0:
            return
        last = self.sc.correction[-1] if self.sc.correction else Correction("stop")
        tap = Correction("stop", link=last.tap_link, direction="oppose", force=0.0,
                         taps=last.taps, tap_force=last.tap_force, tap_s=last.tap_s,
                         tap_gap_s=last.tap_gap_s, tap_delay_s=0.0, tap_link=last.tap_link)
        a = self._start(-1, tap, t, d, ex)
        a.phase = "still"
        a.log["recovery"] = True
        self.act = a
        self._held_since = None

    def _start(self, idx: int, c: Correction, t: float, d: mujoco.MjData, ex: Executor) -> Act:
        link = c.link - 1
        b = int(self.scene.link_body[link])
        pos, rot = d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()
        seg = self.scene.files.segments[ARM_LINKS[link]]
        centre = pos + rot @ seg.point(c.s)
        v = ex.v_ref if np.linalg.norm(ex.v_ref) > 1e-3 else (ex.p[-1] - ex.p[0])
        e1 = _unit(np.asarray(v, float))
        e2 = _unit(np.cross(Z, e1))
        dirn = c.direction
        if dirn == "left":
            f = e2
        elif dirn == "right":
            f = -e2
        elif dirn == "up":
            f = Z.copy()
        elif dirn == "down":
            f = -Z
        elif dirn == "oppose":
            f = -e1
        elif dirn == "away_from_hw":
            f = e2 if float(e2 @ (centre - self.hw)) >= 0 else -e2
        else:
            goal = self.sc.component_position(dirn.split(":", 1)[1])
            g = goal - centre
            g[2] = 0.0
            f = _unit(g)
        if c.elevation_deg:
            el = np.deg2rad(c.elevation_deg)
            f = _unit(np.cos(el) * f + np.sin(el) * Z)
        intended = f.copy()
        if c.aim_deg > 0:
            r = np.random.default_rng(c.aim_seed)
            axis = _unit(np.cross(f, _unit(r.standard_normal(3))))
            ang = np.deg2rad(c.aim_deg)
            f = _unit(f * np.cos(ang) + np.cross(axis, f) * np.sin(ang))
        # The hand presses on the side of the capsule the force points into.
        axis = _unit(rot @ (seg.b - seg.a))
        perp = f - (f @ axis) * axis
        if np.linalg.norm(perp) < 1e-6:
            perp = _unit(np.cross(axis, Z))
        point_w = centre - seg.radius * _unit(perp)
        act = Act(idx=idx, corr=c, t_on=t, body=b, point_local=rot.T @ (point_w - pos),
                  direction=f)
        act.log = {"index": idx, "operator": c.operator, "t_on": t, "segment": ex.segment,
                   "arrivals": ex.arrivals, "sigma_on": ex.sigma, "link": link,
                   "link_name": ARM_LINKS[link], "s": c.s, "direction": intended.tolist(),
                   "applied_direction": f.tolist(),
                   "peak_force": c.force, "point_on": point_w.tolist(),
                   "speed_scale": c.speed_scale if c.operator == "slow" else None,
                   "target": c.target or None,
                   "target_position": (self.sc.component_position(c.target).tolist()
                                       if c.target else None),
                   "end_moved": c.end_moved if c.operator == "guide" else None}
        return act

    def _moved(self, ex: Executor) -> float:
        first = ex.first_path.get(ex.segment)
        if first is None:
            return 0.0
        sig = ex.first_sigma[ex.segment]
        nom = np.array([np.interp(ex.sigma, sig, first[:, i]) for i in range(3)])
        return float(np.linalg.norm(ex.x_des - nom))

    def step(self, t: float, d: mujoco.MjData, ex: Executor,
             hand_speed: float) -> tuple[int, Array, Array] | None:
        """The force this tick: (body, world point, world force) or None."""
        if self.act is None:
            self._recover(t, d, ex)
        if self.act is None:
            if not self.pending:
                return None
            idx, c = self.pending[0]
            if not (ex.arrivals == c.after_arrivals and ex.segment >= 0 and ex.moving()
                    and ex.sigma >= c.at_sigma and not ex.hold):
                return None
            self.pending.pop(0)
            self.act = self._start(idx, c, t, d, ex)
        a = self.act
        c = a.corr
        amp = 0.0
        if a.phase == "push":
            amp = c.force * _cos_env((t - a.t_on) / c.rise_s)
            held = t - a.t_on - c.rise_s
            moved = c.operator == "guide" and held > 0 and self._moved(ex) >= c.end_moved
            if held >= c.duration_s or moved:
                a.phase = "release"
                a.t_release = t
                a.log["released_because"] = "moved" if moved else "duration"
        elif a.phase == "release":
            amp = c.force * (1.0 - _cos_env((t - a.t_release) / c.release_s))
            if t - a.t_release >= c.release_s:
                a.t_off = t
                a.log["t_release"] = a.t_release
                a.log["t_off"] = t
                a.phase = "still" if c.operator == "stop" else "done"
        elif a.phase == "still":
            if hand_speed < 0.005:
                a.t_still = a.t_still or t
                if t - a.t_still >= c.tap_delay_s:
                    a.phase = "taps"
                    a.tap_t0 = t
                    a.attempts += 1
                    period = c.tap_s + c.tap_gap_s
                    a.taps += [[t + k * period, t + k * period + c.tap_s] for k in range(c.taps)]
            else:
                a.t_still = None
        elif a.phase == "taps":
            assert a.tap_t0 is not None
            period = c.tap_s + c.tap_gap_s
            k, r = divmod(t - a.tap_t0, period)
            if k < c.taps and r < c.tap_s:
                amp = c.tap_force * np.sin(np.pi * r / c.tap_s)
            if t - a.tap_t0 >= c.taps * period:
                a.phase = "check"
                a.t_still = t
        elif a.phase == "check":
            if np.linalg.norm(ex.v_ref) > 0.005 and not ex.hold:
                a.log["resumed_at"] = t
                a.phase = "done"
            elif t - (a.t_still or t) > 1.5:
                if a.attempts >= 3:
                    a.phase = "done"
                else:
                    a.phase = "still"
                    a.t_still = None
        if a.phase == "done":
            a.log["taps"] = a.taps
            a.log["attempts"] = a.attempts
            a.log.setdefault("t_off", t)
            (self.recoveries if a.log.get("recovery") else self.log).append(a.log)
            self.act = None
            return None
        if amp <= 0.0:
            return None
        if a.phase in ("taps",):
            # Taps land on the wrist (tap_link), into its surface.
            b = int(self.scene.link_body[c.tap_link - 1])
            seg = self.scene.files.segments[ARM_LINKS[c.tap_link - 1]]
            pos, rot = d.xpos[b], d.xmat[b].reshape(3, 3)
            centre = pos + rot @ seg.point(0.5)
            f = a.direction
            axis = _unit(rot @ (seg.b - seg.a))
            perp = f - (f @ axis) * axis
            p = centre - seg.radius * _unit(perp if np.linalg.norm(perp) > 1e-6
                                            else np.cross(axis, Z))
            return b, p, amp * f
        p = d.xpos[a.body] + d.xmat[a.body].reshape(3, 3) @ a.point_local
        return a.body, p, amp * a.direction
