"""The simulated human: intents map to the forces the docs promise, with overlap."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from tatic.sim.config import OPERATORS, GeneratorConfig
from tatic.sim.dataset import make_trajectory, operators_for_trajectory
from tatic.sim.human import Human, HumanPlan, canonical_frames, make_persons
from tatic.sim.layout import Layout


@pytest.fixture(scope="module")
def plans() -> list[tuple[HumanPlan, Layout]]:
    from tatic.sim.scene import build_scene

    cfg = GeneratorConfig()
    scene = build_scene(cfg)
    human = Human(scene, cfg.human, cfg.robot.timestep)
    out = []
    for traj in range(12):
        lay, ref = make_trajectory(cfg, scene, "id", traj)
        frames = canonical_frames(ref, 20)
        rng = np.random.default_rng(traj)
        for op in operators_for_trajectory(cfg, "id", traj):
            for _ in range(2):
                out.append((human.plan(op, ref, lay, frames, 20, rng), lay))
    return out


def test_durations_and_balance_as_configured(plans: list[tuple[HumanPlan, Layout]]) -> None:
    lo, hi = GeneratorConfig().human.contact_duration
    dur = np.array([(p.k_off - p.k_on) * 1e-3 for p, _ in plans])
    assert dur.min() >= lo - 1e-9 and dur.max() <= hi + 1e-9
    assert dur.min() < 0.7 and dur.max() > 1.6  # the whole brief-contact range is used
    counts = Counter(p.operator for p, _ in plans)
    assert set(counts) == set(OPERATORS) and len(set(counts.values())) == 1


def test_operator_geometry(plans: list[tuple[HumanPlan, Layout]]) -> None:
    for p, _lay in plans:
        e1 = p.frame_onset[:, 0]
        if p.operator in ("slow", "stop"):
            assert p.direction @ e1 < -0.99  # oppose the motion
        elif p.operator == "guide":
            assert abs(p.direction @ e1) < 0.5  # lateral
            assert p.magnitude is not None and 0 <= p.magnitude <= 1
        elif p.operator == "yield":
            assert p.safety_margin is not None
        elif p.operator == "switch":
            assert p.target in (0, 1)
        f = p.force.sum(axis=0)
        assert f @ p.direction > 0.6 * np.linalg.norm(f)  # applied ~ intended, with noise


def test_slow_and_stop_overlap_but_differ_in_strength(plans: list[tuple[HumanPlan, Layout]]
                                                      ) -> None:
    slow = [p.peak_force for p, _ in plans if p.operator == "slow"]
    stop = [p.peak_force for p, _ in plans if p.operator == "stop"]
    assert np.median(stop) > np.median(slow)
    assert max(slow) > min(stop)  # overlapping: force alone does not separate them


def test_persons_are_distinct_and_fixed() -> None:
    cfg = GeneratorConfig().human
    a, b = make_persons(cfg), make_persons(cfg)
    assert a == b and len(a) == cfg.persons
    assert len({round(p.strength, 3) for p in a}) == cfg.persons
