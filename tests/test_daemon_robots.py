"""The daemon knows which arm it runs ([service] robot_model) and compares it with the robot
the estimator config was calibrated on (refused on a mismatch unless allowed) and the one the
intent model was trained on (degraded); on the FR3 it detects and isolates a push."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from tatic import models
from tatic.daemon.config import load_config
from tatic.daemon.service import Daemon
from tatic.errors import TaticError
from tatic.estimation import load_estimator_config
from tatic.estimation.config import load_estimator_config_robot

from rest_push import pulse, rest_push_stream


def _daemon(**service):
    return Daemon(load_config(None, {"service": service}))


def _fr3_estimator() -> dict:
    # The shipped values, stated as calibrated on the FR3 (a user's own calibration would
    # have its own numbers; the robot key is what is under test).
    return {**load_estimator_config(None), "robot": "fr3"}


def test_the_shipped_estimator_config_states_its_robot_and_tatic_core_never_sees_it():
    robot, cfg = load_estimator_config_robot(None)
    assert robot == "panda" and "robot" not in cfg
    assert "robot" not in load_estimator_config(None)


def test_panda_by_default_nominal(capsys):
    d = _daemon(engine="rule")
    assert d.robot_model.name == "panda" and d.robot_model.link_names[0] == "panda_link1"
    assert not any(k.startswith("robot_") for k in d.degraded)
    assert d.status()["robot_model"] == "panda" and d.status()["health"] == "ok"
    assert "warning" not in capsys.readouterr().err


def test_an_estimator_calibrated_on_another_arm_is_refused():
    with pytest.raises(TaticError, match="calibrated on the panda, the daemon runs the fr3"):
        _daemon(robot_model="fr3", engine="rule")
    cfg = load_config(None, {"service": {"engine": "rule"}, "estimator": _fr3_estimator()})
    with pytest.raises(TaticError, match="calibrated on the fr3, the daemon runs the panda"):
        Daemon(cfg)


def test_allowed_mismatch_runs_degraded_with_one_line_each(capsys):
    d = _daemon(robot_model="fr3", engine="auto", allow_robot_mismatch=True)
    assert d.robot_model.name == "fr3"
    st = d.status()
    assert st["health"] == "degraded" and st["robot_model"] == "fr3"
    assert "robot_estimator" in d.degraded
    err = capsys.readouterr().err.splitlines()
    assert sum("estimator config was calibrated on the panda" in e for e in err) == 1
    if d.engine.model_id != "rule-baseline/1":  # the shipped card predates its robot field
        assert "trained on the panda, the daemon runs the fr3" in d.degraded["robot_model"]
        assert sum("intent model was trained on the panda" in e for e in err) == 1


def test_an_fr3_estimator_on_the_fr3_with_the_rule_engine_is_nominal(capsys):
    cfg = load_config(None, {"service": {"robot_model": "fr3", "engine": "rule"},
                             "estimator": _fr3_estimator()})
    d = Daemon(cfg)
    assert "robot" not in d.est_cfg
    assert not any(k.startswith("robot_") for k in d.degraded)
    assert capsys.readouterr().err == ""


def test_a_urdf_path_and_a_card_that_names_its_robot(tmp_path):
    pytest.importorskip("safetensors")
    from tatic.intent.api import paths

    wsrc, csrc = paths(None)
    card = json.loads(csrc.read_text())
    card["robot"] = "fr3"
    shutil.copy(wsrc, tmp_path / "m.safetensors")
    (tmp_path / "m.json").write_text(json.dumps(card))
    cfg = load_config(None, {"service": {"robot_model": str(models.urdf_path("fr3")),
                                         "model": str(tmp_path / "m.safetensors")},
                             "estimator": _fr3_estimator()})
    d = Daemon(cfg)
    assert d.robot_model.name == "fr3"
    assert not any(k.startswith("robot_") for k in d.degraded)
    # The same card without its robot field: a card from before the field, made on the Panda.
    del card["robot"]
    (tmp_path / "m.json").write_text(json.dumps(card))
    d = Daemon(cfg)
    assert "trained on the panda" in d.degraded["robot_model"]


def test_a_missing_urdf_is_one_clear_error(tmp_path):
    with pytest.raises(TaticError, match="robot URDF not found"):
        _daemon(robot_model=str(tmp_path / "arm.urdf"), engine="rule")
    with pytest.raises(TaticError, match="unknown robot 'ur5'"):
        _daemon(robot_model="ur5", engine="rule")


def _push_stream(robot, link: int) -> list[bytes]:
    """3 s of lockstep state at rest, a 20 N push on `link` from 1 to 1.8 s."""
    return rest_push_stream(robot, pulse(150, 50, 90, np.array([0.0, 20.0, 0.0])), link,
                            (0.088, 0.0, 0.0))


def test_on_the_fr3_the_daemon_detects_and_isolates_a_push():
    from tatic.planner import Task
    from tatic.sim.robot.scenario import load_scenario

    cfg = load_config(None, {"service": {"robot_model": "fr3", "engine": "rule"},
                             "estimator": _fr3_estimator()})
    d = Daemon(cfg)
    d.task = Task.from_json(load_scenario().task_message())
    contacts: list[dict] = []
    d.session = True  # publish path on, into the list below (no Zenoh session)
    d.pub_contact = type("P", (), {"put": lambda _s, b: contacts.append(json.loads(b))})()
    d.pub_cmd = d.pub_intent = type("P", (), {"put": lambda _s, b: None})()
    for payload in _push_stream(d.robot_model, 5):
        d._message(0.0, payload)
    d.session = None
    isolated = [c["link"] for c in contacts if c["link"] is not None]
    assert isolated, "the push on fr3_link6 was not isolated"
    assert max(set(isolated), key=isolated.count) == "fr3_link6"
    first = min(c["stamp"] for c in contacts)
    assert 1.0 <= first < 1.3  # detected within 0.3 s of the onset, not before it


def test_a_calibrated_config_states_its_robot(tmp_path):
    from tatic.sim.calibrate import to_toml

    path = tmp_path / "cal.toml"
    path.write_text(to_toml({"threshold": 7.5, "_calibration": {"robot": "fr3"}}))
    robot, cfg = load_estimator_config_robot(path)
    assert robot == "fr3" and cfg == {"threshold": 7.5}
