"""Streaming features: one semantic step at a time, as the daemon runs them.

    feats = OnlineFeatures(spec)
    feats.reset()                       # at the start of a task / recording
    st = feats.step(inp, ctx)           # every semantic step (spec.semantic_stride samples)
    st.x  (D,) model input  st.E  (3,3) canonical frame  st.q  query bit

`tatic.features.dataset` computes the same numbers for a whole sequence at once with the
batch canonical frame and the same block math; `tatic.pipeline` runs one or the other (the
daemon streaming, datasets in batch) and tests them equal on whole episodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tatic.features import accumulate, blocks
from tatic.features.canonical import CanonicalFrame
from tatic.features.query import QueryMonitor
from tatic.features.spec import FeatureSpec

Array = NDArray[np.float64]


@dataclass
class SemanticInput:
    """What the estimator and the robot state give at the end of one semantic window.

    All vectors are world frame. `link` is -1 (and force / point / s are ignored) when no
    contact is isolated in the window. `contact` is the detector's flag over the window
    (any sample in contact). `link_posterior`, when the estimator provides one, is (L,).
    """

    stamp: float
    p_ee: Array  # (3,) TCP position
    R_ee: Array  # (3,3) TCP orientation
    v_ref: Array  # (3,) planner reference velocity
    contact: bool
    link: int
    s: float
    force: Array  # (3,) force the human applies, world, N
    point: Array  # (3,) estimated contact point, world
    link_posterior: Array | None = None
    rise: float = 0.0  # the contact's rise (s, tatic_core's `rise`); 0 without contact


@dataclass
class TaskContext:
    """The task-level context of Sec. IV-C / IV-E, constant while the task state is."""

    hw_centre: Array  # (3,) O_hw
    hw_radius: float  # R_hw
    hw_pole: Array  # (3,) n_hw
    goals: Array  # (2,3) candidate next goals g0, g1
    admissible: Array  # (2,) bool chi_0, chi_1
    costs: Array  # (2,) composite costs C_0, C_1


@dataclass
class FeatureStep:
    x: Array  # (D,) the model's input at this step (spec.names order)
    E: Array  # (3,3) canonical frame E[t]
    q: int  # query bit q[t]
    x_all: Array  # (D_all,) every feature of the representation (spec.all_names order)


class OnlineFeatures:
    """Causal per-step feature computation with the frame and query monitor state."""

    def __init__(self, spec: FeatureSpec | None = None,
                 initial_forward: Array | None = None) -> None:
        self.spec = spec or FeatureSpec()
        self._frame = CanonicalFrame(self.spec.canonical, initial_forward=initial_forward)
        self._query = QueryMonitor(self.spec.query)
        self._cols = np.asarray(self.spec.columns)
        sp = self.spec
        self._acc = accumulate.Accumulator(sp.base_names, sp.representation, sp.n_links,
                                           sp.release_steps)

    def reset(self) -> None:
        self._frame.reset()
        self._query.reset()
        self._acc.reset()

    def step(self, inp: SemanticInput, ctx: TaskContext) -> FeatureStep:
        E = self._frame.update(np.asarray(inp.v_ref, float), np.asarray(inp.R_ee, float))
        q = self._query.step(ctx.admissible, ctx.costs)
        x_base = blocks.compute(
            self.spec, E, np.asarray(inp.v_ref, float), np.asarray(inp.p_ee, float),
            np.asarray(inp.force, float), np.asarray(inp.point, float),
            np.asarray(inp.link if inp.contact else -1, dtype=np.int64),
            np.asarray(inp.s, float), np.asarray(q, float),
            np.asarray(ctx.hw_centre, float), float(ctx.hw_radius),
            np.asarray(ctx.goals, float),
            blocks.posterior_or_zeros(inp.link_posterior, self.spec.n_links),
            np.asarray(inp.rise if inp.contact else 0.0, float))
        x_all = np.concatenate([x_base, self._acc.step(x_base, inp.contact)])
        return FeatureStep(x=x_all[self._cols], E=E, q=q, x_all=x_all)
