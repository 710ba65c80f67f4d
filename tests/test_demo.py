"""`tatic demo` end to end: sim and daemon as separate processes over loopback Zenoh.

Lockstep mode, so nothing depends on timing. The rule-baseline engine keeps the decisions
fixed across model releases; what is tested is the loop: intents committed, adaptations seen
in the executed motion, and a robot that ignores commands scoring lower. The person is the
benchmark's (tatic.sim.person), drawn from the scenario seed.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tatic.daemon.demo import demo
from tatic.protocol import SCHEMAS
from tatic.sim.robot.scenario import default_scenario_path

jsonschema = pytest.importorskip("jsonschema")  # the lead adds it to the test extra

SCHEMA = json.loads((SCHEMAS / "intent.schema.json").read_text())


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert demo(None, None, str(out), quiet=True, engine="rule") == 0
    return out


def _events(run: Path) -> list[dict]:
    return [json.loads(x) for x in (run / "events.jsonl").read_text().splitlines()]


def test_report_files_and_schema(default_run):
    for name in ("events.jsonl", "summary.json", "summary.md", "index.html", "paths.png",
                 "timeline.png", "sim_log.npz", "status.json"):
        assert (default_run / name).is_file(), name
    events = _events(default_run)
    assert events
    for e in events:
        jsonschema.validate(e, SCHEMA)
    seqs = [e["seq"] for e in events]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    phases = {e["phase"] for e in events}
    assert {"commit", "release"} <= phases
    if any(e["phase"] == "commit" and e["operator"] == "stop" for e in events):
        assert "resume" in phases  # a Stop hold ends with the tap gesture


def test_the_loop_adapts_what_the_daemon_commits(default_run):
    """The benchmark's person makes the corrections (drawn, not scripted), so what the rule
    engine reads varies with the person; what must hold is the loop: each correction is
    performed, each right commit of Guide, Stop and Switch shows in the executed motion, a
    Slow runs at the speed the daemon commanded, and the score is the judge's."""
    s = json.loads((default_run / "summary.json").read_text())
    per = {r["intended"]: r for r in s["corrections"]}
    assert set(per) == {"guide", "yield", "slow", "stop", "switch"}
    assert all(r["t_on"] is not None for r in per.values())
    for op in ("guide", "stop", "switch"):
        if per[op]["correct"]:
            assert per[op]["adapted"], (op, per[op]["detail"])
    if per["stop"]["correct"]:
        stop = per["stop"]["detail"]
        assert stop["ref_zero_after_s"] <= 0.1 and stop["hand_speed_mps"] < 0.005
        assert stop["resumed"]
    assert s["false_resumes"] == 0
    if per["switch"]["correct"]:
        assert per["switch"]["detail"]["uncommitted_at_onset"]
    sl = per["slow"]
    # The Slow's wish firms up while the push lasts (update events): the robot must run at
    # the last ratio the daemon commanded for that push.
    slow_cmd = [e["params"]["speed_scale"] for e in _events(default_run)
                if e["phase"] in ("commit", "update") and e["operator"] == "slow"
                and sl["t_on"] - 0.3 <= e.get("onset_stamp", e["stamp"]) <= sl["t_off"] + 0.3]
    if sl["correct"]:
        assert abs(per["slow"]["detail"]["executed_ratio"] - slow_cmd[-1]) <= 0.05
    rate = sum(r["correct"] and r["adapted"] for r in per.values()) / 5
    assert s["success_rate"] == pytest.approx(rate)
    # The rule engine on the pipeline's estimated features (refitted on benchmark v3 seed 211
    # by tatic.training.rulefit) reads 3 of the default person's 5 and adapts 2 (this person's
    # Guide pushes away from O_hw and is read as Yield; the closed-loop evaluation over many
    # persons is docs/daemon.md's). A floor against a broken loop, not a target: one person's
    # draw moves with any change of the arm's motion, so the floor sits below it, and the
    # control run below must still score lower.
    assert s["commit_accuracy"] >= 0.4 and s["success_rate"] >= 0.2
    c = s["daemon"]["counters"]
    assert c["queue_drops"] == 0 and c["malformed"] == 0 and c["out_of_order"] == 0


def test_a_robot_that_ignores_commands_scores_lower(tmp_path, default_run):
    # The first three corrections only: Guide, Yield, Slow (the compliant arm still moves
    # under each push; that must not count as adaptation).
    text = default_scenario_path().read_text()
    cut = text.index('[[correction]]\noperator = "stop"')
    scen = tmp_path / "short.toml"
    scen.write_text(text[:cut])
    assert demo(str(scen), None, str(tmp_path / "ign"), quiet=True, engine="rule",
                ignore_commands=True) == 0
    s = json.loads((tmp_path / "ign" / "summary.json").read_text())
    # the daemon still reads the person (the Slow; Guide and Yield are misread by the rule
    # engine on the pipeline's estimated features: see test above) ...
    assert s["commit_accuracy"] >= 0.3
    assert s["success_rate"] == 0.0  # ... but nothing was adapted
    base = json.loads((default_run / "summary.json").read_text())
    assert s["success_rate"] < base["success_rate"]


def test_the_report_says_why(default_run):
    """Every correction carries what the daemon read, what the robot did and where a miss
    came from; the page is an HTML table (not Markdown in <pre>) with no empty detail cell."""
    s = json.loads((default_run / "summary.json").read_text())
    assert "final_accuracy" in s and "final_success_rate" in s
    assert {"n", "fixed", "broke"} <= set(s["revisions"]) <= {"n", "fixed", "broke", "by_reason"}
    for r in s["corrections"]:
        x = r["explain"]
        assert (x["miss"] is None) == r["success"], r
        if r["committed"] is not None:
            read = x["read"]
            assert set(read["posterior"]) <= {"guide", "yield", "slow", "stop", "switch"}
            assert read["force_true_n"] > 0 and read["query"] in (0, 1) and read["link"]
        assert x["did"]
    page = (default_run / "index.html").read_text()
    assert "<table>" in page and "<pre>" not in page and "<td></td>" not in page
    assert page.count("<tr class=") == len(s["corrections"])


def test_the_judge_scores_the_final_decision_on_the_arms_motion(default_run):
    """`final_success`: the decision a push ended with, scored on the executed motion as the
    commit is. Re-judged on the run's own log: a right decision that arrives as a revision of
    a wrong commit succeeds if the arm did what was meant; a revision away from a right commit
    fails; `success` stays the commit's."""
    import numpy as np

    from tatic.daemon.judge import Log, decision_for, judge

    sim = json.loads((default_run / "sim.json").read_text())
    z = np.load(default_run / "sim_log.npz")
    log = Log(z["rows"], [str(c) for c in z["columns"]])
    events = _events(default_run)
    base = judge(sim, log, events)
    assert all(r["final_success"] == r["success"] for r in base["corrections"])
    good = next(r for r in base["corrections"] if r["success"])
    corr = next(c for c in sim["corrections"] if c["index"] == good["index"])
    ev = decision_for(corr, [e for e in events if e["phase"] in ("commit", "uncertain")])
    wrong = next(o for o in ("guide", "yield", "slow", "stop", "switch")
                 if o != good["intended"])
    # The same decision, at the same instant, as a revision of a wrong commit.
    fixed = [dict(e, operator=wrong) if e is ev else e for e in events]
    fixed.append(dict(ev, phase="revise", seq=ev["seq"] + 10_000, revises=ev["seq"],
                      reason="push_on"))
    res = judge(sim, log, fixed)
    r = next(x for x in res["corrections"] if x["index"] == good["index"])
    assert not r["correct"] and not r["success"]
    assert r["revised"] and r["final"] == good["intended"] and r["final_success"]
    assert r["detail"]["scored_on"] == "revise" and r["revised_by"] == "push_on"
    assert res["revisions"]["by_reason"] == {"push_on": {"n": 1, "fixed": 1, "broke": 0}}
    # A right commit revised into a wrong operator: the commit succeeded, the push did not.
    broke = events + [dict(ev, phase="revise", operator=wrong, seq=ev["seq"] + 10_000,
                           revises=ev["seq"])]
    r = next(x for x in judge(sim, log, broke)["corrections"] if x["index"] == good["index"])
    assert r["success"] and not r["final_success"]


def test_the_in_process_loop_is_the_two_process_loop(tmp_path, default_run):
    """`tatic.sim.robot.inprocess` (the daemon's code called in the sim's process, what the
    dataset generator records the reacting robot with) is the lockstep run over Zenoh: the
    same person, the same commands at the same samples, the same intent events."""
    from tatic.daemon.config import load_config
    from tatic.daemon.report import build
    from tatic.sim.robot import inprocess
    from tatic.sim.robot.scenario import load_scenario

    out = tmp_path / "inproc"
    cfg = load_config(None, {"service": {"engine": "rule"}})
    got = inprocess.run(load_scenario(None), 0, cfg, out)
    want = json.loads((default_run / "sim.json").read_text())
    assert got["samples"] == want["samples"]
    assert got["corrections"] == want["corrections"]
    assert got["recoveries"] == want["recoveries"]

    def cmds(c):  # (seq counts the two-process daemon's wall-clock heartbeats too)
        return [{k: v for k, v in x.items() if k != "seq"} for x in c]

    assert cmds(got["commands"]) == cmds(want["commands"])

    def ev(e):  # the latency is wall time
        return {k: v for k, v in e.items() if k not in ("latency_ms", "stream")}

    want_ev = [json.loads(x) for x in (default_run / "events.jsonl").read_text().splitlines()]
    assert [ev(e) for e in got["events"]] == [ev(e) for e in want_ev]
    assert len(got["events"]) >= 5
    # And the report judges it the same.
    a, b = build(out), json.loads((default_run / "summary.json").read_text())
    assert [r["success"] for r in a["corrections"]] == [r["success"] for r in b["corrections"]]
    assert a["commit_accuracy"] == b["commit_accuracy"]
