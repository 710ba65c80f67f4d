"""The commit rule and contact segmentation shared by evaluation and the daemon."""

from __future__ import annotations

import numpy as np
import pytest

from tatic.intent.decision import (
    COMMIT,
    UNCERTAIN,
    CommitRule,
    ContactSegmenter,
    DecisionParams,
    segments,
)


def _p(k: int, conf: float) -> np.ndarray:
    p = np.full(5, (1 - conf) / 4)
    p[k] = conf
    return p


def test_commits_once_at_the_first_confident_smoothed_step() -> None:
    rule = CommitRule(DecisionParams(threshold=0.8, smoothing=0.5, min_steps=2, max_steps=50))
    seq = [_p(0, 0.3), _p(3, 0.95), _p(3, 0.95), _p(3, 0.95), _p(1, 0.99)]
    got = [rule.step(p) for p in seq]
    # Smoothed conf of class 3: .95*.5 + .175*.5 = .56, then .76, then .85 -> commit at n = 3.
    assert got[:3] == [None, None, None]
    assert got[3] is not None and got[3].kind == COMMIT and got[3].operator == 3
    assert got[3].step == 3
    assert got[4] is None and rule.decision is got[3]  # once per episode


def test_min_steps_blocks_an_instant_commit() -> None:
    rule = CommitRule(DecisionParams(threshold=0.5, min_steps=2))
    assert rule.step(_p(2, 0.99)) is None
    assert rule.step(_p(2, 0.99)) is None
    assert rule.step(_p(2, 0.99)).step == 2


def test_below_threshold_until_the_deadline_is_uncertain() -> None:
    rule = CommitRule(DecisionParams(threshold=0.9, max_steps=5))
    out = [rule.step(_p(1, 0.6)) for _ in range(10)]
    d = next(x for x in out if x is not None)
    assert d.kind == UNCERTAIN and d.operator == 1 and d.step == 5


def test_release_before_a_commit_is_uncertain() -> None:
    rule = CommitRule(DecisionParams(threshold=0.9))
    rule.step(_p(4, 0.5))
    d = rule.finish()
    assert d is not None and d.kind == UNCERTAIN and d.operator == 4
    assert rule.finish() is None
    assert CommitRule().finish() is None  # no step, nothing to report


def test_segmenter_bridges_short_gaps_and_releases_after_quiet_steps() -> None:
    c = np.zeros(40, bool)
    c[5:9] = True  # a tap
    c[11:20] = True  # the push, 2 quiet steps after the tap: same episode
    c[32:34] = True  # later, 12 quiet steps later: a new episode
    assert segments(c, release_steps=4) == [(5, 23), (32, 37)]
    seg = ContactSegmenter(2)
    assert [seg.step(x) for x in (False, True, False, True, False, False, False)] == \
        ["idle", "onset", "active", "active", "active", "release", "idle"]


def test_revise_rule_moves_a_slow_to_a_stop_with_hysteresis():
    from tatic.intent.decision import ReviseParams, ReviseRule

    ops = ("guide", "yield", "slow", "stop", "switch")
    r = ReviseRule(ReviseParams(enabled=True, threshold=0.75, margin=0.3, steps=5), ops, 2,
                   _p(2, 0.8))
    # A brief excursion toward Stop (3 steps) is not enough ...
    assert [r.step(_p(3, 0.95)) for _ in range(3)] == [None] * 3
    assert [r.step(_p(2, 0.9)) for _ in range(6)] == [None] * 6
    # ... a sustained one is: once p_bar clears threshold and margin, 5 steps in a row.
    got = [r.step(_p(3, 0.95)) for _ in range(12)]
    k = next(i for i, v in enumerate(got) if v is not None)
    assert got[k] == 3 and all(v is None for v in got[k + 1:])
    assert r.current == 3 and r.revisions == 1


def test_revise_rule_never_leaves_a_stop_or_a_switch_and_respects_its_budget():
    from tatic.intent.decision import ReviseParams, ReviseRule

    ops = ("guide", "yield", "slow", "stop", "switch")
    for final in (3, 4):
        r = ReviseRule(ReviseParams(enabled=True, steps=2), ops, final, _p(final, 0.8))
        assert all(r.step(_p(0, 0.99)) is None for _ in range(30))
    r = ReviseRule(ReviseParams(enabled=True, steps=2, max_revisions=1), ops, 0, _p(0, 0.8))
    assert any(r.step(_p(1, 0.99)) == 1 for _ in range(10))
    assert all(r.step(_p(2, 0.99)) is None for _ in range(30))  # budget spent
    off = ReviseRule(ReviseParams(enabled=False, steps=1), ops, 0, _p(0, 0.8))
    assert all(off.step(_p(1, 0.99)) is None for _ in range(10))


def test_revise_rule_into_limits_the_operators_a_decision_may_become():
    from tatic.daemon.config import load_config
    from tatic.errors import TaticError
    from tatic.intent.decision import ReviseParams, ReviseRule

    ops = ("guide", "yield", "slow", "stop", "switch")
    into = ReviseParams(enabled=True, steps=2, into=("stop", "switch"))
    # A committed Guide that drifts toward Yield (the arm's own detour moved the context)
    # stays a Guide; the same Guide drifting toward Switch is revised.
    r = ReviseRule(into, ops, 0, _p(0, 0.8))
    assert all(r.step(_p(1, 0.99)) is None for _ in range(30))
    r = ReviseRule(into, ops, 0, _p(0, 0.8))
    assert any(r.step(_p(4, 0.99)) == 4 for _ in range(10))
    # A Slow the person pushes on against becomes a Stop, as without the limit.
    r = ReviseRule(into, ops, 2, _p(2, 0.8))
    assert any(r.step(_p(3, 0.99)) == 3 for _ in range(10))
    # Empty (the default): any operator.
    r = ReviseRule(ReviseParams(enabled=True, steps=2), ops, 0, _p(0, 0.8))
    assert any(r.step(_p(1, 0.99)) == 1 for _ in range(10))
    assert load_config(overrides={"revise": {"into": ["stop"]}}).revise.into == ("stop",)
    with pytest.raises(TaticError, match="into: unknown"):
        load_config(overrides={"revise": {"into": ["stp"]}})
