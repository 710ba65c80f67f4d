"""The trees engine (tatic.intent.trees): scikit-learn's HistGradientBoosting exported to
safetensors and evaluated in numpy equals scikit-learn; the stream's output at step k equals
the batch evaluator on the summary of the first k steps; a trained model loads through
`tatic.intent.load`, runs in the daemon's pipeline (online equals offline) and commits on
generated pushes; tampered weights do not load; no scikit-learn at run time.

Tiny on purpose (30 generated episodes, 20 boosting rounds): it checks equalities and
contracts, not accuracy.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tatic.cli import main
from tatic.errors import TaticError

sklearn = pytest.importorskip("sklearn")

CFG = """
[trees]
max_iter = 20
grid = [[0.1, 3], [0.1, 0]]
"""


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from tatic.features.estimated import default_estimator_config
    from tatic.features.spec import FeatureSpec
    from tatic.training.data import load_table

    root = tmp_path_factory.mktemp("trees")
    mp = pytest.MonkeyPatch()
    mp.setenv("TATIC_CACHE", str(root / "cache"))
    data = root / "id"
    assert main(["dataset", "generate", "--split", "id", "--seed", "7", "--episodes", "30",
                 "--out", str(data), "--quiet"]) == 0
    (root / "trees.toml").write_text(CFG)
    model = root / "model" / "trees"
    assert main(["train", "--kind", "trees", "--data", str(data), "--out", str(model),
                 "--config", str(root / "trees.toml"), "--quiet"]) == 0
    spec = FeatureSpec()
    tab = load_table(data, spec, default_estimator_config(), progress=False)
    yield {"root": root, "data": data, "model": model, "spec": spec, "tab": tab}
    mp.undo()


def _rows(world: dict[str, Any]) -> Any:
    from tatic.training.trees_train import stack

    tab = world["tab"]
    return stack(tab, np.flatnonzero(tab.part == "train"), world["spec"], tuple(range(2, 26)))


@pytest.fixture(scope="module")
def fitted(world: dict[str, Any]) -> tuple[Any, Any, Any, Any]:
    from sklearn.ensemble import HistGradientBoostingClassifier as HC
    from sklearn.ensemble import HistGradientBoostingRegressor as HR
    from threadpoolctl import threadpool_limits

    r = _rows(world)
    y = world["tab"].op[r.ep]
    with threadpool_limits(1):  # OpenMP threads spinning on a busy machine: 100x slower
        clf = HC(max_iter=15, max_depth=None, early_stopping=False, random_state=0).fit(
            r.X, y)
        reg = HR(max_iter=15, max_depth=4, early_stopping=False, random_state=0).fit(
            r.X, r.dl[:, 1])
        binary = HC(max_iter=15, early_stopping=False, random_state=0).fit(r.X, y == 2)
    return r, clf, reg, binary


def _test_rows(world: dict[str, Any], r: Any) -> np.ndarray:
    """Summaries of val/test contacts, plus a copy with 15 % of the entries missing (NaN)."""
    from tatic.training.trees_train import stack

    tab = world["tab"]
    X = stack(tab, np.flatnonzero(tab.part != "train"), world["spec"], (2, 5, 9, 17, 25)).X
    rng = np.random.default_rng(0)
    holes = X.copy()
    holes[rng.random(X.shape) < 0.15] = np.nan
    return np.concatenate([X, holes, r.X[:50]])


def _forest(est: Any, cols: list[int], n_out: int) -> Any:
    from tatic.intent.trees import Forest
    from tatic.training.trees_train import export_hgb, pack

    base, trees = export_hgb(est, cols)
    full = np.zeros(n_out)
    full[cols] = base
    return Forest(pack(full, trees), est.n_features_in_, n_out)


def test_the_numpy_evaluator_equals_scikit_learn(world: dict[str, Any], fitted: Any) -> None:
    r, clf, reg, binary = fitted
    X = _test_rows(world, r)
    assert np.isnan(X).any()
    f = _forest(clf, list(range(5)), 5)
    z = f.raw(X)
    p = np.exp(z - z.max(1, keepdims=True))
    p /= p.sum(1, keepdims=True)
    np.testing.assert_allclose(p, clf.predict_proba(X), atol=1e-9, rtol=0)
    for k in range(0, X.shape[0], 37):  # the streaming row path, one row at a time
        np.testing.assert_allclose(f.raw_one(X[k]), z[k], atol=1e-12, rtol=0)
    np.testing.assert_allclose(_forest(reg, [0], 1).raw(X)[:, 0], reg.predict(X), atol=1e-9,
                               rtol=0)
    zb = _forest(binary, [0], 1).raw(X)[:, 0]
    np.testing.assert_allclose(1 / (1 + np.exp(-zb)), binary.predict_proba(X)[:, 1],
                               atol=1e-9, rtol=0)
    # The comparison covers deep trees and both missing-value directions.
    nodes = np.concatenate([t.nodes for it in clf._predictors for t in it])
    split = nodes["is_leaf"] == 0
    assert nodes["depth"].max() >= 4
    assert set(nodes["missing_go_to_left"][split]) == {0, 1}


MISREADS = {
    "left and right swapped": lambda n, d: n.update(left=n["right"].copy(),
                                                    right=n["left"].copy()),
    "missing_go_to_left inverted": lambda n, d: n.update(
        missing_go_to_left=1 - n["missing_go_to_left"]),
    "feature index off by one": lambda n, d: n.update(feature_idx=(n["feature_idx"] + 1) % d),
    "bin_threshold read as threshold": lambda n, d: n.update(
        num_threshold=n["bin_threshold"].astype(float)),
    "count read as value": lambda n, d: n.update(value=n["count"].astype(float)),
    "is_categorical read as is_leaf": lambda n, d: n.update(is_leaf=n["is_categorical"].copy()),
}


@pytest.mark.parametrize("what", sorted(MISREADS))
def test_a_misread_node_field_breaks_the_equality(world: dict[str, Any], fitted: Any,
                                                  what: str) -> None:
    from tatic.intent.trees import Forest
    from tatic.training.trees_train import export_hgb, pack

    r, clf, _, _ = fitted
    X = _test_rows(world, r)
    base, trees = export_hgb(clf, list(range(5)))
    bad = []
    for col, nodes in trees:
        fields = {k: nodes[k].copy() for k in nodes.dtype.names}
        MISREADS[what](fields, X.shape[1])  # d: the summary features the forest reads
        rec = np.zeros(len(nodes), nodes.dtype)
        for k, v in fields.items():
            rec[k] = v
        bad.append((col, rec))
    try:
        z = Forest(pack(base, bad), 96, 5).raw(X)
    except TaticError:
        return  # refused at load: as good as a failure
    p = np.exp(z - z.max(1, keepdims=True))
    p /= p.sum(1, keepdims=True)
    assert np.abs(p - clf.predict_proba(X)).max() > 1e-6


def test_categorical_splits_are_refused() -> None:
    from sklearn.ensemble import HistGradientBoostingClassifier as HC
    from threadpoolctl import threadpool_limits

    from tatic.training.trees_train import export_hgb

    rng = np.random.default_rng(0)
    X = np.c_[rng.integers(0, 4, 200), rng.normal(size=200)]
    with threadpool_limits(1):
        m = HC(max_iter=3, categorical_features=[0]).fit(X, X[:, 0] % 2)
    with pytest.raises(TaticError, match="categorical"):
        export_hgb(m, [0])


def test_the_stream_at_step_k_equals_the_batch_summary_of_k_steps(world: dict[str, Any]
                                                                  ) -> None:
    from tatic.intent import load
    from tatic.intent.trees import TreesModel, heads
    from tatic.training.baselines import summaries
    from tatic.training.data import contact_sequence

    model = load(world["model"])
    assert isinstance(model, TreesModel) and model.card["kind"] == "trees"
    tab, spec = world["tab"], world["spec"]
    stream = model.stream()
    cols = np.asarray(spec.columns)
    checked = long_ones = 0
    assert model.hold_after == max(model.horizons) == 25
    for i in np.flatnonzero(tab.part != "train")[:6]:
        _, s = contact_sequence(tab, int(i), spec.release_steps)
        if s is None:
            continue
        x = tab.x_all[s.rows][:, cols]
        fwd = model.forward(x)
        stream.reset()
        for k in range(1, min(len(x), 30) + 1):
            out = stream.step(x[k - 1])
            # The reference summary: baselines' two-pass definition of the first k steps;
            # past the last trained horizon h the scalars hold at their value at step h.
            ref = model.output({key: v[0] for key, v in heads(model.raw(
                summaries(tab, np.array([i]), spec, k).X)).items()})
            if k >= model.hold_after:
                if k == model.hold_after:
                    held = (ref.magnitude, ref.speed_scale, ref.safety_margin)
                ref.magnitude, ref.speed_scale, ref.safety_margin = held
                long_ones += 1
            for a, b in ((out.probs, ref.probs), (out.target_probs, ref.target_probs),
                         (out.direction, ref.direction)):
                np.testing.assert_allclose(a, b, atol=1e-9, rtol=0)
            for a, b in ((out.magnitude, ref.magnitude), (out.speed_scale, ref.speed_scale),
                         (out.safety_margin, ref.safety_margin)):
                assert abs(a - b) <= 1e-9
            # forward (evaluation's batch path, numpy heads) is the stream (Python floats).
            b = model.output({key: v[k - 1] for key, v in fwd.items()})
            for a, c in ((out.probs, b.probs), (out.target_probs, b.target_probs),
                         (out.direction, b.direction)):
                np.testing.assert_allclose(a, c, atol=1e-12, rtol=0)
            assert abs(out.speed_scale - b.speed_scale) <= 1e-12
            checked += 1
        assert stream.steps == min(len(x), 30)
    assert checked >= 60 and long_ones >= 3
    assert abs(float(np.linalg.norm(out.direction)) - 1) < 1e-9
    assert out.probs.shape == (5,) and abs(out.probs.sum() - 1) < 1e-12


def test_the_card_records_what_it_is(world: dict[str, Any]) -> None:
    from tatic.intent.api import sha256

    card = json.loads(world["model"].with_suffix(".json").read_text())
    w = world["model"].with_suffix(".safetensors")
    assert card["schema"] == "tatic.intent-model/1" and card["kind"] == "trees"
    assert card["model_id"] == f"trees-{sha256(w)[:12]}"
    assert card["horizons"] == list(range(2, 26))
    assert card["summary"]["stats"] == ["mean", "std", "min", "max", "last"]
    assert card["summary"]["columns"] == list(world["spec"].names)
    assert card["training"]["data_fingerprint"] and card["estimator"]["fingerprint"]
    sel = card["training"]["selection"]
    assert len(sel["grid"]) == 2 and 2 <= sel["horizon"] <= 25
    assert set(card["training"]["heads"]) == {"op", "dir[6]", "dir[7]", "dir[8]", "mag", "spd",
                                              "saf", "tgt"}
    assert 0 < card["decision"]["threshold"] < 1 and card["calibration"]["temperature"] > 0
    assert "val_episode_macro_f1" in card["metrics"]


def test_tatic_evaluate_scores_a_trees_model(world: dict[str, Any], tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "eval"
    assert main(["evaluate", "--model", str(world["model"]), "--data", str(world["data"]),
                 "--out", str(out), "--subset", "all", "--quiet"]) == 0
    res = json.loads((out / "metrics.json").read_text())
    card = json.loads(world["model"].with_suffix(".json").read_text())
    assert res["model_id"] == card["model_id"] and res["episodes"] == 30
    assert res["calibration"]["temperature"] == card["calibration"]["temperature"]
    assert sum(res["episode"]["outcomes"].values()) == 30
    assert res["params"]["gt_filtered"]["counts"]["dir"] > 0
    capsys.readouterr()
    assert main(["train", "--kind", "trees", "--data", str(world["data"]), "--out",
                 str(tmp_path / "x"), "--epochs", "3", "--quiet"]) != 0
    assert "epochs" in capsys.readouterr().err


def test_tampered_weights_or_card_do_not_load(world: dict[str, Any], tmp_path: Path) -> None:
    from tatic.intent import load

    base = tmp_path / "m"
    shutil.copy(world["model"].with_suffix(".json"), base.with_suffix(".json"))
    w = bytearray(world["model"].with_suffix(".safetensors").read_bytes())
    w[-3] ^= 0x01  # one bit of one node value
    base.with_suffix(".safetensors").write_bytes(bytes(w))
    with pytest.raises(TaticError, match="sha256"):
        load(base)
    shutil.copy(world["model"].with_suffix(".safetensors"), base.with_suffix(".safetensors"))
    card = json.loads(base.with_suffix(".json").read_text())
    card["kind"] = "forest"
    base.with_suffix(".json").write_text(json.dumps(card))
    with pytest.raises(TaticError, match="kind"):
        load(base)


def test_scikit_learn_is_not_imported_at_run_time(world: dict[str, Any]) -> None:
    code = ("import sys, numpy as np; from tatic.intent import load; "
            f"m = load({str(world['model'])!r}); s = m.stream(); "
            "[s.step(np.zeros(m.spec.dim)) for _ in range(3)]; "
            "bad = [k for k in sys.modules if k.split('.')[0] in ('sklearn', 'torch', "
            "'joblib', 'scipy')]; print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr


def _daemon_pipe(model: Path) -> Any:
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon

    d = Daemon(load_config(None, {"service": {"engine": "model", "model": str(model)}}))
    assert d.engine.model_id.startswith("trees-") and not d.degraded
    return d.pipe


def test_the_daemon_runs_a_trees_model_and_commits_on_generated_pushes(world: dict[str, Any]
                                                                      ) -> None:
    """The daemon's own pipeline, fed sample by sample, equals its batch path, and commits
    the true operator on pushes of the generated dataset."""
    import h5py

    from tatic.intent.decision import COMMIT
    from tatic.pipeline import read_recording, run_recording

    online, offline = _daemon_pipe(world["model"]), _daemon_pipe(world["model"])
    files = sorted((world["data"] / "episodes").glob("*.h5"))[:4]
    right = 0
    for path in files:
        rec = read_recording(path)
        with h5py.File(path, "r") as f:
            true = int(f["truth"].attrs["operator_index"])
        online.reset()
        probs, decisions = [], []
        for k in range(rec.q.shape[0]):
            blk = online.push(float(rec.t[k]), rec.q[k], rec.qd[k], rec.tau[k], rec.v_ref[k])
            if blk is None:
                continue
            st = online.semantic(blk.inp, rec.ctx)
            probs.append(st.out.probs if st.out is not None else np.full(5, np.nan))
            if st.decision is not None:
                decisions.append((len(probs) - 1, st.decision))
        off = run_recording(offline, rec)
        np.testing.assert_allclose(np.array(probs), np.array(
            [o.probs if o is not None else np.full(5, np.nan) for o in off.outs]),
            atol=1e-9, rtol=0)
        assert [(k, d.kind, d.operator) for k, d in decisions] == \
               [(k, d.kind, d.operator) for k, d in off.decisions]
        right += any(d.kind == COMMIT and d.operator == true for _, d in decisions)
    assert right >= 2, f"{right} of {len(files)} generated pushes committed right"


def test_the_daemon_loop_emits_valid_events_with_a_trees_model(world: dict[str, Any]) -> None:
    import tatic_core as tc
    from tatic import models
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon
    from tatic.planner import Task
    from tatic.protocol import SCHEMAS, wire
    from tatic.sim.robot.scenario import load_scenario

    from rest_push import pulse, rest_push_stream

    d = Daemon(load_config(None, {"service": {"engine": "model",
                                              "model": str(world["model"])}}))
    d.task = Task.from_json(load_scenario().task_message())
    events: list[dict[str, Any]] = []
    d.send = lambda body: None
    emit = d.emit
    d.emit = lambda *a, **k: events.append(emit(*a, **k))
    robot = tc.Robot.from_urdf(models.urdf_path("panda"))
    for payload in rest_push_stream(robot, pulse(150, 50, 90, np.array([0.0, 20.0, 0.0])), 5):
        d._message(0.0, payload)
    assert any(e["phase"] in ("commit", "uncertain") for e in events)
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((SCHEMAS / "intent.schema.json").read_text())
    for e in events:
        jsonschema.validate(json.loads(wire.dumps(e)), schema)
        assert e["model_id"] == d.engine.model_id


def test_the_rust_evaluator_gives_the_numpy_bits(world: dict[str, Any], fitted: Any) -> None:
    """`tatic_core.Forest` (the streaming step's fast path) against the numpy reference:
    the same float64 sums in the same order, so equal bit for bit, NaN rows included."""
    from tatic.intent import load

    r, clf, reg, _ = fitted
    X = _test_rows(world, r)
    for est, cols, n_out in ((clf, list(range(5)), 5), (reg, [0], 1)):
        f = _forest(est, cols, n_out)
        assert f.rust is not None
        assert np.array_equal(f.raw(X, "rust"), f.raw(X, "numpy"))
        for k in range(0, X.shape[0], 11):
            assert np.array_equal(f.rust.raw_one(X[k]), f.raw_one(X[k]))
        assert f.rust.depth == f.depth and f.rust.n_trees == f.n_trees
    model = load(world["model"])
    tab, spec = world["tab"], world["spec"]
    fast, ref = model.stream("rust"), model.stream("numpy")
    assert (fast.backend, ref.backend) == ("rust", "numpy")
    from tatic.training.data import contact_sequence

    steps = 0
    for i in np.flatnonzero(tab.part != "train")[:6]:
        _, s = contact_sequence(tab, int(i), spec.release_steps)
        if s is None:
            continue
        x = tab.x_all[s.rows][:, np.asarray(spec.columns)]
        fast.reset()
        ref.reset()
        for row in x[:25]:
            a, b = fast.step(row), ref.step(row)
            assert np.array_equal(a.probs, b.probs) and a.speed_scale == b.speed_scale
            assert np.array_equal(a.direction, b.direction)
            steps += 1
    assert steps >= 40
    # Missing features: NaN in the summary's min, max, mean and std, each split's missing side.
    holes = X[:30, :spec.dim].copy()
    holes[np.random.default_rng(1).random(holes.shape) < 0.2] = np.nan
    fast.reset()
    ref.reset()
    for row in holes:
        a, b = fast.step(row), ref.step(row)
        assert np.array_equal(a.probs, b.probs) and a.magnitude == b.magnitude
    assert fast.steps == ref.steps == len(holes)


def test_the_rust_evaluator_refuses_a_damaged_forest(world: dict[str, Any],
                                                     fitted: Any) -> None:
    import tatic_core
    from tatic.training.trees_train import export_hgb, pack

    _, clf, _, _ = fitted
    base, trees = export_hgb(clf, list(range(5)))
    good = pack(base, trees)
    d = clf.n_features_in_
    assert tatic_core.Forest(good, d).n_trees == len(trees)
    split = np.flatnonzero(good["nodes.is_leaf"] == 0)[0]
    damage = {
        "a child before its parent (a cycle)": ("nodes.left", split, split),
        "a feature past the row": ("nodes.feature", split, d),
        "an output column past the baseline": ("trees.output", 0, 5),
        "a NaN threshold": ("nodes.threshold", split, np.nan),
    }
    for what, (key, at, value) in damage.items():
        w = {k: v.copy() for k, v in good.items()}
        w[key][at] = value
        with pytest.raises(ValueError, match="trees"):
            tatic_core.Forest(w, d)
            pytest.fail(what)
    with pytest.raises(ValueError, match="lack"):
        tatic_core.Forest({k: v for k, v in good.items() if k != "baseline"}, d)
    with pytest.raises(ValueError, match="shape|expected"):
        tatic_core.Forest(good, d).raw_one(np.zeros(d + 1))
