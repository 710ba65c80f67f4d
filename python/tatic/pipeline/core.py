"""The one streaming pipeline: estimator -> windows -> features -> segmenter -> engine -> decision.

    pipe = Pipeline.from_config(robot, est_config, spec, engine)   # engine optional
    blk = pipe.push(stamp, q, qd, tau, v_ref)     # 1 kHz; every `stride` samples a Block
    st = pipe.semantic(blk.inp, ctx)              # features, contact event, engine, decision
    run = pipe.run(t, Q, QD, TAU, V_REF, ctx)     # a whole recording at once (batch)

Streaming: `push` buffers samples and runs the estimator once per semantic step
(`ContactEstimator.step_block`, no per-sample Python). Batch: one `ContactEstimator.process`
over the recording (identical to the same samples stepped, tatic_core's contract), the same
`Windows` fold read at each block's last row, the vectorised canonical frame and feature
blocks, then the same segmenter, engine and commit rule step by step. Online equals offline by
construction: the daemon runs this object (tests/test_pipeline.py checks it on its code).

The engine is anything with `reset()`, `step(FeatureStep)` and a `decision` (the daemon's
ModelEngine / RuleEngine); it runs from a contact episode's onset to its release, as the
commit rule (tatic.intent.decision) does. `sanitize` maps an engine output to one with
`valid` and `probs` (the daemon passes tatic.adapt's bounds); by default outputs pass as is.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.features.dataset import features_from_inputs
from tatic.features.online import FeatureStep, OnlineFeatures, SemanticInput, TaskContext
from tatic.features.segment import ONSET, RELEASE, ContactSegmenter
from tatic.features.spec import FeatureSpec
from tatic.intent.decision import CommitRule, Decision, DecisionParams
from tatic.pipeline.windows import Windows, from_result, from_rows

Array = NDArray[np.float64]


@dataclass
class Block:
    """One semantic window's estimator output."""

    inp: SemanticInput
    eta_bar: float  # at the last sample
    eta_bar_max: float  # over the block
    stamps: Array | None = None  # (S,) per sample, with per_sample=True
    eta_bars: Array | None = None  # (S,) the detector statistic per sample (tap gestures)


@dataclass
class Step:
    """One semantic step after the estimator: what the daemon acts on."""

    fs: FeatureStep
    event: str  # tatic.features.segment: onset / active / release / idle
    out: Any = None  # the engine's (sanitized) output, inside a contact episode
    decision: Decision | None = None  # the commit rule's, at most one per contact episode


@dataclass
class Run:
    """A whole recording through the pipeline (`Pipeline.run`)."""

    inputs: list[SemanticInput]
    x_all: Array  # (T, D_all)
    E: Array  # (T, 3, 3)
    q: NDArray[np.int64]  # (T,)
    events: list[str] = field(default_factory=list)
    outs: list[Any] = field(default_factory=list)  # None outside contact episodes
    decisions: list[tuple[int, Decision]] = field(default_factory=list)  # (step, decision)

    @property
    def contact(self) -> NDArray[np.bool_]:
        return np.array([i.contact for i in self.inputs], dtype=bool)

    @property
    def link(self) -> NDArray[np.int64]:
        return np.array([i.link if i.contact else -1 for i in self.inputs], dtype=np.int64)

    @property
    def stamp(self) -> Array:
        return np.array([i.stamp for i in self.inputs], dtype=float)


def _pass(out: Any) -> Any:
    return out


class Pipeline:
    def __init__(self, robot: Any, estimator: Any, spec: FeatureSpec, engine: Any = None,
                 decision: DecisionParams | None = None,
                 sanitize: Callable[[Any], Any] | None = None) -> None:
        self.robot = robot
        self.est = estimator
        self.spec = spec
        self.stride = spec.semantic_stride
        self.engine = engine
        self.windows = Windows(robot)
        self.features = OnlineFeatures(spec)
        self.segmenter = ContactSegmenter(spec.release_steps)
        self.rule = CommitRule(decision or getattr(engine, "decision", None) or DecisionParams())
        self.sanitize = sanitize or _pass
        n = robot.dof
        self._q = np.zeros((self.stride, n))
        self._qd = np.zeros((self.stride, n))
        self._tau = np.zeros((self.stride, n))
        self._t = np.zeros(self.stride)
        self._i = 0
        self._active = False  # inside a contact episode (ONSET .. RELEASE)

    @classmethod
    def from_config(cls, robot: Any, est_config: dict[str, Any], spec: FeatureSpec,
                    engine: Any = None, **kw: Any) -> Pipeline:
        from tatic.estimation.config import make_estimator

        return cls(robot, make_estimator(robot, est_config), spec, engine, **kw)

    # ------------------------------------------------------------------ state
    def set_engine(self, engine: Any, decision: DecisionParams | None = None) -> None:
        self.engine = engine
        self.rule = CommitRule(decision or getattr(engine, "decision", None) or DecisionParams())
        self._active = False

    def restart_stream(self) -> None:
        """A hole in the samples (or a new stream): the estimator and the window start
        afresh; the features, segmenter and the contact episode go on."""
        self.est.reset()
        self.windows.reset()
        self._i = 0

    def end_episode(self) -> None:
        """Forget the contact episode in progress: no engine step until the next onset."""
        self._active = False

    def reset(self) -> None:
        """Everything from scratch (a new recording)."""
        self.restart_stream()
        self.features.reset()
        self.segmenter.reset()
        self.rule.reset()
        if self.engine is not None:
            self.engine.reset()
        self._active = False

    # ------------------------------------------------------------------ estimator
    def push(self, stamp: float, q: Array, qd: Array, tau: Array, v_ref: Array,
             per_sample: bool = False) -> Block | None:
        """One 1 kHz sample; every `stride` samples the Block of the window they complete."""
        i = self._i
        self._q[i], self._qd[i], self._tau[i], self._t[i] = q, qd, tau, stamp
        self._i = i + 1
        if self._i < self.stride:
            return None
        self._i = 0
        return self.step_block(self._q, self._qd, self._tau, self._t, v_ref, per_sample)

    def step_block(self, Q: Array, QD: Array, TAU: Array, T: Array, v_ref: Array,
                   per_sample: bool = False) -> Block:
        """One semantic window of samples (S, n) in one estimator call. per_sample: also the
        per-sample detector statistic (via `process` on the block, the same samples stepped)."""
        if per_sample:
            out = self.est.process(Q, QD, TAU, T=T)
            c_any, c_last, est, rise = from_rows(out, 0, Q.shape[0])
            eb = np.asarray(out["eta_bar"], float)
            inp = self.windows.input(float(T[-1]), Q[-1], v_ref, c_any, c_last, est, rise)
            return Block(inp, float(eb[-1]), float(eb.max()), np.array(T, float), eb)
        r = self.est.step_block(Q, QD, TAU, T=T)
        c_any, c_last, est, rise = from_result(r)
        inp = self.windows.input(float(T[-1]), Q[-1], v_ref, c_any, c_last, est, rise)
        return Block(inp, float(r.eta_bar), float(r.eta_bar_max))

    # ------------------------------------------------------------------ semantic step
    def semantic(self, inp: SemanticInput, ctx: TaskContext) -> Step:
        return self._after_features(self.features.step(inp, ctx), inp.contact)

    def _after_features(self, fs: FeatureStep, contact: bool) -> Step:
        ev = self.segmenter.step(contact)
        if ev == ONSET:
            self._active = True
            self.rule.reset()
            if self.engine is not None:
                self.engine.reset()
        st = Step(fs, ev)
        if self._active and self.engine is not None:
            out = self.sanitize(self.engine.step(fs))
            st.out = out
            d = self.rule.step(out.probs) if getattr(out, "valid", True) else None
            if d is None and ev == RELEASE:
                d = self.rule.finish()
            st.decision = d
        if ev == RELEASE:
            self._active = False
        return st

    # ------------------------------------------------------------------ batch
    def inputs(self, t: Array, Q: Array, QD: Array, TAU: Array, V_REF: Array
               ) -> list[SemanticInput]:
        """The estimator over a whole recording (N, n), from a fresh stream: one SemanticInput
        per complete semantic window (what `run` computes its features from; a trailing
        partial window is not used). What the robot measures, before any feature."""
        self.restart_stream()
        S = self.stride
        nb = Q.shape[0] // S
        out = self.est.process(Q[:nb * S], QD[:nb * S], TAU[:nb * S], T=t[:nb * S])
        inputs = []
        for k in range(nb):
            c_any, c_last, est, rise = from_rows(out, k * S, (k + 1) * S)
            last = (k + 1) * S - 1
            inputs.append(self.windows.input(float(t[last]), Q[last], V_REF[last], c_any,
                                             c_last, est, rise))
        return inputs

    def run(self, t: Array, Q: Array, QD: Array, TAU: Array, V_REF: Array, ctx: TaskContext
            ) -> Run:
        """A whole recording (N, n), from a reset pipeline: the same outputs as `reset`, then
        pushing its samples one by one and stepping `semantic` on every Block (features to
        float rounding: the batch frame and blocks are vectorised). A trailing partial
        window is not used (as in streaming, where it never completes)."""
        self.reset()
        inputs = self.inputs(t, Q, QD, TAU, V_REF)
        nb = len(inputs)
        ef = features_from_inputs(self.spec, inputs, ctx)
        run = Run(inputs, ef.x_all, ef.E, ef.q)
        if self.engine is None:
            for c in ef.contact:
                run.events.append(self.segmenter.step(bool(c)))
                run.outs.append(None)
            return run
        cols = np.asarray(self.spec.columns)
        for k in range(nb):
            fs = FeatureStep(x=ef.x_all[k, cols], E=ef.E[k], q=int(ef.q[k]), x_all=ef.x_all[k])
            st = self._after_features(fs, bool(ef.contact[k]))
            run.events.append(st.event)
            run.outs.append(st.out)
            if st.decision is not None:
                run.decisions.append((k, st.decision))
        return run
