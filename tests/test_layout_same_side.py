"""`[layout] goal_same_side`: the two candidate parts on one side of the start's axis (so a
committed segment heads toward both), off in benchmark v3 without changing its draws or its
config fingerprint."""

from __future__ import annotations

import dataclasses

import numpy as np

from tatic.sim.config import config_to_dict, load_config
from tatic.sim.layout import sample_layout


def _sides(same: float, n: int = 40) -> list[bool]:
    cfg = load_config()
    lay_cfg = dataclasses.replace(cfg.layout, goal_same_side=same)
    params = cfg.planner.params()
    out = []
    for i in range(n):
        rng = np.random.default_rng([7, i])
        lay = sample_layout(lay_cfg, params, "id", ("ambiguous", "clear", "single")[i % 3], rng)
        c, s = np.cos(-lay.yaw), np.sin(-lay.yaw)
        local = (lay.components[list(lay.candidates), :2] - lay.centre[:2]) @ np.array(
            [[c, -s], [s, c]]).T
        out.append(bool(np.sign(local[0, 1]) == np.sign(local[1, 1])))
    return out


def test_candidates_flank_the_start_in_v3_and_share_a_side_when_asked() -> None:
    assert not any(_sides(0.0))
    assert all(_sides(1.0))
    half = _sides(0.5, 60)
    assert 0.25 < np.mean(half) < 0.75


def test_v3_draws_and_fingerprint_are_unchanged_by_the_option() -> None:
    cfg = load_config()
    assert "goal_same_side" not in config_to_dict(cfg)["layout"]
    on = dataclasses.replace(cfg, layout=dataclasses.replace(cfg.layout, goal_same_side=0.3))
    assert config_to_dict(on)["layout"]["goal_same_side"] == 0.3
    params = cfg.planner.params()
    a = sample_layout(cfg.layout, params, "id", "clear", np.random.default_rng(3))
    b = sample_layout(dataclasses.replace(cfg.layout, goal_same_side=0.0), params, "id",
                      "clear", np.random.default_rng(3))
    assert np.array_equal(a.components, b.components)
