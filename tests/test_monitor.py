"""The query monitor, Eq. 23-25 and the smoother."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tatic import monitor
from tatic.monitor import MonitorParams, QueryMonitor


def test_admissible_set_and_gated_softmin() -> None:
    assert monitor.admissible_set([1, 0]) == (0,)
    assert monitor.admissible_set([0, 0]) == ()
    np.testing.assert_allclose(monitor.softmin([0.3, 0.1], [1, 0], 0.1), [1.0, 0.0])
    np.testing.assert_allclose(monitor.softmin([0.3, 0.3], [1, 1], 0.1), [0.5, 0.5])
    p = monitor.softmin([0.0, 0.1], [1, 1], 0.1)
    assert p[0] == pytest.approx(1 / (1 + np.exp(-1.0)))
    assert monitor.softmin([0.0, 0.0], [0, 0], 0.1).sum() == 0.0


def test_ambiguity_is_normalised_binary_entropy() -> None:
    assert monitor.ambiguity([0.5, 0.5]) == pytest.approx(1.0)
    assert monitor.ambiguity([1.0, 0.0]) == 0.0
    assert monitor.ambiguity([0.11, 0.89]) == pytest.approx(0.4999, abs=1e-3)


def test_raw_query_rule_eq25() -> None:
    assert monitor.raw_query([0, 0], 0.0, 0.9) == 1  # inconsistent
    assert monitor.raw_query([1, 0], 1.0, 0.9) == 0  # unique
    assert monitor.raw_query([1, 1], 0.95, 0.9) == 1
    assert monitor.raw_query([1, 1], 0.85, 0.9) == 0


@given(st.floats(0, 5), st.floats(0, 5), st.floats(0.01, 1.0))
def test_softmin_properties(c0: float, c1: float, temp: float) -> None:
    p = monitor.softmin([c0, c1], [1, 1], temp)
    assert p.sum() == pytest.approx(1.0)
    if c0 < c1:
        assert p[0] >= p[1]
    elif c1 < c0:
        assert p[1] >= p[0]
    assert 0.0 <= monitor.ambiguity(p) <= 1.0 + 1e-12


def test_smoother_has_hysteresis_and_matches_the_batch_form() -> None:
    amb, clear = [0.3, 0.3], [0.1, 0.5]
    costs = [amb] * 3 + [clear] + [amb] * 3 + [clear] * 8
    chi = [[1, 1]] * len(costs)
    q = monitor.query_sequence(chi, costs)
    # One clear step inside an ambiguous stretch does not drop the label; a run of them does.
    assert q[:7].tolist() == [1] * 7
    assert q[-1] == 0 and q[7] == 1
    mon = QueryMonitor()
    assert [mon.step(c, k) for c, k in zip(chi, costs, strict=True)] == q.tolist()
    # Constant input: q equals q~ from the first step.
    assert monitor.query_sequence([[1, 0]] * 4, [amb] * 4).tolist() == [0] * 4


def test_bad_params_and_shapes() -> None:
    with pytest.raises(ValueError):
        MonitorParams(on=0.2, off=0.5)
    with pytest.raises(ValueError):
        monitor.softmin([1.0, 2.0, 3.0], [1, 1], 0.1)
    with pytest.raises(ValueError):
        monitor.query_sequence([[1, 1]], [[0.1, 0.2], [0.1, 0.2]])


def test_query_sequence_equals_the_streaming_monitor_on_piecewise_constant_states():
    # The batch form evaluates q~ once per run of identical planner states; it must give
    # exactly what stepping QueryMonitor sample by sample gives, switches and hysteresis too.
    rng = np.random.default_rng(0)
    for _ in range(100):
        n = int(rng.integers(1, 300))
        chi, costs = np.ones((n, 2), int), np.ones((n, 2))
        k = 0
        while k < n:
            m = int(rng.integers(1, 40))
            chi[k:k + m] = rng.integers(0, 2, 2)
            costs[k:k + m] = rng.uniform(0, 1, 2) * rng.integers(0, 2)
            k += m
        mon = monitor.QueryMonitor()
        ref = [mon.step(chi[t], costs[t]) for t in range(n)]
        assert monitor.query_sequence(chi, costs).tolist() == ref
