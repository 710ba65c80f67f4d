"""Separability check: a single-frame linear classifier on *ground-truth* contact features.

    python -m tatic.sim.probe DATA_DIR [TEST_DIR]   (TEST_DIR: e.g. the OOD split; default: the
                                                 test trajectories of DATA_DIR)

Uses the paper's feature blocks (Sec. IV-C) computed from the true force and contact point at
random single frames inside each contact, trains multinomial logistic regression on the train
trajectories and reports the test macro-F1. If this came close to 1, the benchmark would be
trivially separable and prove nothing about temporal models (docs/sim-benchmarks.md).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def _unit(v: Array) -> Array:
    return v / max(float(np.linalg.norm(v)), 1e-9)


def frame_features(f: h5py.File, k: int) -> Array:
    tr, lay = f["truth"], f["layout"]
    e = f["canonical/E"][min(k // 20, f["canonical/E"].shape[0] - 1)]
    force = tr["force"][k].astype(float)
    point = tr["point"][k].astype(float)
    ee = f["ee/pos"][k].astype(float)
    o = lay["hw_centre"][:]
    fl = e.T @ force
    fh = _unit(fl)
    a = [fh @ _unit(e.T @ _unit(point - o))]
    for g in lay["goals"][:]:
        a.append(fh @ _unit(e.T @ (g - ee)))
    link = np.zeros(7)
    link[int(tr.attrs["link"])] = 1.0
    return np.r_[np.linalg.norm(f["reference/v_ref"][k]), fh, np.linalg.norm(fl),
                 lay.attrs["hw_radius"] - np.linalg.norm(point - o), a, a[1] - a[2],
                 f["planner"].attrs["query"], link, tr.attrs["s"]]


def _collect(data: Path, frames_per_episode: int) -> tuple[list[Array], list[int], list[str]]:
    man = json.loads((data / "manifest.json").read_text())
    xs, ys, parts = [], [], []
    for ep in man["episodes"]:
        with h5py.File(data / ep["file"], "r") as f:
            on, off = int(f["truth"].attrs["onset"]), int(f["truth"].attrs["offset"])
            rng = np.random.default_rng(ep["trajectory"] * 10 + ep["episode"])
            for k in rng.integers(on + 20, off - 20, frames_per_episode):
                xs.append(frame_features(f, int(k)))
                ys.append(int(f["truth"].attrs["operator_index"]))
                parts.append(ep["part"])
    return xs, ys, parts


def probe(data: Path, test_data: Path | None = None,
          frames_per_episode: int = 4) -> dict[str, object]:
    man = json.loads((data / "manifest.json").read_text())
    xs, ys, parts = _collect(data, frames_per_episode)
    if test_data is not None:
        parts = ["train" if q == "train" else "unused" for q in parts]
        tx, ty, _ = _collect(test_data, frames_per_episode)
        xs, ys, parts = xs + tx, ys + ty, parts + ["test"] * len(tx)
    if "train" not in parts or "test" not in parts:
        raise SystemExit("probe: need train trajectories in DATA_DIR and test ones somewhere")
    x, y, p = np.array(xs), np.array(ys), np.array(parts)
    tr, te = p == "train", p == "test"
    mu, sd = x[tr].mean(0), x[tr].std(0) + 1e-9
    xs_ = np.c_[(x - mu) / sd, np.ones(len(x))]
    w = np.zeros((xs_.shape[1], 5))
    onehot = np.eye(5)[y[tr]]
    for _ in range(3000):
        z = xs_[tr] @ w
        z -= z.max(1, keepdims=True)
        pr = np.exp(z)
        pr /= pr.sum(1, keepdims=True)
        w -= 0.5 * (xs_[tr].T @ (pr - onehot) / tr.sum() + 1e-3 * w)
    pred = (xs_[te] @ w).argmax(1)
    f1 = []
    cm = np.zeros((5, 5), int)
    for t, q in zip(y[te], pred, strict=True):
        cm[t, q] += 1
    for c in range(5):
        tp, fp, fn = cm[c, c], cm[:, c].sum() - cm[c, c], cm[c, :].sum() - cm[c, c]
        f1.append(2 * tp / max(2 * tp + fp + fn, 1))
    return {"test_frames": int(te.sum()), "accuracy": float((pred == y[te]).mean()),
            "macro_f1": float(np.mean(f1)), "f1": [float(v) for v in f1],
            "confusion": cm.tolist(), "operators": man["operators"]}


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    res = probe(Path(args[0]), Path(args[1]) if len(args) > 1 else None)
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
