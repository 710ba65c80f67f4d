"""Dataset episodes with a reacting robot (`--robot daemon`): real closed-loop runs of the
daemon's code on the split's layouts, recorded in the episode format, with what the robot did.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

h5py = pytest.importorskip("h5py")

from tatic.pipeline.episode import read_recording  # noqa: E402
from tatic.sim.config import config_to_dict, load_config  # noqa: E402
from tatic.taxonomy import OPERATORS  # noqa: E402


@pytest.fixture(scope="module")
def reacting(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reacting") / "d"
    r = subprocess.run([sys.executable, "-m", "tatic", "dataset", "generate", "--split", "id",
                        "--episodes", "5", "--seed", "501", "--robot", "daemon", "--quiet",
                        "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return out


def _episodes(d: Path) -> list[Path]:
    return sorted((d / "episodes").glob("*.h5"))


def test_the_robot_reacted_through_the_daemon_not_the_label(reacting: Path) -> None:
    files = _episodes(reacting)
    assert len(files) >= 4
    agree = 0
    for p in files:
        with h5py.File(p, "r") as f:
            assert f.attrs["robot_reacts"] == "daemon"
            rb = f["robot"].attrs
            tr = f["truth"].attrs
            events = json.loads(rb["events"])
            commits = [e for e in events if e["phase"] == "commit"]
            # The engine's decision is what the robot acted on; it is the rule engine's, and
            # it is recorded whether or not it matches the person's intent.
            assert rb["engine"] == "rule" and rb["model_id"].startswith("rule")
            assert rb["committed"] == (commits[0]["operator"] if commits else "")
            agree += rb["committed"] == tr["operator"]
            speed, hold = f["robot/speed"][:], f["robot/hold"][:].astype(bool)
            t = f["t"][:]
            if rb["final"] == "stop":
                # A Stop decision holds the arm from the next lockstep block on (until the
                # resume taps).
                k = int(np.searchsorted(t, rb["final_stamp"]))
                assert not hold[:k - 1].any() and hold[k + 20:k + 200].all()
            elif rb["committed"] == "slow":
                k = int(np.searchsorted(t, rb["commit_stamp"]))
                assert speed[k + 100] < 1.0
            else:
                assert not hold[: int(tr["offset"])].any()
            # Labels per sample: the push's window, where the person's force acts.
            op = f["truth/op_active"][:]
            on, off = int(tr["onset"]), int(tr["offset"])
            assert (op[on:off] == OPERATORS.index(tr["operator"])).all()
            assert (op[:on] == -1).all() and (op[off:] == -1).all()
            fn = np.linalg.norm(f["truth/force"][:], axis=1)
            assert fn[on:off].max() > 3.0 and np.all(fn[:on] == 0.0)
            # Where the hand pressed, on the link that was touched.
            assert 0.0 <= tr["s"] <= 1.0 and abs(tr["capsule_gap"]) < 0.1
            assert (f["truth/link"][on:off] == tr["link"]).all()
    assert agree >= 1  # the rule engine reads some of them right, not all by construction


def test_reacting_episodes_read_like_any_episode(reacting: Path) -> None:
    # The features' reader sees the signals a deployed daemon would (the executed v_ref).
    p = _episodes(reacting)[0]
    rec = read_recording(p)
    with h5py.File(p, "r") as f:
        n = int(f.attrs["samples"])
        assert np.array_equal(rec.v_ref, f["reference/v_ref"][:].astype(float))
    assert rec.q.shape == (n, 7) and rec.tau.shape == (n, 7)
    from tatic.sim import audit

    rows = audit.load_split(reacting)
    assert len(rows) == len(_episodes(reacting))


def test_the_reacting_robot_is_part_of_the_fingerprint_only_when_on() -> None:
    from dataclasses import replace

    cfg = load_config(None)
    assert "reaction" not in config_to_dict(cfg)
    on = replace(cfg, reaction=replace(cfg.reaction, robot="daemon"))
    assert config_to_dict(on)["reaction"]["robot"] == "daemon"


def test_injected_wrong_reactions(tmp_path: Path) -> None:
    # Every commit replaced by another operator: the robot reacts wrongly, the person answers
    # it, and the episode says what was injected.
    cfg = tmp_path / "wrong.toml"
    cfg.write_text("[reaction]\nrobot = \"daemon\"\nwrong_rate = 1.0\n")
    out = tmp_path / "d"
    r = subprocess.run([sys.executable, "-m", "tatic", "dataset", "generate", "--split", "id",
                        "--episodes", "2", "--seed", "502", "--config", str(cfg), "--quiet",
                        "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    files = _episodes(out)
    assert files
    for p in files:
        with h5py.File(p, "r") as f:
            rb, truth = f["robot"].attrs, f["truth"].attrs["operator"]
            if rb["committed"]:
                assert rb["injected"] == rb["committed"] != truth
    man = json.loads((out / "manifest.json").read_text())
    assert man["generator_config"]["reaction"]["wrong_rate"] == 1.0


def test_injected_late_reactions(tmp_path: Path) -> None:
    # Every commit acted on 0.4 s late: the same decision as without the delay (nothing
    # before the commit differs), reaching the robot 20 semantic steps later, or at the
    # release if the person has let go by then; the episode says so.
    runs = {}
    for name, extra in (("prompt", ""), ("late", "late_rate = 1.0\nlate_s = [0.4, 0.4]\n")):
        cfg = tmp_path / f"{name}.toml"
        cfg.write_text("[reaction]\nrobot = \"daemon\"\n" + extra)
        out = tmp_path / name
        r = subprocess.run([sys.executable, "-m", "tatic", "dataset", "generate", "--split",
                            "id", "--episodes", "3", "--seed", "503", "--config", str(cfg),
                            "--quiet", "--out", str(out)], capture_output=True, text=True,
                           timeout=600)
        assert r.returncode == 0, r.stderr
        runs[name] = {p.name: p for p in _episodes(out)}
    assert runs["prompt"].keys() == runs["late"].keys() and runs["late"]
    delayed = 0
    for name, p in runs["late"].items():
        with h5py.File(runs["prompt"][name], "r") as f:
            a = dict(f["robot"].attrs)
        with h5py.File(p, "r") as f:
            b, off = dict(f["robot"].attrs), float(f["t"][int(f["truth"].attrs["offset"])])
        assert a["late_s"] == 0.0 and b["late_s"] == 0.4
        if not a["committed"]:
            continue
        assert b["committed"] == a["committed"]
        lag = b["commit_stamp"] - a["commit_stamp"]
        assert abs(lag - 0.4) < 0.011 or (0.0 < lag < 0.4 and b["commit_stamp"] <= off + 0.21)
        delayed += 1
    assert delayed >= 1


def test_the_same_seed_makes_the_same_file(reacting: Path, tmp_path: Path) -> None:
    # Same config and seed, same data: the closed loop is lockstep, and what would differ
    # from run to run (the daemon's wall-clock latencies, its stream id) is not recorded.
    out = tmp_path / "again"
    r = subprocess.run([sys.executable, "-m", "tatic", "dataset", "generate", "--split", "id",
                        "--episodes", "1", "--seed", "501", "--robot", "daemon", "--quiet",
                        "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    first = _episodes(out)[0]
    assert first.read_bytes() == (reacting / "episodes" / first.name).read_bytes()
