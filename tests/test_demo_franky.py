"""`tatic demo --robot franky-sim`: the default scenario's cell and person on franky-sim's FR3,
driven by `tatic driver franka` over the libfranka protocol, in real time.

Bounded run: the default scenario up to its first correction (the Guide) and 5 s of robot
time, the rule engine, the person of seed 3. What is tested: the demo runs its four processes
(daemon, franky-sim with the person, driver, the recording peer), the report judges the
correction from the world's log, and it is marked as run on the FR3, another robot than the
Panda the shipped model (and the rule thresholds) were made on, with the accuracy it got.
"""

from __future__ import annotations

import json
import re
import time

import pytest

from tatic.daemon.demo import demo
from tatic.sim.robot.scenario import default_scenario_path

pytest.importorskip("franky", reason="the franka extra is not installed (pip install "
                    "'tatic[franka-sim]')")
pytest.importorskip("franky_sim", reason="franky-sim is not installed (pip install "
                    "'tatic[franka-sim]')")

BOUND_S = 60.0


def test_demo_on_franky_sim_marks_the_fr3_and_gives_its_accuracy(tmp_path):
    text = default_scenario_path().read_text()
    text = text[:text.index('[[correction]]\noperator = "yield"')]
    assert text.count("[[correction]]") == 1 and 'operator = "guide"' in text
    scen = tmp_path / "guide.toml"
    text, n = re.subn(r"(?m)^max_time_s = [0-9.]+$", "max_time_s = 5.0", text)
    assert n == 1
    scen.write_text(text)
    out = tmp_path / "demo"
    t0 = time.monotonic()
    assert demo(str(scen), 3, str(out), quiet=True, engine="rule", robot="franky-sim") == 0
    wall = time.monotonic() - t0
    s = json.loads((out / "summary.json").read_text())
    sim = json.loads((out / "sim.json").read_text())
    print(f"\nwall {wall:.1f} s; robot {sim['sim_time_s']:.1f} s; "
          f"{s['corrections'][0]['intended']} -> {s['corrections'][0]['committed']} "
          f"{s['corrections'][0]['detail']}")
    assert wall < BOUND_S
    # The run's robot, and the robot the engine was made on.
    assert sim["robot"] == "fr3" and sim["arm"] == "franky-sim"
    # The arm never touched itself (a real FR3's self-collision reflex; franky-sim has none).
    assert sim["self_contact"]["ticks"] == 0, sim["self_contact"]
    assert s["robot"] == {"run": "fr3", "arm": "franky-sim, driven by tatic driver franka",
                          "engine_made_on": "panda", "same_robot": False}
    assert "franky-sim's FR3" in s["data"] and "not a hardware result" in s["data"]
    status = json.loads((out / "status.json").read_text())
    assert status["robot_model"] == "fr3" and status["model_id"] == s["model_id"]
    for name in ("summary.md", "index.html"):
        page = (out / name).read_text()
        assert "Robot: FR3 (franky-sim" in page and "not the panda" in page, name
        assert f"accuracy on the FR3: commit {s['commit_accuracy']:.2f}" in page, name
    # The accuracy is the judge's, on the world's log of what the FR3 did.
    (r,) = s["corrections"]
    assert r["intended"] == "guide" and r["t_on"] is not None  # the person made it
    assert s["commit_accuracy"] == float(r["correct"])
    assert s["success_rate"] == float(r["success"])
    # The person of seed 3 guides the wrist sideways; the rule engine reads it, and the FR3's
    # executed path moves toward the push (the judge's criterion: >= 1 cm, within 45 deg).
    assert r["committed"] == "guide" and r["success"], r
    assert r["detail"]["displacement_m"] >= 0.01
    for name in ("events.jsonl", "contact.jsonl", "sim_log.npz", "demo.mcap", "paths.png",
                 "timeline.png", "driver.log", "daemon.toml", "driver.toml"):
        assert (out / name).is_file(), name
    assert "stopped cleanly" in (out / "driver.log").read_text()  # not a lost connection
