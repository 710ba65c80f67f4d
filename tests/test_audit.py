"""`tatic dataset audit`: the cues it reads, its statistics, and the card it writes."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from tatic.cli import main
from tatic.errors import TaticError
from tatic.sim import audit

TINY = """
[dataset]
id_trajectories = 5
ood_trajectories = 2
episodes_per_trajectory = 5
compression = 1
store_truth_state = false
[trajectory]
min_motion_s = 2.8
pre_roll_s = 0.3
post_roll_s = 0.2
[human]
contact_duration = [0.53, 1.2]
"""


def test_auc_is_the_folded_rank_statistic() -> None:
    y = np.array([True] * 50 + [False] * 50)
    assert audit.auc(np.r_[np.ones(50), np.zeros(50)], y) == 1.0
    assert audit.auc(np.r_[np.zeros(50), np.ones(50)], y) == 1.0  # either direction
    assert audit.auc(np.ones(100), y) == 0.5
    x = np.r_[np.arange(50) + 25.0, np.arange(50.0)]  # half overlap
    assert audit.auc(x, y) == pytest.approx(1 - 0.5 * (25 * 25) / 2500, abs=0.01)


def _push(direction: np.ndarray, n: int = 1000, gap: bool = False) -> dict:
    t = np.arange(n) * 1e-3
    env = np.clip(t / 0.2, 0, 1) * np.clip((t[-1] - t) / 0.1, 0, 1)
    if gap:
        env[400:450] = 0.0
    force = np.outer(10.0 * env, direction)
    e = np.eye(3)
    return audit.features_from_arrays(
        {"operator": "slow", "link": 4, "trajectory": 0, "target": -1, "preferred": 0},
        force=force, point=np.tile([0.5, 0.0, 0.4], (n, 1)), dt=1e-3,
        v_ref=np.tile([0.1, 0.0, 0.0], (n, 1)), sigma_on=0.3,
        ee=np.tile([0.5, 0.0, 0.3], (n, 1)), frames=np.tile(e, (60, 1, 1)), stride=20,
        onset=100, goals=np.array([[0.7, 0.3, 0.0], [0.7, -0.3, 0.0]]),
        o_hw=np.array([0.5, -0.4, 0.0]), r_hw=0.3, q=1,
        active=(np.linalg.norm(force, axis=1) > 0.5).astype(np.uint8))


def test_episode_cues_read_the_push() -> None:
    r = _push(np.array([-1.0, 0.0, 0.0]))
    assert r["f_loc_x"] == pytest.approx(-1.0) and r["v_peak"] == pytest.approx(0.1)
    assert r["duration"] == pytest.approx(1.0) and r["rise50"] == pytest.approx(0.1, abs=2e-3)
    assert r["peak_force"] == pytest.approx(10.0, rel=1e-3) and r["taps_in_push"] == 0
    assert r["d_hw"] == pytest.approx(0.3 - np.linalg.norm([0.0, 0.4, 0.4]))
    assert r["link4"] == 1.0 and r["q"] == 1.0
    left = _push(np.array([0.0, 1.0, 0.0]), gap=True)
    assert left["a0"] > 0.5 > left["a1"] and left["a_esc"] > 0.5
    assert left["taps_in_push"] == 1
    assert left["heading"] in (0, 1)


def test_switch_rules_score_against_the_truth() -> None:
    rows = [{"operator": "switch", "target": t, "heading": h, "preferred": p,
             "a0": 0.9 if t == 0 else 0.1, "a1": 0.1 if t == 0 else 0.9}
            for t, h, p in [(0, 0, 0), (1, 0, 0), (0, 1, 1), (1, 1, 1)]]
    sr = audit.switch_rules(rows)
    assert sr["heading"] == 0.5 and sr["other"] == 0.5
    assert sr["preferred"] == 0.5 and sr["best_aligned"] == 1.0


def test_missing_scikit_learn_is_one_clear_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "sklearn.ensemble", None)
    with pytest.raises(TaticError, match="scikit-learn"):
        audit._learner(0)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("audit")
    cfg = root / "tiny.toml"
    cfg.write_text(TINY)
    for split in ("id", "ood"):
        assert main(["dataset", "generate", "--split", split, "--out", str(root / split),
                     "--config", str(cfg), "--quiet"]) == 0
    return root / "id", root / "ood"


def test_audit_end_to_end_writes_tables_and_the_card(tiny: tuple[Path, Path],
                                                     tmp_path: Path) -> None:
    data, ood = tiny
    card = tmp_path / "card.md"
    card.write_text("# Card\n\nprose stays\n\n<!-- audit:begin -->\nSTALE-TABLE\n"
                    "<!-- audit:end -->\nafter\n")
    assert main(["dataset", "audit", str(data), "--ood", str(ood), "--out",
                 str(tmp_path / "a"), "--card", str(card), "--folds", "2"]) == 0
    res = json.loads((tmp_path / "a" / "audit.json").read_text())[0]
    assert res["episodes"] == 25 and res["ood_episodes"] == 10 and res["folds"] == 2
    assert {r["frame"] for r in res["ablation"]} == {"canonical", "world"}
    assert all(0.0 <= r["id_cv_f1"] <= 1.0 and 0.0 <= r["ood_f1"] <= 1.0
               for r in res["ablation"])
    assert len(res["pairwise"]) == 10 and all(0.5 <= p["auc"] <= 1.0 for p in res["pairwise"])
    text = card.read_text()
    assert "prose stays" in text and "after" in text and "STALE-TABLE" not in text
    assert "kinematic-only macro-F1" in text and "Simulated data" in text
    assert main(["dataset", "audit", str(data), "--ood", str(ood), str(ood)]) == 2
    # v3's probes: context alone, a depth-3 tree, the refitted rule engine, the early window.
    pr = res["probes"]
    for k in ("context_only_f1", "tree3_f1", "rules_f1", "early_f1"):
        assert 0.0 <= pr[k] <= 1.0, k
    assert set(pr["rules_fit"]) == {"oppose_cos", "stop_force", "near_hw", "escape_cos",
                                    "goal_cos", "goal_gap"}
    assert "depth-3 decision tree" in text and "context alone" in text
    assert len(res["config_hash"]) == 16


def test_rules_export_loads_as_daemon_config_and_scaling_row(tiny: tuple[Path, Path],
                                                           tmp_path: Path) -> None:
    from tatic.daemon.config import load_config as load_daemon_config

    data, ood = tiny
    out = tmp_path / "a"
    assert main(["dataset", "audit", str(data), "--out", str(out), "--folds", "2",
                 "--scaling", str(data), str(ood)]) == 0
    res = json.loads((out / "audit.json").read_text())[0]
    rule = load_daemon_config(out / "rules.toml").rule
    assert rule.stop_force == res["probes"]["rules_fit"]["stop_force"]
    sc = json.loads((out / "scaling.json").read_text())
    assert sc["test_episodes"] == 10 and sc["rows"][0]["episodes"] == 25
    assert 0.0 <= sc["rows"][0]["f1"] <= 1.0
