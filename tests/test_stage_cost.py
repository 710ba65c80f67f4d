"""`tatic.training.stage_cost`: summaries cut at a time after the *true* onset, so that feature
sources whose detectors fire at different times are compared at the same moment."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tatic.estimation import load_estimator_config
from tatic.features.spec import FeatureSpec
from tatic.pipeline.oracle import is_oracle, truth_parts
from tatic.training.data import contact_sequence, load_table
from tatic.training.stage_cost import SOURCES, source_config, summaries_at


def test_each_source_is_the_estimator_with_its_stages_replaced() -> None:
    est = load_estimator_config()
    assert source_config("estimated", est) == est and not is_oracle(est)
    assert truth_parts(source_config("truth", est)) == ("detect", "link", "force")
    assert truth_parts(source_config("link+force", est)) == ("link", "force")
    for name in SOURCES[1:-1]:
        cfg = source_config(name, est)
        assert is_oracle(cfg) and {k: cfg[k] for k in est} == est


def test_summaries_are_cut_at_the_true_onset(small_id: Path, tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TATIC_CACHE", str(tmp_path))
    spec = FeatureSpec()
    truth = load_table(small_id, spec, {"oracle": "truth"}, progress=False)
    est = load_table(small_id, spec, load_estimator_config(), progress=False)
    for k in (0, 3, 8):
        X, ok = summaries_at(truth, spec, k)
        # The truth's "detector" fires at the onset: every push has k + 1 steps by then
        # (fewer only if it is released before that).
        assert ok.all()
        for i in range(len(truth)):
            _, s = contact_sequence(truth, i, spec.release_steps)
            assert s is not None and s.start_step == truth.onset_step[i]
            n = min(k + 1, s.rows.stop - s.rows.start, truth.cut_step[i] - s.start_step + 1)
            assert X[i, -2] == n and X[i, -1] == k
        Xe, oke = summaries_at(est, spec, k)
        for i in range(len(est)):
            _, s = contact_sequence(est, i, spec.release_steps)
            late = s is None or s.start_step > est.onset_step[i] + k
            if late:  # a detector that has not fired by the deadline has nothing to summarise
                assert not oke[i] and not Xe[i].any()
            else:
                assert s is not None
                assert Xe[i, -2] == min(est.onset_step[i] + k - s.start_step + 1,
                                        s.rows.stop - s.rows.start,
                                        est.cut_step[i] - s.start_step + 1)
    # The estimator detects later than the truth: at a short deadline it has seen less.
    _, ok_t = summaries_at(truth, spec, 0)
    _, ok_e = summaries_at(est, spec, 0)
    assert ok_t.sum() >= ok_e.sum()
    assert np.isfinite(summaries_at(est, spec, 15)[0]).all()
