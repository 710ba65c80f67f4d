"""Dataset episodes in which the robot reacts as deployed (`[reaction] robot = "daemon"`).

Benchmark v3's recordings keep the nominal reference whatever the person does, so no
training episode shows a robot that slowed, held, gave way or changed goal because of the
push, nor a person correcting a robot that read them wrong. Here each episode of a split is
instead a closed-loop run, in this process, of `tatic sim`'s arm against the daemon's own
code (`tatic.sim.robot.inprocess`): the layout and the planner state are the split's, the
correction is the episode's (operator, context, person of the split's cast, Switch target),
and everything else happens as in deployment. The daemon's engine (the rule engine or a
model: `[reaction] engine`) sees only what the robot measures; the label never reaches it,
so `v_ref`, the hold flag and a replanned goal carry what the engine decided, not the truth.
The person (`tatic.sim.person`, the same module as the open-loop episodes) lets go when the
arm did what they meant and pushes on when it did not (`[human.react]`).

What is recorded: the measured signals, the executed reference (after adaptation), the
person's force, point and link per sample, the labels, and the robot's reaction (the speed
scale, the hold flag, the commands and the daemon's intent events, the engine's model id),
in the episode format of docs/dataset.md plus a `robot` group. The reader's features come
from the same pipeline as for any episode (`tatic.pipeline.episode.read_recording`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.daemon.service import Daemon
from tatic.errors import TaticError
from tatic.features.segment import ONSET, RELEASE
from tatic.intent.decision import COMMIT
from tatic.sim.config import OPERATORS, GeneratorConfig
from tatic.sim.layout import Layout
from tatic.sim.person import Person
from tatic.sim.robot.process import RobotProcess
from tatic.sim.scene import Scene

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Dropped:
    """An episode that could not be run as a closed loop, and why."""

    why: str


@dataclass
class ReactingRun:
    """One closed-loop episode as it ran."""

    records: NDArray[Any]  # tatic.state/1 records as sent (measured q, qd, tau; x_ref, ...)
    points: Array  # (N,3) the person's hand on the arm, world (NaN untouched)
    rows: Array  # the robot process's log rows (LOG_COLUMNS)
    columns: list[str]
    correction: dict[str, Any]  # the person's log of the episode's correction
    recoveries: list[dict[str, Any]]
    commands: list[dict[str, Any]]
    events: list[dict[str, Any]]
    model_id: str
    injected: str = ""  # the operator of an injected wrong reaction, "" when none
    late_s: float = 0.0  # an injected late reaction's delay (s), 0 when none


def daemon_config(cfg: GeneratorConfig) -> Any:
    from tatic.daemon.config import load_config

    rc = cfg.reaction
    svc: dict[str, Any] = {"engine": rc.engine}
    if rc.model:
        svc["model"] = rc.model
    return load_config(rc.daemon_config or None, {"service": svc})


def scenario_for(cfg: GeneratorConfig, spec: Any, lay: Layout, person: int,
                 rng: np.random.Generator) -> Any:
    """The episode as a `tatic sim` scenario: the layout's task, one correction."""
    from tatic.sim.robot.scenario import Correction, Scenario, ScenarioMeta

    rc = cfg.reaction
    task = lay.task.to_dict()
    names = [c["name"] for c in task["components"]]
    band = rc.onset_late if spec.late == 1 else rc.onset_early
    target = ""
    if spec.operator == "switch":
        target = names[int(lay.candidates[spec.target if spec.target >= 0 else 0])]
    corr = Correction(operator=spec.operator, after_arrivals=0,
                      at_sigma=float(rng.uniform(*band)), target=target)
    meta = ScenarioMeta(name=spec.name, person=person, max_time_s=rc.max_time_s,
                        tail_s=rc.tail_s)
    return Scenario(scenario=meta, task=task, correction=(corr,))


class _EpisodeRobot(RobotProcess):
    """Ends as a recorded episode does: once the person is done and the arm has come to rest,
    or `after_release_s` after the push was let go (a Stop read as something else leaves a
    person waiting for a stop that never comes, not a recording)."""

    def finished(self) -> bool:
        t = self.k * self.dt
        a = self.human.act
        off = a.log.get("t_off") if a is not None and not a.log.get("recovery") else None
        if off is None and self.human.log:
            off = self.human.log[0].get("t_off")
        if off is not None and t >= off + self.gcfg.reaction.after_release_s:
            return True
        return super().finished()


class _LatePipeline:
    """The daemon's pipeline, whose commit reaches the daemon `delay` semantic steps after
    the commit rule made it (or at the release, if that comes first): an injected late
    reaction. Everything else is the pipeline's own."""

    def __init__(self, pipe: Any, delay: int) -> None:
        self._pipe = pipe
        self._delay = delay
        self._held: Any = None
        self._wait = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self._pipe, name)

    def semantic(self, inp: Any, ctx: Any) -> Any:
        st = self._pipe.semantic(inp, ctx)
        if st.event == ONSET:
            self._held = None
        if st.decision is not None and st.decision.kind == COMMIT and self._held is None:
            self._held, self._wait = st.decision, self._delay
            return replace(st, decision=None)
        if self._held is not None:
            self._wait -= 1
            if self._wait <= 0 or st.event == RELEASE:
                st, self._held = replace(st, decision=self._held), None
        return st


class _InjectingDaemon(Daemon):
    """The daemon, whose commits are replaced by `injected` when one is drawn: an injected
    wrong reaction (the fault is the generator's; the engine never sees it); and acted on
    late when a delay is drawn (`late`)."""

    injected: str = ""
    late_s: float = 0.0

    def delay(self, late_s: float) -> None:
        self.late_s = late_s
        self.pipe = _LatePipeline(self.pipe, max(1, round(late_s / (self.stride / 1000.0))))

    def _decide(self, d: Any, out: Any, fs: Any, rec: Any, ep: Any, contact: Any,
                lat: float) -> None:
        if self.injected and d.kind == COMMIT:
            d = replace(d, operator=OPERATORS.index(self.injected))
        super()._decide(d, out, fs, rec, ep, contact, lat)


def run_episode(cfg: GeneratorConfig, scene: Scene, cast: list[Person], spec: Any,
                lay: Layout, daemon_cfg: Any, seed: int, person: int,
                rng: np.random.Generator) -> ReactingRun | Dropped:
    """One closed-loop episode, or Dropped(why): the person never made the correction, or
    `tatic sim` cannot start on the layout."""
    from tatic.sim.robot.process import LOG_COLUMNS, SimConfig

    sc = scenario_for(cfg, spec, lay, person, rng)
    daemon = _InjectingDaemon(daemon_cfg)
    # Drawn for every episode (so the other draws do not depend on the rate).
    u, pick = float(rng.uniform()), int(rng.integers(len(OPERATORS) - 1))
    if u < cfg.reaction.wrong_rate:
        daemon.injected = [o for o in OPERATORS if o != spec.operator][pick]
    # Late reactions from a stream of their own: every other draw is the same at any rate.
    late = np.random.default_rng([seed, 0x1A7E])
    u_late, late_s = float(late.uniform()), float(late.uniform(*cfg.reaction.late_s))
    if u_late < cfg.reaction.late_rate:
        daemon.delay(late_s)
    events: list[bytes] = []
    daemon.outlet = lambda key, payload: events.append(payload) if key == "intent" else None
    try:
        proc = _EpisodeRobot(SimConfig(seed=seed, mode="lockstep"), sc, None, progress=False,
                             generator=cfg, scene=scene, cast=cast)
    except TaticError as exc:
        # `tatic sim` starts hovering above the current component at its own height; on a
        # few layouts drawn for the recorded split that pose is out of the arm's reach.
        return Dropped(f"tatic sim cannot start on this layout ({exc})")
    proc.keep_records = True
    try:
        summary = proc.run_in_process(daemon)
    finally:
        daemon.stop()
    corr = [c for c in summary["corrections"] if not c.get("recovery")]
    a = proc.human.act
    if not corr and a is not None and not a.log.get("recovery"):
        corr = [a.log]  # released, still waiting (a Stop's resume taps) at the cut
    if not corr or "t_off" not in corr[0]:
        return Dropped("the correction was never made (a Yield whose arm never skirted O_hw "
                       "before max_time_s)")
    return ReactingRun(records=np.concatenate(proc.records), points=np.asarray(proc.points),
                       rows=np.asarray(proc.rows), columns=list(LOG_COLUMNS),
                       correction=corr[0], recoveries=summary["recoveries"],
                       commands=summary["commands"],
                       events=[_stable(json.loads(e)) for e in events],
                       model_id=str(daemon.engine.model_id), injected=daemon.injected,
                       late_s=daemon.late_s)


def _stable(ev: dict[str, Any]) -> dict[str, Any]:
    """An intent event without what differs from run to run (the wall-clock latency, the
    daemon's random stream id), so that an episode file is the same for the same seed."""
    return {k: v for k, v in ev.items() if k not in ("latency_ms", "stream")}


def _decisions(events: list[dict[str, Any]]) -> tuple[str, str, float, float]:
    """(committed operator, final operator, commit stamp, final stamp); "" / NaN if none."""
    com = [e for e in events if e.get("phase") == "commit"]
    if not com:
        return "", "", float("nan"), float("nan")
    rev = [e for e in events if e.get("phase") == "revise" and e["stamp"] >= com[0]["stamp"]]
    last = rev[-1] if rev else com[0]
    return com[0]["operator"], last["operator"], float(com[0]["stamp"]), float(last["stamp"])


def write_episode(path: Path, cfg: GeneratorConfig, spec: Any, lay: Layout, run: ReactingRun,
                  scene: Scene) -> dict[str, Any]:
    from tatic.features import canonical
    from tatic.planner import Task, plan
    from tatic.protocol import wire
    from tatic.record.h5writer import SCHEMA, DeterministicWriter
    from tatic.sim.robot_files import ARM_LINKS

    rec = run.records
    n = rec.shape[0]
    dt = cfg.robot.timestep
    stride = cfg.dataset.semantic_stride
    col = {c: i for i, c in enumerate(run.columns)}
    rows = run.rows
    force = rows[:, [col["force_x"], col["force_y"], col["force_z"]]]
    link_col = rows[:, col["human_link"]].astype(int)
    corr = run.correction
    op = corr["operator"]
    op_index = OPERATORS.index(op)
    k_on = int(round(corr["t_on"] / dt))
    k_off = min(int(round(corr["t_off"] / dt)), n)
    link = int(corr["link"])
    v_ref = rec["v_ref"].astype(float)
    frames = canonical.frames(v_ref[::stride])
    committed, final, t_commit, t_final = _decisions(run.events)
    from tatic.sim.dataset import query_labels
    from tatic.sim.human import project_on_segment

    p_local = np.asarray(corr["point_local"], float)
    s_on, gap = project_on_segment(scene.files.segments[ARM_LINKS[link]], p_local)
    # The planner state the daemon's mission planned its first segment with (the same call,
    # on the same task, from the same hand position), what the reader's context must be.
    st = plan(Task.from_json(lay.task.to_dict()), cfg.planner.params(),
              hand=rec["x_ref"][0].astype(float))
    w = DeterministicWriter(path, cfg.dataset.compression)
    try:
        w.attrs("", {
            "schema": SCHEMA, "name": spec.name, "split": spec.split,
            "trajectory": spec.trajectory, "episode": spec.episode, "dt": dt, "samples": n,
            "seed": cfg.dataset.seed, "operator": op, "operator_index": op_index,
            "person": int(corr["person"]), "link_names": json.dumps(list(ARM_LINKS)),
            "operators": json.dumps(list(OPERATORS)), "robot_reacts": "daemon",
        })
        w.array("", "t", rec["stamp"].astype(float))
        w.array("signals", "q", rec["q"].astype(float), {"unit": "rad"})
        w.array("signals", "qd", rec["qd"].astype(float), {"unit": "rad/s"})
        w.array("signals", "tau_meas", rec["tau"].astype(float), {"unit": "N m"})
        # The reference as executed: after the daemon's adaptation (speed, hold, detours,
        # a replanned goal): what a deployed robot's own reference is.
        w.array("reference", "sigma", rec["sigma"].astype(np.float32))
        w.array("reference", "x_ref", rec["x_ref"].astype(np.float32), {"unit": "m"})
        w.array("reference", "v_ref", v_ref.astype(np.float32), {"unit": "m/s"})
        w.array("reference", "segment", rec["segment"].astype(np.int16))
        moving = np.flatnonzero(np.linalg.norm(v_ref, axis=1) > 1e-4)
        w.attrs("reference", {"motion_start": int(moving[0]) if moving.size else 0,
                              "motion_end": int(moving[-1]) if moving.size else 0,
                              "adapted": 1})
        w.array("ee", "pos", rec["p_ee"].astype(np.float32), {"unit": "m"})
        w.array("ee", "quat", rec["quat_ee"].astype(np.float32), {"convention": "w x y z"})

        contact = np.zeros(n, np.uint8)
        contact[k_on:k_off] = 1
        op_active = np.full(n, -1, np.int8)
        op_active[k_on:k_off] = op_index
        link_arr = np.where(link_col >= 0, link_col, -1).astype(np.int8)
        link_arr[k_on:k_off] = link  # the whole push, its zero-force first sample included
        taps = ((link_col >= 0) & (contact == 0)).astype(np.uint8)
        hold = (rec["flags"] & wire.FLAG_HOLD).astype(bool)  # the robot held
        fnorm = np.linalg.norm(force, axis=1)
        idx = (np.arange(n) // stride).clip(max=frames.shape[0] - 1)
        f_can = np.einsum("nji,nj->ni", frames[idx], force)
        w.array("truth", "contact", contact)
        w.array("truth", "op_active", op_active)
        w.array("truth", "taps", taps)
        w.array("truth", "hold", hold.astype(np.uint8))
        w.array("truth", "force_active", (fnorm > 0.5).astype(np.uint8))
        w.array("truth", "link", link_arr)
        w.array("truth", "point", run.points.astype(np.float32), {"unit": "m",
                                                                  "frame": "world"})
        w.array("truth", "force", force.astype(np.float32), {"unit": "N", "frame": "world"})
        w.array("truth", "force_canonical", f_can.astype(np.float32),
                {"unit": "N", "frame": "canonical E[t]"})
        w.array("truth", "point_local", p_local, {"frame": "contact link"})
        d_world = np.asarray(corr["direction"], float)
        e_on = frames[min(k_on // stride, frames.shape[0] - 1)]
        w.array("truth", "direction", d_world, {"frame": "world"})
        w.array("truth", "direction_canonical", e_on.T @ d_world)
        w.array("truth", "frame_onset", e_on)
        w.attrs("truth", {
            "operator": op, "operator_index": op_index, "person": int(corr["person"]),
            "link": link, "link_name": ARM_LINKS[link], "s": s_on, "capsule_gap": gap,
            "onset": k_on, "offset": k_off, "duration": (k_off - k_on) * dt,
            "magnitude": _nan(corr.get("magnitude")),
            "safety_margin": _nan(corr.get("safety_margin")),
            "speed_scale": _nan(corr.get("speed_scale")),
            "target": spec.target if op == "switch" else -1,
            "peak_force": float(corr["peak_force"]),
            "insisted": int("insisted_at" in corr),
            "released_because": str(corr.get("released_because", "")),
            "near_hw": int(bool(corr.get("near_hw"))),
            "context_near": spec.near, "context_late": spec.late,
        })
        w.array("canonical", "E", frames)
        w.array("canonical", "index", np.arange(frames.shape[0]) * stride)

        w.array("layout", "components", lay.components)
        w.array("layout", "component_yaw", lay.component_yaw)
        w.array("layout", "goals", st.goals)
        w.array("layout", "target", lay.target)
        w.array("layout", "hw_centre", lay.hw_centre)
        w.array("layout", "hw_pole", lay.hw_pole)
        w.array("layout", "translation", lay.translation)
        w.attrs("layout", {"names": json.dumps(list(lay.names)), "start": lay.start,
                           "candidates": [int(c) for c in st.candidates],
                           "committed": int(st.preferred), "kind": lay.kind,
                           "hw_radius": lay.hw_radius, "yaw": lay.yaw})
        w.array("planner", "q", query_labels(cfg, st, n))
        w.attrs("planner", {"admissible": [int(a) for a in st.admissible],
                            "costs": [float(c) for c in st.costs],
                            "pi": [float(p) for p in st.pi], "ambiguity": st.ambiguity,
                            "query": st.query_raw, "preferred": st.preferred,
                            "kind": lay.kind, "task": lay.task.to_json()})
        # What the robot did, and what drove it.
        w.array("robot", "speed", rec["speed"].astype(np.float32))
        w.array("robot", "hold", hold.astype(np.uint8))
        w.attrs("robot", {
            "engine": cfg.reaction.engine, "model_id": run.model_id,
            "injected": run.injected, "late_s": run.late_s,
            "committed": committed, "final": final,
            "commit_stamp": t_commit, "final_stamp": t_final,
            "commands": json.dumps(run.commands), "events": json.dumps(run.events),
            "recoveries": json.dumps(run.recoveries),
        })
        w.attrs("sim", {"mismatch": json.dumps(scene.mismatch)})
        w.close()
    except BaseException:
        w.abort()
        raise
    return {"name": spec.name, "operator": op, "person": int(corr["person"]), "link": link,
            "duration": (k_off - k_on) * dt, "samples": n, "bytes": path.stat().st_size,
            "query": st.query_raw, "committed": committed, "final": final}


def _nan(v: Any) -> float:
    return float("nan") if v is None else float(v)
