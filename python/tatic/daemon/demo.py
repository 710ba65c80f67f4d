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


def _pump(proc: subprocess.Popen[str], log: Path, echo: bool, prefix: str) -> threading.Thread:
    def run() -> None:
        assert proc.stdout is not None
        with log.open("w") as fh:
            for line in proc.stdout:
                fh.write(line)
                fh.flush()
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


def default_out(scenario: str | None, seed: int | None) -> str:
    """The report directory of a run: each scenario and seed its own, so that a second run
    does not overwrite the first one's report (`tatic demo` alone keeps tatic-out/demo)."""
    name = "demo"
    if scenario is not None:
        name += "-" + Path(scenario).stem
    if seed is not None and seed != 0:  # seed 0 is the default run
        name += f"-seed{seed}"
    return str(Path("tatic-out") / name)


def demo(scenario: str | None, seed: int | None, out: str, quiet: bool = False,
         ignore_commands: bool = False, engine: str = "rule", model: str | None = None,
         sim_timeout_s: float = 400.0, video: bool = False) -> int:
    t0 = time.monotonic()
    from tatic.extras import require

    require("demo", "mujoco", "matplotlib")  # the sim process and the report
    if scenario is not None:
        _check_scenario(scenario)
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in ("events.jsonl", "contact.jsonl", "summary.json", "status.json", "demo.mcap",
                 "video.webp"):
        (out_dir / name).unlink(missing_ok=True)
    ep = endpoint(free_port())
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, flush=True))
    say(f"tatic demo: daemon and sim on {ep} (loopback), report in {out_dir}/")
    dargs = ["daemon", "--listen", ep, "--engine", engine] + (["--model", model] if model else [])
    daemon = _spawn(dargs, out_dir / "daemon.log")
    pumps = [_pump(daemon, out_dir / "daemon.log", not quiet, "daemon")]
    events: list[bytes] = []
    contacts: list[bytes] = []
    # The demo's own peer also listens, and the sim connects to it as well as to the daemon:
    # Zenoh peers do not route for each other, and the recording needs the sim's state.
    ep_rec = endpoint(free_port())
    z = open_session(listen=[ep_rec], connect=[ep])
    sim = None
    recorder = None
    try:
        prefix = "tatic/arm0"
        # Everything under the prefix goes to demo.mcap too (`tatic replay` reproduces it).
        from tatic.record.recorder import Recorder

        recorder = Recorder(z, prefix, out_dir / "demo.mcap", status_period_s=0.0,
                            metadata={"engine": engine, "model": model or "",
                                      "source": "tatic demo"})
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
        args = ["sim", "--connect", ep, "--connect", ep_rec, "--out", str(out_dir)]
        if scenario:
            args += ["--scenario", scenario]
        if seed is not None:
            args += ["--seed", str(seed)]
        if ignore_commands:
            args += ["--ignore-commands"]
        say("tatic demo: daemon up; starting the simulated arm (lockstep) and the scenario")
        sim = _spawn(args, out_dir / "sim.log")
        pumps.append(_pump(sim, out_dir / "sim.log", not quiet, "sim"))
        try:
            sim.wait(timeout=sim_timeout_s)
        except subprocess.TimeoutExpired:
            _stop(sim)
            raise TaticError(f"the sim did not finish within {sim_timeout_s:.0f} s") from None
        if sim.returncode != 0:
            raise TaticError(f"the sim failed (code {sim.returncode}); see "
                             f"{out_dir / 'sim.log'}")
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
        if sim is not None:
            _stop(sim)
        code = _stop(daemon)
        for p in pumps:
            p.join(timeout=2.0)
    (out_dir / "events.jsonl").write_bytes(b"".join(e + b"\n" for e in events))
    (out_dir / "contact.jsonl").write_bytes(b"".join(c + b"\n" for c in contacts))
    if video:
        _video(out_dir, say)
    from tatic.daemon.report import build, detail_text

    summary = build(out_dir, {"wall_s": round(time.monotonic() - t0, 1),
                              "daemon_exit_code": code})
    say(f"tatic demo: success_rate {summary['success_rate']:.2f} over "
        f"{len(summary['corrections'])} corrections (engine {summary['model_id']}); "
        f"{summary['wall_s']:.0f} s wall; open {out_dir / 'index.html'}")
    degraded = (summary.get("daemon") or {}).get("degraded") or []
    if degraded:
        say(f"tatic demo: the daemon ran DEGRADED: {'; '.join(degraded)}")
    for r in summary["corrections"]:
        x = r.get("explain") or {}
        miss = "" if x.get("miss") is None else f"  [miss from {x['miss']}: {x.get('why')}]"
        say(f"  {r['intended']:>6} -> {r['committed'] or '-':>6}  adapted={r['adapted']}  "
            + detail_text(r) + miss)
    return 0
