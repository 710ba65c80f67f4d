"""`tatic dataset evaluate` and `tatic dataset calibrate` on a small generated split."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from tatic.cli import main

pytest.importorskip("tatic_core")


@pytest.fixture(scope="module")
def data(small_id: Path) -> Path:
    return small_id


def test_evaluate_scores_every_episode(data: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "eval.json"
    assert main(["dataset", "evaluate", str(data), "--out", str(out)]) == 0
    # A short summary that fits a terminal; the full table goes to a file (beside --out).
    printed = capsys.readouterr().out
    lines = printed.splitlines()
    assert all(len(ln) <= 100 or str(data) in ln or str(tmp_path) in ln for ln in lines)
    assert len(lines) <= 9 and str(out.with_suffix(".md")) in printed
    table = out.with_suffix(".md").read_text()
    assert "| all |" in table and "e2e_force_err_pct_median" in table
    res = json.loads(out.read_text())
    total = res["per_link"]["all"]
    assert res["episodes"] == total["episodes"] == 6
    # Pushes of 0.8-1.2 s by the simulated persons are detected with the shipped config.
    assert total["missed"] <= 0.2
    assert total["delay5_median_ms"] is not None and total["delay5_median_ms"] < 150
    assert res["false_alarms_per_min"] < 1.0


def test_calibration_is_silent_on_its_own_free_motion(data: Path, tmp_path: Path) -> None:
    cal = tmp_path / "cal.toml"
    assert main(["dataset", "calibrate", str(data), "--subset", "all", "--observer", "momentum",
                 "--margin", "1.05", "--out", str(cal)]) == 0
    cfg = tomllib.loads(cal.read_text())["estimator"]
    assert cfg["observer"] == "momentum" and len(cfg["W_tau"]) == 7
    out = tmp_path / "eval.json"
    assert main(["dataset", "evaluate", str(data), "--config", str(cal), "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["false_alarms"] == 0


def test_evaluate_errors_are_one_line(data: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    for args, needle in [
        ([str(tmp_path)], "no manifest.json"),
        ([str(data), "--config", '{"treshold": 1}'], "unknown key 'treshold'"),
        ([str(data), "--config", "{bad"], "estimator config"),
        ([str(data), "--config", str(tmp_path / "none.toml")], "neither a JSON object nor"),
    ]:
        assert main(["dataset", "evaluate", *args]) == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and "\n" not in err, err


def test_evaluate_uses_the_config_it_is_given(data: Path, tmp_path: Path) -> None:
    """The fit's F_max comes from the user's config (it was fixed at 100 N inside), and the
    end-to-end figures and the detection trade-off are reported."""
    runs = {}
    for name, cfg in (("shipped", None), ("tight", '{"F_max": 1.0}')):
        out = tmp_path / f"{name}.json"
        args = ["dataset", "evaluate", str(data), "--out", str(out)]
        assert main(args + (["--config", cfg] if cfg else [])) == 0
        runs[name] = json.loads(out.read_text())
    tight, shipped = runs["tight"]["per_link"]["all"], runs["shipped"]["per_link"]["all"]
    # Pushes are 5-30 N: a 1 N bound leaves most of each force unexplained.
    assert tight["force_err_pct_median"] > 50 > shipped["force_err_pct_median"]
    assert shipped["e2e_position_err_cm_median"] is not None
    assert shipped["post_isolation_episode_acc"] is not None
    curve = runs["shipped"]["tradeoff"]
    assert len(curve) >= 5
    # A higher threshold never raises the false-alarm rate much, and misses more or as many.
    assert curve[-1]["false_alarms_per_min"] <= curve[0]["false_alarms_per_min"]
    assert curve[-1]["missed"] >= curve[0]["missed"]
