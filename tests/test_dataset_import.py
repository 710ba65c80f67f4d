"""`tatic dataset import`: a real demo recording becomes dataset episodes whose signals are the
recorded state stream sample for sample, whose labels sit on the contacts they name (the
person's actual pushes for an annotations file; the daemon's own episodes for
`--labels daemon`), and that `tatic evaluate` scores with the label source stated."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap")
h5py = pytest.importorskip("h5py")

from tatic.errors import TaticError  # noqa: E402
from tatic.protocol import wire  # noqa: E402
from tatic.record.annotations import read_annotations  # noqa: E402
from tatic.record.importer import import_recording  # noqa: E402
from tatic.record.mcap_file import read  # noqa: E402
from tatic.taxonomy import OPERATORS  # noqa: E402

P = "tatic/arm0"


def _tatic(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tatic", *args], capture_output=True,
                          text=True, timeout=600, cwd=cwd)


def _recorded_states(mcap: Path) -> np.ndarray:
    """The raw state stream, decoded independently of the importer."""
    return np.concatenate([wire.decode_state(m.data) for m in read(mcap, [f"{P}/state"])])


def _pushes(run: Path) -> list[tuple[float, float, str]]:
    """The person's pushes as the simulator applied them: where its force was on (sim log),
    matched to the scripted corrections (sim.json), on the robot's clock."""
    z = np.load(run / "sim_log.npz")
    cols = [str(c) for c in z["columns"]]
    rows = z["rows"].astype(float)
    t = np.round(rows[:, cols.index("t")], 3)
    on = np.linalg.norm(rows[:, cols.index("force_x"):cols.index("force_z") + 1], axis=1) > 0
    starts = t[1:][np.diff(on.astype(int)) == 1]
    ends = t[1:][np.diff(on.astype(int)) == -1]
    out = []
    for c in json.loads((run / "sim.json").read_text())["corrections"]:
        i = int(np.argmin(np.abs(starts - c["t_on"])))
        out.append((float(starts[i]), float(ends[ends > starts[i]][0]), c["operator"]))
    return out


def _force_on(run: Path) -> dict[int, bool]:
    z = np.load(run / "sim_log.npz")
    cols = [str(c) for c in z["columns"]]
    rows = z["rows"].astype(float)
    ms = np.round(rows[:, cols.index("t")] * 1000).astype(int)
    f = np.linalg.norm(rows[:, cols.index("force_x"):cols.index("force_z") + 1], axis=1)
    return dict(zip(ms.tolist(), (f > 0).tolist(), strict=True))


def _check_signals(ds: Path, states: np.ndarray) -> None:
    man = json.loads((ds / "manifest.json").read_text())
    st = states["stamp"]
    for e in man["episodes"]:
        with h5py.File(ds / e["file"], "r") as f:
            t = f["t"][:]
            i0 = int(np.searchsorted(st, t[0]))
            sl = slice(i0, i0 + t.size)
            # Sample for sample, bit for bit: the recorded records of that time range.
            assert np.array_equal(t, st[sl])
            assert np.all(np.diff(states["seq"][sl]) == 1)
            for src, dst in (("q", "signals/q"), ("qd", "signals/qd"),
                             ("tau", "signals/tau_meas"), ("v_ref", "reference/v_ref")):
                assert np.array_equal(f[dst][:], states[src][sl]), (e["name"], dst)
            assert f.attrs["label_source"] == man["label_source"]
            assert f.attrs["ground_truth"] == 0
            for absent in ("force", "point", "link", "direction"):
                assert absent not in f["truth"]  # not fabricated
            assert "truth/force" in list(f.attrs["absent"])


def test_import_with_annotations_labels_the_persons_pushes(short_run, tmp_path,
                                                           monkeypatch) -> None:
    monkeypatch.setenv("TATIC_CACHE", str(tmp_path / "cache"))  # evaluate's feature cache
    pushes = _pushes(short_run)
    assert [p[2] for p in pushes] == ["guide", "yield"]
    ann = tmp_path / "ann.csv"
    ann.write_text("# the person's pushes, robot clock (s)\nt_start,t_end,operator\n"
                   + "".join(f"{a:.3f},{b:.3f},{op}\n" for a, b, op in pushes))
    out = tmp_path / "ds"
    r = _tatic("dataset", "import", str(short_run / "demo.mcap"), "--out", str(out),
               "--labels", str(ann))
    assert r.returncode == 0, r.stderr
    assert "2 episodes" in r.stdout and "annotations" in r.stdout
    man = json.loads((out / "manifest.json").read_text())
    assert man["schema"] == "tatic.dataset/1" and man["episode_schema"] == "tatic.episode/1"
    assert man["ground_truth"] is False and man["label_source"] == "annotations"
    assert man["task_context"]["replay_identical"] is True
    assert [e["operator"] for e in man["episodes"]] == ["guide", "yield"]
    _check_signals(out, _recorded_states(short_run / "demo.mcap"))
    force_on = _force_on(short_run)
    for e, (a, b, op) in zip(man["episodes"], pushes, strict=True):
        with h5py.File(out / e["file"], "r") as f:
            tr = f["truth"].attrs
            t = f["t"][:]
            contact = f["truth/contact"][:].astype(bool)
            assert tr["operator"] == op and tr["operator_index"] == OPERATORS.index(op)
            # The label covers exactly the samples where the simulator's hand pushed.
            pushed = np.array([force_on[int(round(x * 1000))] for x in t])
            assert pushed.any() and np.array_equal(contact, pushed), e["name"]
            assert t[tr["onset"]] == pytest.approx(a, abs=1e-9)
            assert t[tr["offset"]] == pytest.approx(b, abs=1e-9)  # the release, exclusive
            assert t[0] == pytest.approx(a - 1.0, abs=1e-9)  # the default pre-roll
            op_active = f["truth/op_active"][:]
            assert set(op_active[contact]) == {OPERATORS.index(op)}
            assert set(op_active[~contact]) == {-1}
    # The feature pipeline reads the episodes; the estimator finds the Guide push within the
    # labelled contact (the daemon itself detected it there live).
    from tatic.features.estimated import default_estimator_config
    from tatic.features.spec import FeatureSpec
    from tatic.pipeline import episode_features, read_recording

    rec = read_recording(out / man["episodes"][0]["file"])
    ef = episode_features(rec, FeatureSpec(), _robot(), default_estimator_config())
    with h5py.File(out / man["episodes"][0]["file"], "r") as f:
        on, off = int(f["truth"].attrs["onset"]), int(f["truth"].attrs["offset"])
    stride = FeatureSpec().semantic_stride
    flagged = np.flatnonzero(ef.contact)
    assert flagged.size and np.any((flagged * stride >= on) & (flagged * stride < off))

    ev = _tatic("evaluate", "--data", str(out), "--out", str(tmp_path / "ev"))
    assert ev.returncode == 0, ev.stderr
    assert "labels: annotations" in ev.stdout and "not ground truth" in ev.stdout
    res = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert res["episodes"] == 2 and res["label_source"] == "annotations"
    assert res["ground_truth"] is False and "skipped" in res["params"]
    assert sum(res["episode"]["outcomes"].values()) == 2
    assert [r["support"] for r in res["episode"]["per_class"].values()] == [1, 1, 0, 0, 0]
    # The free motion watched before the pushes is what the recording holds before each onset
    # (to one semantic step per episode), and a commit in it would be a false commit.
    onsets = []
    for e in man["episodes"]:
        with h5py.File(out / e["file"], "r") as f:
            onsets.append(int(f["truth"].attrs["onset"]))
    free = res["episode"]["free_motion_s"]
    assert abs(free - sum(onsets) / 1000.0) <= 2 * stride / 1000.0 + 1e-9, (free, onsets)
    assert res["episode"]["false_commits_per_hour"] == pytest.approx(
        res["episode"]["outcomes"]["early"] / (free / 3600.0))


def _robot():
    from tatic.features.estimated import default_robot

    return default_robot()


def test_import_with_daemon_labels(short_run, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("TATIC_CACHE", str(tmp_path / "cache"))
    events = [json.loads(x) for x in (short_run / "events.jsonl").read_text().splitlines()]
    commits = [e for e in events if e["phase"] == "commit"]
    releases = {e["onset_stamp"]: e["stamp"] for e in events if e["phase"] == "release"}
    assert commits
    out = tmp_path / "ds"
    man = import_recording(short_run / "demo.mcap", out, "daemon")
    assert man["label_source"] == "daemon" and "not ground truth" in man["label_note"]
    assert len(man["episodes"]) == len(commits)
    _check_signals(out, _recorded_states(short_run / "demo.mcap"))
    for e, c in zip(man["episodes"], commits, strict=True):
        with h5py.File(out / e["file"], "r") as f:
            tr = f["truth"].attrs
            t = f["t"][:]
            assert f.attrs["label_source"] == "daemon" and tr["label_source"] == "daemon"
            assert tr["operator"] == c["operator"] and tr["daemon_commit_seq"] == c["seq"]
            # The daemon's own contact episode: its detected onset to its release.
            assert t[tr["onset"]] == pytest.approx(c["onset_stamp"], abs=1e-9)
            assert t[tr["offset"]] == pytest.approx(releases[c["onset_stamp"]], abs=1e-9)
    # Deterministic: the same recording and labels give the same bytes.
    again = import_recording(short_run / "demo.mcap", tmp_path / "ds2", "daemon")
    assert again == man
    for e in man["episodes"]:
        assert (out / e["file"]).read_bytes() == (tmp_path / "ds2" / e["file"]).read_bytes()
    ev = _tatic("evaluate", "--data", str(out), "--out", str(tmp_path / "ev"))
    assert ev.returncode == 0, ev.stderr
    assert "the daemon's own decisions" in ev.stdout
    res = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert res["episodes"] == len(commits) and res["label_source"] == "daemon"
    # Ground-truth-only scoring refuses the import with one line.
    bad = _tatic("dataset", "evaluate", str(out))
    assert bad.returncode == 2 and "imported recording" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("text, message", [
    ("", "empty"),
    ("start,end,operator\n1,2,guide\n", "header"),
    ("t_start,t_end,operator\n", "no contacts"),
    ("t_start,t_end,operator\n1.0,2.0,gide\n", "operator 'gide' is not one of"),
    ("t_start,t_end,operator\n2.0,1.0,guide\n", "is not after"),
    ("t_start,t_end,operator\n1.0,x,guide\n", "t_end 'x' is not a number"),
    ("t_start,t_end,operator\n1.0,nan,guide\n", "not finite"),
    ("t_start,t_end,operator\n1.0,2.0\n", "2 fields"),
    ("t_start,t_end,operator,target\n1.0,2.0,guide,1\n", "only switch"),
    ("t_start,t_end,operator,target\n1.0,2.0,switch,2\n", "must be 0 or 1"),
    ("t_start,t_end,operator\n1.0,2.0,guide\n\n# c\n1.5,3.0,slow\n", "overlaps"),
])
def test_malformed_annotations_fail_with_file_and_line(tmp_path, text, message) -> None:
    p = tmp_path / "a.csv"
    p.write_text(text)
    with pytest.raises(TaticError, match=message) as exc:
        read_annotations(p)
    if message not in ("empty", "no contacts"):
        assert f"{p}:" in str(exc.value)  # file:line


def test_annotations_accept_comments_case_and_switch_targets(tmp_path) -> None:
    p = tmp_path / "a.csv"
    p.write_text("# made in Foxglove\nt_start,t_end,operator,target\n\n5,6,Switch,1\n"
                 "1.5,2.25,GUIDE\n3,4,stop,\n")
    labels = read_annotations(p)
    assert [(x.t_start, x.operator, x.target) for x in labels] == [
        (1.5, 0, -1), (3.0, 3, -1), (5.0, 4, 1)]


def test_import_cli_rejects_bad_annotations_in_one_line(short_run, tmp_path) -> None:
    ann = tmp_path / "late.csv"
    ann.write_text("t_start,t_end,operator\n1.8,2.5,guide\n900,901,stop\n")
    r = _tatic("dataset", "import", str(short_run / "demo.mcap"), "--out",
               str(tmp_path / "ds"), "--labels", str(ann))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{ann}:3" in lines[0] and "outside the recorded state" \
        in lines[0]
    assert not (tmp_path / "ds").exists()  # nothing written
