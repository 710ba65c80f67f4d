"""The push's rise before its detection (tatic_core's `rise`, the `rise` feature block): read
from the estimator's residual on real MuJoCo episodes of the benchmark's person, the same on the
streaming and the batch path, and longer for a gradual Slow than for an abrupt Stop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tatic.features.estimated import default_estimator_config, default_robot
from tatic.features.spec import FeatureSpec
from tatic.pipeline import Pipeline, read_recording

pytest.importorskip("mujoco")

CONFIG = """
[dataset]
id_trajectories = 14
episodes_per_trajectory = 4
[trajectory]
min_motion_s = 2.6
pre_roll_s = 0.3
post_roll_s = 0.2
"""


@pytest.fixture(scope="module")
def split(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tatic.cli import main

    root = tmp_path_factory.mktemp("rise")
    cfg = root / "rise.toml"
    cfg.write_text(CONFIG)
    out = root / "id"
    assert main(["dataset", "generate", "--split", "id", "--seed", "77", "--out", str(out),
                 "--config", str(cfg), "--quiet", "--workers", "2"]) == 0
    return out


def _rises(path: Path, spec: FeatureSpec) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    import h5py

    rec = read_recording(path)
    pipe = Pipeline.from_config(default_robot(), default_estimator_config(), spec)
    run = pipe.run(rec.t, rec.q, rec.qd, rec.tau, rec.v_ref, rec.ctx)
    col = spec.all_names.index("rise_s")
    with h5py.File(path, "r") as f:
        op = str(f["truth"].attrs["operator"])
    return op, run.x_all[:, col], run.contact, run.x_all


def test_rise_is_a_contact_feature_and_longer_for_slow_than_for_stop(split: Path) -> None:
    spec = FeatureSpec(blocks=("kin", "ws", "alg", "ctx", "loc", "rise"))
    assert spec.names[-1] == "rise_s"
    first: dict[str, list[float]] = {"slow": [], "stop": []}
    for path in sorted((split / "episodes").glob("*.h5")):
        op, rise, contact, _ = _rises(path, spec)
        assert np.all(rise[~contact] == 0.0), "no rise outside a contact"
        assert np.all((rise >= 0.0) & (rise <= 1.0)), "within the horizon"
        on = np.flatnonzero(contact)
        if on.size == 0:
            continue
        # Constant within each contact episode (it is measured at the detection).
        starts = np.flatnonzero(np.diff(np.concatenate([[False], contact]).astype(int)) == 1)
        for s in starts:
            e = s + int(np.argmin(contact[s:])) if not contact[s:].all() else len(contact)
            assert np.ptp(rise[s:e]) == 0.0
        if op in first:
            first[op].append(float(rise[on[0]]))
    assert len(first["slow"]) >= 5 and len(first["stop"]) >= 5, first
    # The benchmark's person ramps a Slow up gradually and a Stop abruptly (docs/simulated-
    # human.md); before this block the estimated features saw neither from the detection on.
    assert np.median(first["slow"]) > 1.3 * np.median(first["stop"]), first


def test_rise_streaming_equals_batch(split: Path) -> None:
    spec = FeatureSpec(blocks=("kin", "ws", "alg", "ctx", "loc", "rise"))
    path = sorted((split / "episodes").glob("*.h5"))[0]
    rec = read_recording(path)
    _, _, _, x_batch = _rises(path, spec)
    pipe = Pipeline.from_config(default_robot(), default_estimator_config(), spec)
    S = spec.semantic_stride
    col = spec.all_names.index("rise_s")
    rows = []
    for k in range(rec.q.shape[0] // S):
        sl = slice(k * S, (k + 1) * S)
        blk = pipe.step_block(rec.q[sl], rec.qd[sl], rec.tau[sl], rec.t[sl],
                              rec.v_ref[(k + 1) * S - 1])
        rows.append(pipe.semantic(blk.inp, rec.ctx).fs.x_all[col])
    assert np.array_equal(np.array(rows), x_batch[:len(rows), col])
