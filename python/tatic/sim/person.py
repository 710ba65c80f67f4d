"""The one simulated person: traits, the per-operator tables, and a push as a state machine.

Both the dataset generator (`tatic.sim.human`, open loop along a planned reference) and the
closed-loop robot process (`tatic sim`, `tatic.sim.robot.human`) make their corrections from
the functions here, so a model meets in the closed loop the person it learned from:
1. the person: strength, abruptness, pace, tremor, aim, link preference (`make_persons`);
2. the intent: the operator's parameters and how firm a push they imply (`draw_intent`);
3. the act: the push's timing (`draw_timing`), its intended direction given the task
   context (`intent_direction`), the direction the hand actually applies (`applied`), the
   tremor and wander (`draw_noise`), and the resume taps after a Stop (`draw_taps`);
4. the push itself (`Push`): rise, hold and release, stepped sample by sample, released early
   when the person sees the robot did what they meant.
How each operator pushes is one row of `[human.<op>]` in the generator config.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tatic.sim.config import HumanConfig, OperatorProfile

Array = NDArray[np.float64]
Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Person:
    pid: int
    strength: float  # multiplies every force
    abruptness: float  # multiplies rise and release times (< 1: abrupt)
    pace: float  # multiplies durations
    tremor_amp: float  # relative to the force, physiological tremor
    tremor_hz: float
    jitter_amp: float  # relative slow wander of the magnitude
    dir_jitter_deg: float  # slow wander of the direction
    aim_error_deg: float  # spread of the fixed per-episode direction error
    vertical_bias: float  # tendency to push slightly down (<0) or up (>0)
    link_weights: tuple[float, ...]  # over HumanConfig.links

    def link_probs(self, prof: OperatorProfile) -> Array:
        """P(link) over HumanConfig.links for a push of this operator."""
        w = np.asarray(self.link_weights) * np.asarray(prof.link_bias)
        return w / w.sum()


def make_persons(cfg: HumanConfig, seed: int | None = None,
                 count: int | None = None) -> list[Person]:
    """A fixed cast drawn from the trait distributions (person_seed by default; the persons
    split passes new_person_seed, the training split its own seed and a larger count: same
    distributions, other people)."""
    tr = cfg.traits
    rng = np.random.default_rng(cfg.person_seed if seed is None else seed)
    out = []
    for pid in range(cfg.persons if count is None else count):
        w = rng.dirichlet(np.full(len(cfg.links), tr.link_concentration))
        out.append(Person(
            pid=pid, strength=float(rng.uniform(*tr.strength)),
            abruptness=float(rng.uniform(*tr.abruptness)), pace=float(rng.uniform(*tr.pace)),
            tremor_amp=float(rng.uniform(*tr.tremor_amp)),
            tremor_hz=float(rng.uniform(*tr.tremor_hz)),
            jitter_amp=float(rng.uniform(*tr.jitter_amp)),
            dir_jitter_deg=float(rng.uniform(*tr.dir_jitter_deg)),
            aim_error_deg=float(rng.uniform(*tr.aim_error_deg)),
            vertical_bias=float(rng.normal(0.0, tr.vertical_bias_std)),
            link_weights=tuple(float(x) for x in 0.7 * w + 0.3 / len(cfg.links)),
        ))
    return out


# ----------------------------------------------------------------------------- geometry

def unit(v: Array) -> Array:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def rotate_random(d: Array, deg: float, rng: np.random.Generator) -> Array:
    """d turned by a random angle (~N(0, deg)) about a random perpendicular axis."""
    axis = unit(np.cross(d, unit(rng.standard_normal(3))))
    ang = np.deg2rad(deg) * rng.standard_normal()
    return unit(d * np.cos(ang) + np.cross(axis, d) * np.sin(ang))


def yaw_rotate(d: Array, deg: float) -> Array:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return unit(np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]]))


def smooth_noise(n: int, rng: np.random.Generator, width: int, dim: int = 1) -> Array:
    """Unit-variance low-pass noise (Hann-filtered white noise), (n, dim)."""
    w = np.hanning(max(width, 3))
    w /= np.sqrt((w**2).sum())
    x = rng.standard_normal((n + w.size, dim))
    return np.stack([np.convolve(x[:, i], w, mode="valid")[:n] for i in range(dim)], axis=1)


def envelope(n: int, dt: float, rise: float, release: float) -> Array:
    t = np.arange(n) * dt
    dur = n * dt
    e = np.ones(n)
    up = t < rise
    e[up] = 0.5 - 0.5 * np.cos(np.pi * t[up] / rise)
    down = t > dur - release
    e[down] = 0.5 - 0.5 * np.cos(np.pi * (dur - t[down]) / release)
    return e


# ----------------------------------------------------------------------------- the intent

@dataclass(frozen=True)
class Intent:
    operator: str
    level: float  # in [0, 1]: how firm a push the intent implies
    magnitude: float | None = None  # Guide m
    safety_margin: float | None = None  # Yield r_s
    speed_scale: float | None = None  # Slow alpha_v


def draw_intent(operator: str, cfg: HumanConfig, rng: np.random.Generator,
                speed_scale: float | None = None) -> Intent:
    """The operator's parameters; `speed_scale` pins a Slow's wish (else drawn)."""
    u = float(rng.uniform())
    if operator == "guide":
        m = float(rng.uniform(0.1, 1.0))
        return Intent(operator, m, magnitude=m)
    if operator == "yield":
        r_s = float(rng.uniform(0.0, 1.0))
        return Intent(operator, r_s, safety_margin=r_s)
    if operator == "slow":
        lo, hi = cfg.speed_scale
        drawn = float(rng.uniform(lo, hi))
        alpha = drawn if speed_scale is None else float(np.clip(speed_scale, lo, hi))
        # A slower wish, a firmer push.
        return Intent(operator, (hi - alpha) / max(hi - lo, 1e-9), speed_scale=alpha)
    return Intent(operator, u)


@dataclass(frozen=True)
class Timing:
    n: int  # planned samples of contact
    magnitude: float  # peak force, N
    rise: float  # s
    release: float  # s


def draw_timing(prof: OperatorProfile, cfg: HumanConfig, person: Person, level: float,
                rng: np.random.Generator, dt: float) -> Timing:
    dur = rng.uniform(*prof.duration) * person.pace
    dur = float(np.clip(dur, *cfg.contact_duration))
    mag = (prof.force[0] + (prof.force[1] - prof.force[0]) * level) * person.strength
    mag *= rng.uniform(0.85, 1.15)
    # rise_level > 0: a firmer push of the same intent also builds up more slowly, so a Stop
    # is either hard or sharp (force and rise each overlap Slow's; together they do less).
    u_rise = prof.rise_level * level + (1.0 - prof.rise_level) * float(rng.uniform())
    rise = (prof.rise[0] + (prof.rise[1] - prof.rise[0]) * u_rise) * person.abruptness
    release = rng.uniform(*prof.release) * person.abruptness
    squeeze = min(1.0, 0.85 * dur / (rise + release))
    return Timing(n=round(dur / dt), magnitude=float(mag), rise=max(rise * squeeze, 0.03),
                  release=max(release * squeeze, 0.03))


def intent_direction(prof: OperatorProfile, e_on: Array, centre: Array, goals: Array,
                     hw_centre: Array, target: int | None, rng: np.random.Generator,
                     near: bool = False, undecided: bool = False,
                     tool: Array | None = None) -> Array:
    """The direction (world, unit) a person with this intent means, given the task context:
    the canonical frame at onset `e_on`, where the hand is (`centre`), the candidate goals,
    O_hw, whether the arm skirts O_hw (`near`), whether the planner is undecided, and where
    the tool is (`tool`; a Switch with `goal_from_tool` pushes toward the goal as seen from
    the tool, where the arm is to go)."""
    h1 = unit(e_on[:, 0] - (e_on[:, 0] @ Z) * Z)
    h2 = np.cross(Z, h1)
    kind = prof.direction
    if kind == "guide":
        return _guide_direction(prof, h1, h2, centre, goals, hw_centre, rng, near, undecided,
                                tool)
    if kind == "oppose":
        return rotate_random(-e_on[:, 0], prof.cone_deg, rng)
    if kind == "goal" or (kind == "lateral" and rng.uniform() < prof.toward_goal):
        origin = tool if (prof.goal_from_tool and tool is not None) else centre
        d = _goal_direction(prof, kind, h1, origin, goals, target, rng)
        # v3 (exclusive): a Switch where the arm skirts O_hw does not lead away from it; that
        # push would mean a Yield.
        esc = _away(prof, centre, hw_centre)
        for _ in range(30 if prof.exclusive and near else 0):
            if d @ esc <= prof.max_escape_cos:
                break
            d = _goal_direction(prof, kind, h1, origin, goals, target, rng)
        return d
    if kind == "escape":
        d = _escape_direction(prof, h2, centre, hw_centre, rng)
        # v3 (exclusive): a Yield while the planner is undecided does not lead toward either
        # candidate; that push would mean a Switch.
        for _ in range(30 if prof.exclusive and undecided else 0):
            if max(unit(np.array([d[0], d[1], 0.0])) @ r for r in _goal_rays(goals, centre)) \
                    <= prof.max_goal_cos:
                break
            d = _escape_direction(prof, h2, centre, hw_centre, rng)
        return d
    az = np.deg2rad(rng.uniform(*prof.azimuth_deg)) * rng.choice([-1.0, 1.0])
    d = np.cos(az) * h1 + np.sin(az) * h2
    return rotate_random(d, prof.cone_deg, rng)


def _away(prof: OperatorProfile, centre: Array, hw_centre: Array) -> Array:
    """"Away from O_hw" as this operator's table measures it: u_esc (Eq. 16) in 3-D, or its
    horizontal part (v3's default: the arm passes above the person's space, so the 3-D u_esc
    mostly points up, and a person moves an intruding arm off their space sideways)."""
    raw = centre - hw_centre
    return unit(raw) if prof.escape_3d else unit(np.array([raw[0], raw[1], 0.0]))


def _goal_rays(goals: Array, centre: Array, flat: bool = True) -> list[Array]:
    rays = []
    for g in goals:
        r = np.asarray(g, float) - centre
        if flat:
            r[2] = 0.0
        rays.append(unit(r))
    return rays


def _goal_direction(prof: OperatorProfile, kind: str, h1: Array, centre: Array, goals: Array,
                    target: int | None, rng: np.random.Generator) -> Array:
    k = target if (kind == "goal" and target is not None) else int(rng.integers(2))
    to_goal = np.asarray(goals[k], float) - centre
    if not prof.goal_3d:
        to_goal[2] = 0.0
    # The arm already moves forward: a redirecting push mostly carries the sideways part of
    # the goal direction.
    to_goal -= rng.uniform(*prof.forward_drop) * (to_goal @ h1) * h1
    d = unit(to_goal)
    if kind == "lateral":
        d = yaw_rotate(d, prof.toward_goal_error_deg * rng.standard_normal())
    elif prof.elevation_deg != (0.0, 0.0):
        # People push "that way" with some lift or press of their own.
        el = np.deg2rad(rng.uniform(*prof.elevation_deg))
        d = unit(np.cos(el) * d + np.sin(el) * Z)
    return d if prof.cone_deg <= 0 else rotate_random(d, prof.cone_deg, rng)


def _escape_direction(prof: OperatorProfile, h2: Array, centre: Array, hw_centre: Array,
                      rng: np.random.Generator) -> Array:
    """Away from O_hw: sideways off the path on the far side, partly along the escape
    direction itself, "away" measured as `_away` does (3-D with escape_3d, else horizontal)."""
    raw = centre - hw_centre
    esc = unit(raw)
    flat = unit(np.array([raw[0], raw[1], 0.0]))
    ref_dir = esc if prof.escape_3d else flat
    away = h2 if flat @ h2 >= 0 else -h2
    away = yaw_rotate(away, prof.azimuth_spread_deg * rng.standard_normal())
    b = rng.uniform(*prof.escape_blend)
    d = rotate_random(unit(b * ref_dir + (1 - b) * away), prof.cone_deg, rng)
    for _ in range(20):  # whatever the spread, the push does lead away from O_hw
        got = d if prof.escape_3d else unit(np.array([d[0], d[1], 0.0]))
        if got @ ref_dir >= prof.min_escape:
            break
        d = unit(d + 0.25 * ref_dir)
    return d


def _guide_direction(prof: OperatorProfile, h1: Array, h2: Array, centre: Array,
                     goals: Array, hw_centre: Array, rng: np.random.Generator, near: bool,
                     undecided: bool, tool: Array | None = None) -> Array:
    """A path-shaping push that means neither of the other lateral operators: while the
    planner is undecided it does not lead toward either candidate goal (that would be a
    Switch), and where the arm skirts O_hw it does not lead away from it (a Yield)."""
    esc = _away(prof, centre, hw_centre)
    # With goal_from_tool the rays are a0's and a1's own: from the tool, in 3-D (the goals lie
    # on the table, below the tool, so a push down would lead toward both).
    from_tool = prof.goal_from_tool and tool is not None
    rays = _goal_rays(goals, tool if from_tool else centre, flat=not from_tool)
    best, best_excess = h2, np.inf
    for _ in range(60):
        az = np.deg2rad(rng.uniform(*prof.azimuth_deg)) * rng.choice([-1.0, 1.0])
        el = np.deg2rad(rng.uniform(*prof.elevation_deg))
        d = np.cos(el) * (np.cos(az) * h1 + np.sin(az) * h2) + np.sin(el) * Z
        d = rotate_random(d, prof.cone_deg, rng)
        flat = d if from_tool else unit(np.array([d[0], d[1], 0.0]))
        excess = max(float(d @ esc - prof.max_escape_cos) if near else 0.0,
                     max(flat @ r for r in rays) - prof.max_goal_cos if undecided else 0.0)
        if excess <= 0.0:
            return d
        if excess < best_excess:
            best, best_excess = d, excess
    # Where no drawn direction means neither a Switch nor a Yield (both constraints bind), the
    # person takes the one that comes closest, not the last one drawn.
    return best


def applied(d: Array, person: Person, rng: np.random.Generator) -> Array:
    """The intent seen through a person: a fixed per-episode aim error and a personal
    vertical habit."""
    a = rotate_random(d, person.aim_error_deg, rng)
    return unit(a + np.array([0.0, 0.0, person.vertical_bias]))


# ----------------------------------------------------------------------------- the push

@dataclass(frozen=True)
class Noise:
    wander: Array  # (n, 3) direction wander, rad-scaled
    tremor: Array  # (n,) relative
    wobble: Array  # (n,) relative


def draw_noise(n: int, person: Person, rng: np.random.Generator, dt: float) -> Noise:
    wander = smooth_noise(n, rng, int(0.25 / dt), 3) * np.deg2rad(person.dir_jitter_deg)
    t = np.arange(n) * dt
    tremor = person.tremor_amp * np.sin(2 * np.pi * person.tremor_hz * t
                                        + rng.uniform(0, 2 * np.pi))
    wobble = person.jitter_amp * smooth_noise(n, rng, int(0.3 / dt))[:, 0]
    return Noise(wander, tremor, wobble)


def wander_directions(base: Array, noise: Noise) -> Array:
    """(n, 3) unit directions: `base` (n, 3) with the person's slow wander across it."""
    w = noise.wander[: base.shape[0]]
    dirs = base + w - np.sum(w * base, axis=1, keepdims=True) * base
    return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


class Push:
    """One push as the person performs it: a cosine rise to the planned peak, a hold, and a
    cosine release, with tremor and wobble. `step()` gives the force magnitude of the next
    sample; `release()` makes the person let go from now on (they saw the robot do what they
    meant, or they give up), with the same release time; `insist()` makes them push on,
    firmer (the robot did something else). `profile()` is the whole push when nobody reacts,
    identical to stepping it."""

    def __init__(self, timing: Timing, noise: Noise, dt: float) -> None:
        self.timing = timing
        self.noise = noise
        self.dt = dt
        self.env = envelope(timing.n, dt, timing.rise, timing.release)
        self.k = 0
        self._rel_from: int | None = None  # sample where an early release began
        self._rel_amp = 1.0  # envelope value at that sample
        self._ins_from: int | None = None  # sample where the person began to insist
        self._ins_amp = 1.0  # envelope value there
        self._ins_gain = 1.0  # the firmer level, relative to the planned peak
        self._ins_ramp = 1  # samples to reach it
        self._ins_end = 0  # sample where they give up (and release)

    def profile(self) -> Array:
        """(n,) force magnitude of the push with no reaction."""
        nz = self.noise
        return self.timing.magnitude * self.env * np.clip(1.0 + nz.wobble + nz.tremor, 0.2,
                                                          None)

    @property
    def done(self) -> bool:
        if self._rel_from is not None:
            return (self.k - self._rel_from) * self.dt >= self.timing.release
        return self._ins_from is None and self.k >= self.timing.n

    @property
    def releasing(self) -> bool:
        return self._rel_from is not None or (
            self._ins_from is None
            and self.k * self.dt > self.timing.n * self.dt - self.timing.release)

    @property
    def insisting(self) -> bool:
        return self._ins_from is not None and self._rel_from is None

    def release(self) -> None:
        if self._rel_from is None and not self.releasing:
            self._rel_from = self.k
            self._rel_amp = self._level(self.k)

    def insist(self, gain: float, ramp_s: float, patience_s: float) -> bool:
        """From now on, ramp up to `gain` times the planned peak over `ramp_s` and push on at
        most `patience_s` before letting go (unless released earlier). Once per push, and
        not once the person has begun to let go; False if refused."""
        if self._ins_from is not None or self.releasing:
            return False
        self._ins_amp = self._level(self.k)
        self._ins_from = self.k
        self._ins_gain = float(gain)
        self._ins_ramp = max(1, round(ramp_s / self.dt))
        self._ins_end = self.k + max(1, round(patience_s / self.dt))
        return True

    def _level(self, k: int) -> float:
        """The envelope (times the insisting gain) at sample k, before any release."""
        if self._ins_from is None or k < self._ins_from:
            return float(self.env[min(k, self.timing.n - 1)])
        x = min((k - self._ins_from) / self._ins_ramp, 1.0)
        return self._ins_amp + (self._ins_gain - self._ins_amp) * (0.5 - 0.5 * np.cos(np.pi * x))

    def noise_index(self, k: int) -> int:
        """The noise sample for push sample k: past the planned length (an insisting push) the
        drawn noise is read back and forth, so it stays continuous."""
        n = self.timing.n
        if k < n or n < 2:
            return min(k, n - 1)
        period = 2 * (n - 1)
        j = k % period
        return j if j < n else period - j

    def step(self) -> float:
        k = self.k
        self.k += 1
        if self.insisting and k >= self._ins_end:
            self._rel_from = k  # they give up
            self._rel_amp = self._level(k)
        if self._rel_from is not None:
            x = (k - self._rel_from) * self.dt / self.timing.release
            if x >= 1.0:
                return 0.0
            e = self._rel_amp * (0.5 + 0.5 * np.cos(np.pi * x))
        elif self._ins_from is not None:
            e = self._level(k)
        elif k >= self.timing.n:
            return 0.0
        else:
            e = float(self.env[k])
        i = self.noise_index(k)
        nz = self.noise
        return float(self.timing.magnitude * e * max(1.0 + nz.wobble[i] + nz.tremor[i], 0.2))


@dataclass(frozen=True)
class Taps:
    spans: tuple[tuple[int, int], ...]  # sample offsets from the first tap, [start, end)
    peak: float  # N
    link: int  # 0-based


def draw_taps(cfg: HumanConfig, person: Person, rng: np.random.Generator, dt: float,
              links: list[int], link_probs: Array) -> Taps:
    """The resume gesture after a Stop hold: a few short taps on a link the person likes."""
    tr = cfg.traits
    n_taps = int(rng.integers(tr.tap_count[0], tr.tap_count[1] + 1))
    spans = []
    k = 0
    for _ in range(n_taps):
        n = round(rng.uniform(*tr.tap_length) / dt)
        spans.append((k, k + n))
        k += n + round(rng.uniform(*tr.tap_gap) / dt)
    link = links[int(rng.choice(len(links), p=link_probs))]
    peak = float(rng.uniform(*tr.tap_force) * person.strength)
    return Taps(tuple(spans), peak, link)
