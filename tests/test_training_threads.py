"""Every scikit-learn fit of the offline tools runs under a thread bound (tatic.training.threads):
the bound is the one HistGradientBoosting reads, 0 means every core, none exceeds the cores."""

from __future__ import annotations

import os

import numpy as np
import pytest

from tatic.errors import TaticError
from tatic.training.threads import DEFAULT, limited, resolve

pytest.importorskip("sklearn")


def test_resolve_defaults_to_one_and_never_exceeds_the_cores() -> None:
    cores = os.cpu_count() or 1
    assert DEFAULT == 1 and resolve(None) == 1 and resolve(1) == 1
    assert resolve(0) == cores and resolve(10**6) == cores
    with pytest.raises(TaticError, match=">= 0"):
        resolve(-1)


def test_the_bound_is_the_one_histgradientboosting_reads() -> None:
    from sklearn.ensemble import HistGradientBoostingClassifier
    from sklearn.utils._openmp_helpers import _openmp_effective_n_threads
    from threadpoolctl import threadpool_info

    before = _openmp_effective_n_threads()
    with limited(1) as n:
        assert n == 1
        assert _openmp_effective_n_threads() == 1
        assert all(p["num_threads"] == 1 for p in threadpool_info()
                   if p["user_api"] == "openmp")
        x = np.random.default_rng(0).normal(size=(200, 3))
        m = HistGradientBoostingClassifier(max_iter=5, early_stopping=False).fit(x, x[:, 0] > 0)
        assert m.score(x, x[:, 0] > 0) > 0.9
    assert _openmp_effective_n_threads() == before  # restored on exit
