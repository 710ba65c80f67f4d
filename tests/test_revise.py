"""A decision may change while the push lasts: the real daemon (estimator, rule engine,
commit and revise rules, adaptation) on a synthetic push that starts as a Slow and firms up
into a Stop. The revision is its own intent event (phase `revise`, `revises` = the commit's
seq) and the robot follows it (a hold)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tatic.daemon.config import load_config
from tatic.daemon.service import Daemon
from tatic.planner import Task
from tatic.protocol import SCHEMAS, wire
from tatic.sim.robot.scenario import load_scenario

from rest_push import rest_push_stream

SCHEMA = json.loads((SCHEMAS / "intent.schema.json").read_text())


def _run(revise: bool, engines: tuple[str, ...] = ("model", "rule"),
         more: dict | None = None, firm: float = 2.1, link: int = 5,
         point: tuple[float, float, float] = (0.0, 0.0, 0.0)
         ) -> tuple[list[dict], list[dict]]:
    import tatic_core as tc
    from tatic import models

    cfg = load_config(None, {"service": {"engine": "rule"},
                            "revise": {"enabled": revise, "engines": list(engines),
                                       **(more or {})}})
    d = Daemon(cfg)
    d.task = Task.from_json(load_scenario().task_message())
    sent: list[dict] = []
    events: list[dict] = []
    d.send = lambda body: sent.append(dict(body))
    emit = d.emit
    d.emit = lambda *a, **k: events.append(emit(*a, **k))
    robot = tc.Robot.from_urdf(models.urdf_path("panda"))
    # Against the canonical forward axis: a Slow (well below the rule engine's Stop force)
    # firming up to a Stop (well above it), whatever the shipped thresholds are.
    slow, stop = 0.65 * cfg.rule.stop_force, firm * cfg.rule.stop_force
    assert slow >= 1.5 * cfg.rule.min_force
    mags = [m for n, m in ((50, 0.0), (25, slow), (25, stop), (50, 0.0)) for _ in range(n)]
    for p in rest_push_stream(robot, [np.array([-m, 0.0, 0.0]) for m in mags], link, point):
        d._message(0.0, p)
    return events, sent


def test_a_slow_that_firms_up_is_revised_to_a_stop_and_the_robot_holds():
    events, sent = _run(revise=True)
    phases = [(e["phase"], e["operator"]) for e in events]
    assert phases[0] == ("commit", "slow"), phases
    rev = [e for e in events if e["phase"] == "revise"]
    assert len(rev) == 1 and rev[0]["operator"] == "stop"
    assert rev[0]["revises"] == events[0]["seq"] and rev[0]["seq"] > events[0]["seq"]
    assert rev[0]["onset_stamp"] == events[0]["onset_stamp"]
    jsonschema = pytest.importorskip("jsonschema")
    for e in events:
        jsonschema.validate(json.loads(wire.dumps(e)), SCHEMA)
    assert any(c["kind"] == "hold" for c in sent)  # the robot acts on the latest decision


@pytest.mark.parametrize("revise, engines", [(False, ("model", "rule")), (True, ("model",))])
def test_without_revisions_the_commit_stands(revise: bool, engines: tuple[str, ...]):
    # Off, or on only for the model engine (`[revise] engines`) while the rule engine decides.
    events, sent = _run(revise=revise, engines=engines)
    assert [e["phase"] for e in events if e["phase"] in ("commit", "revise")] == ["commit"]
    assert not any(c["kind"] == "hold" for c in sent)


def test_the_push_on_rule_reads_the_force_where_the_posterior_does_not_move():
    # The posterior's rule made unreachable (threshold above 1): only the measured force can
    # revise. A Slow pushed on 1.6 x firmer is revised (reason "push_on"); one that stays as
    # it settled is not.
    # On panda_link6, off its axis: where the estimator places it (the rule trusts links 5-7).
    more = {"threshold": 1.01, "push_on": 1.3, "push_on_n": 2.0}
    at = {"link": 5, "point": (0.0, 0.05, 0.0)}
    events, sent = _run(True, ("rule",), more, firm=0.65 * 1.6, **at)
    rev = [e for e in events if e["phase"] == "revise"]
    assert [(e["phase"], e["operator"]) for e in events][0] == ("commit", "slow")
    assert len(rev) == 1 and rev[0]["operator"] == "stop" and rev[0]["reason"] == "push_on"
    assert rev[0]["probs"]["stop"] < 0.75  # the posterior alone would not have moved
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.validate(json.loads(wire.dumps(rev[0])), SCHEMA)
    assert any(c["kind"] == "hold" for c in sent)
    events, sent = _run(True, ("rule",), more, firm=0.65, **at)
    assert [e["phase"] for e in events if e["phase"] in ("commit", "revise")] == ["commit"]
    assert not any(c["kind"] == "hold" for c in sent)
