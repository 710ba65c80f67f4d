"""The simulated human does what docs/simulated-human.md claims, and no more than that."""

from __future__ import annotations

from collections import Counter

import mujoco
import numpy as np
import pytest

from tatic.sim.config import GeneratorConfig
from tatic.sim.dataset import _worker_state, make_trajectory, split_assignment
from tatic.sim.human import HumanPlan, canonical_frames, make_persons
from tatic.sim.layout import Layout
from tatic.sim.trajectory import Reference

CFG = GeneratorConfig()


@pytest.fixture(scope="module")
def plans() -> list[tuple[HumanPlan, Layout, Reference]]:
    scene, human = _worker_state(CFG, "id")
    out = []
    assign = split_assignment(CFG, "id")
    for traj in range(14):
        lay, ref = make_trajectory(CFG, scene, "id", traj)
        frames = canonical_frames(ref, 20)
        rng = np.random.default_rng(100 + traj)
        for op, tgt in assign[traj]:
            for _ in range(2):
                p = human.plan(op, ref, lay, frames, 20, rng, target=tgt if tgt >= 0 else None)
                out.append((p, lay, ref))
    return out


def _horizontal(v: np.ndarray) -> np.ndarray:
    h = np.array([v[0], v[1], 0.0])
    return h / np.linalg.norm(h)


def test_durations_within_bounds(plans: list) -> None:
    lo, hi = CFG.human.contact_duration
    dur = np.array([(p.k_off - p.k_on) * 1e-3 for p, _, _ in plans])
    assert dur.min() >= lo - 1e-9 and dur.max() <= hi + 1e-9
    assert dur.min() < 0.75 and dur.max() > 1.6


def test_yield_pushes_away_from_the_operation_space(plans: list) -> None:
    _, human = _worker_state(CFG, "id")
    n, horizontal = 0, []
    for p, lay, ref in plans:
        if p.operator != "yield":
            continue
        # The link as the person sees it: the middle of its primitives at the onset. v3 reads
        # "away" as u_esc in 3-D (Eq. 16; escape_3d): its least cosine is the table's.
        pc = human._link_points(ref, np.array([p.k_on]), [p.link])[0, 0]
        esc = pc - lay.hw_centre
        esc /= np.linalg.norm(esc)
        assert p.direction @ esc >= CFG.human.yield_.min_escape - 1e-9
        horizontal.append(_horizontal(p.direction) @ _horizontal(esc))
        n += 1
    assert n >= 8
    # ... and mostly sideways off the person's space, not only up.
    assert np.mean(np.array(horizontal) > 0.0) >= 0.8


def test_switch_pushes_toward_its_own_goal(plans: list) -> None:
    sw = [(p, lay, ref) for p, lay, ref in plans if p.operator == "switch"]
    assert sw and {p.target for p, _, _ in sw} == {0, 1}
    for p, lay, ref in sw:
        assert lay.state.admissible[p.target] and lay.state.query_raw == 1
        # v3: the person pushes toward the goal as seen from the tool (where the arm is to
        # go, the rays of a0 and a1), keeping 10-70 % of its forward part (the arm already
        # moves ahead).
        tool = ref.x_ref[p.k_on]
        to_own = _horizontal(lay.goals()[p.target] - tool)
        to_other = _horizontal(lay.goals()[1 - p.target] - tool)
        d = _horizontal(p.direction)
        assert d @ to_own > 0.4 and d @ to_own > d @ to_other + 0.05


def test_stop_holds_after_release_and_taps_follow(plans: list) -> None:
    stops = [(p, ref) for p, _, ref in plans if p.operator == "stop"]
    assert stops
    for p, nominal in stops:
        held = p.reference
        assert held is not None and p.hold is not None and p.taps >= 2
        rel, resume = p.hold
        assert rel == p.k_off
        # During the push the reference is the nominal one: the hold cannot give it away.
        np.testing.assert_allclose(held.v_ref[:rel], nominal.v_ref[:rel])
        speed = np.linalg.norm(held.v_ref, axis=1)
        onsets = [t.k_on for t in p.tap_events]
        assert onsets == sorted(onsets) and onsets[0] > rel
        assert p.tap_events[-1].k_off < resume
        for t in p.tap_events:
            assert speed[t.k_on:t.k_off].max() < 1e-9  # taps land on a held arm
        assert speed[resume + 400:resume + 600].max() > 0 or resume + 400 >= speed.size
        # The remaining motion is the nominal one, later.
        np.testing.assert_allclose(held.x_ref[-1], nominal.x_ref[-1], atol=1e-6)
    others = [p for p, _, _ in plans if p.operator != "stop"]
    assert all(p.taps == 0 and p.hold is None for p in others)


def test_slow_and_stop_overlap_but_stop_is_firmer_on_average(plans: list) -> None:
    def stats(op: str) -> tuple[np.ndarray, np.ndarray]:
        ps = [p for p, _, _ in plans if p.operator == op]
        return (np.array([p.peak_force for p in ps]),
                np.array([(p.k_off - p.k_on) * 1e-3 for p in ps]))

    f_slow, d_slow = stats("slow")
    f_stop, d_stop = stats("stop")
    assert np.median(f_stop) > np.median(f_slow)
    assert f_slow.max() > np.percentile(f_stop, 25)  # a firm Slow beats a gentle Stop
    assert d_stop.max() > np.percentile(d_slow, 25)
    # Against the motion: the intent is -e1 turned by N(0, 18 deg), so nearly all lie within
    # 45 deg of it and none beyond the far Gaussian tail (a push that no longer opposes).
    c = np.array([p.direction @ p.frame_onset[:, 0] for p, _, _ in plans
                  if p.operator in ("slow", "stop")])
    assert c.max() < -0.25 and np.mean(c < -np.cos(np.radians(45))) >= 0.9


def test_lateral_operators_share_their_local_directions(plans: list) -> None:
    """Guide, Yield and Switch: the canonical push direction alone does not name them."""
    az = {op: [] for op in ("guide", "yield", "switch")}
    for p, _, _ in plans:
        if p.operator in az:
            dc = p.direction_canonical
            az[p.operator].append(np.degrees(np.arctan2(abs(dc[1]), dc[0])))
    ranges = {op: (np.percentile(v, 5), np.percentile(v, 95)) for op, v in az.items()}
    for a in az:
        for b in az:
            lo = max(ranges[a][0], ranges[b][0])
            hi = min(ranges[a][1], ranges[b][1])
            assert hi - lo > 20.0, (a, b, ranges)


def test_contact_is_on_the_arms_own_geometry_and_pushes_into_it(plans: list) -> None:
    _, human = _worker_state(CFG, "id")
    gaps = []
    for p, _, _ in plans:
        prim = human.prims[p.link][p.primitive]
        local = prim.rot.T @ (p.point_local - prim.pos)
        if prim.kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            r, h = prim.size[0], prim.size[1]
            on_side = abs(np.hypot(local[0], local[1]) - r) < 1e-9 and abs(local[2]) <= h
            on_cap = abs(abs(local[2]) - h) < 1e-9 and np.hypot(local[0], local[1]) <= r
            assert on_side or on_cap
        gaps.append(p.capsule_gap)
    # The estimator's capsule is a different, coarser shape: the points are not all on it.
    assert np.max(np.abs(gaps)) > 0.01


def test_persons_split_has_new_people_from_the_same_traits() -> None:
    h = CFG.human
    cast, new = make_persons(h), make_persons(h, h.new_person_seed)
    assert cast == make_persons(h) and len(new) == len(cast)
    assert not {p.strength for p in cast} & {p.strength for p in new}
    lo, hi = h.traits.strength
    assert all(lo <= p.strength <= hi for p in cast + new)


def test_operators_happen_near_o_hw(plans: list) -> None:
    near = Counter(p.operator for p, _, _ in plans if p.near_hw)
    assert set(near) == {"guide", "yield", "slow", "stop", "switch"}, near
    assert all(p.near_hw for p, _, _ in plans if p.operator == "yield")
