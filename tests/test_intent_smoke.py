"""End to end on a tiny generated dataset: `tatic train` -> `tatic evaluate` -> load().

Small on purpose (20 short episodes, a 16-channel TCN, 2 epochs): it checks that the commands
run, write what they document and refuse what they must, not the model's accuracy.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tatic.cli import main
from tatic.errors import TaticError
from tatic.intent import load

DATA_CFG = """
[dataset]
id_trajectories = 10
episodes_per_trajectory = 2
[trajectory]
min_motion_s = 2.6
pre_roll_s = 0.3
post_roll_s = 0.2
[human]
contact_duration = [0.53, 1.2]
"""

TRAIN_CFG = """
[train]
epochs = 2
batch = 8
threads = 1
[train.model]
channels = 16
neck = 8
"""


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("smoke")
    mp = pytest.MonkeyPatch()
    mp.setenv("TATIC_CACHE", str(root / "cache"))
    (root / "data.toml").write_text(DATA_CFG)
    (root / "train.toml").write_text(TRAIN_CFG)
    data = root / "id"
    assert main(["dataset", "generate", "--split", "id", "--out", str(data), "--config",
                 str(root / "data.toml"), "--quiet"]) == 0
    model = root / "model" / "tcn"
    assert main(["train", "--data", str(data), "--out", str(model), "--config",
                 str(root / "train.toml"), "--quiet"]) == 0
    out = root / "eval"
    assert main(["evaluate", "--model", str(model), "--data", str(data), "--out", str(out),
                 "--subset", "all", "--quiet"]) == 0
    yield {"root": root, "data": data, "model": model, "eval": out}
    mp.undo()


def test_train_writes_weights_and_a_complete_card(trained: dict[str, Path]) -> None:
    card = json.loads(trained["model"].with_suffix(".json").read_text())
    assert trained["model"].with_suffix(".safetensors").is_file()
    for key in ("architecture", "feature_spec", "normalization", "calibration", "decision",
                "estimator", "training", "weights"):
        assert key in card
    assert card["feature_spec"]["dim"] == 20  # the paper's 19 and the rise
    assert card["calibration"]["temperature"] > 0
    assert card["estimator"]["tatic_core_version"]
    assert len(card["training"]["history"]) == 2


def test_evaluate_writes_documented_metrics_and_plots(trained: dict[str, Path]) -> None:
    m = json.loads((trained["eval"] / "metrics.json").read_text())
    assert m["schema"] == "tatic.intent-metrics/1" and m["simulated"] is True
    assert m["episodes"] == 20
    ep = m["episode"]
    assert set(ep["outcomes"]) == {"correct", "wrong", "early", "uncertain", "missed"}
    assert sum(ep["outcomes"].values()) == 20
    assert np.array(ep["confusion"]).sum() == 20
    assert 0.0 <= ep["macro_f1"] <= 1.0
    lo, hi = ep["macro_f1_ci95"]
    assert lo <= hi
    assert set(m["per_class"] if "per_class" in m else ep["per_class"]) == \
        {"guide", "yield", "slow", "stop", "switch"}
    assert 0.0 <= m["calibration"]["ece_after"] <= 1.0
    assert len(m["risk_coverage"]) >= 5
    covs = [r["coverage"] for r in m["risk_coverage"]]
    assert covs == sorted(covs, reverse=True)  # a higher threshold never commits more
    assert set(m["params"]) == {"gt_filtered", "e2e"}
    for png in ("confusion.png", "reliability.png"):
        assert (trained["eval"] / png).read_bytes()[:4] == b"\x89PNG"


def test_stream_equals_whole_sequence_through_the_api(trained: dict[str, Path]) -> None:
    model = load(trained["model"])
    x = np.random.default_rng(0).normal(size=(40, model.spec.dim)) * model.std + model.mean
    ref = model.forward(x)
    st = model.stream()
    for t in range(40):
        out = st.step(x[t])
        z = ref["op"][t] / model.temperature
        np.testing.assert_allclose(out.probs, np.exp(z) / np.exp(z).sum(), atol=1e-5)
        assert abs(out.probs.sum() - 1) < 1e-9 and 0 <= out.magnitude <= 1


def test_load_refuses_mismatched_files(trained: dict[str, Path], tmp_path: Path) -> None:
    import shutil

    src = trained["model"]
    for suffix in (".safetensors", ".json"):
        shutil.copy(src.with_suffix(suffix), tmp_path / f"m{suffix}")
    base = tmp_path / "m"
    with open(base.with_suffix(".safetensors"), "ab") as fh:
        fh.write(b"\0")
    with pytest.raises(TaticError, match="sha256"):
        load(base)
    shutil.copy(src.with_suffix(".safetensors"), base.with_suffix(".safetensors"))
    card = json.loads(base.with_suffix(".json").read_text())
    card["feature_spec"]["names"][0] = "something_else"
    base.with_suffix(".json").write_text(json.dumps(card))
    with pytest.raises(TaticError, match="feature names"):
        load(base)
    with pytest.raises(TaticError, match="not found"):
        load(tmp_path / "nothing")
    with pytest.warns(UserWarning, match="estimator config"):
        load(src, estimator_config={"threshold": 1.0})


def test_user_errors_are_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "m")]) == 2
    assert "no manifest.json" in capsys.readouterr().err
    assert main(["evaluate", "--model", str(tmp_path / "none"), "--data", str(tmp_path),
                 "--out", str(tmp_path / "e")]) == 2


def test_no_stream_reaches_past_the_release_or_into_a_stop_hold(trained: dict[str, Path]
                                                                 ) -> None:
    """Benchmark v2 records the hold a Stop causes (v_ref ramps to 0 after the release) and
    the resume taps: none of that may reach the model, in training or evaluation."""
    import h5py

    from tatic.features.estimated import default_estimator_config
    from tatic.features.spec import FeatureSpec
    from tatic.taxonomy import STOP
    from tatic.training.data import contact_sequence, load_table

    tab = load_table(trained["data"], FeatureSpec(), default_estimator_config(),
                     progress=False, use_cache=False)
    man = json.loads((trained["data"] / "manifest.json").read_text())
    holds = 0
    for i, ep in enumerate(man["episodes"]):
        with h5py.File(trained["data"] / ep["file"], "r") as f:
            off, hold = int(f["truth"].attrs["offset"]), int(f["truth"].attrs["hold_start"])
        segs, hit = contact_sequence(tab, i, 10)
        base = int(tab.start[i])
        for _a, b in segs:
            assert (b * 20) <= off and (hold < 0 or b * 20 <= hold)  # last window ends before
        if hit is not None:
            assert hit.rows.stop - base <= off // 20
        holds += int(tab.op[i] == STOP and hold >= 0)
    assert holds > 0  # the data really has Stop holds to keep out


def test_reproduce_runs_every_table_row_in_parallel_workers(trained: dict[str, Path]) -> None:
    out = trained["root"] / "reproduce"
    assert main(["reproduce", "--out", str(out), "--id-data", str(trained["data"]),
                 "--ood-data", str(trained["data"]), "--quick", "--config",
                 str(trained["root"] / "train.toml"), "--jobs", "2",
                 "--extra-data", f"again={trained['data']}"]) == 0
    rep = json.loads((out / "reproduce.json").read_text())
    assert rep["schema"] == "tatic.reproduce/1" and rep["simulated"] is True
    expected = {"full", "kin", "kin+ws", "kin+ws+alg", "world", "world+se2", "full+acc"}
    assert set(rep["tcn"]) == expected
    for name, rows in rep["tcn"].items():
        assert len(rows) == 1 and rows[0]["seed"] == 0, name
        for split in ("train", "test", "ood", "again"):
            assert 0.0 <= rows[0][split]["macro_f1"] <= 1.0, (name, split)
        # Each row is its own trained model, written where the report says.
        assert Path(rows[0]["model"]).with_suffix(".json").is_file()
    assert set(rep["baselines"]) == {"trees", "mlp", "lin"}
    assert all("again" in rep["baselines"][k][0] for k in rep["baselines"])
    md = (out / "tables.md").read_text()
    for heading in ("Table I", "Table II", "Table III", "Table IV", "full+acc", "trees",
                    "Every split", "| again |"):
        assert heading in md


def test_reproduce_refuses_a_bad_extra_dataset(trained: dict[str, Path],
                                               capsys: pytest.CaptureFixture) -> None:
    out = trained["root"] / "reproduce-bad"
    assert main(["reproduce", "--out", str(out), "--extra-data", "nodir"]) == 2
    assert main(["reproduce", "--out", str(out), "--extra-data",
                 f"x={trained['root'] / 'missing'}"]) == 2
    assert not (out / "reproduce.json").exists()
