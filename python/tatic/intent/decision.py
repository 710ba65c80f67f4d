"""The committed decision per contact episode: segmentation and the streaming commit rule.

Used by both the episode-level evaluation and the daemon, so the figures describe what the
robot acts on.

Contact episodes come from `tatic.features.segment` (below the features, which need them too).

Commit rule (`CommitRule`), per contact episode, on the calibrated operator posterior:
    p_bar[n] = p[n]                                   n = 0 (the detection step)
    p_bar[n] = p_bar[n-1] + smoothing (p[n] - p_bar[n-1])
    commit at the first n >= min_steps with max(p_bar[n]) >= threshold: operator argmax;
    if none by n = max_steps (or the episode ends first): "uncertain" (abstain), with the
    best guess argmax(p_bar) attached. `threshold` is the model's abstain threshold.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tatic.errors import TaticError
from tatic.features.segment import ONSET, RELEASE, ContactSegmenter, segments
from tatic.taxonomy import OPERATORS

__all__ = ["COMMIT", "FINAL_OPERATORS", "ONSET", "RELEASE", "UNCERTAIN", "CommitRule",
           "ContactSegmenter", "Decision", "DecisionParams", "ReviseParams", "ReviseRule",
           "segments"]

COMMIT = "commit"
UNCERTAIN = "uncertain"


@dataclass(frozen=True)
class DecisionParams:
    threshold: float = 0.7  # smoothed max posterior needed to commit (the abstain threshold)
    smoothing: float = 0.5  # EMA gain per semantic step on the posterior
    min_steps: int = 2  # earliest commit: this many steps after the detection step
    max_steps: int = 50  # deadline (1 s at 50 Hz) after which the episode is "uncertain"


@dataclass(frozen=True)
class Decision:
    kind: str  # COMMIT or UNCERTAIN
    operator: int  # committed operator, or the best guess when uncertain
    confidence: float  # max of the smoothed posterior at that step
    step: int  # semantic steps since the detection step (0 = the detection step)
    probs: NDArray[np.float64]  # the smoothed posterior at that step


class CommitRule:
    """Feed the posterior of each semantic step of one contact episode; at most one Decision."""

    def __init__(self, params: DecisionParams | None = None) -> None:
        self.p = params or DecisionParams()
        self.reset()

    def reset(self) -> None:
        self._bar: NDArray[np.float64] | None = None
        self._n = -1
        self.decision: Decision | None = None

    @property
    def done(self) -> bool:
        return self.decision is not None

    def step(self, probs: ArrayLike) -> Decision | None:
        """The Decision if this step makes it (once per episode), else None."""
        if self.decision is not None:
            return None
        p = np.asarray(probs, dtype=float)
        self._n += 1
        self._bar = p.copy() if self._bar is None else \
            self._bar + self.p.smoothing * (p - self._bar)
        conf = float(self._bar.max())
        if self._n >= self.p.min_steps and conf >= self.p.threshold:
            self.decision = Decision(COMMIT, int(self._bar.argmax()), conf, self._n,
                                     self._bar.copy())
        elif self._n >= self.p.max_steps:
            self.decision = Decision(UNCERTAIN, int(self._bar.argmax()), conf, self._n,
                                     self._bar.copy())
        return self.decision

    def finish(self) -> Decision | None:
        """The contact episode ended: "uncertain" if nothing was committed yet."""
        if self.decision is None and self._bar is not None:
            self.decision = Decision(UNCERTAIN, int(self._bar.argmax()),
                                     float(self._bar.max()), self._n, self._bar.copy())
            return self.decision
        return None


@dataclass(frozen=True)
class ReviseParams:
    """When a committed decision may change while the same push lasts (DESIGN: `revise`)."""

    enabled: bool = False  # measured to break more than it fixes with the rule engine
    threshold: float = 0.75  # the new operator's smoothed posterior must reach this ...
    margin: float = 0.3  # ... and exceed the committed operator's by this much ...
    steps: int = 5  # ... for this many consecutive semantic steps (100 ms at 50 Hz)
    smoothing: float = 0.5  # EMA gain per step, as the commit rule's
    max_revisions: int = 1  # per contact episode
    engines: tuple[str, ...] = ("model", "rule")  # which engines' commits may be revised
    # The operators a decision may be revised into (empty: any). A revision into Guide, Yield
    # or Slow reads a push whose context the arm's own reaction has already changed (a Guide
    # moves the arm, which moves d_hw and the alignments); a Stop or a Switch is what a person
    # pushing on against the wrong reaction most often meant.
    into: tuple[str, ...] = ()
    # The push-on rule (measured force, not the posterior): a committed Slow becomes a Stop
    # when the push, once it has settled (its smoothed |f| within `settle_spread` over
    # SETTLE_STEPS steps), grows `push_on` times firmer than that level and at least
    # `push_on_n` N more, for `steps` steps in a row. 0 = off.
    push_on: float = 0.0
    push_on_n: float = 3.0
    settle_spread: float = 0.12
    # The links (1-based) whose fitted |f| the rule trusts: on the Panda's links 3-4 three or
    # four joint torques leave the force poorly observed (its estimate jumps 2-5 x within one
    # push there: docs/daemon.md, "The push-on rule"), on 5-7 it is within a few degrees.
    push_on_links: tuple[int, ...] = (5, 6, 7)

    def validate(self, where: str) -> None:
        if self.push_on != 0.0 and self.push_on <= 1.0:
            raise TaticError(f"config: [{where}] push_on must be 0 (off) or > 1, "
                             f"got {self.push_on}")
        if any(k < 1 for k in self.push_on_links):
            raise TaticError(f"config: [{where}] push_on_links are 1-based link numbers")
        if self.push_on_n < 0 or not 0.0 < self.settle_spread < 1.0:
            raise TaticError(f"config: [{where}] push_on_n must be >= 0 and settle_spread "
                             "in (0, 1)")
        bad = [e for e in self.engines if e not in ("model", "rule")]
        if bad:
            raise TaticError(f"config: [{where}] engines: unknown {bad}; known: model, rule")
        bad = [o for o in self.into if o not in OPERATORS]
        if bad:
            raise TaticError(f"config: [{where}] into: unknown {bad}; known: "
                             f"{', '.join(OPERATORS)}")

    def applies_to(self, engine: str) -> bool:
        """Whether commits of this engine kind ("model" or "rule") may be revised."""
        return self.enabled and engine in self.engines


# A Stop is never revised away (its hold ends only with the resume gesture), nor a Switch (the
# planner has already replanned to the new goal).
FINAL_OPERATORS = ("stop", "switch")
SETTLE_STEPS = 6  # 120 ms at 50 Hz: the push has reached its level when |f| is this steady


class ReviseRule:
    """Per contact episode, after its commit: a hysteresis on the posterior.

    p_bar follows the posterior with the commit rule's EMA from the commit on; the decision
    moves to operator o when p_bar[o] >= threshold and p_bar[o] - p_bar[current] >= margin
    for `steps` consecutive steps, at most `max_revisions` times, never away from a final
    operator (FINAL_OPERATORS), only into `into` when it is set.

    The push-on rule reads the measured force instead (`push_on` > 0, `force` given to
    `step`): a committed Slow becomes a Stop when the person pushes on, firmer, against an arm
    that has slowed. The posterior does not see this (a model trained on recordings, where
    the robot never answered wrongly, never saw a person insist); the force does.
    """

    def __init__(self, params: ReviseParams, operators: tuple[str, ...], current: int,
                 probs: ArrayLike) -> None:
        self.p = params
        self.ops = operators
        self.current = int(current)
        self.p_bar = np.asarray(probs, float).copy()
        self.run = 0
        self.revisions = 0
        self._cand = -1
        self.f_bar: float | None = None  # smoothed |f|, N
        self._recent: list[float] = []  # its last SETTLE_STEPS values
        self.level: float | None = None  # the settled level the push-on rule compares with
        self._firm = 0
        self.reason = ""  # of the last revision: "posterior" or "push_on"

    def _push_on(self, force: float | None, link: int) -> bool:
        """The push-on rule's vote at this step (and its state update)."""
        p = self.p
        # Only steps localized on a trusted link count (the same torques explained at link 3
        # or 4 are often another force, 2-5 x); a hop among trusted links does not restart
        # the comparison (measured: restarting missed 4 of 28 insisting Stops, none fewer
        # false; docs/daemon.md).
        if (p.push_on <= 0.0 or force is None or not np.isfinite(force)
                or link + 1 not in p.push_on_links):
            return False
        f = float(force)
        self.f_bar = f if self.f_bar is None else self.f_bar + p.smoothing * (f - self.f_bar)
        if self.level is None:
            self._recent = (self._recent + [self.f_bar])[-SETTLE_STEPS:]
            top = max(self._recent)
            if (len(self._recent) == SETTLE_STEPS and top > 0.0
                    and top - min(self._recent) <= p.settle_spread * top):
                self.level = float(np.mean(self._recent))
            return False
        firm = (self.f_bar >= p.push_on * self.level
                and self.f_bar - self.level >= p.push_on_n)
        self._firm = self._firm + 1 if firm else 0
        return self._firm >= p.steps

    def step(self, probs: ArrayLike, force: float | None = None, link: int = -1
             ) -> int | None:
        """The operator to revise to at this step, or None. `force`, `link`: the estimated
        |f| of the push at this step (N) and the link it was fitted on, for the push-on
        rule."""
        p = self.p
        self.p_bar += p.smoothing * (np.asarray(probs, float) - self.p_bar)
        if (not p.enabled or self.revisions >= p.max_revisions
                or self.ops[self.current] in FINAL_OPERATORS):
            return None
        if (self.ops[self.current] == "slow" and "stop" in self.ops
                and (not p.into or "stop" in p.into) and self._push_on(force, link)):
            return self._move(self.ops.index("stop"), "push_on")
        k = int(np.argmax(self.p_bar))
        ok = (k != self.current and self.p_bar[k] >= p.threshold
              and self.p_bar[k] - self.p_bar[self.current] >= p.margin
              and (not p.into or self.ops[k] in p.into))
        self.run = self.run + 1 if ok and k == self._cand else int(ok)
        self._cand = k if ok else -1
        if self.run >= p.steps:
            return self._move(k, "posterior")
        return None

    def _move(self, k: int, reason: str) -> int:
        self.current, self.run, self._cand = k, 0, -1
        self.revisions += 1
        self.reason = reason
        return k


def decide_sequence(probs: Iterable[ArrayLike], params: DecisionParams) -> Decision | None:
    """The commit rule over one contact episode's posteriors, in batch: what
    `tatic.pipeline.Pipeline` decides step by step on them, with the episode ending after the
    last one ("uncertain" then if nothing was committed). Evaluation scores this."""
    rule = CommitRule(params)
    for p in probs:
        d = rule.step(p)
        if d is not None:
            return d
    return rule.finish()
