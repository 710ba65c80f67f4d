"""Features: online (tatic.pipeline streaming, step_block per semantic step, as the daemon) ==
offline (the pipeline's batch path, whole episode), on real episodes.

Also: the canonical frame's streaming and batch forms agree from the first step, the features
are invariant to a yaw + shift of the whole scene in the canonical representation (and not in
the world one), and the query monitor reproduces the generator's raw query bit.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from tatic.cli import main
from tatic.errors import TaticError
from tatic.features import canonical
from tatic.features.dataset import features_from_inputs
from tatic.features.estimated import default_estimator_config, default_robot
from tatic.features.online import SemanticInput, TaskContext
from tatic.features.query import QueryMonitor, raw_query
from tatic.features.spec import PAPER_BLOCKS, FeatureSpec, QueryParams
from tatic.pipeline import Pipeline, episode_features, read_recording


@pytest.fixture(scope="module")
def episodes(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = tmp_path_factory.mktemp("feat") / "id"
    assert main(["dataset", "generate", "--split", "id", "--out", str(out), "--episodes", "2",
                 "--quiet"]) == 0
    return sorted((out / "episodes").glob("*.h5"))


def _online(rec, pipe: Pipeline):  # noqa: ANN202 - a test helper
    """The daemon's path: sample by sample into the pipeline, one semantic step per block."""
    xs, es, qs, cs, ls = [], [], [], [], []
    for k in range(rec.q.shape[0]):
        blk = pipe.push(float(rec.t[k]), rec.q[k], rec.qd[k], rec.tau[k], rec.v_ref[k])
        if blk is None:
            continue
        fs = pipe.semantic(blk.inp, rec.ctx).fs
        xs.append(fs.x_all)
        es.append(fs.E)
        qs.append(fs.q)
        cs.append(blk.inp.contact)
        ls.append(blk.inp.link if blk.inp.contact else -1)
    from types import SimpleNamespace

    return SimpleNamespace(x_all=np.array(xs), E=np.array(es), q=np.array(qs),
                           contact=np.array(cs), link=np.array(ls))


@pytest.mark.parametrize("representation", ["canonical", "world"])
def test_online_equals_offline_on_whole_episodes(episodes: list[Path],
                                                 representation: str) -> None:
    robot, cfg = default_robot(), default_estimator_config()
    spec = FeatureSpec(representation=representation)
    for path in episodes:
        rec = read_recording(path)
        off = episode_features(rec, spec, robot, cfg)
        on = _online(rec, Pipeline.from_config(robot, cfg, spec))
        assert off.x_all.shape == on.x_all.shape == (rec.q.shape[0] // 20, len(spec.all_names))
        np.testing.assert_allclose(off.x_all, on.x_all, atol=1e-9, rtol=0)
        np.testing.assert_allclose(off.E, on.E, atol=1e-12, rtol=0)
        np.testing.assert_array_equal(off.contact, on.contact)
        np.testing.assert_array_equal(off.link, on.link)
        np.testing.assert_array_equal(off.q, on.q)
        # The episode's contact is seen: detection, a link and a force in the features.
        assert off.contact.any()
        names = list(spec.all_names)
        assert np.any(off.x_all[:, names.index("f_norm")] > 3.0)
        # ... and so are the opt-in blocks: a link posterior that sums to one wherever a link
        # is isolated, and running push statistics inside the contact episode.
        post = off.x_all[:, [names.index(f"post_{j}") for j in range(7)]]
        has = off.link >= 0
        assert has.any() and np.allclose(post[has].sum(axis=1), 1.0, atol=1e-6)
        assert np.all(post[~has] == 0.0)
        assert np.any(off.x_all[:, names.index("acc_max_f_norm")] > 3.0)


def test_features_use_no_ground_truth(episodes: list[Path], tmp_path: Path) -> None:
    """Overwriting every truth array of an episode leaves its features unchanged."""
    import shutil

    robot, cfg, spec = default_robot(), default_estimator_config(), FeatureSpec()
    path = tmp_path / "scrambled.h5"
    shutil.copy(episodes[0], path)
    ref = episode_features(read_recording(episodes[0]), spec, robot, cfg).x_all
    rng = np.random.default_rng(0)
    with h5py.File(path, "r+") as f:
        for ds in f["truth"].values():
            ds[...] = rng.normal(size=ds.shape).astype(ds.dtype)
        for key in ("onset", "offset", "operator_index", "link"):
            f["truth"].attrs[key] = 1
        for key in ("ee/pos", "ee/quat", "canonical/E"):
            f[key][...] = 0
    np.testing.assert_array_equal(
        episode_features(read_recording(path), spec, robot, cfg).x_all, ref)


def test_canonical_stream_and_batch_agree_from_the_first_step() -> None:
    rng = np.random.default_rng(0)
    v = np.vstack([np.zeros((5, 3)), rng.normal(0, 0.1, (40, 3)) * [1, 1, 0.3],
                   np.zeros((5, 3))])
    batch = canonical.frames(v)
    cf = canonical.CanonicalFrame()
    for t in range(v.shape[0]):
        np.testing.assert_array_equal(cf.update(v[t]), batch[t])
    # Causal: changing the future leaves the past frames untouched.
    w = v.copy()
    w[20:] = rng.normal(0, 0.1, (30, 3))
    np.testing.assert_array_equal(canonical.frames(w)[:20], batch[:20])
    # The first moving sample re-initialises the frame (E[0] = E~[0]), no smoothing from the
    # rest placeholder.
    np.testing.assert_allclose(batch[5][:, 0], v[5] / np.linalg.norm(v[5]), atol=1e-12)


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _synthetic(rot: np.ndarray, shift: np.ndarray) -> tuple[list[SemanticInput], TaskContext]:
    rng = np.random.default_rng(5)
    n = 30
    v = np.cumsum(rng.normal(0, 0.01, (n, 3)) * [1, 1, 0.1], axis=0) + [0.12, 0.03, 0.0]
    p = np.cumsum(v * 0.02, axis=0) + [0.4, 0.1, 0.3]
    f = rng.normal(0, 8, (n, 3))
    pt = p + rng.normal(0, 0.05, (n, 3))
    inputs = [SemanticInput(stamp=0.02 * t, p_ee=rot @ p[t] + shift, R_ee=rot,
                            v_ref=rot @ v[t], contact=t >= 10, link=4 if t >= 10 else -1,
                            s=0.3, force=rot @ f[t], point=rot @ pt[t] + shift)
              for t in range(n)]
    ctx = TaskContext(hw_centre=rot @ np.array([0.5, 0.3, 0.1]) + shift, hw_radius=0.2,
                      hw_pole=np.array([0, 0, 1.0]),
                      goals=np.array([rot @ g + shift for g in ([0.6, -0.1, 0.2],
                                                                 [0.3, 0.25, 0.2])]),
                      admissible=np.array([True, True]), costs=np.array([0.4, 0.45]))
    return inputs, ctx


def test_canonical_features_are_invariant_to_yaw_and_shift_of_the_scene() -> None:
    rot, shift = _rz(0.6), np.array([0.1, -0.08, 0.0])
    for rep, invariant in (("canonical", True), ("world", False)):
        spec = FeatureSpec(representation=rep)
        a = features_from_inputs(spec, *_synthetic(np.eye(3), np.zeros(3))).x_all
        b = features_from_inputs(spec, *_synthetic(rot, shift)).x_all
        if invariant:
            np.testing.assert_allclose(a, b, atol=1e-9)
        else:
            assert np.abs(a - b).max() > 0.05


def test_query_monitor_reproduces_the_generators_raw_bit(episodes: list[Path]) -> None:
    params = QueryParams()
    for path in episodes:
        with h5py.File(path, "r") as f:
            pl = f["planner"].attrs
            assert raw_query(pl["admissible"], pl["costs"], params) == int(pl["query"])
    assert raw_query([False, False], [1.0, 1.0], params) == 1  # inconsistent: ask
    assert raw_query([True, False], [1.0, 1.0], params) == 0  # unique target
    assert raw_query([True, True], [0.5, 0.5], params) == 1  # U = 1 >= tau_U
    assert raw_query([True, True], [0.1, 0.9], params) == 0


def test_query_hysteresis_ignores_a_one_step_flicker() -> None:
    mon = QueryMonitor(QueryParams(smoothing=0.5, on=0.7, off=0.3))  # EMA 0.5 for the test
    amb, clear = ([True, True], [0.5, 0.5]), ([True, False], [0.5, 0.5])
    assert mon.step(*clear) == 0
    assert [mon.step(*amb), mon.step(*clear)] == [0, 0]  # one ambiguous step: no query
    assert [mon.step(*amb) for _ in range(3)] == [0, 1, 1]  # persistent: query
    assert mon.step(*clear) == 1  # one clear step does not drop it


def test_spec_round_trip_and_block_selection() -> None:
    spec = FeatureSpec(blocks=("kin", "ws"))
    assert spec.names == ("v_mag", "f_loc_x", "f_loc_y", "f_loc_z", "f_norm", "d_hw")
    full = FeatureSpec()
    assert full.dim == 20 and full.loc_columns == list(range(11, 19))
    assert full.names[-1] == "rise_s" and FeatureSpec(blocks=PAPER_BLOCKS).dim == 19
    assert FeatureSpec.from_dict(full.to_dict()) == full
    d = full.to_dict()
    d["names"] = d["names"][::-1]
    with pytest.raises(TaticError):
        FeatureSpec.from_dict(d)
    with pytest.raises(TaticError):
        FeatureSpec(representation="polar")
