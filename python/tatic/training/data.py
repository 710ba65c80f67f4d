"""Datasets -> cached estimated features + labels -> contact-episode sequences.

Cache: one .npz per (dataset, representation, estimator config, feature code version) under
$TATIC_CACHE (default ~/.cache/tatic/features). Features come from tatic.pipeline's batch path
(tatic_core's estimates, the daemon's own code);
ground truth is read only for labels and for scoring.

Labels (T = spec.window, the receptive field). The sequence of a contact episode starts at
the detected onset (the first semantic step the detector flags) and ends when the segmenter
releases it (spec.release_steps quiet steps) or at the push's true release, whichever comes
first (`contact_sequence`). A step t is labelled with the episode's operator when its
window's last sample is at or after the true onset: the window ending at t then contains the
correction (T exceeds every contact). Steps before the true onset (an early detection) carry
no label, and a commit there counts as an error in evaluation. Nothing after the push's
release is used, for any operator: from there a recorded Stop shows the hold the daemon's
Stop would cause (benchmark v2) and its resume taps, which would give the label away. The
tap gestures are separate contacts after the release and never enter a Stop's sequence.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tatic.errors import TaticError
from tatic.features.spec import FeatureSpec
from tatic.intent.decision import segments
from tatic.taxonomy import GUIDE, N_OPERATORS, OPERATORS, SLOW, SWITCH, YIELD

FEATURE_VERSION = 6  # bump when feature or label code changes what it computes
WARMUP_STEPS = 10  # the estimator's filters start from rest: detections in the first 0.2 s
#                    are ignored, as `tatic dataset evaluate` does


def cache_dir() -> Path:
    return Path(os.environ.get("TATIC_CACHE", Path.home() / ".cache" / "tatic")) / "features"


@dataclass
class Table:
    """A dataset's features and labels, episodes concatenated (row ranges in `start`)."""

    names: list[str]
    part: NDArray[np.str_]  # per episode: train / val / test
    trajectory: NDArray[np.int64]
    person: NDArray[np.int64]
    op: NDArray[np.int64]
    onset_step: NDArray[np.int64]  # first step whose window's last sample >= true onset
    offset_step: NDArray[np.int64]  # first step whose window starts at/after the true offset
    cut_step: NDArray[np.int64]  # streams end before this step (see `contact_sequence`)
    direction: NDArray[np.float64]  # (E, 3) world
    magnitude: NDArray[np.float64]
    speed: NDArray[np.float64]
    safety: NDArray[np.float64]
    target: NDArray[np.int64]
    start: NDArray[np.int64]  # (E+1,) row offsets
    x_all: NDArray[np.float64]  # (R, D_all)
    E: NDArray[np.float64]  # (R, 3, 3)
    contact: NDArray[np.bool_]  # (R,)
    meta: dict[str, Any]

    def __len__(self) -> int:
        return int(self.op.size)

    def rows(self, i: int) -> slice:
        return slice(int(self.start[i]), int(self.start[i + 1]))


def _manifest(data: Path) -> dict[str, Any]:
    m = data / "manifest.json"
    if not m.is_file():
        raise TaticError(f"{data} has no manifest.json: not a dataset written by "
                         "`tatic dataset generate`")
    return json.loads(m.read_text())


def dataset_fingerprint(data: Path) -> str:
    return hashlib.sha256((data / "manifest.json").read_bytes()).hexdigest()[:16]


def _part_of(manifest: dict[str, Any], entry: dict[str, Any]) -> str:
    return str(entry.get("part", "test"))


_WORKER_ROBOT: dict[str, Any] = {}


def _episode(path: Path, spec: FeatureSpec, est_config: dict[str, Any], robot: Any
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """One episode file: its stateless feature blocks, frames, detector flags and labels."""
    import h5py

    from tatic.pipeline import episode_features, read_recording
    from tatic.pipeline.oracle import is_oracle, truth_features

    if robot is None:  # a worker process: the default robot, built once per process
        from tatic.features.estimated import default_robot

        robot = _WORKER_ROBOT.setdefault("panda", default_robot())
    ef = (truth_features(path, spec, robot, est_config) if is_oracle(est_config)
          else episode_features(read_recording(path), spec, robot, est_config))
    with h5py.File(path, "r") as f:
        tr = f["truth"].attrs
        lab = {"on": int(tr["onset"]), "off": int(tr["offset"]),
               "hold": int(tr.get("hold_start", -1)), "person": int(tr.get("person", -1)),
               "op": int(tr["operator_index"]),
               # An imported recording has labels but no true direction or parameters: NaN
               # (absent), which scoring skips (tatic.record.importer).
               "direction": (f["truth/direction"][:].astype(float)
                             if "direction" in f["truth"] else np.full(3, np.nan)),
               "magnitude": float(tr.get("magnitude", np.nan)),
               "speed": float(tr.get("speed_scale", np.nan)),
               "safety": float(tr.get("safety_margin", np.nan)),
               "target": int(tr.get("target", -1))}
    # The cache holds the stateless blocks.
    return ef.x_all[:, :len(spec.base_names)], ef.E, ef.contact, lab


def _episodes(paths: list[Path], spec: FeatureSpec, est_config: dict[str, Any]
              ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]]:
    return [_episode(p, spec, est_config, None) for p in paths]


def feature_workers(n_episodes: int, workers: int | None) -> int:
    """Processes for a feature build: `workers`, else $TATIC_FEATURE_WORKERS, else every core
    (at most 8); one for small datasets, where starting processes costs more than it saves."""
    if workers is None:
        env = os.environ.get("TATIC_FEATURE_WORKERS", "")
        if env.strip().isdigit():
            workers = int(env)
        else:
            workers = min(os.cpu_count() or 1, 8) if n_episodes >= 200 else 1
    return max(1, min(int(workers), n_episodes))


def build(data: Path, spec: FeatureSpec, est_config: dict[str, Any], robot: Any = None,
          progress: bool = True, workers: int = 1) -> Table:
    """Features + labels of every episode file of `data`, in manifest order. With `workers`
    > 1 (and the default robot) episodes are fitted in that many processes, in contiguous
    chunks: the same numbers as one process, since each episode is computed alone. `robot`
    None: the shipped default robot."""
    from tatic.features.estimated import config_fingerprint

    m = _manifest(data)
    entries = [e for e in m["episodes"] if (data / e["file"]).is_file()]
    if not entries:
        raise TaticError(f"no episode files in {data}")
    cols: dict[str, list[Any]] = {k: [] for k in (
        "part", "trajectory", "person", "op", "onset_step", "offset_step", "cut_step",
        "direction",
        "magnitude", "speed", "safety", "target")}
    xs, es, cs = [], [], []
    start = [0]
    stride = spec.semantic_stride
    t0 = time.time()
    paths = [data / e["file"] for e in entries]

    def results() -> Any:
        if workers <= 1 or robot is not None:
            for pth in paths:
                yield _episode(pth, spec, est_config, robot)
            return
        from concurrent.futures import ProcessPoolExecutor

        chunk = 25
        groups = [paths[i:i + chunk] for i in range(0, len(paths), chunk)]
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for res in pool.map(_episodes, groups, [spec] * len(groups),
                                [est_config] * len(groups)):
                yield from res

    for n, (e, (x, E, contact, lab)) in enumerate(zip(entries, results(), strict=True), 1):
        for k in ("person", "op", "direction", "magnitude", "speed", "safety", "target"):
            cols[k].append(lab[k])
        on, off, hold = lab["on"], lab["off"], lab["hold"]
        cols["part"].append(_part_of(m, e))
        cols["trajectory"].append(int(e["trajectory"]))
        # Step t covers samples [t S, (t+1) S).
        cols["onset_step"].append(on // stride)
        cols["offset_step"].append((off + stride - 1) // stride)
        # Last step whose window ends before the push is released (and before a Stop's
        # simulated hold starts): later samples show the hold the daemon's Stop would cause.
        cut = min(off, hold) if hold >= 0 else off
        cols["cut_step"].append(cut // stride)
        xs.append(x)
        es.append(E)
        cs.append(contact)
        start.append(start[-1] + x.shape[0])
        if progress and (n % 25 == 0 or n == len(entries)):
            rate = n / max(time.time() - t0, 1e-9)
            print(f"\r  features {data.name}: {n}/{len(entries)} episodes "
                  f"({rate:.1f}/s, {workers} process{'es' if workers > 1 else ''})",
                  end="\n" if n == len(entries) else "", file=sys.stderr, flush=True)
    meta = {"data": str(data), "fingerprint": dataset_fingerprint(data),
            "representation": spec.representation, "feature_version": FEATURE_VERSION,
            "estimator_fingerprint": config_fingerprint(est_config),
            "split": m.get("split"), "episodes": len(entries),
            # Where the labels come from: the simulator's truth, or (an imported recording)
            # a person's annotations or the daemon's own decisions.
            "ground_truth": bool(m.get("ground_truth", True)),
            "simulated": bool(m.get("simulated", True)),
            "label_source": str(m.get("label_source", "simulation"))}
    return Table(
        names=list(spec.base_names), part=np.array(cols["part"]),
        trajectory=np.array(cols["trajectory"], dtype=np.int64),
        person=np.array(cols["person"], dtype=np.int64),
        op=np.array(cols["op"], dtype=np.int64),
        onset_step=np.array(cols["onset_step"], dtype=np.int64),
        offset_step=np.array(cols["offset_step"], dtype=np.int64),
        cut_step=np.array(cols["cut_step"], dtype=np.int64),
        direction=np.array(cols["direction"]), magnitude=np.array(cols["magnitude"]),
        speed=np.array(cols["speed"]), safety=np.array(cols["safety"]),
        target=np.array(cols["target"], dtype=np.int64), start=np.array(start, dtype=np.int64),
        x_all=np.concatenate(xs), E=np.concatenate(es), contact=np.concatenate(cs), meta=meta)


def load_table(data: str | Path, spec: FeatureSpec, est_config: dict[str, Any],
               robot: Any = None, progress: bool = True, use_cache: bool = True,
               workers: int | None = None) -> Table:
    """Features + labels of a dataset directory, from the cache when it is current; a build
    runs in `feature_workers(...)` processes (the default robot only)."""
    import tatic_core
    from tatic.features.estimated import config_fingerprint

    d = Path(data)
    key = hashlib.sha256(json.dumps(
        [dataset_fingerprint(d) if (d / "manifest.json").is_file() else str(d),
         spec.representation, spec.semantic_stride, spec.f_min, str(spec.canonical),
         str(spec.query), config_fingerprint(est_config), FEATURE_VERSION,
         tatic_core.__version__]).encode()).hexdigest()[:16]
    path = cache_dir() / f"{d.name}-{spec.representation}-{key}.npz"
    if use_cache and path.is_file():
        z = np.load(path, allow_pickle=False)
        meta = json.loads(str(z["meta"]))
        fields = {k: z[k] for k in z.files if k not in ("meta", "names")}
        return _with_acc(Table(names=list(z["names"]), meta=meta, **fields), spec)
    n_ep = len(_manifest(d)["episodes"]) if (d / "manifest.json").is_file() else 0
    nw = feature_workers(max(n_ep, 1), workers) if robot is None else 1
    tab = build(d, spec, est_config, robot, progress, workers=nw)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        arrays = {k: getattr(tab, k) for k in Table.__dataclass_fields__
                  if k not in ("meta", "names")}
        np.savez(tmp, names=np.array(tab.names), meta=np.array(json.dumps(tab.meta)), **arrays)
        tmp.replace(path)
    return _with_acc(tab, spec)


def select(tab: Table, idx: NDArray[np.int64], part: str | None = None) -> Table:
    """The episodes `idx` of `tab`, in that order; `part` relabels them all (train/val/test)."""
    idx = np.asarray(idx, dtype=np.int64)
    rows = [np.arange(tab.start[i], tab.start[i + 1]) for i in idx]
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    lengths = np.array([x.size for x in rows], dtype=np.int64)
    per_ep = {k: getattr(tab, k)[idx] for k in (
        "part", "trajectory", "person", "op", "onset_step", "offset_step", "cut_step",
        "direction", "magnitude", "speed", "safety", "target")}
    if part is not None:
        per_ep["part"] = np.full(idx.size, part)
    return Table(names=list(tab.names), start=np.concatenate([[0], np.cumsum(lengths)]),
                 x_all=tab.x_all[r], E=tab.E[r], contact=tab.contact[r],
                 meta={**tab.meta, "episodes": int(idx.size)}, **per_ep)


def concat(tables: list[Table]) -> Table:
    """Episodes of several tables as one (e.g. a `--split train` set and another seed's val).
    Trajectory ids are offset per table so that grouping by trajectory never merges layouts
    of different datasets."""
    if not tables:
        raise TaticError("concat: no tables")
    names = tables[0].names
    for t in tables[1:]:
        if t.names != names:
            raise TaticError("concat: tables with different feature columns")
    traj, off = [], 0
    for t in tables:
        traj.append(t.trajectory + off)
        off += int(t.trajectory.max(initial=-1)) + 1
    starts, base = [np.zeros(1, np.int64)], 0
    for t in tables:
        starts.append(t.start[1:] + base)
        base += int(t.start[-1])
    cat = np.concatenate
    return Table(
        names=list(names), part=cat([t.part for t in tables]), trajectory=cat(traj),
        person=cat([t.person for t in tables]), op=cat([t.op for t in tables]),
        onset_step=cat([t.onset_step for t in tables]),
        offset_step=cat([t.offset_step for t in tables]),
        cut_step=cat([t.cut_step for t in tables]),
        direction=cat([t.direction for t in tables]),
        magnitude=cat([t.magnitude for t in tables]), speed=cat([t.speed for t in tables]),
        safety=cat([t.safety for t in tables]), target=cat([t.target for t in tables]),
        start=cat(starts), x_all=cat([t.x_all for t in tables]), E=cat([t.E for t in tables]),
        contact=cat([t.contact for t in tables]),
        meta={"data": [t.meta.get("data") for t in tables],
              "split": "+".join(str(t.meta.get("split")) for t in tables),
              "fingerprint": "+".join(str(t.meta.get("fingerprint")) for t in tables),
              **{k: tables[0].meta.get(k) for k in ("representation", "feature_version",
                                                    "estimator_fingerprint")},
              "episodes": int(sum(len(t) for t in tables))})


def _with_acc(tab: Table, spec: FeatureSpec) -> Table:
    """Append the acc block (a causal function of the cached blocks and the detector flag)."""
    from dataclasses import replace

    from tatic.features.dataset import with_acc

    if tab.names != list(spec.base_names):
        raise TaticError(f"feature cache {tab.meta.get('data')} holds columns {tab.names[:3]}"
                         "...; expected this tatic's base features: clear $TATIC_CACHE")
    x = np.concatenate([with_acc(spec, tab.x_all[tab.rows(i)], tab.contact[tab.rows(i)])
                        for i in range(len(tab))])
    return replace(tab, names=list(spec.all_names), x_all=x)


@dataclass
class Sequence:
    """One detected contact episode of one recorded episode, ready for the model."""

    episode: int
    rows: slice  # rows of the table (the stream from detected onset to release)
    start_step: int  # step index of the detected onset within the episode
    label_from: int  # first labelled position within the sequence (true onset); may be 0


def contact_sequence(tab: Table, i: int, release_steps: int) -> tuple[list[tuple[int, int]],
                                                                      Sequence | None]:
    """Detected contact episodes of episode i, and the one overlapping the true contact (None:
    missed detection).

    Streams end at the push's release (`cut_step`: the last window ending before the true
    offset), for every operator alike: a decision counts only while the person is still
    pushing, and later recorded samples of a Stop show the simulated hold, which would leak
    the label. Detected episodes starting at or after the cut are not considered.
    """
    r = tab.rows(i)
    cut = int(tab.cut_step[i])
    segs = [(a, min(b, cut)) for a, b in segments(tab.contact[r], release_steps)
            if WARMUP_STEPS <= a < cut]
    hit = None
    for a, b in segs:
        if b > tab.onset_step[i]:
            hit = Sequence(episode=i, rows=slice(r.start + a, r.start + b), start_step=a,
                           label_from=max(int(tab.onset_step[i]) - a, 0))
            break
    return segs, hit


def targets(tab: Table, seq: Sequence, representation: str) -> dict[str, np.ndarray]:
    """Per-step labels and masks of a sequence (numpy, length n)."""
    i = seq.episode
    n = seq.rows.stop - seq.rows.start
    lab = np.zeros(n, bool)
    lab[seq.label_from:] = True
    op = int(tab.op[i])
    d = tab.direction[i]
    if representation == "canonical":
        d_seq = np.einsum("nji,j->ni", tab.E[seq.rows], d)  # E[t]^T d
    else:
        d_seq = np.tile(d, (n, 1))

    def mask(cond: bool, value: float) -> np.ndarray:
        return lab & cond & np.isfinite(value)

    return {
        "op": np.full(n, op), "op_mask": lab,
        "tgt": np.full(n, max(int(tab.target[i]), 0)), "tgt_mask": lab & (op == SWITCH),
        "dir": np.nan_to_num(d_seq),
        "dir_mask": lab & (op == GUIDE) & bool(np.isfinite(d).all()),  # absent: imported
        "mag": np.full(n, np.nan_to_num(tab.magnitude[i])),
        "mag_mask": mask(op == GUIDE, tab.magnitude[i]),
        "spd": np.full(n, np.nan_to_num(tab.speed[i])),
        "spd_mask": mask(op == SLOW, tab.speed[i]),
        "saf": np.full(n, np.nan_to_num(tab.safety[i])),
        "saf_mask": mask(op == YIELD, tab.safety[i]),
    }


def class_counts(tab: Table, idx: np.ndarray) -> dict[str, int]:
    c = np.bincount(tab.op[idx], minlength=N_OPERATORS)
    return {OPERATORS[k]: int(c[k]) for k in range(N_OPERATORS)}
