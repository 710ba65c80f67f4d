"""`tatic dataset generate` end to end on a tiny config: files, determinism, workers, shards."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from tatic.cli import main
from tatic.sim.config import GeneratorConfig, load_config

SMALL = """
[dataset]
id_trajectories = 2
ood_trajectories = 1
episodes_per_trajectory = 2
[trajectory]
min_motion_s = 2.6
pre_roll_s = 0.3
post_roll_s = 0.2
[human]
contact_duration = [0.53, 1.2]
"""


@pytest.fixture(scope="module")
def small_cfg(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("cfg") / "small.toml"
    p.write_text(SMALL)
    return p


def _gen(out: Path, cfg: Path, *extra: str, split: str = "id") -> None:
    assert main(["dataset", "generate", "--split", split, "--out", str(out), "--config",
                 str(cfg), "--quiet", *extra]) == 0


def _digests(out: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted((out / "episodes").glob("*.h5"))}


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory, small_cfg: Path) -> Path:
    out = tmp_path_factory.mktemp("ds") / "a"
    _gen(out, small_cfg)
    return out


def test_files_and_manifest(generated: Path) -> None:
    man = json.loads((generated / "manifest.json").read_text())
    assert man["schema"] == "tatic.dataset/1" and man["split"] == "id"
    assert len(man["episodes"]) == 4
    assert sorted(sum(man["splits"].values(), [])) == [0, 1]
    assert man["generator_config"]["dataset"]["id_trajectories"] == 2
    for ep in man["episodes"]:
        assert (generated / ep["file"]).is_file()
    assert not list(generated.rglob("*.part"))


def test_episode_contents_are_consistent(generated: Path, small_cfg: Path) -> None:
    cfg = load_config(small_cfg)
    for path in sorted((generated / "episodes").glob("*.h5")):
        with h5py.File(path, "r") as f:
            n = f.attrs["samples"]
            for key in ("signals/q", "signals/qd", "signals/tau_meas", "reference/q_ref",
                        "ee/pos", "truth/force", "truth/point"):
                assert f[key].shape[0] == n
            tr = f["truth"]
            on, off = tr.attrs["onset"], tr.attrs["offset"]
            c = tr["contact"][:]
            assert c[on:off].all() and c.sum() == off - on
            lo, hi = cfg.human.contact_duration
            assert lo - 1e-9 <= tr.attrs["duration"] <= hi + 1e-9
            force = tr["force"][:]
            taps = tr["taps"][:].astype(bool)
            assert np.all(force[:on] == 0) and np.all(force[off:][~taps[off:]] == 0)
            assert np.all(np.isfinite(tr["point"][on:off]))
            assert tr.attrs["operator"] == f.attrs["operator"]
            assert 0 <= tr.attrs["link"] <= 6
            # The measured position is the true one quantized at the encoder resolution.
            res = 2 * np.pi / 2**cfg.sensors.encoder_bits
            q = f["signals/q"][:]
            np.testing.assert_allclose(q / res, np.round(q / res), atol=1e-6)
            assert np.abs(q - tr["q"][:]).max() < 10 * res
            # Canonical ground truth is the world direction seen in E at onset.
            e = tr["frame_onset"][:]
            np.testing.assert_allclose(e.T @ tr["direction"][:], tr["direction_canonical"][:],
                                       atol=1e-6)
            assert f["layout/goals"].shape == (2, 3)
            assert "query" in f["planner"].attrs


def test_same_config_and_seed_give_identical_bytes(generated: Path, small_cfg: Path,
                                                   tmp_path: Path) -> None:
    again = tmp_path / "b"
    _gen(again, small_cfg, "--workers", "2")
    assert _digests(again) == _digests(generated)
    assert (again / "manifest.json").read_bytes() == (generated / "manifest.json").read_bytes()


def test_shards_partition_the_split(generated: Path, small_cfg: Path, tmp_path: Path) -> None:
    s0, s1 = tmp_path / "s0", tmp_path / "s1"
    _gen(s0, small_cfg, "--shard", "0/2")
    _gen(s1, small_cfg, "--shard", "1/2")
    d0, d1 = _digests(s0), _digests(s1)
    assert d0 and d1 and not (set(d0) & set(d1))
    assert {**d0, **d1} == _digests(generated)


def test_other_seed_differs_and_ood_generates(generated: Path, small_cfg: Path,
                                              tmp_path: Path) -> None:
    _gen(tmp_path / "seed", small_cfg, "--seed", "5", "--episodes", "1")
    _gen(tmp_path / "ood", small_cfg, "--episodes", "1", split="ood")
    name = "id_t000_e0.h5"
    with h5py.File(generated / "episodes" / name, "r") as a, \
            h5py.File(tmp_path / "seed" / "episodes" / name, "r") as b:
        assert a.attrs["seed"] == 0 and b.attrs["seed"] == 5
        ta, tb = a["signals/tau_meas"][:], b["signals/tau_meas"][:]
        assert ta.shape != tb.shape or not np.allclose(ta, tb)
        assert not np.allclose(a["layout/components"][:], b["layout/components"][:])
    with h5py.File(tmp_path / "ood" / "episodes" / "ood_t000_e0.h5", "r") as f:
        yaw = np.rad2deg(f["layout"].attrs["yaw"]) % 360.0
        lo, hi = GeneratorConfig().layout.ood_yaw_deg
        assert lo - 1e-6 <= yaw <= hi + 1e-6


def test_labels_hold_and_task_are_recorded(generated: Path, small_cfg: Path) -> None:
    from tatic.planner import Task, plan

    cfg = load_config(small_cfg)
    seen_stop = False
    for path in sorted((generated / "episodes").glob("*.h5")):
        with h5py.File(path, "r") as f:
            tr = f["truth"]
            on, off = tr.attrs["onset"], tr.attrs["offset"]
            act = tr["op_active"][:]
            assert (act[on:off] == tr.attrs["operator_index"]).all()
            assert (np.delete(act, np.arange(on, off)) == -1).all()
            taps = tr["taps"][:]
            assert taps.sum() == 0 or taps[:off].sum() == 0  # taps never inside the push
            if tr.attrs["operator"] == "stop":
                seen_stop = True
                hs, he = tr.attrs["hold_start"], tr.attrs["hold_end"]
                assert hs == off and he > hs
                onsets = list(tr.attrs["tap_onsets"])
                assert len(onsets) == tr.attrs["taps"] >= 2
                assert all(hs < k < he for k in onsets) and taps[onsets].all()
                assert np.abs(f["reference/v_ref"][onsets[0]]).max() < 1e-6
                assert (tr["hold"][hs:he] == 1).all()
            pl = f["planner"]
            task = Task.from_json(pl.attrs["task"])
            st = plan(task, cfg.planner.params())
            np.testing.assert_allclose(st.costs, pl.attrs["costs"])
            assert st.admissible.astype(int).tolist() == list(pl.attrs["admissible"])
            assert st.query_raw == pl.attrs["query"] == f["planner/q"][on]
            np.testing.assert_allclose(task.positions()[list(task.goals)], f["layout/goals"][:])
    assert seen_stop


def test_rerun_replaces_cleanly_and_foreign_dirs_are_refused(small_cfg: Path,
                                                             tmp_path: Path) -> None:
    out = tmp_path / "re"
    _gen(out, small_cfg)
    first = _digests(out)
    _gen(out, small_cfg)  # the README's first command, run twice
    assert _digests(out) == first
    _gen(out, small_cfg, "--episodes", "1")  # a different plan: stale episodes are removed
    assert set(_digests(out)) == {"id_t000_e0.h5"}
    keep = out / "notes.txt"
    keep.write_text("mine")
    _gen(out, small_cfg)
    assert keep.read_text() == "mine" and set(_digests(out)) == set(first)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "x.txt").write_text("x")
    assert main(["dataset", "generate", "--split", "id", "--out", str(foreign), "--config",
                 str(small_cfg), "--quiet"]) == 2
    _gen(foreign, small_cfg, "--force", "--episodes", "1")
    assert (foreign / "x.txt").is_file()


def test_persons_split_uses_new_people(small_cfg: Path, tmp_path: Path) -> None:
    from tatic.sim.human import make_persons

    _gen(tmp_path / "p", small_cfg, "--episodes", "2", split="persons")
    man = json.loads((tmp_path / "p" / "manifest.json").read_text())
    assert man["split"] == "persons" and man["splits"]["train"] == []
    h = GeneratorConfig().human
    id_strength = {round(p.strength, 9) for p in make_persons(h)}
    new = {round(p.strength, 9) for p in make_persons(h, h.new_person_seed)}
    with h5py.File(tmp_path / "p" / "episodes" / "persons_t000_e0.h5", "r") as f:
        assert f.attrs["split"] == "persons"
        pid = int(f["truth"].attrs["person"])
    assert round(make_persons(h, h.new_person_seed)[pid].strength, 9) in new - id_strength


def test_a_second_config_in_the_same_process_does_not_inherit_the_first(
        generated: Path, small_cfg: Path, tmp_path: Path) -> None:
    """generate() keeps the scene per process; it must be rebuilt when the config changes."""
    import subprocess
    import sys

    other = tmp_path / "other.toml"
    other.write_text(SMALL.replace("contact_duration = [0.53, 1.2]",
                                   "contact_duration = [1.5, 1.9]"))
    _gen(tmp_path / "in_process", other)  # after `generated` was made with small_cfg
    subprocess.run([sys.executable, "-m", "tatic", "dataset", "generate", "--split", "id",
                    "--out", str(tmp_path / "fresh"), "--config", str(other), "--quiet"],
                   check=True)
    assert _digests(tmp_path / "in_process") == _digests(tmp_path / "fresh")
