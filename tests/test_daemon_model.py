"""The model swap-in: the daemon runs a TCN artifact (an untrained one, written in the
shipped format) through `tatic.intent.load`, and whatever it says stays well-formed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tatic.protocol import SCHEMAS, wire
from tatic.sim.robot.scenario import load_scenario

from rest_push import pulse, rest_push_stream

torch = pytest.importorskip("torch")
SCHEMA = json.loads((SCHEMAS / "intent.schema.json").read_text())


def _write_model(base: Path) -> None:
    from safetensors.torch import save_file

    from tatic.features.estimated import config_fingerprint, default_estimator_config
    from tatic.features.spec import FeatureSpec
    from tatic.intent.api import CARD_SCHEMA, paths, sha256
    from tatic.intent.net import IntentTCN, NetConfig, export_inference

    torch.manual_seed(0)
    spec = FeatureSpec()
    net = IntentTCN(NetConfig(d_in=spec.dim, channels=16, levels=3, neck=8)).eval()
    tensors = export_inference(net)
    wpath, cpath = paths(base)
    save_file(tensors, str(wpath))
    est = dict(default_estimator_config())
    est["threshold"] = float(est.get("threshold", 1.5)) * 1.1  # a model of its own estimator
    card = {"schema": CARD_SCHEMA, "model_id": "tcn-untrained-test",
            "architecture": {"kernel": 3, "dilations": net.cfg.dilations},
            "feature_spec": spec.to_dict(),
            "normalization": {"mean": [0.0] * spec.dim, "std": [1.0] * spec.dim},
            "calibration": {"temperature": 1.0},
            "decision": {"threshold": 0.3, "smoothing": 0.5, "min_steps": 2, "max_steps": 50},
            "estimator": {"config": est, "fingerprint": config_fingerprint(est)},
            "weights": {"sha256": sha256(wpath), "tensors": sorted(tensors)}}
    cpath.write_text(json.dumps(card, default=float))


def push_stream(robot) -> list[bytes]:
    """3 s of lockstep state of an arm at rest with a 20 N push on link 6 from 1 to 1.8 s."""
    return rest_push_stream(robot, pulse(150, 50, 90, np.array([0.0, 20.0, 0.0])), 5)


def test_daemon_runs_a_model_artifact(tmp_path):
    import tatic_core as tc
    from tatic import models
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon
    from tatic.planner import Task

    _write_model(tmp_path / "m")
    d = Daemon(load_config(None, {"service": {"engine": "model",
                                              "model": str(tmp_path / "m.safetensors")}}))
    assert d.engine.model_id == "tcn-untrained-test" and not d.degraded
    # The estimator runs with the config the model's training features came from.
    card = json.loads((tmp_path / "m.json").read_text())
    assert d.est_cfg == card["estimator"]["config"]
    d.task = Task.from_json(load_scenario().task_message())
    sent, events = [], []
    d.send = lambda body: sent.append(dict(body))
    emit = d.emit
    d.emit = lambda *a, **k: events.append(emit(*a, **k))
    robot = tc.Robot.from_urdf(models.urdf_path("panda"))
    for payload in push_stream(robot):
        d._message(0.0, payload)
    decisions = [e for e in events if e["phase"] in ("commit", "uncertain")]
    assert decisions, "the push produced no decision"
    jsonschema = pytest.importorskip("jsonschema")
    for e in events:
        jsonschema.validate(json.loads(wire.dumps(e)), SCHEMA)
        assert e["model_id"] == "tcn-untrained-test"
    for c in sent:
        if c["kind"] == "speed":
            assert 0.2 <= c["scale"] <= 1.0
