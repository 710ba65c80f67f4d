"""A feature table built in several processes is the one built in one (each episode is
fitted alone; chunks keep the manifest order)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tatic.features.estimated import default_estimator_config
from tatic.features.spec import FeatureSpec
from tatic.training.data import Table, build, feature_workers

pytest.importorskip("tatic_core")


@pytest.fixture(scope="module")
def data(small_id: Path) -> Path:
    return small_id


def test_two_processes_build_the_same_table_as_one(data: Path) -> None:
    spec, est = FeatureSpec(), default_estimator_config()
    one = build(data, spec, est, progress=False, workers=1)
    two = build(data, spec, est, progress=False, workers=2)
    for name in Table.__dataclass_fields__:
        a, b = getattr(one, name), getattr(two, name)
        if isinstance(a, np.ndarray):
            assert a.shape == b.shape and a.dtype == b.dtype, name
            assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
        else:
            assert a == b, name
    assert len(one) == 6 and one.x_all.shape[0] == one.start[-1] > 0


def test_worker_count(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("TATIC_FEATURE_WORKERS", raising=False)
    assert feature_workers(50, None) == 1  # small: one process
    assert feature_workers(5000, 3) == 3 and feature_workers(2, 8) == 2
    monkeypatch.setenv("TATIC_FEATURE_WORKERS", "2")
    assert feature_workers(50, None) == 2
