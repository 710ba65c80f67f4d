"""`tatic demo` end to end: sim and daemon as separate processes over loopback Zenoh.

Lockstep mode, so nothing depends on timing. The rule-baseline engine keeps the decisions
fixed across model releases; what is tested is the loop: intents committed, adaptations seen
in the executed motion, and a robot that ignores commands scoring lower.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import tatic.daemon
from tatic.daemon.demo import demo
from tatic.sim.robot.scenario import default_scenario_path

jsonschema = pytest.importorskip("jsonschema")  # the lead adds it to the test extra

SCHEMA = json.loads((Path(tatic.daemon.__file__).parent / "schemas" / "intent.schema.json")
                    .read_text())


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert demo(None, None, str(out), quiet=True, engine="rule") == 0
    return out


def test_report_files_and_schema(default_run):
    for name in ("events.jsonl", "summary.json", "summary.md", "index.html", "paths.png",
                 "timeline.png", "sim_log.npz", "status.json"):
        assert (default_run / name).is_file(), name
    events = [json.loads(x) for x in (default_run / "events.jsonl").read_text().splitlines()]
    assert events
    for e in events:
        jsonschema.validate(e, SCHEMA)
    seqs = [e["seq"] for e in events]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    assert {"commit", "update", "release", "resume"} <= {e["phase"] for e in events}


def test_every_correction_is_committed_and_adapted(default_run):
    s = json.loads((default_run / "summary.json").read_text())
    per = {r["intended"]: r for r in s["corrections"]}
    assert set(per) == {"guide", "yield", "slow", "stop", "switch"}
    for op, r in per.items():
        assert r["committed"] == op, (op, r)
        assert r["adapted"], (op, r["detail"])
    assert s["success_rate"] == 1.0
    stop = per["stop"]["detail"]
    assert stop["ref_zero_after_s"] <= 0.1 and stop["hand_speed_mps"] < 0.005
    assert stop["resumed"] and s["false_resumes"] == 0
    assert per["switch"]["detail"]["uncommitted_at_onset"]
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
    assert s["commit_accuracy"] == 1.0  # the daemon still understood the person ...
    assert s["success_rate"] == 0.0  # ... but nothing was adapted
    base = json.loads((default_run / "summary.json").read_text())
    assert s["success_rate"] < base["success_rate"]
