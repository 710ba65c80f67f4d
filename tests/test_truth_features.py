"""Ground-truth features (`tatic.pipeline.oracle`): the estimator replaced by the simulator's
truth, for measuring what the estimator costs the intent model."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from tatic.errors import TaticError
from tatic.features.estimated import default_robot
from tatic.features.spec import FeatureSpec
from tatic.pipeline.oracle import is_oracle
from tatic.training.data import load_table

ORACLE = {"oracle": "truth"}


def test_truth_features_are_the_simulators_push(small_id: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TATIC_CACHE", str(tmp_path))
    spec = FeatureSpec()
    tab = load_table(small_id, spec, ORACLE, progress=False)
    names = tab.names
    i_f, i_l = names.index("f_norm"), names.index("link_0")
    S = spec.semantic_stride
    entries = json.loads((small_id / "manifest.json").read_text())["episodes"]
    assert len(entries) == len(tab)
    for e, path in enumerate(small_id / x["file"] for x in entries):
        with h5py.File(path, "r") as f:
            tr = f["truth"]
            force, link = tr["force"][:], tr["link"][:]
            on = int(tr.attrs["onset"])
        rows = tab.rows(e)
        x, contact = tab.x_all[rows], tab.contact[rows]
        # The "detector" fires in the window of the true onset, not one step later.
        assert int(np.flatnonzero(contact)[0]) == on // S == tab.onset_step[e]
        for k in np.flatnonzero(contact)[:20]:
            last = (k + 1) * S - 1
            if link[last] < 0:
                continue
            f_true = float(np.linalg.norm(force[last].astype(float)))  # stored as float32
            assert x[k, i_f] == pytest.approx(f_true, rel=1e-6) or f_true <= spec.f_min
            assert int(np.argmax(x[k, i_l:i_l + 7])) == int(link[last])


def test_oracle_config_is_exact() -> None:
    assert is_oracle(ORACLE)
    assert not is_oracle({"observer": "momentum"})
    with pytest.raises(TaticError, match="oracle"):
        is_oracle({"oracle": "truht"})
    with pytest.raises(TaticError, match="only"):
        is_oracle({"oracle": "truth", "threshold": 3.0})


def test_a_daemon_estimator_refuses_the_oracle() -> None:
    # Ground truth exists only in simulation: the runtime's estimator never accepts it.
    from tatic.estimation.config import make_estimator

    with pytest.raises(TaticError, match="oracle"):
        make_estimator(default_robot(), dict(ORACLE))


def test_partial_oracles_take_only_their_part_from_the_truth(
        small_id: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A partial oracle splits the estimator's cost by stage: with the truth's link, the
    # detector's flags and the estimator's force stay exactly the estimator's, and the link
    # one-hot is the simulator's wherever the push is on; with the truth's force, the reverse.
    from tatic.estimation import load_estimator_config

    monkeypatch.setenv("TATIC_CACHE", str(tmp_path))
    spec = FeatureSpec()
    est = load_estimator_config()
    t_est = load_table(small_id, spec, est, progress=False)
    t_link = load_table(small_id, spec, {**est, "oracle": "truth", "truth": ["link"]},
                        progress=False)
    t_force = load_table(small_id, spec, {**est, "oracle": "truth", "truth": ["force"]},
                         progress=False)
    names = t_est.names
    i_f, i_l = names.index("f_norm"), names.index("link_0")
    np.testing.assert_array_equal(t_link.contact, t_est.contact)
    np.testing.assert_array_equal(t_force.contact, t_est.contact)
    np.testing.assert_array_equal(t_link.x_all[:, i_f], t_est.x_all[:, i_f])
    np.testing.assert_array_equal(t_force.x_all[:, i_l:i_l + 7], t_est.x_all[:, i_l:i_l + 7])
    S = spec.semantic_stride
    entries = json.loads((small_id / "manifest.json").read_text())["episodes"]
    checked = 0
    for e, path in enumerate(small_id / x["file"] for x in entries):
        with h5py.File(path, "r") as f:
            link = f["truth"]["link"][:]
        rows = t_link.rows(e)
        x_l, x_e = t_link.x_all[rows], t_est.x_all[rows]
        for k in np.flatnonzero(t_link.contact[rows]):
            last = (k + 1) * S - 1
            if link[last] < 0 or not x_e[k, i_l:i_l + 7].any():
                continue  # the push is over, or the estimator has not localized it yet
            assert int(np.argmax(x_l[k, i_l:i_l + 7])) == int(link[last])
            checked += 1
    assert checked > 0
    with pytest.raises(TaticError, match="truth"):
        is_oracle({"oracle": "truth", "truth": ["links"]})
    with pytest.raises(TaticError, match="truth"):
        is_oracle({"oracle": "truth", "truth": "link"})
