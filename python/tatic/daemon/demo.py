"""`tatic demo`: `tatic daemon` and `tatic sim` as separate processes on loopback, a report.

The demo process itself is a third Zenoh peer: it records the intent and contact streams the
way any subscriber would (those recordings are what the report scores), asks the daemon for
its status at the end, and shuts both processes down.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from tatic.errors import TaticError
from tatic.protocol.net import endpoint, free_port, open_session


def _spawn(args: list[str], log: Path) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "tatic", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)


def _pump(proc: subprocess.Popen[str], log: Path, echo: bool, prefix: str,
          on_line: Any = None) -> threading.Thread:
    def run() -> None:
        assert proc.stdout is not None
        with log.open("w") as fh:
            for line in proc.stdout:
                fh.write(line)
                fh.flush()
                if on_line is not None:
                    on_line(line)
                if echo:
                    print(f"  [{prefix}] {line.rstrip()}", flush=True)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def _stop(proc: subprocess.Popen[str]) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return int(proc.returncode)


def _daemon_error(log: Path, code: int) -> str:
    """The daemon's own error line (a model that does not load, a bad config) if it wrote one."""
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        lines = []
    err = next((ln.split("error: ", 1)[1] for ln in reversed(lines) if "error: " in ln), None)
    return (f"the daemon exited (code {code}): {err}" if err else
            f"the daemon exited (code {code}); see {log}")


def _check_scenario(scenario: str) -> None:
    """Fail before any process starts, with the sim's one-line verdict on the scenario: the
    simulator validates it (`tatic sim --check`), as the daemon side may not import it."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    r = subprocess.run([sys.executable, "-m", "tatic", "sim", "--check", "--scenario",
                        scenario], capture_output=True, text=True, env=env, timeout=120)
    if r.returncode != 0:
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        raise TaticError(lines[-1].removeprefix("tatic sim: error: ") if lines else
                         f"scenario {scenario}: the check failed (code {r.returncode})")


def _video(out_dir: Path, say: Any) -> None:
    """Render video.webp in a child process (MUJOCO_GL is read when MuJoCo is imported; a
    missing GL backend must not fail the demo): the report embeds it when it is there."""
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    r = subprocess.run([sys.executable, "-m", "tatic.sim.video", str(out_dir)], env=env,
                       capture_output=True, text=True, timeout=900)
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or [f"exit code {r.returncode}"])[-1]
        print(f"tatic demo: no video: {last}", file=sys.stderr, flush=True)
    else:
        say(f"tatic demo: video in {out_dir / 'video.webp'}")


ROBOTS = ("sim", "franky-sim")
# franky-sim, the driver and the daemon share the machine's cores here, and franky-sim runs in
# real time: a heartbeat or a state message can be late by far more than on a cell's PCs
# without anything being wrong. The demo widens the daemon's staleness hold and the driver's
# watchdog for that (both stay tested at their defaults: tests/test_franka_driver.py); a real
# cell keeps the defaults (50 ms, 150 ms).
FRANKY_STALE_MS = 500.0
FRANKY_WATCHDOG_MS = 1000.0


def franky_sim_daemon_config(engine: str, model: str | None = None) -> str:
    """The daemon's config for franky-sim's FR3: robot_model fr3, and the shipped estimator
    values (calibrated on the simulated Panda: the FR3 has its kinematics) stated for the FR3
    with no joint friction modelled, because the franky-sim world reports tau_J link-side, as
    an FR3's torque sensors measure it, and those do not see the joint friction
    (tatic.sim.robot.franky_world.link_side_torques; docs/franka.md). A real FR3 has its own
    calibration (docs/real-arms.md)."""
    from tatic.estimation import ESTIMATOR_CONFIG

    est = ESTIMATOR_CONFIG.read_text()
    if 'robot = "panda"' not in est:
        raise TaticError("the shipped estimator config no longer states robot = \"panda\"")
    est = est.replace('robot = "panda"', 'robot = "fr3"')
    est += ("friction = { viscous = [0, 0, 0, 0, 0, 0, 0], coulomb = [0, 0, 0, 0, 0, 0, 0], "
            "coulomb_velocity = 0.02 }\n")
    svc = (f'[service]\nrobot_model = "fr3"\nengine = "{engine}"\nstale_ms = '
           f"{FRANKY_STALE_MS}\n" + (f'model = "{model}"\n' if model else "") + "\n")
    return svc + est


def trained_on(model_id: str | None, model: str | None) -> str:
    """The robot the engine that ran was made on: the model card's `robot` (cards written before
    they named it: the simulated Panda); the rule engine's thresholds were fitted on benchmark
    v3's estimated features, the simulated Panda's (tatic.training.rulefit)."""
    if not model_id or model_id.startswith("rule"):
        return "panda"
    from tatic.intent.api import paths

    try:
        card = json.loads(paths(model)[1].read_text())
    except (OSError, ValueError):
        return "unknown"
    robot = card.get("robot")
    return robot if isinstance(robot, str) and robot else "panda"


def default_out(scenario: str | None, seed: int | None, robot: str = "sim") -> str:
    """The report directory of a run: each scenario and seed its own, so that a second run
    does not overwrite the first one's report (`tatic demo` alone keeps tatic-out/demo)."""
    name = "demo" if robot == "sim" else f"demo-{robot}"
    if scenario is not None:
        name += "-" + Path(scenario).stem
    if seed is not None and seed != 0:  # seed 0 is the default run
        name += f"-seed{seed}"
    return str(Path("tatic-out") / name)


class _Robot:
    """The robot side of a demo: `tatic sim` (the simulated Panda, lockstep), or franky-sim's
    FR3 behind the libfranka protocol with `tatic driver franka` driving it (real time), the
    world process playing the person (`tatic sim --franky-sim`)."""

    def __init__(self, kind: str, out_dir: Path, ep: str, ep_rec: str, quiet: bool,
                 say: Any) -> None:
        self.kind = kind
        self.out_dir = out_dir
        self.ep, self.ep_rec = ep, ep_rec
        self.quiet = quiet
        self.say = say
        self.procs: list[tuple[str, subprocess.Popen[str]]] = []
        self.pumps: list[threading.Thread] = []
        self.ready: dict[str, str] = {}
        self.done = threading.Event()

    def _start(self, name: str, args: list[str]) -> subprocess.Popen[str]:
        proc = _spawn(args, self.out_dir / f"{name}.log")

        def on_line(line: str) -> None:
            if line.startswith("READY "):
                self.ready[name] = line.split()[1]
            elif line.startswith("sim: done"):
                self.done.set()

        self.pumps.append(_pump(proc, self.out_dir / f"{name}.log", not self.quiet, name,
                                on_line))
        self.procs.append((name, proc))
        return proc

    def start(self, scenario: str | None, seed: int | None, ignore_commands: bool) -> None:
        extra = (["--scenario", scenario] if scenario else []) + \
            (["--seed", str(seed)] if seed is not None else [])
        if self.kind == "sim":
            args = ["sim", "--connect", self.ep, "--connect", self.ep_rec,
                    "--out", str(self.out_dir)] + extra
            if ignore_commands:
                args += ["--ignore-commands"]
            self.say("tatic demo: daemon up; starting the simulated arm (lockstep) and the "
                     "scenario")
            self._start("sim", args)
            return
        # The world listens where the driver connects: Zenoh peers do not route for each
        # other, and the person must see the driver's state.
        ep_w = endpoint(free_port())
        self.say("tatic demo: daemon up; starting franky-sim's FR3 and the scenario's person")
        world = self._start("sim", ["sim", "--franky-sim", "--connect", self.ep, "--listen",
                                    ep_w, "--out", str(self.out_dir)] + extra)
        # MuJoCo, Pinocchio and franky-sim load slowly on a busy machine.
        deadline = time.monotonic() + 300.0
        while "sim" not in self.ready:
            if world.poll() is not None or time.monotonic() > deadline:
                raise TaticError("franky-sim did not come up within 300 s (see "
                                 f"{self.out_dir / 'sim.log'})")
            time.sleep(0.05)
        ip = self.ready["sim"]
        cfg = self.out_dir / "driver.toml"
        cfg.write_text(f"watchdog_ms = {FRANKY_WATCHDOG_MS}\n")
        self.say(f"tatic demo: franky-sim serves the FR3 on {ip}; starting tatic driver franka")
        self._start("driver", ["driver", "franka", "--robot-ip", ip, "--realtime", "ignore",
                               "--config", str(cfg), "--connect", self.ep,
                               "--connect", self.ep_rec, "--connect", ep_w])

    def wait(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        sim = self.procs[0][1]
        if self.kind == "sim":
            try:
                sim.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                raise TaticError(f"the sim did not finish within {timeout_s:.0f} s") from None
            if sim.returncode != 0:
                raise TaticError(f"the sim failed (code {sim.returncode}); see "
                                 f"{self.out_dir / 'sim.log'}")
            return
        # The world serves the arm until stopped; the scenario is over at `sim: done`.
        while not self.done.wait(0.2):
            for name, p in self.procs:
                if p.poll() is not None:
                    raise TaticError(f"{'franky-sim' if name == 'sim' else 'the driver'} "
                                     f"exited (code {p.returncode}) before the scenario was "
                                     f"over; see {self.out_dir / (name + '.log')}")
            if time.monotonic() > deadline:
                raise TaticError(f"the scenario on franky-sim did not finish within "
                                 f"{timeout_s:.0f} s")

    def stop(self) -> None:
        # The driver first (it brings the arm to rest on the still running franky-sim), then
        # the world.
        for name, p in reversed(self.procs):
            code = _stop(p)
            if name == "driver" and code not in (0, None) and self.kind == "franky-sim":
                print(f"tatic demo: the driver exited with code {code} (see "
                      f"{self.out_dir / 'driver.log'})", file=sys.stderr, flush=True)
        for t in self.pumps:
            t.join(timeout=2.0)


def demo(scenario: str | None, seed: int | None, out: str, quiet: bool = False,
         ignore_commands: bool = False, engine: str = "model", model: str | None = None,
         sim_timeout_s: float = 400.0, video: bool = False, robot: str = "sim",
         config: str | None = None) -> int:
    """`config`: a daemon TOML config for the daemon (over the shipped defaults, as `tatic
    daemon --config`), e.g. a `[revise]` table to try in the closed loop."""
    t0 = time.monotonic()
    from tatic.extras import require

    if robot not in ROBOTS:
        raise TaticError(f"--robot must be one of {', '.join(ROBOTS)}")
    require("demo", "mujoco", "matplotlib")  # the sim process and the report
    if robot == "franky-sim":
        require("demo --robot franky-sim", "franky", "franky_sim")
        if ignore_commands:
            raise TaticError("--ignore-commands is a `tatic sim` control run; the driver "
                             "always executes the daemon's commands")
        if video:
            raise TaticError("--video re-renders tatic sim's Panda scene; not with --robot "
                             "franky-sim")
        if config is not None:
            raise TaticError("--config: with --robot franky-sim the demo writes the daemon's "
                             "config itself (robot_model fr3); not both")
    if config is not None:
        from tatic.daemon.config import load_config

        load_config(config)  # a bad config is one line here, not a daemon that never comes up
    if scenario is not None:
        _check_scenario(scenario)
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in ("events.jsonl", "contact.jsonl", "summary.json", "status.json", "demo.mcap",
                 "video.webp", "sim.json", "sim_log.npz"):
        (out_dir / name).unlink(missing_ok=True)
    ep = endpoint(free_port())
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, flush=True))
    say(f"tatic demo: daemon and {'sim' if robot == 'sim' else 'franky-sim'} on {ep} "
        f"(loopback), report in {out_dir}/")
    dargs = ["daemon", "--listen", ep, "--engine", engine] + (["--model", model] if model else [])
    if robot == "franky-sim":
        dcfg = out_dir / "daemon.toml"
        dcfg.write_text(franky_sim_daemon_config(engine, model))
        dargs += ["--config", str(dcfg)]
    elif config is not None:
        dargs += ["--config", str(Path(config).resolve())]
    daemon = _spawn(dargs, out_dir / "daemon.log")
    pumps = [_pump(daemon, out_dir / "daemon.log", not quiet, "daemon")]
    events: list[bytes] = []
    contacts: list[bytes] = []
    # The demo's own peer also listens, and the robot side connects to it as well as to the
    # daemon: Zenoh peers do not route for each other, and the recording needs the state.
    ep_rec = endpoint(free_port())
    z = open_session(listen=[ep_rec], connect=[ep])
    side = _Robot(robot, out_dir, ep, ep_rec, quiet, say)
    recorder = None
    try:
        prefix = "tatic/arm0"
        # Everything under the prefix goes to demo.mcap too (`tatic replay` reproduces it).
        from tatic.record.recorder import Recorder

        recorder = Recorder(z, prefix, out_dir / "demo.mcap", status_period_s=0.0,
                            metadata={"engine": engine, "model": model or "",
                                      "source": "tatic demo", "robot": robot})
        subs = [z.declare_subscriber(f"{prefix}/intent",
                                     lambda s: events.append(s.payload.to_bytes())),
                z.declare_subscriber(f"{prefix}/contact",
                                     lambda s: contacts.append(s.payload.to_bytes()))]
        deadline = time.monotonic() + 120.0
        while not list(z.liveliness().get(f"{prefix}/alive/daemon")):
            if daemon.poll() is not None:
                pumps[0].join(timeout=2.0)  # its last lines are in the log now
                raise TaticError(_daemon_error(out_dir / "daemon.log", daemon.returncode))
            if time.monotonic() > deadline:
                raise TaticError("the daemon did not come up within 120 s")
            time.sleep(0.2)
        side.start(scenario, seed, ignore_commands)
        side.wait(sim_timeout_s)
        time.sleep(0.3)  # the last events in flight
        status: dict[str, Any] = {}
        status = recorder.poll_status(timeout=5.0) or {}
        (out_dir / "status.json").write_text(json.dumps(status, indent=1))
        for s in subs:
            s.undeclare()
    finally:
        if recorder is not None:
            recorder.close()
        z.close()
        side.stop()
        code = _stop(daemon)
        for p in pumps:
            p.join(timeout=2.0)
    (out_dir / "events.jsonl").write_bytes(b"".join(e + b"\n" for e in events))
    (out_dir / "contact.jsonl").write_bytes(b"".join(c + b"\n" for c in contacts))
    if video:
        _video(out_dir, say)
    from tatic.daemon.report import build, detail_text

    extra: dict[str, Any] = {"wall_s": round(time.monotonic() - t0, 1),
                             "daemon_exit_code": code}
    if robot == "franky-sim":
        made_on = trained_on(status.get("model_id"), model)
        extra["robot"] = {"run": "fr3", "arm": "franky-sim, driven by tatic driver franka",
                          "engine_made_on": made_on, "same_robot": made_on == "fr3"}
    summary = build(out_dir, extra)
    say(f"tatic demo: success_rate {summary['success_rate']:.2f} over "
        f"{len(summary['corrections'])} corrections (engine {summary['model_id']}); "
        f"{summary['wall_s']:.0f} s wall; open {out_dir / 'index.html'}")
    rb = summary.get("robot") or {}
    if rb and not rb.get("same_robot"):
        say(f"tatic demo: robot FR3 (franky-sim), not the {rb['engine_made_on']} the engine "
            f"was made on: commit accuracy {summary['commit_accuracy']:.2f} on the FR3")
    degraded = (summary.get("daemon") or {}).get("degraded") or []
    if degraded:
        say(f"tatic demo: the daemon ran DEGRADED: {'; '.join(degraded)}")
    for r in summary["corrections"]:
        x = r.get("explain") or {}
        miss = "" if x.get("miss") is None else f"  [miss from {x['miss']}: {x.get('why')}]"
        say(f"  {r['intended']:>6} -> {r['committed'] or '-':>6}  adapted={r['adapted']}  "
            + detail_text(r) + miss)
    return 0
