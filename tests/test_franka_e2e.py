"""End to end without a robot, with the benchmark's simulated person: franky-sim (the FR3 in
MuJoCo behind the libfranka protocol) and the scenario's person on it (`tatic sim --franky-sim`:
tatic.sim.person's traits, tables and push state machine, as in `tatic sim`), `tatic driver
franka` over real libfranka, and `tatic daemon` on the FR3 model with the rule engine (the
shipped model was trained on the Panda: the mechanics are tested with the rule engine), as
processes on loopback Zenoh, with a watcher peer. The person's pushes are external forces on
the simulated links, seen by the driver only through the measured joint state.

Checks, on the robot's clock: nobody touches the arm before the person's first push, and the
daemon reports no contact; the person's Guide is detected, isolated on the pushed link and
committed as a Guide, and it bends the executed path (the measured TCP leaves the segment's
nominal toward the push after the person let go, where before the push it tracked it); the
person's Stop is committed, the driver holds and the reference stands still; the person's
taps resume it; killing the daemon makes the driver hold (its watchdog latch)."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tatic.protocol import wire
from tatic.protocol.net import endpoint, free_port, open_session

pytest.importorskip("franky", reason="the franka extra is not installed (pip install "
                    "'tatic[franka-sim]')")
pytest.importorskip("franky_sim", reason="franky-sim is not installed (pip install "
                    "'tatic[franka-sim]')")

HERE = Path(__file__).resolve().parent
PREFIX = "tatic/arm0"
SCENARIO = HERE / "data" / "franky_e2e.toml"
# The person's draws (which person of the cast, force, timing, direction, taps): pinned, so the
# test meets the same person every run. With seed 3 the person's Guide on the wrist points
# neither against the motion nor away from the person's space (a Yield to the rule engine).
SEED = 3
TRACK_M = 0.01  # before the push, the measured TCP stays this close to the nominal


class Watcher:
    """A peer that records the driver's state, the daemon's paths and its intent and contact
    events."""

    def __init__(self, listen: str, connect: str) -> None:
        self.z = open_session(listen=[listen], connect=[connect])
        self.lock = threading.Lock()
        self.recs: list[np.ndarray] = []
        self.intent: list[dict] = []
        self.contact: list[dict] = []
        self.paths: dict[int, dict] = {}  # the first path command of each segment
        self.subs = [
            self.z.declare_subscriber(f"{PREFIX}/state", self._state),
            self.z.declare_subscriber(f"{PREFIX}/command", self._command),
            self.z.declare_subscriber(f"{PREFIX}/intent", lambda s: self._json(self.intent, s)),
            self.z.declare_subscriber(f"{PREFIX}/contact",
                                      lambda s: self._json(self.contact, s))]

    def _state(self, sample) -> None:
        rec = wire.decode_state(sample.payload.to_bytes()).copy()
        with self.lock:
            self.recs.append(rec)

    def _command(self, sample) -> None:
        msg = wire.parse_command(sample.payload.to_bytes())
        if msg is not None and msg["kind"] == "path":
            with self.lock:
                self.paths.setdefault(int(msg["segment"]), msg)

    def _json(self, out: list, sample) -> None:
        with self.lock:
            out.append(json.loads(sample.payload.to_bytes()))

    def latest(self) -> np.ndarray:
        with self.lock:
            return self.recs[-1][-1].copy()

    def records(self) -> np.ndarray:
        with self.lock:
            return np.concatenate(self.recs)

    def wait(self, pred, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                got = pred(self)
            if got:
                return got
            time.sleep(0.02)
        raise AssertionError(f"timed out waiting for {what}")

    def wait_stamp(self, stamp: float, timeout: float, what: str) -> None:
        self.wait(lambda w: w.recs and float(w.recs[-1][-1]["stamp"]) >= stamp, timeout, what)

    def close(self) -> None:
        self.z.close()


class Person:
    """The world process's stdout: `READY <ip>`, then the person's `person: {json}` events."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc = proc
        self.lock = threading.Lock()
        self.ready: str | None = None
        self.events: list[dict[str, Any]] = []
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self.lock:
                self.lines.append(line)
                if line.startswith("READY "):
                    self.ready = line.split()[1]
                elif line.startswith("person: "):
                    self.events.append(json.loads(line[len("person: "):]))

    def event(self, kind: str, operator: str, w: Watcher, timeout: float) -> dict[str, Any]:
        def find(_: Watcher) -> dict[str, Any] | None:
            with self.lock:
                return next((e for e in self.events
                             if e["event"] == kind and e["operator"] == operator), None)

        return w.wait(find, timeout, f"the person's {operator} ({kind})")


def decision(w: Watcher, t_on: float, t_off: float) -> dict[str, Any] | None:
    """The daemon's decision on the contact episode a push caused (the demo judge's match)."""
    return next((e for e in w.intent if e["phase"] in ("commit", "uncertain")
                 and t_on - 0.05 <= float(e.get("onset_stamp", e["stamp"])) <= t_off + 0.3),
                None)


def isolated(w: Watcher, t_on: float, t_off: float) -> str | None:
    """The link the daemon's contact events name most often during a push."""
    with w.lock:
        links = [c["link"] for c in w.contact
                 if c["link"] is not None and t_on <= c["stamp"] <= t_off + 0.05]
    return max(set(links), key=links.count) if links else None


def off_path(p: np.ndarray, path: np.ndarray) -> np.ndarray:
    """(n, 3): from the nearest point of the polyline `path` to each point of p."""
    a, b = path[:-1], path[1:]
    ab = b - a
    s = np.clip(np.einsum("nkd,kd->nk", p[:, None, :] - a[None], ab)
                / np.maximum(np.einsum("kd,kd->k", ab, ab), 1e-12), 0.0, 1.0)
    near = a[None] + s[..., None] * ab[None]
    d = p[:, None, :] - near
    k = np.argmin(np.linalg.norm(d, axis=2), axis=1)
    return d[np.arange(len(p)), k]


def _stop(p: subprocess.Popen | None) -> None:
    if p is not None and p.poll() is None:
        p.kill()
        p.wait(10)


def test_the_benchmark_person_on_franky_sim_guide_bends_stop_holds_taps_resume(tmp_path):
    from tatic.daemon.demo import FRANKY_WATCHDOG_MS, franky_sim_daemon_config
    from tatic.daemon.judge import JudgeParams

    # The demo judge's Guide criterion: the executed path displaced by >= 1 cm toward the push.
    bend_m, bend_cos = JudgeParams().guide_min_m, JudgeParams().guide_cos

    cfg = tmp_path / "cell.toml"
    cfg.write_text(franky_sim_daemon_config("rule"))
    assert 'robot_model = "fr3"' in cfg.read_text() and 'robot = "fr3"' in cfg.read_text()
    drv_cfg = tmp_path / "driver.toml"
    # Load: the daemon's heartbeats can be late by more than the shipped 150 ms here without
    # anything being wrong (the watchdog itself: test_franka_driver.py, and below).
    drv_cfg.write_text(f"watchdog_ms = {FRANKY_WATCHDOG_MS}\n")
    ep_d, ep_w, ep_world = endpoint(free_port()), endpoint(free_port()), endpoint(free_port())
    world = daemon = driver = watcher = None
    person: Person | None = None
    try:
        daemon = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--config",
                                   str(cfg), "--listen", ep_d],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        watcher = w = Watcher(ep_w, ep_d)
        # The world publishes the cell's task (as perception would) until a segment starts.
        world = subprocess.Popen([sys.executable, "-m", "tatic", "sim", "--franky-sim",
                                  "--scenario", str(SCENARIO), "--seed", str(SEED),
                                  "--connect", ep_d, "--listen", ep_world,
                                  "--out", str(tmp_path / "world")],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        person = Person(world)
        ip = w.wait(lambda _: person.ready, 120.0, "franky-sim's READY")
        assert ip.startswith("127."), ip  # loopback only
        driver = subprocess.Popen([sys.executable, "-m", "tatic", "driver", "franka",
                                   "--robot-ip", ip, "--realtime", "ignore",
                                   "--config", str(drv_cfg), "--connect", ep_d,
                                   "--connect", ep_w, "--connect", ep_world, "--quiet"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

        # --- the Guide: the person pushes the wrist during the first segment.
        g_on = person.event("start", "guide", w, 180.0)
        g = person.event("done", "guide", w, 60.0)
        t_on, t_off, seg = float(g["t_on"]), float(g["t_off"]), int(g["segment"])
        assert g["link_name"] == "fr3_link7" and t_on > 1.0, g_on
        with w.lock:
            early = [c for c in w.contact if c["link"] is not None and c["stamp"] < t_on]
        assert not early, early[:3]  # nobody touched the arm: no contact reported
        ev = w.wait(lambda w: decision(w, t_on, t_off), 30.0, "the daemon's decision")
        link = isolated(w, t_on, t_off)
        print(f"\nguide: {g['peak_force']:.1f} N on {g['link_name']} at {t_on:.3f}-{t_off:.3f} "
              f"s; isolated {link}; {ev['phase']} {ev['operator']} at {ev['stamp']:.3f} s")
        assert link == g["link_name"]
        assert ev["phase"] == "commit" and ev["operator"] == "guide", ev
        # The executed path against the segment's nominal (its first path command): the
        # executor's reference, which a push cannot bend (only a new path can), and the
        # measured TCP, which follows it. From the commit to the end of the push's segment.
        t_c = float(ev["stamp"])
        w.wait(lambda w: w.recs and (float(w.recs[-1][-1]["stamp"]) >= t_off + 1.0
                                     or int(w.recs[-1][-1]["segment"]) != seg), 120.0,
               "the Guide's segment after the push")
        recs = w.records()
        recs = recs[recs["segment"] == seg]
        nominal = np.asarray(w.paths[seg]["p"], float)
        t = recs["stamp"]
        before = recs[(t >= float(t[0]) + 0.3) & (t < t_on)]
        bent = recs[(t >= t_c) & (t <= t_off + 1.0)]
        d_before = np.linalg.norm(off_path(before["p_ee"], nominal), axis=1)
        d_ref = off_path(bent["x_ref"], nominal)
        d_tcp = off_path(bent["p_ee"], nominal)
        k = int(np.argmax(np.linalg.norm(d_ref, axis=1)))
        bend = float(np.linalg.norm(d_ref[k]))
        cos = float(d_ref[k] @ np.asarray(g["direction"]) / max(bend, 1e-12))
        tcp_bend = float(np.linalg.norm(d_tcp, axis=1).max())
        # Once the person has let go, the arm runs on the bent reference, not on the push.
        let_go = bent[bent["stamp"] >= t_off + 0.3]
        lag = float(np.linalg.norm(let_go["p_ee"] - let_go["x_ref"], axis=1).max())
        print(f"guide: TCP off the nominal before the push <= {d_before.max() * 1e3:.1f} mm; "
              f"after the commit the reference up to {bend * 1e3:.1f} mm (cos {cos:.2f} to the "
              f"person's direction), the measured TCP up to {tcp_bend * 1e3:.1f} mm; after "
              f"the push the TCP within {lag * 1e3:.1f} mm of the reference")
        assert len(before) > 500 and len(bent) > 500 and len(let_go) > 300
        assert d_before.max() < TRACK_M
        assert bend >= bend_m and cos >= bend_cos
        assert tcp_bend >= bend_m and lag < TRACK_M

        # --- the Stop: a firm push against the motion on the next segment.
        s_on = float(person.event("start", "stop", w, 120.0)["t_on"])
        ev = w.wait(lambda w: decision(w, s_on, s_on + 2.0), 30.0, "the Stop decision")
        assert ev["phase"] == "commit" and ev["operator"] == "stop", ev
        held = w.wait(lambda w: int(w.recs[-1][-1]["flags"]) & wire.FLAG_HOLD
                      and w.recs[-1][-1], 30.0, "the driver's hold")
        t_hold = float(held["stamp"])
        w.wait_stamp(t_hold + 1.0, 60.0, "1 s of hold")
        recs = w.records()
        still = recs[(recs["stamp"] > t_hold + 0.5) & (recs["stamp"] <= t_hold + 1.0)]
        assert (still["flags"] & wire.FLAG_HOLD).all()
        assert float(np.ptp(still["sigma"])) < 1e-6  # the reference stands still
        s = person.event("start", "stop", w, 1.0)
        print(f"stop: {s['peak_force']:.1f} N on {s['link_name']}; committed at "
              f"{ev['stamp']:.3f} s (onset {s_on:.3f} s), hold from {t_hold:.3f} s")

        # --- the taps: the person taps the held arm until it moves (at most 3 tries).
        s = person.event("done", "stop", w, 90.0)
        taps = [tuple(tp) for tp in s["taps"]]
        with w.lock:
            seen = [(round(c["stamp"], 3), c["link"], round(float(np.linalg.norm(c["force"])), 1))
                    for c in w.contact if any(a - 0.05 <= c["stamp"] <= b + 0.1
                                              for a, b in taps)]
        assert s.get("resumed_at") is not None, (s, seen)  # the person saw the arm move again
        res = next(e for e in w.intent if e["phase"] == "resume" and e["stamp"] > t_hold)
        print(f"taps: {len(taps)} in {s['attempts']} gesture(s) from {taps[0][0]:.3f} s; "
              f"resume at {res['stamp']:.3f} s")
        assert any(a - 0.05 <= res["stamp"] <= b + 0.6 for a, b in taps), (res, taps)
        moving = w.wait(lambda w: not int(w.recs[-1][-1]["flags"]) & wire.FLAG_HOLD
                        and w.recs[-1][-1], 30.0, "the hold lifted")
        w.wait(lambda w: float(w.recs[-1][-1]["sigma"]) > float(moving["sigma"]) + 0.01
               or int(w.recs[-1][-1]["segment"]) != int(moving["segment"]), 60.0,
               "progress on the path after the taps")

        # --- losing the daemon: the driver's watchdog holds, latched.
        daemon.kill()
        daemon.wait(10)
        w.wait(lambda w: int(w.recs[-1][-1]["flags"]) & wire.FLAG_WATCHDOG, 30.0,
               "the driver's watchdog")
        assert driver.poll() is None  # it holds; it does not exit
    finally:
        if watcher is not None:
            watcher.close()
            for e in watcher.intent[:12]:
                print("intent", round(e["stamp"], 3), e["phase"], e["operator"])
        if person is not None:
            print("world:", "".join(person.lines[-6:]))
        for name, p in (("driver", driver), ("daemon", daemon), ("world", world)):
            _stop(p)
            if p is not None and p.stderr is not None:
                print(f"{name} stderr: {p.stderr.read()[-2000:]}")
