"""Recorded episodes (HDF5, docs/dataset.md) through the pipeline: features for datasets.

`episode_features` is what training, evaluation and the feature cache use: the pipeline's
batch path (`Pipeline.run`) with no engine. The daemon runs the same object sample by sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.features.dataset import EpisodeFeatures
from tatic.features.online import TaskContext
from tatic.features.spec import FeatureSpec
from tatic.pipeline.core import Pipeline, Run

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


def read_recording(path: str | Path) -> Recording:
    import h5py

    with h5py.File(path, "r") as f:
        lay, pl = f["layout"], f["planner"]
        ctx = TaskContext(
            hw_centre=lay["hw_centre"][:].astype(float), hw_radius=float(lay.attrs["hw_radius"]),
            hw_pole=lay["hw_pole"][:].astype(float), goals=lay["goals"][:].astype(float),
            admissible=np.asarray(pl.attrs["admissible"]).astype(bool),
            costs=np.asarray(pl.attrs["costs"], dtype=float))
        return Recording(t=f["t"][:].astype(float), q=f["signals/q"][:].astype(float),
                         qd=f["signals/qd"][:].astype(float),
                         tau=f["signals/tau_meas"][:].astype(float),
                         v_ref=f["reference/v_ref"][:].astype(float), ctx=ctx)


def run_recording(pipe: Pipeline, rec: Recording) -> Run:
    return pipe.run(rec.t, rec.q, rec.qd, rec.tau, rec.v_ref, rec.ctx)


def features_of(run: Run) -> EpisodeFeatures:
    return EpisodeFeatures(x_all=run.x_all, E=run.E, q=run.q, contact=run.contact,
                           link=run.link, stamp=run.stamp)


def episode_features(rec: Recording, spec: FeatureSpec, robot: Any,
                     est_config: dict[str, Any]) -> EpisodeFeatures:
    """Estimated features of one recorded episode (the pipeline's batch path, no engine)."""
    return features_of(run_recording(Pipeline.from_config(robot, est_config, spec), rec))
