"""Batch features of a whole sequence of semantic inputs (the vectorised form of OnlineFeatures).

`tatic.pipeline` turns a recorded episode into semantic inputs (tatic_core's estimates) and
calls `features_from_inputs`; the daemon runs `OnlineFeatures` one step at a time on the same
inputs. The two agree to float rounding (tests/test_pipeline.py, tests/test_features_online.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tatic.features import accumulate, blocks
from tatic.features.canonical import frames
from tatic.features.online import SemanticInput, TaskContext
from tatic.features.query import QueryMonitor
from tatic.features.spec import FeatureSpec

Array = NDArray[np.float64]


@dataclass
class EpisodeFeatures:
    x_all: Array  # (T, D_all) spec.all_names order
    E: Array  # (T, 3, 3)
    q: NDArray[np.int64]  # (T,)
    contact: NDArray[np.bool_]  # (T,) detector flag per semantic window
    link: NDArray[np.int64]  # (T,) isolated link, -1 none
    stamp: Array  # (T,) time of each window's last sample


def _stack(inputs: list[SemanticInput], n_links: int) -> dict[str, Array]:
    return {
        "stamp": np.array([i.stamp for i in inputs]),
        "p_ee": np.array([i.p_ee for i in inputs]),
        "R_ee": np.array([i.R_ee for i in inputs]),
        "v_ref": np.array([i.v_ref for i in inputs]),
        "contact": np.array([i.contact for i in inputs], dtype=bool),
        "link": np.array([i.link if i.contact else -1 for i in inputs], dtype=np.int64),
        "s": np.array([i.s for i in inputs]),
        "force": np.array([i.force for i in inputs]),
        "point": np.array([i.point for i in inputs]),
        "posterior": np.array([blocks.posterior_or_zeros(i.link_posterior, n_links)
                               for i in inputs]).reshape(len(inputs), n_links),
        "rise": np.array([i.rise if i.contact else 0.0 for i in inputs], float),
    }


def features_from_inputs(spec: FeatureSpec, inputs: list[SemanticInput], ctx: TaskContext
                         ) -> EpisodeFeatures:
    """Batch form of OnlineFeatures over a whole sequence of semantic inputs."""
    a = _stack(inputs, spec.n_links)
    E = frames(a["v_ref"], a["R_ee"], spec.canonical)
    mon = QueryMonitor(spec.query)
    q = np.array([mon.step(ctx.admissible, ctx.costs) for _ in inputs], dtype=np.int64)
    x_base = blocks.compute(spec, E, a["v_ref"], a["p_ee"], a["force"], a["point"], a["link"],
                            a["s"], q.astype(float), ctx.hw_centre, ctx.hw_radius, ctx.goals,
                            a["posterior"], a["rise"])
    x_all = with_acc(spec, x_base, a["contact"])
    return EpisodeFeatures(x_all=x_all, E=E, q=q, contact=a["contact"], link=a["link"],
                           stamp=a["stamp"])


def with_acc(spec: FeatureSpec, x_base: Array, contact: NDArray[np.bool_]) -> Array:
    """Base features (spec.base_names) plus the acc block: spec.all_names order."""
    acc = accumulate.batch(x_base, contact, spec.base_names, spec.representation,
                           spec.n_links, spec.release_steps)
    return np.concatenate([x_base, acc], axis=1)
