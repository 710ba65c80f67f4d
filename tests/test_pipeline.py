"""tatic.pipeline: the daemon's own pipeline, streaming (step_block per semantic step, as the
daemon runs it) equals its batch path (datasets, evaluation) on recorded episodes; each
window's estimate is tatic_core's (no second fit in Python), and never sits at the fit's bound
for a push far below it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from tatic.cli import main
from tatic.pipeline import Pipeline, read_recording, run_recording
from tatic.pipeline.core import Run


@pytest.fixture(scope="module")
def episodes(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    # Seed 5's first ten episodes: before tatic.pipeline, one of them (t001_e0, a 19 N push
    # on panda_link4) had Python's second fit at 150 N on panda_link3.
    out = tmp_path_factory.mktemp("pipe") / "id"
    assert main(["dataset", "generate", "--split", "id", "--seed", "5", "--out", str(out),
                 "--episodes", "10", "--quiet"]) == 0
    return sorted((out / "episodes").glob("*.h5"))


def _daemon_pipeline(engine: str) -> Pipeline:
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon

    return Daemon(load_config(None, {"service": {"engine": engine}})).pipe


def _stream(pipe: Pipeline, rec: Any, per_sample: bool = False) -> Run:
    """Sample by sample, as the daemon's worker feeds it."""
    pipe.reset()
    run = Run([], np.zeros(0), np.zeros(0), np.zeros(0, np.int64))
    xs, es, qs = [], [], []
    for k in range(rec.q.shape[0]):
        blk = pipe.push(float(rec.t[k]), rec.q[k], rec.qd[k], rec.tau[k], rec.v_ref[k],
                        per_sample=per_sample)
        if blk is None:
            continue
        st = pipe.semantic(blk.inp, rec.ctx)
        run.inputs.append(blk.inp)
        xs.append(st.fs.x_all)
        es.append(st.fs.E)
        qs.append(st.fs.q)
        run.events.append(st.event)
        run.outs.append(st.out)
        if st.decision is not None:
            run.decisions.append((len(run.events) - 1, st.decision))
    run.x_all, run.E, run.q = np.array(xs), np.array(es), np.array(qs, dtype=np.int64)
    return run


def _probs(run: Run) -> np.ndarray:
    return np.array([o.probs if o is not None else np.full(5, np.nan) for o in run.outs])


@pytest.mark.parametrize("engine", ["rule", "model"])
def test_the_daemons_pipeline_streaming_equals_batch(episodes: list[Path], engine: str
                                                     ) -> None:
    online, offline = _daemon_pipeline(engine), _daemon_pipeline(engine)
    assert online.stride == 20 and online.engine.model_id == offline.engine.model_id
    decided = pushes = 0
    for path in episodes[:4]:
        rec = read_recording(path)
        on, off = _stream(online, rec), run_recording(offline, rec)
        # Exact: both read the same tatic_core estimates (process == the same samples stepped)
        # and the batch frame / blocks reproduce the streaming ones to the last bit on these
        # episodes; a tolerance of 1e-9 would only admit float re-association.
        np.testing.assert_allclose(on.x_all, off.x_all, atol=1e-9, rtol=0)
        np.testing.assert_array_equal(on.contact, off.contact)
        np.testing.assert_array_equal(on.link, off.link)
        np.testing.assert_array_equal(on.q, off.q)
        assert on.events == off.events  # the contact segments
        np.testing.assert_allclose(_probs(on), _probs(off), atol=1e-9, rtol=0)
        assert [(k, d.kind, d.operator, d.step) for k, d in on.decisions] == \
               [(k, d.kind, d.operator, d.step) for k, d in off.decisions]
        decided += len(on.decisions)
        pushes += "onset" in on.events
    # The comparison covers real decisions: (nearly) every detected push is decided, by a
    # commit or as uncertain (one of these four, a 8 N push, goes undetected).
    assert pushes >= 3 and decided >= pushes


def test_the_hold_path_gives_the_same_windows(episodes: list[Path]) -> None:
    """While a Stop hold waits for taps the daemon asks for per-sample eta_bar (the block via
    `process`): the same estimates as step_block."""
    pipe = _daemon_pipeline("rule")
    rec = read_recording(episodes[0])
    a, b = _stream(pipe, rec), _stream(pipe, rec, per_sample=True)
    np.testing.assert_array_equal(a.x_all, b.x_all)
    assert a.events == b.events


def test_no_estimate_at_the_fit_bound_for_a_push_far_below_it(episodes: list[Path]) -> None:
    """The estimate of every window is tatic_core's; a push under a third of F_max never reads
    near F_max (the second Python fit on the Eq. 5 pick, or on a proximal link whose centreline
    runs along its own joint axis, saturated at the bound)."""
    pipe = _daemon_pipeline("rule")
    f_max = float(pipe.est.config["F_max"])
    checked = 0
    for path in episodes:
        with h5py.File(path, "r") as f:
            true_max = float(np.linalg.norm(f["truth/force"][:], axis=1).max())
        if true_max >= f_max / 3:
            continue
        run = run_recording(pipe, read_recording(path))
        for inp in run.inputs:
            if inp.link >= 0:
                checked += 1
                assert np.linalg.norm(inp.force) < 0.9 * f_max, (path.name, inp.stamp)
            else:  # no estimate: no force enters the features
                assert not inp.force.any()
    assert checked > 100


def test_windows_carry_the_estimators_own_estimate(episodes: list[Path]) -> None:
    """Each semantic step's force / point / link is the estimate tatic_core fitted (the
    latest window of the contact), not a second fit."""
    import tatic_core as tc
    from tatic.features.estimated import default_estimator_config, default_robot
    from tatic.features.spec import FeatureSpec

    robot, cfg, spec = default_robot(), default_estimator_config(), FeatureSpec()
    rec = read_recording(episodes[0])
    run = run_recording(Pipeline.from_config(robot, cfg, spec), rec)
    out = tc.ContactEstimator(robot, cfg).process(rec.q, rec.qd, rec.tau, T=rec.t)
    seen = 0
    for k, inp in enumerate(run.inputs):
        last = (k + 1) * 20 - 1
        if inp.link >= 0 and out["contact"][last]:
            assert inp.link == out["fit_link"][last]
            np.testing.assert_array_equal(inp.force, out["fit_f"][last])
            np.testing.assert_array_equal(inp.point, out["fit_point"][last])
            seen += 1
        if out["contact"][last] and out["fit_link"][last] < 0:
            assert inp.link == -1  # before the contact's first window: not localized yet
    assert seen > 10
