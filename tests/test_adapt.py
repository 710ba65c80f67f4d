"""The adaptation layer (Sec. IV-F): each operator's effect and its bounds, any model output."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tatic.adapt import AdaptConfig, MotionAdapter, TapConfig, TapDetector, arc_path, sanitize
from tatic.adapt.cbf import barrier_rows, filter_step
from tatic.adapt.guide import GuideDeformer, bump
from tatic.adapt.yield_ import detour, inflate

CFG = AdaptConfig()
QUAT = np.array([0.0, 1.0, 0.0, 0.0])
E = np.eye(3)


def _path():
    return arc_path(0, np.array([0.4, -0.3, 0.2]), np.array([0.4, 0.3, 0.2]), QUAT, 1, CFG)


class Out:
    def __init__(self, probs, tprobs=(0.5, 0.5), direction=(0, 1, 0), magnitude=0.5,
                 speed_scale=0.5, safety_margin=0.5):
        self.probs = probs
        self.target_probs = tprobs
        self.direction = direction
        self.magnitude = magnitude
        self.speed_scale = speed_scale
        self.safety_margin = safety_margin


def test_bump_shape():
    xi = np.linspace(0, 1, 101)
    b = bump(xi)
    assert b[0] == 0 and b[-1] == 0 and abs(b[50] - 1.0) < 1e-12
    assert np.all(b >= 0) and np.all(b <= 1 + 1e-12)


def test_guide_moves_future_only_toward_direction_and_keeps_endpoint():
    p = _path()
    g = GuideDeformer(CFG)
    d = np.array([0.0, 0.0, 1.0])
    g.update(p, 0.3, 0.5, E, d)
    moved = p.deform @ d
    assert moved.max() > 0.8 * CFG.m_max * 0.5
    assert np.all(np.abs(p.deform[p.sigma <= 0.3]) < 1e-12)  # the past and "now" stay put
    assert np.allclose(p.deform[-1], 0.0)  # endpoint preserved
    # Incremental injection: the same prediction again adds nothing (no drift, Eq. 28).
    before = p.deform.copy()
    g.update(p, 0.32, 0.5, E, d)
    assert np.allclose(before, p.deform)
    # A larger magnitude injects only the difference.
    g.update(p, 0.32, 0.75, E, d)
    assert p.deform[:, 2].max() > moved.max()


def test_guide_deadband_holds_back_small_increments():
    p = _path()
    g = GuideDeformer(CFG)
    small = CFG.deadband / CFG.m_max * 0.5
    assert not np.any(g.update(p, 0.2, small, E, np.array([1.0, 0, 0])))
    assert not np.any(p.deform)


def test_yield_detour_clears_inflated_zone():
    p = _path()
    zone = inflate(np.array([0.4, 0.0, 0.1]), 0.15, 0.5, CFG)
    assert abs(zone.radius - (0.15 + CFG.r_min + 0.5 * (CFG.r_max - CFG.r_min))) < 1e-12
    inside_before = np.linalg.norm(p.executed - zone.centre, axis=1).min()
    assert inside_before < zone.radius
    detour(p, zone, 0.0, CFG)
    dist = np.linalg.norm(p.executed - zone.centre, axis=1)
    core = (p.sigma > CFG.yield_lead) & (p.sigma < 1 - CFG.yield_lead)
    assert dist[core].min() >= zone.radius
    assert np.allclose(p.deform[0], 0) and np.allclose(p.deform[-1], 0)
    assert np.linalg.norm(p.deform, axis=1).max() <= zone.radius + CFG.yield_margin + 1e-9


def test_a_yield_detour_goes_over_the_zone_rather_than_over_the_robots_base():
    # The default scenario's fifth segment: gpu -> drive bay with a Yield zone kept about the
    # person (O_hw 0.62 m out, R_hw 0.34 m, r 0.10 m). Round the zone's side the path passed
    # 4 cm from the base axis, the IK ran joints 2 and 4 into their limits there and the
    # reference fell 4 cm behind its path: a phantom contact in 3 of 3 closed-loop runs.
    p = arc_path(4, np.array([0.36, 0.4, 0.14]), np.array([0.3, -0.18, 0.14]), QUAT, 4, CFG)
    zone = inflate(np.array([0.62, 0.0, 0.0]), 0.34, 0.56, CFG)
    detour(p, zone, 0.0, CFG)
    x = p.executed
    assert np.linalg.norm(x[:, :2], axis=1).min() >= CFG.base_clearance - 0.01
    core = (p.sigma > 0.2) & (p.sigma < 0.8)
    assert (np.linalg.norm(x[core] - zone.centre, axis=1) - zone.radius).min() >= 0.0
    assert x[:, 2].max() <= 0.7  # over the zone, within the Panda's reach


@settings(max_examples=200, deadline=None, derandomize=True)
@given(cx=st.floats(0.2, 0.6), cy=st.floats(-0.3, 0.3), cz=st.floats(0.0, 0.05),
       r=st.floats(0.1, 0.3), sigma=st.floats(0.0, 0.95))
def test_yield_detour_is_bounded_and_smooth_anywhere(cx, cy, cz, r, sigma):
    # S_hw is a hemisphere on the table (O_hw at table height), R_hw as the benchmark draws.
    p = _path()
    zone = inflate(np.array([cx, cy, cz]), r, 1.0, CFG)
    before = p.executed.copy()
    detour(p, zone, sigma, CFG)
    d = np.linalg.norm(p.deform, axis=1)
    assert d.max() <= zone.radius + CFG.yield_margin + 1e-9
    assert np.all(np.abs(p.deform[p.sigma <= sigma]) < 1e-9)  # the past and "now" stay
    step = np.linalg.norm(np.diff(p.executed, axis=0), axis=1)
    # No waypoint-to-waypoint jump: at the anchors the growth is capped at yield_max_step per
    # waypoint; in between the Gaussian smoothing keeps it within twice that.
    assert step.max() <= np.linalg.norm(np.diff(before, axis=0), axis=1).max() \
        + 2 * CFG.yield_max_step


def test_cbf_filter_blocks_motion_into_ball():
    centre, radius = np.zeros(3), 0.2
    pts = np.array([[0.21, 0.0, 0.0]])
    jac = np.zeros((1, 3, 3))
    jac[0] = np.eye(3)
    a, b = barrier_rows(pts, jac, centre, radius, gamma=0.5, activate=0.05)
    dq = filter_step(np.array([-0.05, 0.01, 0.0]), a, b)
    assert np.linalg.norm(pts[0] + dq - centre) - radius >= 0.5 * 0.01 - 1e-9
    assert abs(dq[1] - 0.01) < 1e-12  # tangential motion is untouched


def test_taps_resume_but_a_push_does_not():
    det = TapDetector(TapConfig(), threshold=1.0)
    t = 0.0

    def run(level, dur):
        nonlocal t
        hit = False
        for _ in range(int(dur * 1000)):
            t += 0.001
            hit |= det.step(t, level)
        return hit

    assert not run(5.0, 0.6)  # the Stop push itself
    assert not run(0.0, 0.5)  # quiet: arms
    assert not run(5.0, 0.8)  # a long push is not a tap
    assert not run(0.0, 0.5)
    assert not run(5.0, 0.08)
    assert not run(0.0, 0.15)
    assert run(5.0, 0.08) or run(0.0, 0.05)  # second tap completes the gesture


floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(probs=st.lists(floats, min_size=0, max_size=6), tp=st.lists(floats, min_size=0,
       max_size=3), d=st.lists(floats, min_size=0, max_size=4), m=floats, a=floats, r=floats,
       op=st.sampled_from(["guide", "yield", "slow", "stop", "switch"]),
       sigma=st.floats(-1, 2), reps=st.integers(1, 5))
def test_commands_stay_in_bounds_whatever_the_model_says(probs, tp, d, m, a, r, op, sigma,
                                                         reps):
    ad = MotionAdapter(CFG)
    ad.new_path(_path())
    hw, rhw = np.array([0.4, 0.0, 0.0]), 0.15
    out = sanitize(Out(probs, tp, d, m, a, r))
    assert np.isfinite(out.probs).all() and abs(out.probs.sum() - 1) < 1e-9
    cmds = []
    eff = ad.commit(op, out, E, sigma, 1.0, hw, rhw, np.array([True, False]))
    cmds += eff.commands
    for _ in range(reps):
        cmds += ad.update(op, out, E, sigma).commands
        cmds += ad.tick(0.02)
    for c in cmds:
        if c["kind"] == "speed":
            assert CFG.alpha_min <= c["scale"] <= 1.0
        if c["kind"] == "path":
            p = np.asarray(c["p"])
            assert np.all(np.isfinite(p))
            dev = np.linalg.norm(p - ad.path.nominal, axis=1)
            assert dev.max() <= max(CFG.m_max, CFG.r_max + rhw + CFG.yield_margin) + 1e-9
            assert np.allclose(p[-1], ad.path.nominal[-1])
            for z in c["keep_out"]:
                assert rhw + CFG.r_min - 1e-12 <= z["radius"] <= rhw + CFG.r_max + 1e-12
    if op == "switch":
        assert eff.params.get("target") in (None, 0)  # never the inadmissible goal
    assert CFG.alpha_min <= ad.speed() <= 1.0


def test_a_guide_after_a_yield_keeps_the_safety_detour() -> None:
    # Seen in the closed loop: a contact read as Guide right after a Yield clipped the whole
    # deformation (the detour included) to the Guide's m_max, and the arm drove back into
    # the person's zone. The Guide's bound is on its own bend; the zone stays clear.
    ad = MotionAdapter(CFG)
    ad.new_path(_path())
    hw, rhw = np.array([0.4, 0.0, 0.1]), 0.15
    y = ad.commit("yield", sanitize(Out([0, 1, 0, 0, 0], safety_margin=1.0)), E, 0.1, 1.0, hw,
                  rhw, np.array([True, True]))
    assert y.acted
    zone = ad.zone
    core = (ad.path.sigma > 0.35) & (ad.path.sigma < 1 - CFG.yield_lead)
    detour_before = np.linalg.norm(ad.path.deform, axis=1).max()
    assert detour_before > 2 * CFG.m_max  # the detour is larger than any Guide may bend
    # A Guide toward the zone's centre, as hard as the model may say.
    toward = (hw - ad.path.at(0.4)) / np.linalg.norm(hw - ad.path.at(0.4))
    g = sanitize(Out([1, 0, 0, 0, 0], direction=toward, magnitude=1.0))
    assert ad.commit("guide", g, E, 0.3, 2.0, hw, rhw, np.array([True, True])).acted
    for _ in range(5):
        ad.update("guide", g, E, 0.3)
    dist = np.linalg.norm(ad.path.executed - zone.centre, axis=1)
    assert dist[core].min() >= zone.radius - 1e-6
    assert np.linalg.norm(ad.path.guide, axis=1).max() <= CFG.m_max + 1e-12
    assert np.linalg.norm(ad.path.deform, axis=1).max() >= 0.9 * detour_before


def test_a_yield_detour_is_run_at_the_nominal_pace() -> None:
    # The detour lengthens the path; on the nominal time law the arm ran it up to twice as
    # fast, and the contact detector read that as a push (a phantom commit 0.5 s after every
    # Yield in the closed loop). The rest of the segment keeps the nominal mean speed.
    ad = MotionAdapter(CFG)
    p = _path()
    ad.new_path(p)
    d0 = p.duration
    hw, rhw = np.array([0.4, 0.0, 0.1]), 0.15
    ad.commit("yield", sanitize(Out([0, 1, 0, 0, 0], safety_margin=1.0)), E, 0.2, 1.0, hw, rhw,
              np.array([True, True]))

    def mean_speed(x: np.ndarray, t: np.ndarray, k: int) -> float:
        return float(np.sum(np.linalg.norm(np.diff(x[k:], axis=0), axis=1)) / (t[-1] - t[k]))

    k = int(np.searchsorted(p.sigma, 0.2))
    t_nom = d0 * (p.times / p.duration)
    assert p.duration > 1.2 * d0  # this detour is long
    assert mean_speed(p.executed, p.times, k) <= mean_speed(p.nominal, t_nom, k) * (1 + 1e-9)
    cmd = p.to_command()
    assert cmd["t"][-1] == round(p.duration, 6)


def test_a_yield_zone_is_kept_for_yield_keep_s_then_dropped_at_a_new_segment() -> None:
    ad = MotionAdapter(CFG)
    ad.new_path(_path(), stamp=0.0)
    out = sanitize(Out([0, 1, 0, 0, 0], safety_margin=0.5))
    hw, rhw = np.array([0.4, 0.0, 0.1]), 0.15
    ad.commit("yield", out, E, 0.1, 5.0, hw, rhw, np.array([True, False]))
    # A segment that starts before yield_keep_s has passed is laid around the zone ...
    cmds = ad.new_path(_path(), stamp=5.0 + CFG.yield_keep_s - 0.5)
    assert cmds[0]["keep_out"] and np.abs(ad.path.deform).max() > 0.05
    # ... the first one after it is the nominal path again, with no keep-out.
    cmds = ad.new_path(_path(), stamp=5.0 + CFG.yield_keep_s + 0.5)
    assert ad.zone is None and not cmds[0]["keep_out"]
    assert np.abs(ad.path.deform).max() == 0.0
    # And without a stamp (a caller that does not know the time) the zone is never dropped.
    ad.commit("yield", out, E, 0.1, 30.0, hw, rhw, np.array([True, False]))
    assert ad.new_path(_path())[0]["keep_out"]
