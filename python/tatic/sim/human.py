"""The dataset's simulated human: the person of `tatic.sim.person`, placed along a planned
reference (open loop, as recorded episodes are).

The person, the intent, the push's timing, direction and noise all come from
`tatic.sim.person` (the same functions `tatic sim` uses in the closed loop); this module adds
where and when along the episode's reference the push happens (near or far from O_hw, early or
late: the v3 context), where on the arm's own geometry the hand lands, and for Stop the hold
and the resume taps. docs/simulated-human.md explains each choice.
The same local push can mean different things: Guide, Yield and Switch share their azimuth
range and force profile and differ only in how the push relates to the task context (O_hw, the
candidate goals, the planner's ambiguity); Slow and Stop share the opposing direction and
overlap in force, ramp and duration.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import mujoco
import numpy as np
from numpy.typing import NDArray

from tatic.features import canonical
from tatic.sim.config import OPERATORS, HumanConfig
from tatic.sim.layout import Layout
from tatic.sim.person import (
    Person,
    Push,
    applied,
    draw_intent,
    draw_noise,
    draw_timing,
    envelope,
    intent_direction,
    make_persons,
    rotate_random,
    unit,
    wander_directions,
)
from tatic.sim.robot_files import ARM_LINKS, Segment
from tatic.sim.scene import Scene
from tatic.sim.trajectory import Reference, with_hold

Array = NDArray[np.float64]
Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Context:
    """The task state a push happens in (v3 draws it before the operator)."""

    near: bool  # where a link of the arm skirts O_hw
    late: bool  # in the late half of the onset range
    far_band: float = 0.12  # a far push keeps the contact point this far outside O_hw, m


@dataclass
class Touch:
    """One contact of the hand: a fixed point on a link, a force profile over [k_on, k_off)."""

    link: int  # 0-based into panda_link1..7
    point_local: Array  # (3,) link frame, on a surface of the link's MuJoCo geometry
    k_on: int
    k_off: int  # exclusive
    force: Array  # (k_off - k_on, 3) world


@dataclass
class HumanPlan:
    operator: str
    op_index: int
    person: int
    link: int  # 0-based index into panda_link1..7 (= joint index)
    s: float  # the contact point projected on the estimator's segment of that link, [0,1]
    point_local: Array  # (3,) link frame
    k_on: int
    k_off: int  # exclusive: the push is released here
    force: Array  # (k_off - k_on, 3) world
    direction: Array  # intended direction d (world, unit)
    direction_canonical: Array  # E[k_on]^T d
    frame_onset: Array  # E at onset (3,3)
    magnitude: float | None  # Guide m in [0,1]
    safety_margin: float | None  # Yield r_s in [0,1]
    speed_scale: float | None  # Slow alpha_v
    target: int | None  # Switch k
    peak_force: float
    taps: int  # resume taps after a Stop hold (0 otherwise)
    tap_events: list[Touch] = field(default_factory=list)
    hold: tuple[int, int] | None = None  # (release, resume start) of a Stop hold
    reference: Reference | None = None  # the held reference (Stop), else the nominal one
    capsule_gap: float = 0.0  # contact point's distance outside the estimator's capsule, m
    primitive: int = -1  # which of the link's MuJoCo primitives the hand is on
    near_hw: bool = False  # the push was placed where the arm skirts O_hw

    def touches(self) -> list[Touch]:
        push = Touch(self.link, self.point_local, self.k_on, self.k_off, self.force)
        return [push, *self.tap_events]


@dataclass(frozen=True)
class Primitive:
    kind: int  # mujoco geom type
    size: Array
    pos: Array  # in the link (body) frame
    rot: Array  # geom frame -> body frame
    area: float


def link_primitives(scene: Scene) -> list[list[Primitive]]:
    """The MuJoCo geometry a hand can touch, per link (the URDF's collision primitives, each
    once: MJCF from URDF repeats them as visual and collision geoms)."""
    m = scene.model
    out: list[list[Primitive]] = []
    for b in scene.link_body:
        seen: set[tuple[float, ...]] = set()
        prims = []
        for g in range(m.ngeom):
            if m.geom_bodyid[g] != b:
                continue
            kind = int(m.geom_type[g])
            key = (kind, *np.round(m.geom_size[g], 5), *np.round(m.geom_pos[g], 5),
                   *np.round(m.geom_quat[g], 5))
            if key in seen or kind not in (2, 3, 5, 6):
                continue
            seen.add(key)
            rot = np.empty(9)
            mujoco.mju_quat2Mat(rot, m.geom_quat[g])
            size = m.geom_size[g].copy()
            if kind in (3, 5):  # capsule, cylinder: radius, half-length
                area = 2 * np.pi * size[0] * 2 * size[1]
            elif kind == 6:
                area = 8 * (size[0] * size[1] + size[1] * size[2] + size[0] * size[2])
            else:
                area = 4 * np.pi * size[0] ** 2
            prims.append(Primitive(kind, size, m.geom_pos[g].copy(), rot.reshape(3, 3),
                                   float(area)))
        out.append(prims)
    return out


def surface_point(prim: Primitive, f_body: Array, spread_deg: float,
                  rng: np.random.Generator) -> Array:
    """A point (body frame) on the primitive's surface whose outward normal opposes the force:
    a hand can only push into a surface."""
    fg = prim.rot.T @ f_body
    spread = np.deg2rad(spread_deg)
    if prim.kind in (3, 5):
        r, half = prim.size[0], prim.size[1]
        perp = np.hypot(fg[0], fg[1])
        if perp > 0.35 or prim.kind == 3:
            th = np.arctan2(-fg[1], -fg[0]) + spread * np.clip(rng.standard_normal(), -1.5, 1.5)
            p = np.array([r * np.cos(th), r * np.sin(th), rng.uniform(-0.8, 0.8) * half])
        else:
            rho, ph = 0.7 * r * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
            p = np.array([rho * np.cos(ph), rho * np.sin(ph), -np.sign(fg[2]) * half])
    elif prim.kind == 6:
        i = int(np.argmax(np.abs(fg)))
        p = rng.uniform(-0.8, 0.8, 3) * prim.size
        p[i] = -np.sign(fg[i]) * prim.size[i]
    else:
        p = prim.size[0] * unit(-unit(fg) + 0.3 * rng.standard_normal(3))
    return prim.pos + prim.rot @ p


def project_on_segment(seg: Segment, p: Array) -> tuple[float, float]:
    """(s in [0,1], distance outside the capsule) of a link-frame point against the estimator's
    coarser segment-and-radius model of the link."""
    ab = seg.b - seg.a
    s = float(np.clip((p - seg.a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
    return s, float(np.linalg.norm(p - seg.point(s)) - seg.radius)


class Human:
    def __init__(self, scene: Scene, cfg: HumanConfig, dt: float,
                 person_seed: int | None = None, persons: int | None = None) -> None:
        self.scene = scene
        self.cfg = cfg
        self.dt = dt
        self.persons = make_persons(cfg, person_seed, persons)
        self.prims = link_primitives(scene)
        self.d = mujoco.MjData(scene.model)

    def _link_pose(self, q: Array, link: int) -> tuple[Array, Array]:
        self.d.qpos[:7] = q
        mujoco.mj_kinematics(self.scene.model, self.d)
        b = self.scene.link_body[link]
        return self.d.xpos[b].copy(), self.d.xmat[b].reshape(3, 3).copy()

    def _link_points(self, ref: Reference, ks: NDArray[np.int64], links: list[int]) -> Array:
        """World points (len(ks), len(links), 3): the middle of each link's primitives."""
        out = np.empty((ks.size, len(links), 3))
        mids = [np.mean([p.pos for p in self.prims[j]], axis=0) for j in links]
        for i, k in enumerate(ks):
            self.d.qpos[:7] = ref.q_ref[k]
            mujoco.mj_kinematics(self.scene.model, self.d)
            for li, j in enumerate(links):
                b = self.scene.link_body[j]
                out[i, li] = self.d.xpos[b] + self.d.xmat[b].reshape(3, 3) @ mids[li]
        return out

    def _touch(self, link: int, q: Array, f_dir: Array, rng: np.random.Generator
               ) -> tuple[Array, Array, int]:
        """(point_local, point_world, primitive) where the hand lands for a push along f_dir."""
        pos, rot = self._link_pose(q, link)
        prims = self.prims[link]
        w = np.array([p.area for p in prims])
        i = int(rng.choice(len(prims), p=w / w.sum()))
        p_local = surface_point(prims[i], rot.T @ f_dir, self.cfg.surface_spread_deg, rng)
        return p_local, pos + rot @ p_local, i

    # ------------------------------------------------------------------ the push
    def plan(self, operator: str, ref: Reference, lay: Layout, frames: Array, stride: int,
             rng: np.random.Generator, target: int | None = None,
             context: Context | None = None) -> HumanPlan:
        """The push of one person with this intent. `context` (v3) pins the task state the
        push happens in (near O_hw or not, early or late); None draws it as v2 did, from the
        operator's own `near_hw` probability over the whole onset range."""
        cfg = self.cfg
        prof = cfg.profile(operator)
        person = self.persons[int(rng.integers(len(self.persons)))]
        allowed = [k - 1 for k in cfg.links]
        lw = np.asarray(person.link_weights) * np.asarray(prof.link_bias)
        lw = lw / lw.sum()

        intent = draw_intent(operator, cfg, rng)
        timing = draw_timing(prof, cfg, person, intent.level, rng, self.dt)
        n = timing.n

        k0, k1 = ref.motion
        span = k1 - k0
        lo_k = k0 + int(prof.onset[0] * span)
        hi_k = max(lo_k + 1, min(k0 + int(prof.onset[1] * span), k1 - n - int(0.03 * span)))
        if operator == "stop":
            hi_k = max(lo_k + 1, min(hi_k, k0 + int(cfg.hold.latest_release * span) - n))
        if context is None:
            near = bool(rng.uniform() < prof.near_hw)
        else:
            near = context.near
            mid = (lo_k + hi_k) // 2
            lo_k, hi_k = (mid, hi_k) if context.late else (lo_k, max(mid, lo_k + 1))
        if near:
            link, k_on = self._near_onset(ref, lay, allowed, lw, lo_k, hi_k, rng)
        elif context is not None:
            link, k_on = self._far_onset(ref, lay, allowed, lw, lo_k, hi_k, context.far_band,
                                         rng)
        else:
            link = allowed[int(rng.choice(len(allowed), p=lw))]
            k_on = int(rng.integers(lo_k, hi_k))
        k_off = min(k_on + n, ref.t.size)
        n = k_off - k_on

        e_on = frames[min(k_on // stride, frames.shape[0] - 1)]
        centre = self._link_points(ref, np.array([k_on]), [link])[0, 0]
        if operator == "switch" and target is None:
            adm = [i for i in range(2) if lay.state.admissible[i]] or [0, 1]
            target = int(adm[int(rng.integers(len(adm)))])
        d = intent_direction(prof, e_on, centre, lay.goals(), lay.hw_centre, target, rng,
                             near=near, undecided=lay.state.query_raw == 1,
                             tool=ref.x_ref[k_on])
        # The applied direction is the intent seen through a person (aim, vertical habit),
        # then slow wander during the contact.
        hand = applied(d, person, rng)
        if prof.direction == "oppose":
            # Resisting the motion means following it: the push keeps its relation to the
            # moving reference direction, i.e. it is fixed in the canonical frame.
            idx = np.minimum((k_on + np.arange(n)) // stride, frames.shape[0] - 1)
            base = np.einsum("nij,j->ni", frames[idx], e_on.T @ hand)
        else:
            base = np.tile(hand, (n, 1))
        noise = draw_noise(n, person, rng, self.dt)
        amp = Push(replace(timing, n=n), noise, self.dt).profile()
        force = wander_directions(base, noise) * amp[:, None]

        p_local, _, prim = self._touch(link, ref.q_ref[k_on], hand, rng)
        s, gap = project_on_segment(self.scene.files.segments[ARM_LINKS[link]], p_local)

        plan = HumanPlan(
            operator=operator, op_index=OPERATORS.index(operator), person=person.pid,
            link=link, s=s, point_local=p_local, k_on=k_on, k_off=k_off, force=force,
            direction=d, direction_canonical=e_on.T @ d, frame_onset=e_on,
            magnitude=intent.magnitude, safety_margin=intent.safety_margin,
            speed_scale=intent.speed_scale, target=target,
            peak_force=float(np.max(amp)), taps=0, reference=ref, capsule_gap=gap,
            primitive=prim, near_hw=near,
        )
        if operator == "stop":
            self._hold_and_taps(plan, ref, person, allowed, lw, rng)
        return plan

    def _far_onset(self, ref: Reference, lay: Layout, allowed: list[int], lw: Array,
                   lo_k: int, hi_k: int, band: float, rng: np.random.Generator
                   ) -> tuple[int, int]:
        """A (link, time) where that link is well outside O_hw: the person is not being
        intruded on. The link is drawn by the person's preference among the links that are
        far at some time (so the preference, not how often a link is far, sets the link, as in
        the closed loop), then the time among that link's far times."""
        ks = np.arange(lo_k, hi_k, 20)
        if ks.size == 0:
            ks = np.array([lo_k])
        pts = self._link_points(ref, ks, allowed)
        out = np.linalg.norm(pts - lay.hw_centre, axis=2) - lay.hw_radius  # (k, link)
        ok = out >= band
        if not ok.any():
            ok = out >= out.max() - 1e-9
        w = np.where(ok.any(axis=0), lw, 0.0)
        li = int(rng.choice(len(allowed), p=w / w.sum()))
        times = np.flatnonzero(ok[:, li])
        return allowed[li], int(ks[int(times[int(rng.integers(times.size))])])

    def _near_onset(self, ref: Reference, lay: Layout, allowed: list[int], lw: Array,
                    lo_k: int, hi_k: int, rng: np.random.Generator) -> tuple[int, int]:
        """A (link, time) where that link skirts the boundary of O_hw. The link is drawn by
        the person's preference among the links that do come near (so not always the one
        closest to the hand), the time by closeness to the boundary. Where O_hw sits along the
        path is drawn per layout, so this is tied to no phase or speed of the motion."""
        band = self.cfg.near_hw_band
        ks = np.arange(lo_k, hi_k, 20)
        if ks.size == 0:
            ks = np.array([lo_k])
        pts = self._link_points(ref, ks, allowed)
        gap = np.abs(np.linalg.norm(pts - lay.hw_centre, axis=2) - lay.hw_radius)
        reach = gap.min(axis=0)
        ok = reach <= 2.0 * band
        if not ok.any():
            ok = reach <= reach.min() + 1e-9
        w = np.where(ok, lw, 0.0)
        li = int(rng.choice(len(allowed), p=w / w.sum()))
        wt = np.exp(-0.5 * (gap[:, li] / band) ** 2) + 1e-12
        return allowed[li], int(ks[int(rng.choice(ks.size, p=wt / wt.sum()))])

    def _hold_and_taps(self, plan: HumanPlan, ref: Reference, person: Person,
                       allowed: list[int], lw: Array, rng: np.random.Generator) -> None:
        """The hold the daemon's Stop makes, after the push is released, and the person's
        resume taps during it (their own labelled events)."""
        hc, tr = self.cfg.hold, self.cfg.traits
        dt = self.dt
        ramp = round(hc.ramp_s / dt)
        k_rel = plan.k_off
        k = k_rel + round(rng.uniform(*hc.taps_after) / dt)
        n_taps = int(rng.integers(tr.tap_count[0], tr.tap_count[1] + 1))
        spans = []
        for _ in range(n_taps):
            n = round(rng.uniform(*tr.tap_length) / dt)
            spans.append((k, k + n))
            k += n + round(rng.uniform(*tr.tap_gap) / dt)
        k_resume = spans[-1][1] + round(rng.uniform(*hc.resume_after) / dt)
        held, k_resume = with_hold(ref, k_rel, k_resume - k_rel - ramp, ramp, dt)
        link = allowed[int(rng.choice(len(allowed), p=lw))]
        # A tap presses into the surface, roughly toward the arm, at a rest pose.
        q_rest = held.q_ref[spans[0][0]]
        pos, _ = self._link_pose(q_rest, link)
        inward = rotate_random(unit(np.array([-pos[0], -pos[1], -0.5])), 25.0, rng)
        p_local, _, _ = self._touch(link, q_rest, inward, rng)
        peak = rng.uniform(*tr.tap_force) * person.strength
        events = []
        for a, b in spans:
            env = envelope(b - a, dt, (b - a) * dt / 2, (b - a) * dt / 2)
            events.append(Touch(link, p_local, a, b, np.outer(peak * env, inward)))
        plan.tap_events = events
        plan.taps = n_taps
        plan.hold = (k_rel, k_resume)
        plan.reference = held


def canonical_frames(ref: Reference, stride: int) -> Array:
    """E[t] (Eq. 11-14) at the semantic rate from the reference velocity."""
    return canonical.frames(ref.v_ref[::stride])


def scripted_push(scene: Scene, ref: Reference, link: int, s: float, force: Array, k_on: int,
                  duration_s: float, dt: float, ramp_s: float = 0.05,
                  operator: str = "guide") -> HumanPlan:
    """A deterministic push (no person, no noise) for tests and scenarios: constant world
    force on `link` (0-based) at fraction s of the estimator's segment, on the capsule surface
    the force enters (the dataset's human uses the MuJoCo geometry instead)."""
    d = mujoco.MjData(scene.model)
    d.qpos[:7] = ref.q_ref[k_on]
    mujoco.mj_kinematics(scene.model, d)
    b = scene.link_body[link]
    pos, rot = d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()
    seg = scene.files.segments[ARM_LINKS[link]]
    f = np.asarray(force, float)
    fhat = unit(f)
    axis = unit(rot @ (seg.b - seg.a))
    perp = fhat - (fhat @ axis) * axis
    if np.linalg.norm(perp) < 1e-6:
        perp = unit(np.cross(axis, np.array([0.0, 0.0, 1.0])))
    point_w = pos + rot @ seg.point(s) - seg.radius * unit(perp)
    n = round(duration_s / dt)
    env = envelope(n, dt, ramp_s, ramp_s)
    e = np.eye(3)
    return HumanPlan(
        operator=operator, op_index=OPERATORS.index(operator), person=-1, link=link, s=s,
        point_local=rot.T @ (point_w - pos), k_on=k_on, k_off=min(k_on + n, ref.t.size),
        force=np.outer(env, f)[: max(0, min(n, ref.t.size - k_on))], direction=fhat,
        direction_canonical=fhat, frame_onset=e, magnitude=None, safety_margin=None,
        speed_scale=None, target=None, peak_force=float(np.linalg.norm(f)), taps=0,
        reference=ref,
    )
