"""The closed-loop simulated person of a scenario: the benchmark's person, reacting to the arm.

The scenario pins only what it wants (operator, when, and optionally where, which person of
the cast, Slow's wish and Switch's target); everything else (force, timing, direction given
the task context, aim, tremor, the contact point on the arm's own geometry, the resume taps)
is drawn from the same tables and by the same functions as the dataset's person
(`tatic.sim.person`). What follows the robot is when the person lets go:
- Guide and Yield are released once the robot's path has moved `end_moved` away from where
  it was heading; a Stop push once the arm holds; otherwise after the planned duration;
- a Stop the arm answers by slowing down without holding: the person pushes on, firmer,
  until it holds or they give up (`[human.react]`, tatic.sim.config.ReactConfig);
- after a Stop, once the arm has come to rest, the person taps the arm to resume it and taps
  again if it does not start moving within 1.5 s (at most 3 tries).
The force acts at a point fixed on the touched link, entering its surface.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from tatic.daemon.mission import NEUTRAL
from tatic.features.canonical import CanonicalFrame
from tatic.sim.config import HumanConfig
from tatic.sim.config import load_config as load_generator_config
from tatic.sim.human import Primitive, link_primitives, surface_point
from tatic.sim.person import (
    Person,
    Push,
    Taps,
    applied,
    draw_intent,
    draw_noise,
    draw_taps,
    draw_timing,
    intent_direction,
    make_persons,
    rotate_random,
    unit,
)
from tatic.sim.robot.scenario import Correction, Scenario
from tatic.sim.robot_files import ARM_LINKS, Segment
from tatic.sim.scene import Scene

Array = NDArray[np.float64]
Z = np.array([0.0, 0.0, 1.0])
FRAME_STRIDE = 20  # the canonical frame is tracked at the semantic rate, as in the dataset


@dataclass(frozen=True)
class ArmGeometry:
    """What the person needs of an arm in a MuJoCo model: the bodies of links 1..7, their names
    as the estimator's robot names them, the estimator's capsule per link (where a scenario
    pins `s`) and the surfaces a hand can land on. `tatic sim` takes them from its Panda scene;
    `tatic sim --franky-sim` from franky-sim's FR3 (tatic.sim.robot.franky_world)."""

    link_body: NDArray[np.int64]
    link_names: tuple[str, ...]
    segments: dict[str, Segment]
    prims: list[list[Primitive]]

    @classmethod
    def of_scene(cls, scene: Scene) -> ArmGeometry:
        return cls(scene.link_body, ARM_LINKS, scene.files.segments, link_primitives(scene))


class ArmView(Protocol):
    """What the person sees of the robot's motion: the executor itself in `tatic sim`, the
    protocol's state and commands as observed on a real-arm driver (franky-sim)."""

    segment: int
    sigma: float
    hold: bool
    arrivals: int
    goal: int  # the current path's goal component (NEUTRAL: the waypoint between two)
    x_ref: Array
    v_ref: Array
    x_des: Array
    first_path: dict[int, Array]
    first_sigma: dict[int, Array]

    def moving(self) -> bool: ...


@dataclass
class Act:
    idx: int
    corr: Correction
    person: Person
    rng: np.random.Generator
    t_on: float
    body: int
    point_local: Array
    direction: Array  # applied direction at onset (world)
    local: Array  # the same in the canonical frame at onset (an opposing push follows it)
    push: Push | None = None
    oppose: bool = False
    k: int = 0
    phase: str = "push"  # push -> (stop: still -> taps -> check) -> done
    t_off: float | None = None
    t_still: float | None = None
    gesture: Taps | None = None
    tap_dir: Array = field(default_factory=lambda: np.zeros(3))
    tap_body: int = -1
    tap_point: Array = field(default_factory=lambda: np.zeros(3))
    taps: list[list[float]] = field(default_factory=list)
    # The reaction to a wrong answer (ReactConfig): what this act's person would do, drawn at
    # the onset from a stream of its own (the push itself is drawn as without it).
    react: tuple[float, float, float, float] | None = None  # notice, gain, ramp, patience
    v_top: float = 0.0  # the fastest |v_ref| since the onset
    slowed_since: float | None = None
    tap_t0: float | None = None
    tap_delay: float = 0.6
    attempts: int = 0
    log: dict[str, Any] = field(default_factory=dict)


class ScenarioHuman:
    def __init__(self, scene: Scene | ArmGeometry, scenario: Scenario, dt: float, seed: int = 0,
                 human: HumanConfig | None = None, cast: list[Person] | None = None) -> None:
        self.arm = scene if isinstance(scene, ArmGeometry) else ArmGeometry.of_scene(scene)
        self.sc = scenario
        self.dt = dt
        self.seed = seed
        self.hcfg = human or load_generator_config().human
        # The ID cast (the persons the shipped model's training data was made by) unless the
        # caller gives another (a dataset split's own persons).
        self.cast = cast if cast is not None else make_persons(self.hcfg)
        self.prims = self.arm.prims
        self.allowed = [k - 1 for k in self.hcfg.links]
        pin = scenario.scenario.person
        self.person = self.cast[pin % len(self.cast)] if pin >= 0 else self.cast[
            int(np.random.default_rng([seed, 1]).integers(len(self.cast)))]
        self.pending = list(enumerate(scenario.correction))
        self.act: Act | None = None
        self.log: list[dict[str, Any]] = []
        hw = scenario.task.get("hw", {})
        self.hw = np.asarray(hw.get("centre", [0, 0, 0]), float)
        self.hw_radius = float(hw.get("radius", 0.2))
        self._parts = np.array([c["position"] for c in scenario.task.get("components", [])],
                               float).reshape(-1, 3)
        self.frame = CanonicalFrame()
        self.E = np.eye(3)
        self._tick = 0
        self.recoveries: list[dict[str, Any]] = []
        self._held_since: float | None = None

    @property
    def done(self) -> bool:
        return not self.pending and self.act is None and not self._stuck

    @property
    def _stuck(self) -> bool:
        return self._held_since is not None

    def _rng(self, idx: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence([self.seed, 2, idx + 1]))

    def _recover(self, t: float, d: mujoco.MjData, ex: ArmView) -> None:
        """The robot holds although this person never asked it to stop (a Stop misread):
        once it has stood still for 1 s they tap it to go on, as they would a stopped arm."""
        if not ex.hold:
            self._held_since = None
            return
        self._held_since = self._held_since if self._held_since is not None else t
        if t - self._held_since < 1.0:
            return
        idx = -1 - len(self.recoveries)
        a = Act(idx=idx, corr=Correction("stop"), person=self.person, rng=self._rng(1000 - idx),
                t_on=t, body=-1, point_local=np.zeros(3), direction=np.zeros(3),
                local=np.zeros(3), phase="still", tap_delay=0.0)
        a.log = {"index": idx, "operator": "stop", "t_on": t, "recovery": True}
        self.act = a
        self._held_since = None

    def _link_pose(self, d: mujoco.MjData, link: int) -> tuple[int, Array, Array]:
        b = int(self.arm.link_body[link])
        return b, d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()

    def _surface(self, link: int, rot: Array, f: Array, rng: np.random.Generator,
                 s: float) -> Array:
        """Link-frame point where the hand lands for a push along f: on the estimator's
        capsule at s when the scenario pins s, else on the link's own geometry, as in the
        dataset."""
        if s >= 0:
            seg = self.arm.segments[self.arm.link_names[link]]
            axis = unit(seg.b - seg.a)
            fl = rot.T @ f
            perp = fl - (fl @ axis) * axis
            if np.linalg.norm(perp) < 1e-6:
                perp = unit(np.cross(axis, rot.T @ Z))
            return seg.point(s) - seg.radius * unit(perp)
        prims = self.prims[link]
        w = np.array([p.area for p in prims])
        i = int(rng.choice(len(prims), p=w / w.sum()))
        return surface_point(prims[i], rot.T @ f, self.hcfg.surface_spread_deg, rng)

    def _start(self, idx: int, c: Correction, t: float, d: mujoco.MjData, ex: ArmView) -> Act:
        rng = self._rng(idx)
        person = self.cast[c.person % len(self.cast)] if c.person >= 0 else self.person
        h = self.hcfg
        prof = h.profile(c.operator)
        intent = draw_intent(c.operator, h, rng,
                             speed_scale=c.speed_scale if c.speed_scale > 0 else None)
        timing = draw_timing(prof, h, person, intent.level, rng, self.dt)
        if c.link > 0:
            link = c.link - 1
        else:
            # By the person's preference; a Yield among the links that do skirt O_hw, as the
            # dataset's person does.
            w = person.link_probs(prof)
            if c.operator == "yield":
                near_w = w * np.array([self._near_link(d, j) for j in self.allowed], float)
                w = near_w if near_w.sum() > 0 else w
            link = self.allowed[int(rng.choice(len(self.allowed), p=w / w.sum()))]
        b, pos, rot = self._link_pose(d, link)
        centre = self._centre(d, link)
        near = self._near_link(d, link)
        # The task context as the person sees it, as the dataset's person knows it: the two
        # parts the arm hesitates between while it heads for the neutral waypoint (there a
        # Guide or a Yield does not lead toward either; that push would mean a Switch).
        between = self._undecided_between(ex)
        if c.target:
            goal = self.sc.component_position(c.target)
            goals, undecided = np.stack([goal, goal]), True
        elif between is not None:
            goals, undecided = between, True
        else:
            goals, undecided = np.stack([centre, centre]), False
        d_int = intent_direction(prof, self.E, centre, goals, self.hw, 0 if c.target else None,
                                 rng, near=near, undecided=undecided,
                                 tool=np.array(ex.x_ref, float))
        hand = applied(d_int, person, rng)
        noise = draw_noise(timing.n, person, rng, self.dt)
        p_local = self._surface(link, rot, hand, rng, c.s)
        act = Act(idx=idx, corr=c, person=person, rng=rng, t_on=t, body=b,
                  point_local=p_local, direction=hand, local=self.E.T @ hand,
                  push=Push(timing, noise, self.dt), oppose=prof.direction == "oppose",
                  tap_delay=float(rng.uniform(*h.hold.taps_after)))
        r = h.react
        if r.enabled and c.operator == "stop":
            rr = np.random.default_rng(np.random.SeedSequence([self.seed, 3, idx + 1]))
            act.react = (float(rr.uniform(*r.notice)), float(rr.uniform(*r.gain)),
                         float(rr.uniform(*r.ramp)) * person.abruptness,
                         float(rr.uniform(*r.patience)))
        act.log = {"index": idx, "operator": c.operator, "t_on": t, "segment": ex.segment,
                   "arrivals": ex.arrivals, "sigma_on": ex.sigma, "link": link,
                   "link_name": self.arm.link_names[link], "person": person.pid, "near_hw": near,
                   "direction": d_int.tolist(), "applied_direction": hand.tolist(),
                   "peak_force": timing.magnitude, "rise_s": timing.rise,
                   "planned_s": timing.n * self.dt,
                   "point_on": (pos + rot @ p_local).tolist(),
                   "point_local": p_local.tolist(),
                   "speed_scale": intent.speed_scale, "magnitude": intent.magnitude,
                   "safety_margin": intent.safety_margin,
                   "target": c.target or None,
                   "target_position": (self.sc.component_position(c.target).tolist()
                                       if c.target else None),
                   "end_moved": c.end_moved if c.operator in ("guide", "yield") else None}
        return act

    def _centre(self, d: mujoco.MjData, link: int) -> Array:
        _, pos, rot = self._link_pose(d, link)
        return pos + rot @ np.mean([p.pos for p in self.prims[link]], axis=0)

    def _near_link(self, d: mujoco.MjData, link: int) -> bool:
        gap = abs(float(np.linalg.norm(self._centre(d, link) - self.hw)) - self.hw_radius)
        return gap <= 2.0 * self.hcfg.near_hw_band

    def _near(self, d: mujoco.MjData, c: Correction) -> bool:
        links = [c.link - 1] if c.link > 0 else self.allowed
        return any(self._near_link(d, j) for j in links)

    def _undecided_between(self, ex: ArmView) -> Array | None:
        """(2, 3) the positions of the two parts the arm visibly hesitates between: it heads
        for the neutral waypoint (path goal NEUTRAL) midway above them. None while it heads
        for one part."""
        first = ex.first_path.get(ex.segment)
        if ex.goal != NEUTRAL or first is None or len(self._parts) < 2:
            return None
        end = np.asarray(first[-1], float)[:2]
        pos = self._parts
        n = len(pos)
        _, i, j = min((float(np.linalg.norm(0.5 * (pos[a, :2] + pos[b, :2]) - end)), a, b)
                        for a in range(n) for b in range(a + 1, n))
        return pos[[i, j]]

    def _moved(self, ex: ArmView) -> float:
        first = ex.first_path.get(ex.segment)
        if first is None:
            return 0.0
        sig = ex.first_sigma[ex.segment]
        nom = np.array([np.interp(ex.sigma, sig, first[:, i]) for i in range(3)])
        return float(np.linalg.norm(ex.x_des - nom))

    def _react(self, a: Act, t: float, ex: ArmView) -> None:
        """A Stop answered by slowing down: the arm slows yet does not hold, so the person
        pushes on, firmer (ReactConfig)."""
        push = a.push
        assert push is not None and a.react is not None
        if push.insisting or ex.hold:
            return
        v = float(np.linalg.norm(ex.v_ref))
        a.v_top = max(a.v_top, v)
        slowed = a.v_top > 0.02 and v < self.hcfg.react.slowed * a.v_top
        if not slowed:
            a.slowed_since = None
            return
        a.slowed_since = a.slowed_since if a.slowed_since is not None else t
        notice, gain, ramp, patience = a.react
        if t - a.slowed_since >= notice and push.insist(gain, ramp, patience):
            a.log["insisted_at"] = t
            a.log["insist_gain"] = gain

    def _push_force(self, a: Act, t: float, ex: ArmView) -> Array | None:
        push = a.push
        assert push is not None
        c = a.corr
        if a.react is not None:
            self._react(a, t, ex)
        if (c.operator in ("guide", "yield") and push.k * self.dt > push.timing.rise
                and self._moved(ex) >= c.end_moved):
            push.release()
            a.log.setdefault("released_because", "moved")
        elif c.operator == "stop" and ex.hold and push.k * self.dt > push.timing.rise:
            push.release()
            a.log.setdefault("released_because", "held")
        k = push.noise_index(push.k)
        amp = push.step()
        if push.done:
            a.log.setdefault("released_because",
                             "gave_up" if "insisted_at" in a.log else "duration")
            return None
        base = unit(self.E @ a.local) if a.oppose else a.direction
        w = push.noise.wander[k]
        f = unit(base + w - (w @ base) * base)
        return amp * f

    def _start_taps(self, a: Act, t: float, d: mujoco.MjData) -> None:
        h = self.hcfg
        prof = h.profile("stop")
        g = draw_taps(h, a.person, a.rng, self.dt, self.allowed, a.person.link_probs(prof))
        b, pos, rot = self._link_pose(d, g.link)
        # A tap presses into the surface, roughly toward the arm.
        inward = rotate_random(unit(np.array([-pos[0], -pos[1], -0.5])), 25.0, a.rng)
        a.gesture, a.tap_dir, a.tap_body = g, inward, b
        a.tap_point = self._surface(g.link, rot, inward, a.rng, -1.0)
        a.tap_t0 = t
        a.attempts += 1
        a.taps += [[t + s0 * self.dt, t + s1 * self.dt] for s0, s1 in g.spans]

    def step(self, t: float, d: mujoco.MjData, ex: ArmView,
             hand_speed: float) -> tuple[int, Array, Array] | None:
        """The force this tick: (body, world point, world force) or None."""
        if self._tick % FRAME_STRIDE == 0:
            self.E = self.frame.update(ex.v_ref)
        self._tick += 1
        if self.act is None:
            self._recover(t, d, ex)
        if self.act is None:
            if not self.pending:
                return None
            idx, c = self.pending[0]
            if not (ex.arrivals == c.after_arrivals and ex.segment >= 0 and ex.moving()
                    and ex.sigma >= c.at_sigma and not ex.hold):
                return None
            # A person asks for room as the arm intrudes: a Yield waits until the arm skirts
            # O_hw (as in the benchmark), or the segment is nearly over.
            if c.operator == "yield" and ex.sigma < 0.9 and not self._near(d, c):
                return None
            self.pending.pop(0)
            self.act = self._start(idx, c, t, d, ex)
        a = self.act
        force: Array | None = None
        if a.phase == "push":
            force = self._push_force(a, t, ex)
            if force is None:
                a.t_off = t
                a.log["t_off"] = t
                a.phase = "still" if a.corr.operator == "stop" else "done"
        elif a.phase == "still":
            if hand_speed < 0.005:
                a.t_still = a.t_still or t
                if t - a.t_still >= a.tap_delay:
                    a.phase = "taps"
                    self._start_taps(a, t, d)
            else:
                a.t_still = None
        elif a.phase == "taps":
            assert a.tap_t0 is not None and a.gesture is not None
            k = round((t - a.tap_t0) / self.dt)
            for s0, s1 in a.gesture.spans:
                if s0 <= k < s1:
                    x = (k - s0) / max(s1 - s0, 1)
                    force = a.gesture.peak * float(np.sin(np.pi * x)) * a.tap_dir
            if k >= a.gesture.spans[-1][1]:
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
                    a.tap_delay = 0.3
        if a.phase == "done":
            a.log["taps"] = a.taps
            a.log["attempts"] = a.attempts
            a.log.setdefault("t_off", t)
            (self.recoveries if a.log.get("recovery") else self.log).append(a.log)
            self.act = None
            return None
        if force is None or float(np.linalg.norm(force)) <= 0.0:
            return None
        if a.phase == "taps":
            p = d.xpos[a.tap_body] + d.xmat[a.tap_body].reshape(3, 3) @ a.tap_point
            return a.tap_body, p, force
        p = d.xpos[a.body] + d.xmat[a.body].reshape(3, 3) @ a.point_local
        return a.body, p, force
