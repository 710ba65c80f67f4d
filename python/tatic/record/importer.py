"""`tatic dataset import`: a recording (`tatic record`, `tatic demo`) -> a dataset directory.

The output is the dataset format of docs/dataset.md (`tatic.dataset/1` manifest,
`tatic.episode/1` HDF5 files), so the feature pipeline (`tatic.pipeline.read_recording`) and
`tatic evaluate` read it like a generated split. What differs, because a real session has no
ground truth (docs/recording.md, "Import"):

- **One episode per labelled contact**: the recorded state from `pre_roll` s before the
  contact's start to `post_roll` s after its end, never reaching into the neighbouring
  contacts (a pre-roll stops at the previous contact's end, a post-roll at the next one's
  start), so each episode holds one labelled push. The pre-roll lets the estimator's filters,
  which start afresh per episode, settle before the push (`tatic evaluate` ignores detections
  in an episode's first 0.2 s).
- **Signals as recorded**: `signals/q`, `qd`, `tau_meas` and the references are the raw
  `tatic.state/1` records of that time range, bit for bit; `t` is their `stamp`.
- **Labels, not truth**: `truth/contact`, `truth/op_active` and the `truth` attrs operator,
  onset, offset and target come from the label source (`label_source`: "annotations" or
  "daemon"), in the file and in the manifest. What only a simulator knows (the force, point,
  link, direction and parameters of the push, the true state) is absent, listed in the
  manifest's and each file's `absent`, never filled in.
- **The task context** (O_hw, the two candidate goals, admissibility, costs) is the recorded
  daemon's own: the recording is replayed offline through the daemon's code (as `tatic replay`
  does) and the mission's context at each contact's onset is stored in `layout` and `planner`.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.errors import TaticError
from tatic.features.online import TaskContext
from tatic.record.annotations import Label, daemon_labels, read_annotations
from tatic.record.mcap_file import RAW_STATE_ENCODING, read, read_metadata
from tatic.taxonomy import OPERATORS

MANIFEST_SCHEMA = "tatic.dataset/1"
EPISODE_SCHEMA = "tatic.episode/1"
SPLIT = "recording"
# Dataset fields (docs/dataset.md) an imported episode does not have: nothing measured them.
ABSENT = ("truth/force", "truth/force_canonical", "truth/point", "truth/point_local",
          "truth/link", "truth/direction", "truth/direction_canonical", "truth/frame_onset",
          "truth/torque_bias", "truth/taps", "truth/hold", "truth/force_active", "truth/q",
          "truth/qd", "truth/tau_joint", "truth.magnitude", "truth.speed_scale",
          "truth.safety_margin", "reference/q_ref", "reference/qd_ref",
          "reference/quat_ref", "canonical/E", "planner/q", "layout/components")
STAMP_TOL = 1e-9  # a label time and a record's stamp within 1 ns are the same instant


@dataclass
class Stream:
    """The recording's state records (decoded tatic.state/1), in arrival order."""

    rec: NDArray[Any]  # structured, wire.STATE_DTYPE
    messages: int


def read_states(path: str | Path, prefix: str) -> Stream:
    from tatic.protocol import wire

    key = f"{prefix}/state"
    parts, n = [], 0
    for m in read(path, [key]):
        if m.encoding != RAW_STATE_ENCODING:
            continue
        n += 1
        try:
            parts.append(wire.decode_state(m.data))
        except wire.DecodeError:
            continue  # the daemon drops these too (counted as bad messages)
    if not parts:
        raise TaticError(f"{path} holds no {key} messages: nothing to import")
    rec = np.concatenate(parts)
    st = rec["stamp"]
    back = np.flatnonzero(np.diff(st) <= 0)
    if back.size:
        i = int(back[0])
        raise TaticError(f"{path}: the robot's clock does not increase at state record {i + 1} "
                         f"(stamp {st[i]:.6f} then {st[i + 1]:.6f}; a restarted robot?): label "
                         "times would be ambiguous. Import one stream per recording")
    return Stream(rec, n)


class _Contexts:
    """The daemon's task context over the recording: (stamp, context) at every change."""

    def __init__(self) -> None:
        self.stamps: list[float] = []
        self.ctx: list[TaskContext] = []

    def note(self, stamp: float, ctx: TaskContext | None) -> None:
        if ctx is None:
            return
        if self.ctx and _same(self.ctx[-1], ctx):
            return
        self.stamps.append(stamp)
        self.ctx.append(ctx)

    def at(self, stamp: float) -> TaskContext | None:
        """The context of the last semantic step strictly before `stamp`."""
        i = int(np.searchsorted(np.asarray(self.stamps), stamp, side="left")) - 1
        return self.ctx[i] if i >= 0 else None


def _same(a: TaskContext, b: TaskContext) -> bool:
    return all(np.array_equal(np.asarray(getattr(a, k)), np.asarray(getattr(b, k)))
               for k in ("hw_centre", "hw_radius", "hw_pole", "goals", "admissible", "costs"))


def daemon_contexts(path: str | Path, config: str | None, engine: str | None,
                    model: str | None) -> tuple[_Contexts, Any, bool, str]:
    """Replay the recording through the daemon's code and note its mission's context."""
    from tatic.daemon.service import Daemon
    from tatic.protocol import wire
    from tatic.record.replay import compare, feed, offline_daemon

    ctxs = _Contexts()
    replayed: list[dict[str, Any]] = []

    class Offline(Daemon):
        def emit(self, *args: Any, **kw: Any) -> dict[str, Any]:
            ev = super().emit(*args, **kw)
            replayed.append(json.loads(wire.dumps(ev)))
            return ev

        def _semantic(self, inp: Any, rec: Any, t_in: float) -> None:
            super()._semantic(inp, rec, t_in)
            m = self.mission
            ctxs.note(float(rec["stamp"]), m.context() if m is not None else None)

    d, prefix = offline_daemon(path, config, engine, model, Offline)
    _, recorded = feed(d, path, prefix)
    identical = not compare(recorded, replayed)
    return ctxs, d, identical, prefix


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _prepare_out(out: Path, force: bool) -> None:
    """An earlier tatic dataset in `out` is replaced cleanly (the files its manifest lists);
    any other non-empty directory is refused unless `force`."""
    man = out / "manifest.json"
    try:
        if man.is_file():
            try:
                old = json.loads(man.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError):
                old = None
            if not isinstance(old, dict) or old.get("schema") != MANIFEST_SCHEMA:
                if not force:
                    raise TaticError(f"{out} holds a manifest.json that is not a tatic "
                                     "dataset; use another --out or --force")
            else:
                for ep in old.get("episodes", []):
                    f = out / str(ep.get("file", ""))
                    if f.is_file() and f.resolve().is_relative_to(out.resolve()):
                        f.unlink()
        elif out.is_dir() and any(out.iterdir()) and not force:
            raise TaticError(f"{out} is not empty and holds no tatic dataset; use another "
                             "--out or --force")
        (out / "episodes").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TaticError(f"cannot write to output directory {out}: {exc.strerror}") from None


def import_recording(recording: str | Path, out: str | Path, labels: str,
                     pre_roll_s: float = 1.0, post_roll_s: float = 0.5,
                     config: str | None = None, engine: str | None = None,
                     model: str | None = None, force: bool = False) -> dict[str, Any]:
    """Write the dataset; returns its manifest. `labels`: an annotations file or "daemon"."""
    rec_path, out = Path(recording), Path(out)
    if not math.isfinite(pre_roll_s) or pre_roll_s < 0 or not math.isfinite(post_roll_s) \
            or post_roll_s < 0:
        raise TaticError("--pre-roll and --post-roll must be >= 0 s")
    meta = read_metadata(rec_path)
    prefix = meta.get("prefix", "tatic/arm0")
    stream = read_states(rec_path, prefix)
    st = stream.rec["stamp"]
    t_first, t_last = float(st[0]), float(st[-1])
    ctxs, daemon, identical, _ = daemon_contexts(rec_path, config, engine, model)
    if labels == "daemon":
        events = []
        for m in read(rec_path, [f"{prefix}/intent"]):
            try:
                events.append(json.loads(m.data))
            except ValueError:
                raise TaticError(f"{rec_path}: a recorded intent event is not JSON") from None
        if not events:
            raise TaticError(f"{rec_path} holds no {prefix}/intent events: --labels daemon "
                             "needs the daemon's recorded decisions")
        contacts, skipped = daemon_labels(events, t_last)
        source = "daemon"
        label_file: dict[str, Any] | None = None
    else:
        ann = Path(labels)
        contacts, skipped = read_annotations(ann), []
        source = "annotations"
        label_file = {"file": ann.name, "sha256": _sha256(ann)}
        for c in contacts:
            if c.t_start < t_first - STAMP_TOL or c.t_end > t_last + STAMP_TOL:
                raise TaticError(f"{c.where}: contact [{c.t_start}, {c.t_end}) lies outside "
                                 f"the recorded state ({t_first:.3f} to {t_last:.3f} s on the "
                                 "robot's clock)")
    if not contacts:
        raise TaticError(f"no labelled contacts in {labels}: nothing to import")
    # Every contact's range and context first: a label that cannot be imported fails
    # before anything is written.
    cuts = []
    for k, c in enumerate(contacts):
        prev_end = contacts[k - 1].t_end if k > 0 else -math.inf
        next_start = contacts[k + 1].t_start if k + 1 < len(contacts) else math.inf
        a = max(c.t_start - pre_roll_s, prev_end)
        b = min(c.t_end + post_roll_s, next_start)
        i0 = int(np.searchsorted(st, a - STAMP_TOL, side="left"))
        i1 = int(np.searchsorted(st, b + STAMP_TOL, side="right"))
        onset = int(np.searchsorted(st, c.t_start - STAMP_TOL, side="left")) - i0
        offset = int(np.searchsorted(st, c.t_end - STAMP_TOL, side="left")) - i0
        if offset <= onset:
            raise TaticError(f"{c.where}: no state record within [{c.t_start}, {c.t_end})")
        ctx = ctxs.at(c.t_start)
        if ctx is None:
            raise TaticError(f"{c.where}: no task context before t = {c.t_start:.3f} s (the "
                             "daemon had no task or had not started its mission): the "
                             "candidate goals and O_hw at that contact are unknown")
        cuts.append((i0, i1, onset, offset, ctx))
    _prepare_out(out, force)
    names = list(daemon.robot_model.link_names)
    entries = []
    for k, (c, (i0, i1, onset, offset, ctx)) in enumerate(zip(contacts, cuts, strict=True)):
        name = f"{SPLIT}_c{k:03d}"
        file = f"episodes/{name}.h5"
        _write_episode(out / file, name, k, stream.rec[i0:i1], onset, offset, c, ctx, source,
                       names, rec_path.name)
        entries.append({"name": name, "file": file, "trajectory": k, "episode": 0,
                        "operator": OPERATORS[c.operator], "target": c.target, "part": "test",
                        "t_start": c.t_start, "t_end": c.t_end, "label_source": source,
                        "labelled_by": _labelled_by(c, source)})
    man = {
        "schema": MANIFEST_SCHEMA,
        "episode_schema": EPISODE_SCHEMA,
        "split": SPLIT,
        "source": "recording",
        "simulated": meta.get("source") == "tatic demo",
        "ground_truth": False,
        "label_source": source,
        "label_note": ("the daemon's own decisions (its commits, or the revision that replaced "
                       "one), not ground truth" if source == "daemon" else
                       "a person's annotations of the recording, not the simulator's truth"),
        "labels": label_file,
        "recording": {"file": rec_path.name, "sha256": _sha256(rec_path), "prefix": prefix,
                      "metadata": dict(sorted(meta.items())),
                      "state_messages": stream.messages, "state_records": int(st.size),
                      "stamp_range": [t_first, t_last]},
        "cut": {"rule": "one episode per labelled contact, pre_roll_s before its start to "
                        "post_roll_s after its end, clipped to the neighbouring contacts",
                "pre_roll_s": pre_roll_s, "post_roll_s": post_roll_s},
        "task_context": {"from": "the recorded daemon's mission, replayed offline; the "
                                 "context of the last semantic step before each onset",
                         "engine": daemon.engine.model_id, "replay_identical": identical},
        "absent": list(ABSENT),
        "operators": list(OPERATORS),
        "link_names": names,
        "trajectories": len(entries),
        "episodes_per_trajectory": 1,
        "splits": {"train": [], "val": [], "test": list(range(len(entries)))},
        "episodes": entries,
        "skipped": skipped,
    }
    (out / "manifest.json").write_text(json.dumps(man, indent=1, sort_keys=True) + "\n")
    return man


def _labelled_by(c: Label, source: str) -> str:
    """Where the label came from: the annotations file's name and line, or the daemon's
    commit event (no directory: the dataset does not depend on where the file lay)."""
    return Path(c.where).name if source == "annotations" else c.where


def _write_episode(path: Path, name: str, k: int, r: NDArray[Any], onset: int, offset: int,
                   c: Label, ctx: TaskContext, source: str, link_names: list[str],
                   recording: str) -> None:
    from tatic.record.h5writer import DeterministicWriter

    n = int(r.shape[0])
    st = r["stamp"]
    # The nominal period (to 1 ns; the stamps themselves are in `t`).
    dt = round(float(np.median(np.diff(st))), 9) if n > 1 else 0.001
    contact = np.zeros(n, np.uint8)
    contact[onset:offset] = 1
    op_active = np.full(n, -1, np.int8)
    op_active[onset:offset] = c.operator
    w = DeterministicWriter(path, compression=4)
    try:
        w.attrs("", {"schema": EPISODE_SCHEMA, "name": name, "split": SPLIT, "trajectory": k,
                     "episode": 0, "dt": dt, "samples": n, "seed": -1,
                     "operator": OPERATORS[c.operator], "operator_index": c.operator,
                     "person": -1, "link_names": link_names, "operators": list(OPERATORS),
                     "source": "recording", "recording": recording, "label_source": source,
                     "ground_truth": 0, "absent": list(ABSENT)})
        w.array("", "t", st.astype(np.float64))
        w.array("", "seq", r["seq"].astype(np.int64))
        for src, dst in (("q", "q"), ("qd", "qd"), ("tau", "tau_meas"), ("flags", "flags")):
            w.array("signals", dst, np.ascontiguousarray(r[src]))
        for name_ in ("sigma", "x_ref", "v_ref", "speed", "segment"):
            w.array("reference", name_, np.ascontiguousarray(r[name_]))
        # The robot's own TCP pose (what it reported), not a simulator's truth.
        w.array("ee", "pos", np.ascontiguousarray(r["p_ee"]))
        w.array("ee", "quat", np.ascontiguousarray(r["quat_ee"]))
        w.attrs("ee", {"source": "the robot's reported p_ee, quat_ee"})
        w.array("truth", "contact", contact)
        w.array("truth", "op_active", op_active)
        w.attrs("truth", {"operator": OPERATORS[c.operator], "operator_index": c.operator,
                          "person": -1, "onset": onset, "offset": offset,
                          "duration": float(st[offset - 1] - st[onset]) + dt,
                          "target": c.target, "magnitude": math.nan,
                          "speed_scale": math.nan, "safety_margin": math.nan,
                          "hold_start": -1, "hold_end": -1, "taps": 0,
                          "label_source": source, "t_start": c.t_start, "t_end": c.t_end,
                          "labelled_by": _labelled_by(c, source), **c.extra})
        w.array("layout", "hw_centre", np.asarray(ctx.hw_centre, float))
        w.array("layout", "hw_pole", np.asarray(ctx.hw_pole, float))
        w.array("layout", "goals", np.asarray(ctx.goals, float))
        w.attrs("layout", {"hw_radius": float(ctx.hw_radius)})
        w.attrs("planner", {"admissible": np.asarray(ctx.admissible, np.int8),
                            "costs": np.asarray(ctx.costs, float),
                            "source": "the recorded daemon's mission at the onset"})
    except BaseException:
        w.abort()
        raise
    w.close()
