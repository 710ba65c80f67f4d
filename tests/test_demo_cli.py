"""`tatic demo` as a newcomer meets it: its help, where each run's report goes, and a bad
scenario refused in one line before any process starts."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tatic.cli import _build_parser
from tatic.daemon.demo import default_out, demo
from tatic.errors import TaticError


def _help(*cmd: str) -> str:
    r = subprocess.run([sys.executable, "-m", "tatic", *cmd, "--help"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_demo_help_describes_every_option() -> None:
    text = _help("demo")
    assert "scored against what the scenario intended" in text  # the description
    assert "tatic-out/demo" in text  # --out's default
    for opt in ("--engine", "--quiet", "--out", "--seed", "--scenario"):
        block = text.split(opt, 2)[-1].split("\n  -", 1)[0]
        assert len(block.split()) > 3, f"{opt} has no help text"


def test_daemon_help_explains_prefix() -> None:
    text = _help("daemon")
    assert "{prefix} is the robot's key prefix, tatic/ROBOT" in text


def test_each_run_keeps_its_report_directory() -> None:
    assert default_out(None, None) == "tatic-out/demo"  # README relies on it
    assert default_out(None, 0) == "tatic-out/demo"  # seed 0 is the default run
    outs = {default_out(None, 3), default_out(None, 4), default_out("x/my.toml", None),
            default_out("x/my.toml", 3), default_out(None, None)}
    assert len(outs) == 5
    assert default_out(None, 3) == "tatic-out/demo-seed3"


def test_the_cli_fills_the_per_seed_default() -> None:
    args = _build_parser().parse_args(["demo", "--seed", "3"])
    assert args.out is None  # run_demo picks default_out(scenario, seed)


@pytest.mark.parametrize(("body", "want"), [
    ('[[correction]]\noperator = "shove"\n', "correction[0].operator must be one of"),
    ('[[correction]]\noperator = "slow"\nfoo = 1\n', "unknown key 'correction[0].foo'"),
    ('[[correction]]\noperator = "switch"\n', "a Switch needs its target"),
    ('[[correction]\n', "not valid TOML"),
])
def test_a_bad_scenario_fails_in_one_line_before_any_process(
        tmp_path: Path, body: str, want: str) -> None:
    scen = tmp_path / "bad.toml"
    scen.write_text(body)
    out = tmp_path / "out"
    with pytest.raises(TaticError) as exc:
        demo(str(scen), None, str(out), quiet=True, engine="rule")
    msg = str(exc.value)
    assert msg.startswith(f"scenario {scen}: ") and want in msg, msg
    assert "\n" not in msg and "config:" not in msg and "scenario:" not in msg
    assert not out.exists()  # nothing started, nothing written


def test_the_shipped_scenario_checks_clean() -> None:
    r = subprocess.run([sys.executable, "-m", "tatic", "sim", "--check"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and r.stderr == "", r.stderr


def test_one_outlier_does_not_set_the_force_axis() -> None:
    import numpy as np

    from tatic.daemon.report import force_axis_top

    f_true = np.r_[np.zeros(100), np.full(50, 30.0)]
    f_est = np.r_[np.full(60, 15.0), np.full(60, 29.0), [150.0]]
    top = force_axis_top(f_true, f_est)
    assert 30.0 < top < 40.0
    assert force_axis_top(f_true, f_est[:-1]) == pytest.approx(top)


def test_a_failed_correction_never_has_an_empty_detail_cell() -> None:
    from tatic.daemon.report import detail_text

    base = {"intended": "stop", "t_on": 1.0, "detail": {}, "committed": "slow",
            "phase": "commit"}
    assert "committed slow, not stop" in detail_text(base)
    assert "abstained" in detail_text(dict(base, phase="uncertain"))
    assert "no decision" in detail_text(dict(base, committed=None, phase=None))
    assert "not performed" in detail_text(dict(base, t_on=None, committed=None))


def _timeline(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, hold: bool, v_ref: float):
    """The report's timeline figure of a synthetic 4 s run (a 20 N push from 1 s to 2 s, one
    commit), kept open for inspection."""
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from tatic.daemon.judge import Log
    from tatic.daemon.report import _timeline_figure

    cols = ["t", "hold", "speed"] + [f"{k}_{a}" for k in ("force", "vref") for a in "xyz"]
    t = np.arange(0.0, 4.0, 0.001)
    rows = np.zeros((t.size, len(cols)))
    rows[:, 0], rows[:, 2], rows[:, 6] = t, 1.0, v_ref
    push = (t >= 1.0) & (t < 2.0)
    rows[push, 3] = 20.0
    if hold:
        rows[t >= 2.5, 1] = 1.0
    probs = {"guide": 0.9, "yield": 0.05, "slow": 0.03, "stop": 0.01, "switch": 0.01}
    contacts = [{"stamp": float(s), "probs": probs, "force": [19.0, 0.0, 0.0]}
                for s in np.arange(1.0, 2.0, 0.02)]
    events = [{"phase": "commit", "operator": "guide", "stamp": 1.3}]
    kept: list = []
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    _timeline_figure(tmp_path, Log(rows, cols), contacts, events, {"corrections": []})
    assert (tmp_path / "timeline.png").is_file()
    fig, = kept
    fig.canvas.draw()
    return fig


def test_timeline_legends_sit_beside_the_commit_labels_and_hold_only_when_held(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fig = _timeline(tmp_path, monkeypatch, hold=False, v_ref=0.1)
    post, _, speed = fig.axes[:3]
    r = fig.canvas.get_renderer()
    for ax in (post, speed):
        # Outside the axes: no commit label above the posteriors can hide under a legend.
        assert ax.get_legend().get_window_extent(r).x0 >= ax.get_window_extent(r).x1
    assert any(t.get_text() == "C:guide" for t in post.texts)
    assert "hold" not in [t.get_text() for t in speed.get_legend().get_texts()]
    held = _timeline(tmp_path, monkeypatch, hold=True, v_ref=0.1).axes[2]
    assert "hold" in [t.get_text() for t in held.get_legend().get_texts()]


def test_timeline_speed_axis_fits_the_reference_speed(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    # |v_ref| = 0.5 m/s is 2.5 on the axis's 0.2 m/s scale: above the old fixed clip of 1.5.
    speed = _timeline(tmp_path, monkeypatch, hold=False, v_ref=0.5).axes[2]
    assert speed.get_ylim()[1] >= 2.5
    assert not any("clipped" in t.get_text() for t in speed.get_legend().get_texts())


def test_a_bad_daemon_config_fails_in_one_line_before_any_process(tmp_path: Path) -> None:
    # `tatic demo --config`: the daemon's config is read before anything starts, so a typo in
    # a [revise] table is one line, not a daemon that never comes up.
    cfg = tmp_path / "daemon.toml"
    cfg.write_text('[revise]\nenabled = true\ninto = ["stp"]\n')
    out = tmp_path / "out"
    with pytest.raises(TaticError, match="into: unknown") as exc:
        demo(None, None, str(out), quiet=True, engine="rule", config=str(cfg))
    assert "\n" not in str(exc.value)
    assert not out.exists()
    args = _build_parser().parse_args(["demo", "--seeds", "2", "--config", str(cfg)])
    assert args.config == str(cfg)


def test_the_closed_loop_resumes_only_runs_made_with_the_same_daemon_config(
        tmp_path: Path) -> None:
    from tatic.daemon.closed_loop import _provenance

    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text("[revise]\nenabled = true\n")
    b.write_text("[revise]\nenabled = false\n")
    pa, pb = (_provenance(None, "model", None, "sim", 1, str(p)) for p in (a, b))
    assert pa["config"] != pb["config"] and pa["config"] is not None
    assert _provenance(None, "model", None, "sim", 1)["config"] is None
    b.write_text(a.read_text())  # same content, another path: the same figure
    assert _provenance(None, "model", None, "sim", 1, str(b))["config"] == pa["config"]
