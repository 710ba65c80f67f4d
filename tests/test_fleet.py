"""A cell through one router: 4 `tatic daemon`s, one robot prefix each, and their robots, all
connected to one Zenoh router process (`python -m tatic.daemon.router`) on loopback rather
than peer to peer. Lockstep records from minimal wire robots (not 4 MuJoCo processes: the
machine has 2 cores). Each daemon serves its own prefix only, through the router."""

from __future__ import annotations

import json
import subprocess
import sys
import time

from wire_robot import Robot, wait_alive

from tatic.protocol.net import endpoint, free_port
from tatic.sim.robot.scenario import load_scenario

N = 4


def test_four_daemons_through_one_router(tmp_path) -> None:
    ep = endpoint(free_port())
    cfg = tmp_path / "client.toml"  # every process is a client of the router
    cfg.write_text('[network]\nmode = "client"\n')
    router = subprocess.Popen([sys.executable, "-m", "tatic.daemon.router", "--listen", ep],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    daemons: list[subprocess.Popen] = []
    robots: list[Robot] = []
    try:
        assert "tatic router: listening" in router.stdout.readline()
        for k in range(N):  # daemons connect to the router only: no listen endpoint
            p = subprocess.Popen([sys.executable, "-m", "tatic", "daemon", "--connect", ep,
                                  "--robot", f"arm{k}", "--engine", "rule", "--config",
                                  str(cfg)],
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            daemons.append(p)
        for k, p in enumerate(daemons):
            assert f"tatic/arm{k}" in p.stdout.readline()
        task = json.dumps(load_scenario().task_message())
        for k in range(N):
            r = Robot(ep, prefix=f"tatic/arm{k}", mode="client")
            robots.append(r)
            wait_alive(r)
            r.z.put(f"{r.prefix}/task", task)
        for k, r in enumerate(robots):
            deadline = time.monotonic() + 20
            while not r.status()["task"]:
                assert time.monotonic() < deadline, f"arm{k} never took its task"
                time.sleep(0.1)
        for _ in range(3):  # interleaved: every robot's records acknowledged by its daemon
            for r in robots:
                r.send(r.records(20 * (1 + robots.index(r))))
        for k, r in enumerate(robots):
            st = r.status()
            assert st["robot"] == f"arm{k}" and st["counters"]["processed"] == 3 * 20 * (k + 1)
            assert st["counters"]["queue_drops"] == 0 and st["health"] != "failed"
            assert r.wait(lambda c, k=k: c["kind"] == "path" and c["robot"] == f"arm{k}")
            assert all(c["robot"] == f"arm{k}" for c in r.cmds)  # no cross-talk
    finally:
        for r in robots:
            r.z.close()
        for p in (*daemons, router):
            p.terminate()
        for p in (*daemons, router):
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
