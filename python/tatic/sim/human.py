"""The simulated human: intent first, then the force a person with that intent would apply.

An episode's correction is drawn in three layers (docs/simulated-human.md explains each choice):
1. intent: the operator and its parameters (Guide d, m; Yield r_s; Slow alpha_v; Switch k);
2. the person: strength, timing style, tremor, jitter, preferred links and spots, tapping habit;
3. the physical act: contact link and point, world direction, magnitude and time profile.
Operators are made to overlap as the paper reports (Guide/Yield lateral, Slow/Stop opposing).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from tatic import canonical
from tatic.sim.config import OPERATORS, HumanConfig
from tatic.sim.layout import Layout
from tatic.sim.robot_files import ARM_LINKS
from tatic.sim.scene import Scene
from tatic.sim.trajectory import Reference

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Person:
    pid: int
    strength: float  # multiplies every force
    rise_frac: float  # fraction of the contact spent ramping up
    release_frac: float
    tremor_amp: float  # relative to the force, physiological tremor
    tremor_hz: float
    jitter_amp: float  # relative slow wander of the magnitude
    dir_jitter_deg: float  # slow wander of the direction
    link_weights: tuple[float, ...]  # over HumanConfig.links
    s_mean: float  # preferred spot along a link's segment
    tap_prob: float  # how often this person taps before a Stop push
    duration_scale: float
    vertical_bias: float  # tendency to push slightly down (<0) or up (>0)


def make_persons(cfg: HumanConfig) -> list[Person]:
    """A fixed cast, the same in every split (drawn from person_seed, not the dataset seed)."""
    rng = np.random.default_rng(cfg.person_seed)
    out = []
    for pid in range(cfg.persons):
        w = rng.dirichlet(np.full(len(cfg.links), 0.9))
        out.append(Person(
            pid=pid, strength=float(rng.uniform(0.75, 1.3)),
            rise_frac=float(rng.uniform(0.12, 0.3)), release_frac=float(rng.uniform(0.1, 0.3)),
            tremor_amp=float(rng.uniform(0.02, 0.07)), tremor_hz=float(rng.uniform(7.0, 11.0)),
            jitter_amp=float(rng.uniform(0.04, 0.12)),
            dir_jitter_deg=float(rng.uniform(3.0, 10.0)),
            link_weights=tuple(float(x) for x in 0.7 * w + 0.3 / len(cfg.links)),
            s_mean=float(rng.uniform(0.3, 0.7)), tap_prob=float(rng.uniform(0.2, 0.8)),
            duration_scale=float(rng.uniform(0.85, 1.15)),
            vertical_bias=float(rng.normal(0.0, 0.15)),
        ))
    return out


@dataclass
class HumanPlan:
    operator: str
    op_index: int
    person: int
    link: int  # 0-based index into panda_link1..7 (= joint index)
    s: float  # along the link's contact segment
    point_local: Array  # (3,) link frame, on the capsule surface
    k_on: int
    k_off: int  # exclusive
    force: Array  # (k_off - k_on, 3) world
    direction: Array  # intended direction d (world, unit); Guide/Yield/Switch
    direction_canonical: Array  # E[k_on]^T d
    frame_onset: Array  # E at onset (3,3)
    magnitude: float | None  # Guide m in [0,1]
    safety_margin: float | None  # Yield r_s in [0,1]
    speed_scale: float | None  # Slow alpha_v
    target: int | None  # Switch k
    peak_force: float
    taps: int


def smooth_noise(n: int, rng: np.random.Generator, width: int, dim: int = 1) -> Array:
    """Unit-variance low-pass noise (Hann-filtered white noise), (n, dim)."""
    w = np.hanning(max(width, 3))
    w /= np.sqrt((w**2).sum())
    x = rng.standard_normal((n + w.size, dim))
    out = np.stack([np.convolve(x[:, i], w, mode="valid")[:n] for i in range(dim)], axis=1)
    return out


def envelope(n: int, dt: float, rise: float, release: float) -> Array:
    t = np.arange(n) * dt
    dur = n * dt
    e = np.ones(n)
    up = t < rise
    e[up] = 0.5 - 0.5 * np.cos(np.pi * t[up] / rise)
    down = t > dur - release
    e[down] = 0.5 - 0.5 * np.cos(np.pi * (dur - t[down]) / release)
    return e


def _unit(v: Array) -> Array:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _rotate_random(d: Array, deg: float, rng: np.random.Generator) -> Array:
    """d turned by a random small angle (~N(0, deg)) about a random perpendicular axis."""
    axis = _unit(np.cross(d, _unit(rng.standard_normal(3))))
    ang = np.deg2rad(deg) * rng.standard_normal()
    return _unit(d * np.cos(ang) + np.cross(axis, d) * np.sin(ang))


class Human:
    def __init__(self, scene: Scene, cfg: HumanConfig, dt: float) -> None:
        self.scene = scene
        self.cfg = cfg
        self.dt = dt
        self.persons = make_persons(cfg)
        self.d = mujoco.MjData(scene.model)

    def _link_pose(self, q: Array, link: int) -> tuple[Array, Array]:
        self.d.qpos[:7] = q
        mujoco.mj_kinematics(self.scene.model, self.d)
        b = self.scene.link_body[link]
        return self.d.xpos[b].copy(), self.d.xmat[b].reshape(3, 3).copy()

    def _points_over_time(self, ref: Reference, ks: NDArray[np.int64], links: list[int],
                          s: float) -> Array:
        """World centreline points (len(ks), len(links), 3) along the reference motion."""
        out = np.empty((ks.size, len(links), 3))
        segs = [self.scene.files.segments[ARM_LINKS[j]] for j in links]
        for i, k in enumerate(ks):
            self.d.qpos[:7] = ref.q_ref[k]
            mujoco.mj_kinematics(self.scene.model, self.d)
            for li, (j, sg) in enumerate(zip(links, segs, strict=True)):
                b = self.scene.link_body[j]
                out[i, li] = self.d.xpos[b] + self.d.xmat[b].reshape(3, 3) @ sg.point(s)
        return out

    def plan(self, operator: str, ref: Reference, lay: Layout, frames: Array, stride: int,
             rng: np.random.Generator) -> HumanPlan:
        cfg = self.cfg
        person = self.persons[int(rng.integers(len(self.persons)))]
        allowed = [k - 1 for k in cfg.links]
        lw = np.asarray(person.link_weights)
        s = float(np.clip(rng.normal(person.s_mean, 0.15), 0.05, 0.95))
        of = cfg.operator_force(operator)
        m = alpha = r_s = None
        target = None

        # Intent parameters first; duration follows from intent and the person's pace.
        u = rng.uniform()
        if operator == "guide":
            m = float(rng.uniform(0.1, 1.0))
            level = m
            dur_level = 0.3 + 0.7 * m
        elif operator == "yield":
            r_s = float(rng.uniform(0.0, 1.0))
            level = 0.3 + 0.7 * r_s
            dur_level = u
        elif operator == "slow":
            lo, hi = cfg.speed_scale
            alpha = float(rng.uniform(lo, hi))
            level = (hi - alpha) / max(hi - lo, 1e-9)  # slower wish -> firmer push
            dur_level = 0.5 + 0.5 * u
        elif operator == "stop":
            level = u
            dur_level = rng.uniform()
        else:
            level = u
            dur_level = rng.uniform()
        dur = of.duration[0] + (of.duration[1] - of.duration[0]) * dur_level
        dur *= person.duration_scale * rng.uniform(0.9, 1.1)
        dur = float(np.clip(dur, *cfg.contact_duration))
        n = round(dur / self.dt)
        mag = (of.force[0] + (of.force[1] - of.force[0]) * level) * person.strength
        mag *= rng.uniform(0.85, 1.15)

        k0, k1 = ref.motion
        span = k1 - k0
        lo_k = k0 + int(0.08 * span)
        hi_k = max(lo_k + 1, k1 - n - int(0.04 * span))
        near_boundary = operator == "yield" or (operator == "guide"
                                                and rng.uniform() < cfg.guide_near_boundary)
        if near_boundary:
            link, k_on = self._yield_onset(ref, lay, allowed, lw, s, lo_k, hi_k, rng)
        else:
            link = allowed[int(rng.choice(len(allowed), p=lw / lw.sum()))]
            k_on = int(rng.integers(lo_k, hi_k))
        k_off = min(k_on + n, ref.t.size)
        n = k_off - k_on

        e_on = frames[min(k_on // stride, frames.shape[0] - 1)]
        e1, e2, e3 = e_on[:, 0], e_on[:, 1], e_on[:, 2]
        pos, rot = self._link_pose(ref.q_ref[k_on], link)
        seg = self.scene.files.segments[ARM_LINKS[link]]
        centre_w = pos + rot @ seg.point(s)

        if operator in ("guide", "yield"):
            # Both are lateral pushes of the same shape (paper Sec. V-B: they are the most
            # confused pair). Guide picks a side freely; Yield pushes to the side that leads
            # away from the human's operation space.
            side = float(rng.choice([-1.0, 1.0]))
            if operator == "yield":
                esc = centre_w - lay.hw_centre
                side = 1.0 if esc @ e2 >= 0 else -1.0
            psi = np.deg2rad(np.clip(rng.normal(0.0, 20.0), -45.0, 45.0))
            fwd = np.deg2rad(rng.normal(0.0, 10.0))
            d = _unit(np.cos(psi) * side * e2 + np.sin(psi) * e3 + np.sin(fwd) * e1)
        elif operator in ("slow", "stop"):
            d = _unit(-e1)
        else:
            other = 1 - lay.committed
            target = other if rng.uniform() < cfg.switch_other_prob else lay.committed
            goal = lay.components[lay.candidates[target]]
            to_goal = goal - centre_w
            to_goal[2] = 0.0
            d = _unit(to_goal)

        # The applied direction is the intent seen through a person: a fixed per-episode
        # error, a personal vertical habit, then slow wander during the contact.
        applied = _rotate_random(d, cfg.direction_noise_deg, rng)
        applied = _unit(applied + np.array([0.0, 0.0, person.vertical_bias]))
        wander = smooth_noise(n, rng, int(0.25 / self.dt), 3) * np.deg2rad(person.dir_jitter_deg)
        dirs = applied + wander - (wander @ applied)[:, None] * applied
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)

        rise = max(person.rise_frac * dur, 0.04)
        release = max(person.release_frac * dur, 0.04)
        taps = 0
        if operator == "stop":
            rise = max(0.3 * rise, 0.04)  # decisive onset
            if rng.uniform() < person.tap_prob:
                taps = int(rng.integers(1, 3))
        elif operator == "slow":
            rise = max(rise, 0.3 * dur)  # gentle, sustained
            release = max(release, 0.25 * dur)
        env = self._tapped_envelope(n, dur, rise, release, taps, rng)
        t = np.arange(n) * self.dt
        tremor = person.tremor_amp * np.sin(2 * np.pi * person.tremor_hz * t
                                            + rng.uniform(0, 2 * np.pi))
        wobble = person.jitter_amp * smooth_noise(n, rng, int(0.3 / self.dt))[:, 0]
        amp = mag * env * np.clip(1.0 + wobble + tremor, 0.2, None)
        force = dirs * amp[:, None]

        # The hand presses on the side of the capsule that the force points into.
        axis = _unit(rot @ (seg.b - seg.a))
        perp = applied - (applied @ axis) * axis
        if np.linalg.norm(perp) < 1e-6:
            perp = _unit(np.cross(axis, _unit(rng.standard_normal(3))))
        point_w = centre_w - seg.radius * _unit(perp)
        point_local = rot.T @ (point_w - pos)

        return HumanPlan(
            operator=operator, op_index=OPERATORS.index(operator), person=person.pid, link=link,
            s=s, point_local=point_local, k_on=k_on, k_off=k_off, force=force, direction=d,
            direction_canonical=e_on.T @ d, frame_onset=e_on, magnitude=m, safety_margin=r_s,
            speed_scale=alpha, target=target, peak_force=float(np.max(amp)), taps=taps,
        )

    def _tapped_envelope(self, n: int, dur: float, rise: float, release: float, taps: int,
                         rng: np.random.Generator) -> Array:
        if taps == 0:
            return envelope(n, self.dt, rise, release)
        env = np.zeros(n)
        k = 0
        for _ in range(taps):
            tap_n = int(rng.uniform(0.07, 0.14) / self.dt)
            gap_n = int(rng.uniform(0.08, 0.15) / self.dt)
            if k + tap_n + gap_n > n // 2:
                break
            env[k:k + tap_n] = rng.uniform(0.5, 0.9) * envelope(tap_n, self.dt,
                                                                tap_n * self.dt / 2,
                                                                tap_n * self.dt / 2)
            k += tap_n + gap_n
        rest = n - k
        env[k:] = envelope(rest, self.dt, min(rise, 0.4 * rest * self.dt),
                           min(release, 0.4 * rest * self.dt))
        return env

    def _yield_onset(self, ref: Reference, lay: Layout, allowed: list[int], lw: Array, s: float,
                     lo_k: int, hi_k: int, rng: np.random.Generator) -> tuple[int, int]:
        """Yield happens where the arm skirts the human's space: pick (link, time) with
        weight = person's link preference x closeness of that link to the boundary."""
        ks = np.arange(lo_k, hi_k, 20)
        if ks.size == 0:
            ks = np.array([lo_k])
        pts = self._points_over_time(ref, ks, allowed, s)
        gap = np.linalg.norm(pts - lay.hw_centre, axis=2) - lay.hw_radius
        w = np.exp(-0.5 * (gap / 0.04) ** 2) * lw[None, :]
        w = w.ravel() + 1e-12
        idx = int(rng.choice(w.size, p=w / w.sum()))
        ti, li = divmod(idx, len(allowed))
        return allowed[li], int(ks[ti])


def canonical_frames(ref: Reference, stride: int) -> Array:
    """E[t] (Eq. 8-11) at the semantic rate from the reference velocity."""
    return canonical.frames(ref.v_ref[::stride])


def scripted_push(scene: Scene, ref: Reference, link: int, s: float, force: Array, k_on: int,
                  duration_s: float, dt: float, ramp_s: float = 0.05,
                  operator: str = "guide") -> HumanPlan:
    """A deterministic push (no person, no noise) for tests and scenarios: constant world
    force on `link` (0-based) at fraction s of its segment, on the surface the force enters."""
    d = mujoco.MjData(scene.model)
    d.qpos[:7] = ref.q_ref[k_on]
    mujoco.mj_kinematics(scene.model, d)
    b = scene.link_body[link]
    pos, rot = d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()
    seg = scene.files.segments[ARM_LINKS[link]]
    f = np.asarray(force, float)
    fhat = _unit(f)
    axis = _unit(rot @ (seg.b - seg.a))
    perp = fhat - (fhat @ axis) * axis
    if np.linalg.norm(perp) < 1e-6:
        perp = _unit(np.cross(axis, np.array([0.0, 0.0, 1.0])))
    point_w = pos + rot @ seg.point(s) - seg.radius * _unit(perp)
    n = round(duration_s / dt)
    env = envelope(n, dt, ramp_s, ramp_s)
    e = np.eye(3)
    return HumanPlan(
        operator=operator, op_index=OPERATORS.index(operator), person=-1, link=link, s=s,
        point_local=rot.T @ (point_w - pos), k_on=k_on, k_off=min(k_on + n, ref.t.size),
        force=np.outer(env, f)[: max(0, min(n, ref.t.size - k_on))], direction=fhat,
        direction_canonical=fhat, frame_onset=e, magnitude=None, safety_margin=None,
        speed_scale=None, target=None, peak_force=float(np.linalg.norm(f)), taps=0,
    )
