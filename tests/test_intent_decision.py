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


def test_push_on_rule_makes_a_slow_a_stop_when_the_settled_push_grows_firmer():
    from tatic.intent.decision import ReviseParams, ReviseRule

    ops = ("guide", "yield", "slow", "stop", "switch")
    on = ReviseParams(enabled=True, steps=5, push_on=1.3, push_on_n=3.0)
    def run(params: ReviseParams, current: int, forces, links=None) -> list:
        # The posterior stays on the committed operator throughout: only the force speaks.
        # Link index 5 (panda_link6) unless given.
        r = ReviseRule(params, ops, current, _p(current, 0.8))
        links = [5] * len(forces) if links is None else links
        return [r.step(_p(current, 0.9), f, k) for f, k in zip(forces, links, strict=True)]

    rng = np.random.default_rng(0)
    # A Slow push that rises slowly (0.7 s) and then wobbles by +-8 %: never revised.
    rise = 10.0 * (0.5 - 0.5 * np.cos(np.pi * np.arange(35) / 35))
    steady = 10.0 * (1.0 + 0.08 * np.sin(np.arange(60) / 4.0)) + rng.normal(0, 0.2, 60)
    assert all(v is None for v in run(on, 2, np.r_[rise, steady]))
    # The same push, then pushed on to 1.5 x: a Stop, once it is firm for 5 steps.
    firmer = np.r_[rise, steady[:20], np.linspace(10.0, 15.0, 15), np.full(20, 15.0)]
    got = run(on, 2, firmer)
    k = next(i for i, v in enumerate(got) if v is not None)
    assert got[k] == 3 and all(v is None for v in got[k + 1:])
    assert 35 + 20 + 5 <= k <= 35 + 20 + 15 + 5
    # Missing force (no contact isolated) neither counts nor resets the settled level.
    assert run(on, 2, [None] * 50) == [None] * 50
    # Off, not a Slow, or Stop not among `into`: no revision.
    assert all(v is None for v in run(ReviseParams(enabled=True, steps=5), 2, firmer))
    assert all(v is None for v in run(on, 0, firmer))
    no_stop = ReviseParams(enabled=True, steps=5, push_on=1.3, into=("switch",))
    assert all(v is None for v in run(no_stop, 2, firmer))
    # On link 3 (poorly observed) the fitted force is not trusted: settled on link 6, the
    # firmer part read on link 3 does not count; read on link 5 (trusted) it does.
    assert all(v is None for v in run(on, 2, firmer, [2] * len(firmer)))
    hop = [5] * (35 + 20) + [2] * (len(firmer) - 35 - 20)
    assert all(v is None for v in run(on, 2, firmer, hop))
    hop = [5] * (35 + 20) + [4] * (len(firmer) - 35 - 20)
    assert any(v == 3 for v in run(on, 2, firmer, hop))
    # A small absolute rise (a light push, +1.5 N) is below push_on_n.
    light = np.r_[np.full(10, 3.0), np.full(20, 4.5)]
    assert all(v is None for v in run(on, 2, light))


def test_push_on_config_is_validated():
    from tatic.daemon.config import load_config
    from tatic.errors import TaticError

    assert load_config(overrides={"revise": {"push_on": 1.3}}).revise.push_on == 1.3
    with pytest.raises(TaticError, match="push_on"):
        load_config(overrides={"revise": {"push_on": 0.9}})
