"""Features of recorded episodes (HDF5, docs/dataset.md), offline and, for tests, online.

`episode_features` is the offline form: `ContactEstimator.process` over the whole recording,
the batch semantic windows, the batch canonical frame and the vectorised blocks.
`episode_features_online` replays the same recording sample by sample through
`ContactEstimator.step`, `SemanticSampler` and `OnlineFeatures`, as the daemon does. The two
must agree (tests/test_features_online.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.features import accumulate, blocks
from tatic.features.canonical import frames
from tatic.features.estimated import SemanticSampler, batch_inputs
from tatic.features.online import OnlineFeatures, SemanticInput, TaskContext
from tatic.features.query import QueryMonitor
from tatic.features.spec import FeatureSpec

Array = NDArray[np.float64]


@dataclass
class Recording:
    """The signals the daemon would receive, plus the task context, of one episode."""

    t: Array
    q: Array
    qd: Array
    tau: Array
    v_ref: Array
    ctx: TaskContext


@dataclass
class EpisodeFeatures:
    x_all: Array  # (T, D_all) spec.all_names order
    E: Array  # (T, 3, 3)
    q: NDArray[np.int64]  # (T,)
    contact: NDArray[np.bool_]  # (T,) detector flag per semantic window
    link: NDArray[np.int64]  # (T,) isolated link, -1 none
    stamp: Array  # (T,) time of each window's last sample


def read_recording(path: str | Path) -> Recording:
    import h5py

    with h5py.File(path, "r") as f:
        lay, pl = f["layout"], f["planner"]
        ctx = TaskContext(
            hw_centre=lay["hw_centre"][:].astype(float), hw_radius=float(lay.attrs["hw_radius"]),
            hw_pole=lay["hw_pole"][:].astype(float), goals=lay["goals"][:].astype(float),
            admissible=np.asarray(pl.attrs["admissible"]).astype(bool),
            costs=np.asarray(pl.attrs["costs"], dtype=float))
        return Recording(t=f["t"][:].astype(float), q=f["signals/q"][:],
                         qd=f["signals/qd"][:], tau=f["signals/tau_meas"][:],
                         v_ref=f["reference/v_ref"][:].astype(float), ctx=ctx)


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
                            a["posterior"])
    x_all = with_acc(spec, x_base, a["contact"])
    return EpisodeFeatures(x_all=x_all, E=E, q=q, contact=a["contact"], link=a["link"],
                           stamp=a["stamp"])


def with_acc(spec: FeatureSpec, x_base: Array, contact: NDArray[np.bool_]) -> Array:
    """Base features (spec.base_names) plus the acc block: spec.all_names order."""
    acc = accumulate.batch(x_base, contact, spec.base_names, spec.representation,
                           spec.n_links, spec.release_steps)
    return np.concatenate([x_base, acc], axis=1)


def episode_features(rec: Recording, spec: FeatureSpec, robot: Any,
                     est_config: dict[str, Any]) -> EpisodeFeatures:
    import tatic_core as tc

    est = tc.ContactEstimator(robot, est_config)
    out = est.process(rec.q, rec.qd, rec.tau)
    inputs = batch_inputs(robot, est_config, rec.t, rec.q, out, rec.v_ref, spec.semantic_stride)
    return features_from_inputs(spec, inputs, rec.ctx)


def episode_features_online(rec: Recording, spec: FeatureSpec, robot: Any,
                            est_config: dict[str, Any]) -> EpisodeFeatures:
    """The daemon's path, sample by sample: the reference for the offline form."""
    import tatic_core as tc

    est = tc.ContactEstimator(robot, est_config)
    sampler = SemanticSampler(robot, est_config, spec.semantic_stride)
    feats = OnlineFeatures(spec)
    xs, es, qs, cs, ls, st = [], [], [], [], [], []
    for k in range(rec.q.shape[0]):
        r = est.step(rec.q[k], rec.qd[k], rec.tau[k])
        inp = sampler.push(float(rec.t[k]), rec.q[k], np.asarray(r.tau_ext), bool(r.contact),
                           int(r.link), rec.v_ref[k],
                           np.asarray(r.posterior) if r.contact and r.link >= 0 else None)
        if inp is None:
            continue
        fs = feats.step(inp, rec.ctx)
        xs.append(fs.x_all)
        es.append(fs.E)
        qs.append(fs.q)
        cs.append(inp.contact)
        ls.append(inp.link if inp.contact else -1)
        st.append(inp.stamp)
    return EpisodeFeatures(x_all=np.array(xs), E=np.array(es), q=np.array(qs, dtype=np.int64),
                           contact=np.array(cs, dtype=bool), link=np.array(ls, dtype=np.int64),
                           stamp=np.array(st))
