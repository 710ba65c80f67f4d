"""The closed-loop evaluation's pooling: intervals and counts that a figure is quoted from."""

from __future__ import annotations

import pytest

from tatic.daemon.closed_loop import markdown, pool, wilson


def test_wilson_matches_published_values() -> None:
    # Newcombe (1998), Table I: 0/10 -> [0, 0.2775], 10/10 -> [0.7225, 1], 81/263 ->
    # [0.2553, 0.3662].
    assert wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert wilson(81, 263) == pytest.approx((0.2553, 0.3662), abs=1e-4)
    assert wilson(0, 0) == (0.0, 1.0)


def _row(intended: str, committed: str | None, adapted: bool, lat: float | None = 0.2
         ) -> dict:
    return {"intended": intended, "committed": committed, "final": committed,
            "correct": committed == intended, "adapted": adapted,
            "success": committed == intended and adapted, "latency_s": lat,
            "detail": {"performed": committed is not None or lat is not None}}


def test_pool_counts_every_correction_once_and_misses_as_errors() -> None:
    a = {"success_rate": 0.5, "commit_accuracy": 1.0, "model_id": "rule", "seed": 0,
         "corrections": [_row("stop", "stop", True, 0.15), _row("slow", "slow", False, 0.3)]}
    b = {"success_rate": 0.0, "commit_accuracy": 0.0, "model_id": "rule", "seed": 1,
         "corrections": [_row("stop", "slow", True), _row("guide", None, False, None)]}
    res = pool([a, b])
    assert res["corrections"] == 4 and res["runs"] == 2
    assert res["success"]["k"] == 1 and res["commit_accuracy"]["k"] == 2
    assert res["per_operator"]["stop"]["commit"] == {"k": 1, "n": 2, "rate": 0.5,
                                                     "ci95": list(wilson(1, 2))}
    assert res["confusion"]["stop"]["slow"] == 1 and res["confusion"]["guide"]["none"] == 1
    assert res["not_performed"] == 1
    # latency only over right commits
    assert res["onset_to_commit_ms"]["n"] == 2
    assert res["onset_to_commit_ms"]["p50"] in (150.0, 300.0)
    res.update(scenario="s", seeds=[0, 1], engine="rule", model_id="rule")
    text = markdown(res)
    assert "0.250 [" in text and "(1/4)" in text and "simulated" in text


def test_a_resumed_evaluation_reuses_only_runs_made_by_the_same_code_and_engine(tmp_path
                                                                                 ) -> None:
    import json

    from tatic.daemon.closed_loop import _provenance, _reusable

    d = tmp_path / "seed-7"
    d.mkdir()
    prov = _provenance(None, "model", None, "sim", 7)
    assert prov["seed"] == 7 and prov["engine"] == "model"
    assert not _reusable(d, prov)  # nothing there yet
    (d / "summary.json").write_text(json.dumps({"corrections": []}))
    (d / "run.json").write_text(json.dumps(prov))
    assert _reusable(d, prov) == (not prov["dirty"])
    for key, other in (("engine", "rule"), ("commit", "0" * 40), ("seed", 8),
                       ("model", "/elsewhere/tcn.safetensors")):
        assert not _reusable(d, {**prov, key: other}), key
    # A checkout with uncommitted changes never vouches for an earlier run.
    dirty = {**prov, "dirty": True}
    (d / "run.json").write_text(json.dumps(dirty))
    assert not _reusable(d, dirty)
    # A run that was cut off (no summary) is made again.
    (d / "run.json").write_text(json.dumps(prov))
    (d / "summary.json").unlink()
    assert not _reusable(d, prov)
