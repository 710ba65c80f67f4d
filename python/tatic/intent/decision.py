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

    def validate(self, where: str) -> None:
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


class ReviseRule:
    """Per contact episode, after its commit: a hysteresis on the posterior.

    p_bar follows the posterior with the commit rule's EMA from the commit on; the decision
    moves to operator o when p_bar[o] >= threshold and p_bar[o] - p_bar[current] >= margin
    for `steps` consecutive steps, at most `max_revisions` times, never away from a final
    operator (FINAL_OPERATORS). For example a Slow becomes a Stop when the person pushes on,
    firmer, against an arm that has slowed.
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

    def step(self, probs: ArrayLike) -> int | None:
        """The operator to revise to at this step, or None."""
        p = self.p
        self.p_bar += p.smoothing * (np.asarray(probs, float) - self.p_bar)
        if (not p.enabled or self.revisions >= p.max_revisions
                or self.ops[self.current] in FINAL_OPERATORS):
            return None
        k = int(np.argmax(self.p_bar))
        ok = (k != self.current and self.p_bar[k] >= p.threshold
              and self.p_bar[k] - self.p_bar[self.current] >= p.margin
              and (not p.into or self.ops[k] in p.into))
        self.run = self.run + 1 if ok and k == self._cand else int(ok)
        self._cand = k if ok else -1
        if self.run >= p.steps:
            self.current, self.run, self._cand = k, 0, -1
            self.revisions += 1
            return k
        return None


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
