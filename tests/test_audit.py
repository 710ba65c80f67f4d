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
    head = (tmp_path / "a" / "audit.md").read_text().split("\n\n")[0]
    assert "; ground-truth features;" in head and res["features"] == "truth"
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


def test_a_missed_push_is_an_error_for_every_learner() -> None:
    from sklearn.tree import DecisionTreeClassifier

    rng = np.random.default_rng(0)
    y = np.repeat(np.arange(5), 20)
    x = (y[:, None] + 0.1 * rng.standard_normal((100, 3))).astype(float)
    g = np.arange(100) // 4
    ok = np.ones(100, bool)
    ok[::10] = False  # every tenth push missed by the detector
    x[~ok] = np.nan
    pred = audit._cv_predict(x, y, g, 3, 0, DecisionTreeClassifier(random_state=0), ok=ok)
    assert (pred[~ok] == -1).all() and (pred[ok] == y[ok]).all()
    f1, per = audit._macro_f1(y, pred)
    assert f1 == pytest.approx(2 * 18 / (2 * 18 + 2))  # 2 of 20 per class missed, no FP
    assert audit.rule_predict([{"operator": "slow", "missed": True}], {}).tolist() == [-1]


# Estimated vs. true peak force: the estimator's constrained fit on the isolated link, read at
# the 50 Hz step of the largest estimate. On benchmark v3 (dev data, 500 episodes) about 3 in 4
# detected pushes are within 25 % of the true peak; a wrong link (a shorter or longer lever
# arm) is what puts the others far off.
PEAK_TOL = 0.25


def test_estimated_features_follow_the_truth_and_the_report_says_so(
        tiny: tuple[Path, Path], tmp_path: Path) -> None:
    import h5py

    data, _ = tiny
    rows = audit.load_split(data, features="estimated")
    man = json.loads((data / "manifest.json").read_text())
    assert [r["name"] for r in rows] == [e["name"] for e in man["episodes"]]
    found = [r for r in rows if not r["missed"]]
    assert len(found) >= 0.8 * len(rows)
    link_ok, peak_ok = 0, 0
    for r in found:
        with h5py.File(data / f"episodes/{r['name']}.h5", "r") as f:
            tr = f["truth"].attrs
            link_ok += r["link"] == int(tr["link"])
            peak_ok += abs(r["peak_force"] / float(tr["peak_force"]) - 1.0) <= PEAK_TOL
        # Timing cues count from the estimated start: the detection less the estimator's rise.
        lead = r["onset_lag_s"] - r["onset_backdated_lag_s"]
        assert 0.0 <= lead <= 1.0 + 1e-9
        assert r["duration"] > lead and r["early"]["duration"] - lead <= audit.EARLY_S + 1e-9
    # The detected episode, not the truth's: the detector fires some steps after the onset;
    # less its rise, the estimated start is nearer the true onset.
    lag = np.median([r["onset_lag_s"] for r in found])
    assert 0.0 < lag <= 0.3, lag
    back = np.median([abs(r["onset_backdated_lag_s"]) for r in found])
    assert back < 0.75 * lag, (back, lag)
    assert link_ok >= 0.7 * len(found), (link_ok, len(found))
    assert peak_ok >= 0.6 * len(found), (peak_ok, len(found))
    out = tmp_path / "e"
    assert main(["dataset", "audit", str(data), "--features", "estimated", "--out", str(out),
                 "--folds", "2"]) == 0
    res = json.loads((out / "audit.json").read_text())[0]
    assert res["features"] == "estimated" and res["detection"]["pushes"] == len(rows)
    assert res["detection"]["missed"] == len(rows) - len(found)
    head = (out / "audit.md").read_text().split("\n\n")[0]
    assert "estimated features (tatic_core estimator, shipped config)" in head
    assert "ground-truth" not in head
    assert "kinematic-only macro-F1" in (out / "audit.md").read_text()
