"""A closed-loop run in one process: `tatic sim`'s arm and person against the daemon's code.

The robot process (`RobotProcess`, lockstep) and the daemon (`tatic.daemon.service.Daemon`,
its estimator, engine, commit and revise rules, adaptation and mission) exchange the same
tatic.task/1, tatic.state/1 and tatic.command/1 messages as over Zenoh, byte for byte, but
through function calls: each state message is processed before the arm takes its next step,
as the lockstep protocol demands. So a run equals the two-process lockstep run of the same
scenario, seed and daemon config (tests/test_demo.py), without ports, processes or
network, and costs only the computation: what the dataset generator needs to record
episodes in which the robot reacts as deployed.

Writes what `tatic demo` writes for its report (`sim.json`, `sim_log.npz`, `events.jsonl`,
`contact.jsonl`, `status.json`), so `tatic.daemon.report.build` judges it the same way.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from tatic.daemon.config import DaemonConfig
from tatic.daemon.service import Daemon
from tatic.sim.robot.process import RobotProcess, SimConfig
from tatic.sim.robot.scenario import Scenario


def run(scenario: Scenario, seed: int, daemon_cfg: DaemonConfig, out_dir: str | Path | None,
        sim_cfg: SimConfig | None = None) -> dict[str, Any]:
    """One lockstep run. Returns the robot process's summary (`sim.json`'s content) with
    the daemon's intent and contact messages under "events" and "contacts"."""
    # No network: the daemon's session is never opened; its events go to our listener.
    daemon = Daemon(daemon_cfg)
    events: list[bytes] = []
    contacts: list[bytes] = []

    def listen(key: str, payload: bytes) -> None:
        if key == "intent":
            events.append(payload)
        elif key == "contact":
            contacts.append(payload)

    daemon.outlet = listen
    cfg = replace(sim_cfg or SimConfig(), seed=seed, mode="lockstep")
    proc = RobotProcess(cfg, scenario, out_dir, progress=False)
    try:
        summary = proc.run_in_process(daemon)
        status = daemon.status()
    finally:
        daemon.stop()
    if out_dir is not None:
        out = Path(out_dir)
        (out / "events.jsonl").write_bytes(b"".join(e + b"\n" for e in events))
        (out / "contact.jsonl").write_bytes(b"".join(c + b"\n" for c in contacts))
        (out / "status.json").write_text(json.dumps(status, indent=1))
    summary["events"] = [json.loads(e) for e in events]
    summary["contacts"] = [json.loads(c) for c in contacts]
    summary["status"] = status
    return summary
