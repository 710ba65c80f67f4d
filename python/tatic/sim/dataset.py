"""`tatic dataset generate`: the ID, OOD and new-persons splits, seeded per trajectory and episode.

Every episode's randomness comes from SeedSequence([seed, split, trajectory, episode]), so an
episode is the same whichever worker, shard or machine makes it. Work is handed out one
trajectory at a time (its layout and IK are shared by its episodes).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic import monitor
from tatic.errors import TaticError
from tatic.record.h5writer import SCHEMA, DeterministicWriter
from tatic.sim.config import OPERATORS, GeneratorConfig, config_to_dict
from tatic.sim.episode import measure, simulate
from tatic.sim.human import Context, Human, HumanPlan, canonical_frames
from tatic.sim.layout import Layout, place_operation_space, sample_layout
from tatic.sim.robot_files import ARM_LINKS
from tatic.sim.scene import Scene, build_scene
from tatic.sim.trajectory import Reference, plan_reference

MANIFEST_SCHEMA = "tatic.dataset/1"
SPLIT_CODE = {"id": 1, "ood": 2, "persons": 3, "train": 4}
SPLITS = tuple(SPLIT_CODE)


def _rng(*key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(k) for k in key]))


@dataclass(frozen=True)
class EpisodeSpec:
    split: str
    trajectory: int
    episode: int
    operator: str
    target: int = -1  # Switch: the candidate the person will pick (balanced per split)
    near: int = -1  # v3 context: 1 near O_hw, 0 far; -1: v2 (the operator's own near_hw)
    late: int = -1  # v3 context: 1 late, 0 early in the onset range

    @property
    def name(self) -> str:
        return f"{self.split}_t{self.trajectory:03d}_e{self.episode}"

    @property
    def file(self) -> str:
        return f"episodes/{self.name}.h5"


def parse_shard(text: str | None) -> tuple[int, int]:
    if not text:
        return 0, 1
    try:
        i_s, n_s = text.split("/")
        i, n = int(i_s), int(n_s)
    except ValueError:
        raise TaticError(f"--shard must look like I/N (e.g. 0/4), got '{text}'") from None
    if n < 1 or not 0 <= i < n:
        raise TaticError(f"--shard I/N needs 0 <= I < N, got '{text}'")
    return i, n


def n_trajectories(cfg: GeneratorConfig, split: str) -> int:
    d = cfg.dataset
    return {"id": d.id_trajectories, "ood": d.ood_trajectories,
            "persons": d.persons_trajectories, "train": d.train_trajectories}[split]


def _check_split(split: str) -> None:
    if split not in SPLIT_CODE:
        raise TaticError(f"unknown split '{split}' (use {', '.join(SPLITS)})")


def trajectory_kinds(cfg: GeneratorConfig, split: str) -> list[str]:
    """The planner state each trajectory's layout is drawn for: exactly
    round(ambiguous_fraction * T) ambiguous ones, the rest split between one candidate blocked
    and a clear preference; which trajectory gets which is a seeded permutation."""
    _check_split(split)
    nt = n_trajectories(cfg, split)
    n_amb = round(cfg.layout.ambiguous_fraction * nt)
    n_single = round(cfg.layout.single_fraction * (nt - n_amb))
    kinds = ["ambiguous"] * n_amb + ["single"] * n_single + ["clear"] * (nt - n_amb - n_single)
    perm = _rng(cfg.dataset.seed, SPLIT_CODE[split], 98).permutation(nt)
    return [kinds[int(i)] for i in np.argsort(perm)]


def split_assignment(cfg: GeneratorConfig, split: str) -> list[list[tuple[str, int]]]:
    """(operator, Switch target) for every episode, balanced over the split: each operator gets
    an equal share; Switches only where the planner is ambiguous (a person redirects the robot
    when its next goal is open), the two targets alternating so each gets half; every other
    operator fills the remaining slots, so it also occurs at ambiguous states."""
    kinds = trajectory_kinds(cfg, split)
    nt, e = len(kinds), cfg.dataset.episodes_per_trajectory
    rng = _rng(cfg.dataset.seed, SPLIT_CODE[split], 7)
    total = nt * e
    quota = {op: total // 5 for op in OPERATORS}
    for op in rng.permutation(list(OPERATORS))[: total % 5]:
        quota[str(op)] += 1
    amb = [t for t in range(nt) if kinds[t] == "ambiguous"]
    slots: list[list[tuple[str, int]]] = [[] for _ in range(nt)]
    n_switch = min(quota["switch"], len(amb) * e)
    flip = int(rng.integers(2))
    for i in range(n_switch):
        t = amb[i % len(amb)]
        slots[t].append(("switch", (flip + i // len(amb) + amb.index(t)) % 2))
    others = [op for op in OPERATORS if op != "switch"]
    left = quota["switch"] - n_switch
    deck: list[str] = []
    for op in others:
        deck += [op] * quota[op]
    for i in range(left):
        deck.append(others[i % len(others)])
    deck = [deck[int(i)] for i in rng.permutation(len(deck))]
    k = 0
    for t in range(nt):
        while len(slots[t]) < e:
            slots[t].append((deck[k], -1))
            k += 1
        order = rng.permutation(e)
        slots[t] = [slots[t][int(i)] for i in order]
    return slots


def context_assignment(cfg: GeneratorConfig, split: str) -> list[list[tuple[str, int, int, int]]]:
    """v3: (operator, Switch target, near, late) per episode. The context comes first, as it
    would in a cell: the planner state is the trajectory's, whether the arm skirts O_hw and
    whether it is early or late in the segment are drawn, and only then the operator, from
    the documented P(operator | context) table ([context] in the config)."""
    kinds = trajectory_kinds(cfg, split)
    c = cfg.context
    code = SPLIT_CODE[split]
    out: list[list[tuple[str, int, int, int]]] = []
    for t, kind in enumerate(kinds):
        row = []
        for e in range(cfg.dataset.episodes_per_trajectory):
            rng = _rng(cfg.dataset.seed, code, t, e, 5)
            near = bool(rng.uniform() < c.near)
            late = bool(rng.uniform() < c.late)
            p = np.asarray(c.row(near, kind == "ambiguous", late))
            op = OPERATORS[int(rng.choice(len(OPERATORS), p=p))]
            tgt = int(rng.integers(2)) if op == "switch" else -1
            row.append((op, tgt, int(near), int(late)))
        out.append(row)
    return out


def operators_for_trajectory(cfg: GeneratorConfig, split: str, traj: int) -> list[str]:
    return [op for op, _ in split_assignment(cfg, split)[traj]]


def plan_split(cfg: GeneratorConfig, split: str) -> tuple[list[EpisodeSpec], dict[str, list[int]]]:
    _check_split(split)
    nt = n_trajectories(cfg, split)
    if cfg.context.enabled:
        specs = [EpisodeSpec(split, t, e, op, tgt, near, late)
                 for t, row in enumerate(context_assignment(cfg, split))
                 for e, (op, tgt, near, late) in enumerate(row)]
    else:
        assign = split_assignment(cfg, split)
        specs = [EpisodeSpec(split, t, e, op, tgt) for t in range(nt)
                 for e, (op, tgt) in enumerate(assign[t])]
    if split == "train":
        # The large training split is all training: its trajectories are its own draws from
        # the ID layout distribution, never the ID split's val or test ones.
        parts: dict[str, list[int]] = {"train": list(range(nt)), "val": [], "test": []}
    elif split in ("ood", "persons"):
        parts = {"train": [], "val": [], "test": list(range(nt))}
    else:
        perm = _rng(cfg.dataset.seed, SPLIT_CODE[split], 99).permutation(nt)
        n_tr = round(cfg.dataset.split[0] * nt)
        n_va = round(cfg.dataset.split[1] * nt)
        parts = {"train": sorted(int(x) for x in perm[:n_tr]),
                 "val": sorted(int(x) for x in perm[n_tr:n_tr + n_va]),
                 "test": sorted(int(x) for x in perm[n_tr + n_va:])}
    return specs, parts


# ----------------------------------------------------------------------------- worker side

_WORKER: dict[str, Any] = {}


def _worker_state(cfg: GeneratorConfig, split: str = "id") -> tuple[Scene, Human]:
    # Building the scene costs far more than an episode, so a process keeps it, but only for
    # the config (and cast) it was built from: a second generate() in the same process with
    # another config must not inherit the first one's robot or persons.
    seed, count = cfg.human.person_seed, None
    if split == "persons":
        seed = cfg.human.new_person_seed
    elif split == "train":
        seed, count = cfg.dataset.train_person_seed, cfg.dataset.train_persons
    key = repr(cfg)
    if _WORKER.get("key") != key:
        _WORKER.clear()
        _WORKER.update(key=key, scene=build_scene(cfg))
    if seed not in _WORKER:
        _WORKER[seed] = Human(_WORKER["scene"], cfg.human, cfg.robot.timestep, seed, count)
    return _WORKER["scene"], _WORKER[seed]


def make_trajectory(cfg: GeneratorConfig, scene: Scene, split: str,
                    traj: int) -> tuple[Layout, Reference]:
    rng = _rng(cfg.dataset.seed, SPLIT_CODE[split], traj, 1)
    kind = trajectory_kinds(cfg, split)[traj]
    params = cfg.planner.params()
    last: TaticError | None = None
    for _ in range(50):
        lay = sample_layout(cfg.layout, params, split, kind, rng)
        try:
            ref, path = plan_reference(scene, lay, cfg.trajectory, cfg.robot.timestep, rng)
        except TaticError as exc:  # unreachable draw: redraw, deterministically
            last = exc
            continue
        return place_operation_space(lay, path, cfg.layout, rng), ref
    raise TaticError(f"trajectory {split}/{traj}: no feasible layout ({last})")


def run_episode(cfg: GeneratorConfig, scene: Scene, human: Human, spec: EpisodeSpec,
                lay: Layout, ref: Reference, frames: Any = None
                ) -> tuple[HumanPlan, Any, Any, Any]:
    """One episode; `frames` are the nominal reference's canonical frames if the caller
    already has them (they are shared by a trajectory's episodes)."""
    rng = _rng(cfg.dataset.seed, SPLIT_CODE[spec.split], spec.trajectory, spec.episode, 2)
    stride = cfg.dataset.semantic_stride
    if frames is None:
        frames = canonical_frames(ref, stride)
    ctx = None if spec.near < 0 else Context(bool(spec.near), bool(spec.late),
                                             cfg.context.far_band)
    plan = human.plan(spec.operator, ref, lay, frames, stride, rng,
                      target=spec.target if spec.target >= 0 else None, context=ctx)
    if plan.reference is not None and plan.reference is not ref:
        frames = canonical_frames(plan.reference, stride)  # the held reference (Stop)
    rec = simulate(scene, ref, plan, lay)
    meas = measure(rec, cfg.sensors, cfg.robot.timestep, rng)
    return plan, rec, meas, frames


def query_labels(cfg: GeneratorConfig, st: Any, n: int) -> NDArray[np.int8]:
    """q[t] over an episode of n samples whose planner state `st` is constant."""
    mp = cfg.planner.params().monitor_params()
    return monitor.query_sequence(np.tile(st.admissible, (n, 1)), np.tile(st.costs, (n, 1)), mp)


def _nan(v: float | None) -> float:
    return float("nan") if v is None else float(v)


def write_episode(path: Path, cfg: GeneratorConfig, spec: EpisodeSpec, lay: Layout,
                  plan: HumanPlan, rec: Any, meas: Any, frames: np.ndarray,
                  scene: Scene) -> dict[str, Any]:
    ref = plan.reference
    assert ref is not None
    n = ref.t.size
    dt = cfg.robot.timestep
    st = lay.state
    compact = spec.split == "train" and cfg.dataset.train_compact

    def digits(d: int) -> int | None:
        # The compact training split keeps a fixed number of decimals, far below the noise of
        # each signal (encoder 6e-6 rad; torque noise >= 0.04 N m), not the raw float bits.
        return d if compact else None
    w = DeterministicWriter(path, max(cfg.dataset.compression, 6) if compact
                            else cfg.dataset.compression, compact=compact)
    try:
        w.attrs("", {
            "schema": SCHEMA, "name": spec.name, "split": spec.split,
            "trajectory": spec.trajectory, "episode": spec.episode, "dt": dt, "samples": n,
            "seed": cfg.dataset.seed, "operator": plan.operator, "operator_index": plan.op_index,
            "person": plan.person, "link_names": json.dumps(list(ARM_LINKS)),
            "operators": json.dumps(list(OPERATORS)),
        })
        w.array("", "t", ref.t)
        w.array("signals", "q", meas.q, {"unit": "rad"}, digits(5))
        w.array("signals", "qd", meas.qd, {"unit": "rad/s"}, digits(4))
        w.array("signals", "tau_meas", meas.tau, {"unit": "N m"}, digits(2))
        w.array("reference", "sigma", ref.sigma.astype(np.float32), digits=digits(5))
        w.array("reference", "x_ref", ref.x_ref.astype(np.float32), {"unit": "m"}, digits(5))
        w.array("reference", "quat_ref", ref.quat_ref.astype(np.float32),
                {"convention": "w x y z"}, digits(5))
        w.array("reference", "v_ref", ref.v_ref.astype(np.float32), {"unit": "m/s"}, digits(5))
        if not compact:  # the joint-space reference: the compact split keeps x_ref only
            w.array("reference", "q_ref", ref.q_ref.astype(np.float32))
            w.array("reference", "qd_ref", ref.qd_ref.astype(np.float32))
        w.attrs("reference", {"motion_start": ref.motion[0], "motion_end": ref.motion[1],
                              "path_length": ref.length})
        w.array("ee", "pos", rec.ee_pos.astype(np.float32), {"unit": "m"}, digits(5))
        w.array("ee", "quat", rec.ee_quat.astype(np.float32), {"convention": "w x y z"},
                digits(4))

        contact = np.zeros(n, np.uint8)
        contact[plan.k_on:plan.k_off] = 1
        op_active = np.full(n, -1, np.int8)
        op_active[plan.k_on:plan.k_off] = plan.op_index
        link = np.full(n, -1, np.int8)
        taps = np.zeros(n, np.uint8)
        for tch in plan.touches():
            link[tch.k_on:tch.k_off] = tch.link
        for tch in plan.tap_events:
            taps[tch.k_on:tch.k_off] = 1
        hold = np.zeros(n, np.uint8)
        if plan.hold is not None:
            hold[plan.hold[0]:plan.hold[1]] = 1
        fnorm = np.linalg.norm(rec.force, axis=1)
        idx = (np.arange(n) // cfg.dataset.semantic_stride).clip(max=frames.shape[0] - 1)
        f_can = np.einsum("nji,nj->ni", frames[idx], rec.force)
        w.array("truth", "contact", contact)
        w.array("truth", "op_active", op_active)
        w.array("truth", "taps", taps)
        w.array("truth", "hold", hold)
        w.array("truth", "force_active", (fnorm > 0.5).astype(np.uint8))
        w.array("truth", "link", link)
        w.array("truth", "point", rec.point.astype(np.float32),
                {"unit": "m", "frame": "world"}, digits(5))
        w.array("truth", "force", rec.force.astype(np.float32),
                {"unit": "N", "frame": "world"}, digits(4))
        if not compact:  # = E[t]^T force, from the two arrays beside it
            w.array("truth", "force_canonical", f_can.astype(np.float32),
                    {"unit": "N", "frame": "canonical E[t]"})
        w.array("truth", "point_local", plan.point_local, {"frame": "contact link"})
        w.array("truth", "direction", plan.direction, {"frame": "world"})
        w.array("truth", "direction_canonical", plan.direction_canonical)
        w.array("truth", "frame_onset", plan.frame_onset)
        w.array("truth", "torque_bias", meas.torque_bias)
        w.attrs("truth", {
            "operator": plan.operator, "operator_index": plan.op_index, "person": plan.person,
            "link": plan.link, "link_name": ARM_LINKS[plan.link], "s": plan.s,
            "onset": plan.k_on, "offset": plan.k_off,
            "duration": (plan.k_off - plan.k_on) * dt,
            "magnitude": _nan(plan.magnitude), "safety_margin": _nan(plan.safety_margin),
            "speed_scale": _nan(plan.speed_scale),
            "target": -1 if plan.target is None else plan.target,
            "peak_force": plan.peak_force, "taps": plan.taps,
            "tap_onsets": [t.k_on for t in plan.tap_events] or [-1],
            "tap_offsets": [t.k_off for t in plan.tap_events] or [-1],
            "tap_link": plan.tap_events[0].link if plan.tap_events else -1,
            "hold_start": plan.hold[0] if plan.hold else -1,
            "hold_end": plan.hold[1] if plan.hold else -1,
            "capsule_gap": plan.capsule_gap, "primitive": plan.primitive,
            "near_hw": int(plan.near_hw),
        })
        if spec.near >= 0:  # v3's drawn context (v2 episodes stay byte-identical without it)
            w.attrs("truth", {"context_near": spec.near, "context_late": spec.late})
        if cfg.dataset.store_truth_state and not compact:
            w.array("truth", "q", rec.q.astype(np.float32))
            w.array("truth", "qd", rec.qd.astype(np.float32))
            w.array("truth", "tau_joint", rec.tau.astype(np.float32))
        w.array("canonical", "E", frames.astype(np.float32) if compact else frames,
                digits=digits(5))
        w.array("canonical", "index", np.arange(frames.shape[0]) * cfg.dataset.semantic_stride)

        w.array("layout", "components", lay.components)
        w.array("layout", "component_yaw", lay.component_yaw)
        w.array("layout", "goals", lay.goals())
        w.array("layout", "target", lay.target)
        w.array("layout", "hw_centre", lay.hw_centre)
        w.array("layout", "hw_pole", lay.hw_pole)
        w.array("layout", "translation", lay.translation)
        w.attrs("layout", {"names": json.dumps(list(lay.names)), "start": lay.start,
                           "candidates": list(lay.candidates), "committed": lay.committed,
                           "path_target": lay.path_target, "kind": lay.kind,
                           "hw_radius": lay.hw_radius, "yaw": lay.yaw})
        # The planner state is constant within an episode (H changes only when a Switch is
        # committed, which recorded episodes do not do); q is the monitor's smoothed label.
        w.array("planner", "q", query_labels(cfg, st, n))
        w.attrs("planner", {"admissible": [int(a) for a in st.admissible],
                            "costs": [float(c) for c in st.costs],
                            "pi": [float(p) for p in st.pi],
                            "ambiguity": st.ambiguity, "query": st.query_raw,
                            "committed": lay.committed, "preferred": st.preferred,
                            "path_target": lay.path_target, "kind": lay.kind,
                            "task": lay.task.to_json()})
        w.attrs("sim", {"mismatch": json.dumps(scene.mismatch)})
        w.close()
    except BaseException:
        w.abort()
        raise
    return {"name": spec.name, "operator": plan.operator, "person": plan.person,
            "link": plan.link, "duration": (plan.k_off - plan.k_on) * dt,
            "samples": n, "bytes": path.stat().st_size, "query": st.query_raw}


def _resumed(spec: EpisodeSpec, out: Path) -> dict[str, Any]:
    """The summary row of an episode an earlier, interrupted run already wrote."""
    return {"name": spec.name, "operator": spec.operator, "person": -1, "link": -1,
            "duration": float("nan"), "samples": 0, "bytes": (out / spec.file).stat().st_size,
            "query": -1, "wall_s": 0.0, "resumed": True}


def _reacting_trajectory(cfg: GeneratorConfig, specs: list[EpisodeSpec], out: str,
                         resume: bool, scene: Scene, human: Human,
                         lay: Layout) -> list[dict[str, Any]]:
    """The trajectory's episodes with a robot that reacts through the daemon's code
    (`tatic.sim.reacting`): the layout is the split's; the nominal reference is not used
    (the daemon plans its own path on the layout's task, as deployed)."""
    from tatic.sim import reacting

    dcfg = _WORKER.get(("daemon", repr(cfg.reaction)))
    if dcfg is None:
        dcfg = _WORKER[("daemon", repr(cfg.reaction))] = reacting.daemon_config(cfg)
    results = []
    for spec in specs:
        t0 = time.perf_counter()
        done = Path(out) / spec.file
        if resume and (done.is_file() or done.with_suffix(".dropped").is_file()):
            results.append(_resumed(spec, Path(out)) if done.is_file() else
                           {"name": spec.name, "operator": spec.operator, "dropped": True,
                            "resumed": True, "wall_s": 0.0})
            continue
        rng = _rng(cfg.dataset.seed, SPLIT_CODE[spec.split], spec.trajectory, spec.episode, 6)
        person = int(rng.integers(len(human.persons)))
        seed = int(rng.integers(2**31))
        run = reacting.run_episode(cfg, scene, human.persons, spec, lay, dcfg, seed, person,
                                   rng)
        if isinstance(run, reacting.Dropped):
            # No episode (never performed, or the arm cannot start there); a marker that
            # says why, so that a resumed run does not try it again.
            done.with_suffix(".dropped").write_text(run.why + "\n")
            results.append({"name": spec.name, "operator": spec.operator, "dropped": True,
                            "why": run.why, "wall_s": time.perf_counter() - t0})
            continue
        info = reacting.write_episode(done, cfg, spec, lay, run, scene)
        info["wall_s"] = time.perf_counter() - t0
        results.append(info)
    return results


def generate_trajectory(cfg: GeneratorConfig, specs: list[EpisodeSpec], out: str,
                        resume: bool = True) -> list[dict[str, Any]]:
    if resume and all((Path(out) / s.file).is_file() for s in specs):
        return [_resumed(s, Path(out)) for s in specs]
    scene, human = _worker_state(cfg, specs[0].split)
    lay, ref = make_trajectory(cfg, scene, specs[0].split, specs[0].trajectory)
    if cfg.reaction.robot == "daemon":
        return _reacting_trajectory(cfg, specs, out, resume, scene, human, lay)
    frames = canonical_frames(ref, cfg.dataset.semantic_stride)
    results = []
    for spec in specs:
        t0 = time.perf_counter()
        done = Path(out) / spec.file
        if resume and done.is_file():
            # Episodes are written atomically (.part, then renamed), so a file that exists is
            # complete; and it is what this spec makes, since the manifest is unchanged.
            results.append(_resumed(spec, Path(out)))
            continue
        plan, rec, meas, ep_frames = run_episode(cfg, scene, human, spec, lay, ref, frames)
        info = write_episode(Path(out) / spec.file, cfg, spec, lay, plan, rec, meas, ep_frames,
                             scene)
        info["wall_s"] = time.perf_counter() - t0
        results.append(info)
    return results


# ----------------------------------------------------------------------------- driver side

class Progress:
    def __init__(self, total: int, label: str, enabled: bool) -> None:
        self.total, self.label, self.enabled = total, label, enabled
        self.done = 0
        self.t0 = time.monotonic()
        self.last = 0.0
        self.tty = sys.stderr.isatty()

    def update(self, k: int) -> None:
        self.done += k
        now = time.monotonic()
        if not self.enabled or (now - self.last < (0.5 if self.tty else 10.0)
                                and self.done < self.total):
            return
        self.last = now
        el = now - self.t0
        rate = self.done / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        eta_s = f"{eta:5.0f}s" if math.isfinite(eta) else "    ?"
        msg = (f"[{self.label}] {self.done}/{self.total} episodes  {rate:5.2f} ep/s  "
               f"ETA {eta_s}")
        print(("\r" + msg) if self.tty else msg, end="" if self.tty else "\n", file=sys.stderr,
              flush=True)
        if self.tty and self.done >= self.total:
            print(file=sys.stderr)


def _prepare_out(out: Path, man: dict[str, Any], force: bool) -> None:
    """Make `out` ready for this dataset. A directory holding an earlier tatic dataset is
    replaced cleanly: the files its manifest lists (and its shard summaries) are removed, and
    nothing else. The same manifest (a rerun, or another shard of the same plan) keeps its
    files, since they are rewritten identically. A non-empty directory that is not a tatic
    dataset is refused unless `force`."""
    old_path = out / "manifest.json"
    try:
        if old_path.is_file():
            try:
                old = json.loads(old_path.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError):
                old = None
            if not isinstance(old, dict) or old.get("schema") != MANIFEST_SCHEMA:
                if not force:
                    raise TaticError(f"{out} holds a manifest.json that is not a tatic dataset; "
                                     "use another --out or --force")
            elif _comparable(old) != _comparable(man):
                for ep in old.get("episodes", []):
                    f = out / str(ep.get("file", ""))
                    if f.is_file() and f.resolve().is_relative_to(out.resolve()):
                        f.unlink()
                for f in (out / "shards").glob("shard-*-of-*.json"):
                    f.unlink()
        elif out.is_dir() and any(out.iterdir()) and not force:
            raise TaticError(f"{out} is not empty and holds no tatic dataset; use another --out "
                             "or --force")
        (out / "episodes").mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise TaticError(f"cannot write to output directory {out}: {exc.strerror}") from None


def _comparable(man: dict[str, Any]) -> str:
    return json.dumps(man, sort_keys=True)


def manifest(cfg: GeneratorConfig, split: str, specs: list[EpisodeSpec],
             parts: dict[str, list[int]]) -> dict[str, Any]:
    part_of = {t: p for p, ts in parts.items() for t in ts}
    return {
        "schema": MANIFEST_SCHEMA,
        "episode_schema": SCHEMA,
        "split": split,
        "seed": cfg.dataset.seed,
        "seeding": "numpy SeedSequence([seed, split_code, trajectory, episode, purpose]); "
                   "split_code id=1 ood=2 persons=3",
        "operators": list(OPERATORS),
        "link_names": list(ARM_LINKS),
        "trajectories": n_trajectories(cfg, split),
        "episodes_per_trajectory": cfg.dataset.episodes_per_trajectory,
        "splits": parts,
        "episodes": [{"name": s.name, "file": s.file, "trajectory": s.trajectory,
                      "episode": s.episode, "operator": s.operator, "target": s.target,
                      "near": s.near, "late": s.late,
                      "part": part_of.get(s.trajectory, "test")} for s in specs],
        "planner_kinds": trajectory_kinds(cfg, split),
        "generator_config": config_to_dict(cfg, closed_loop=False),
    }


def generate(cfg: GeneratorConfig, split: str, out: Path, episodes: int | None = None,
             workers: int = 1, shard: tuple[int, int] = (0, 1),
             progress: bool = True, force: bool = False) -> dict[str, Any]:
    if episodes is not None and episodes < 1:
        raise TaticError("--episodes must be >= 1")
    if split == "train" and episodes is not None:
        # A training split of any size: as many trajectories as N episodes need.
        ept = cfg.dataset.episodes_per_trajectory
        cfg = replace(cfg, dataset=replace(cfg.dataset,
                                           train_trajectories=-(-episodes // ept)))
    specs, parts = plan_split(cfg, split)
    if episodes is not None:
        specs = specs[:episodes]
    if workers < 1:
        raise TaticError("--workers must be >= 1")
    man = manifest(cfg, split, specs, parts)
    _prepare_out(out, man, force)
    (out / "manifest.json").write_text(json.dumps(man, indent=1, sort_keys=True) + "\n")

    i, n = shard
    by_traj: dict[int, list[EpisodeSpec]] = {}
    for s in specs:
        if s.trajectory % n == i:
            by_traj.setdefault(s.trajectory, []).append(s)
    total = sum(len(v) for v in by_traj.values())
    prog = Progress(total, f"dataset {split}" + (f" shard {i}/{n}" if n > 1 else ""), progress)
    results: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    if workers == 1:
        for group in by_traj.values():
            r = generate_trajectory(cfg, group, str(out))
            results.extend(r)
            prog.update(len(r))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futs = [pool.submit(generate_trajectory, cfg, g, str(out)) for g in by_traj.values()]
            for f in as_completed(futs):
                r = f.result()
                results.extend(r)
                prog.update(len(r))
    wall = time.perf_counter() - t0
    results.sort(key=lambda r: r["name"])
    sim_s = sum(r.get("samples", 0) for r in results) * cfg.robot.timestep
    summary = {
        "shard": f"{i}/{n}", "episodes": results, "wall_s": wall, "workers": workers,
        "simulated_s": sim_s, "resumed": sum(bool(r.get("resumed")) for r in results),
        "realtime_factor_per_core": (sim_s / wall / workers) if wall > 0 else None,
        "bytes": sum(r.get("bytes", 0) for r in results),
        "dropped": sum(bool(r.get("dropped")) for r in results),
    }
    # Timings vary run to run, so they live beside the data, not in the manifest.
    shard_dir = out / "shards"
    shard_dir.mkdir(exist_ok=True)
    (shard_dir / f"shard-{i}-of-{n}.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary


def default_workers() -> int:
    return max(1, (os.cpu_count() or 1))
