"""The gradient-boosted-trees intent engine at run time: numpy only, no scikit-learn, no pickle.

A trees model (card `kind: "trees"`) is a set of boosted regression trees over a running
summary of the features of the contact episode so far: per feature of the spec's columns its
mean, std, min, max and last value, plus the step count (as `tatic.training.baselines`). The
trees were trained on the summaries of the first h steps for every h in the card's
`horizons` (`tatic.training.trees_train`), so they can be read at any step since the detected
onset: `TreesStream.step` updates the summary in O(1) (running mean / variance, min, max,
last, count) and evaluates every tree once, in Rust (`tatic_core.Forest`, the same bits)
when it is built, else in numpy. Its outputs have the TCN's shape: "op" (log
posteriors, which the temperature then scales), "tgt" logits, a unit direction, and the three
scalars in [0, 1].

Weights (safetensors), all trees of all heads in flat node arrays, tree t holding nodes
`trees.offset[t] : trees.offset[t + 1]` and adding its leaf value to raw output column
`trees.output[t]`:
    nodes.feature (int32), nodes.threshold (f64), nodes.left / nodes.right (int32, indices
    within the tree), nodes.value (f64, leaves), nodes.missing_left (uint8), nodes.is_leaf
    (uint8); baseline (f64, one per raw column: scikit-learn's initial raw prediction).
A split sends x to the left when x <= threshold, a missing (NaN) x to the side
`missing_left` names: scikit-learn's `TreePredictor` rule for numerical splits.

Raw columns (`RAW_COLUMNS`): op 0-4 (multiclass raw scores, softmax link), tgt 5 (binary
raw score of target 1, logistic link), dir 6-8, mag 9, spd 10, saf 11 (identity link).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from tatic.errors import TaticError
from tatic.features.spec import FeatureSpec
from tatic.intent.decision import DecisionParams

F64 = NDArray[np.float64]
KIND = "trees"
FORMAT = "tatic-intent-trees/1"
SUMMARY_STATS = ("mean", "std", "min", "max", "last")
RAW_COLUMNS = {"op": (0, 5), "tgt": (5, 6), "dir": (6, 9), "mag": (9, 10), "spd": (10, 11),
               "saf": (11, 12)}
N_RAW = 12
HELD = slice(9, 12)  # mag, spd, saf: what holds past the last trained horizon (TreesModel)
TENSORS = ("baseline", "nodes.feature", "nodes.is_leaf", "nodes.left", "nodes.missing_left",
           "nodes.right", "nodes.threshold", "nodes.value", "trees.offset", "trees.output")


def summary_dim(d: int) -> int:
    return len(SUMMARY_STATS) * d + 1


class RunningSummary:
    """The summary of the steps seen so far, updated in O(1) per step (Welford's variance).

    `row()` is [mean, std (population), min, max, last, n]: `baselines.summaries` of the
    first n steps, to float rounding (its two-pass std and pairwise mean differ in the last
    bits, which cannot move a tree split: the trees' thresholds lie between training values).
    The statistics live in views of one row buffer, so a step allocates almost nothing.
    """

    def __init__(self, d: int) -> None:
        self.d = d
        self._row = np.zeros(summary_dim(d))
        self.mean, self._std = self._row[0:d], self._row[d:2 * d]
        self.lo, self.hi = self._row[2 * d:3 * d], self._row[3 * d:4 * d]
        self.last = self._row[4 * d:5 * d]
        self.m2 = np.zeros(d)
        self.reset()

    def reset(self) -> None:
        self.n = 0
        self._row[:] = 0.0
        self.m2[:] = 0.0
        self.lo[:] = np.inf
        self.hi[:] = -np.inf

    def update(self, x: F64) -> None:
        self.n += 1
        delta = x - self.mean
        self.mean += delta / self.n
        self.m2 += delta * (x - self.mean)
        np.minimum(self.lo, x, out=self.lo)
        np.maximum(self.hi, x, out=self.hi)
        self.last[:] = x

    def row(self) -> F64:
        """The summary now: a view, valid until the next update or reset."""
        np.maximum(self.m2, 0.0, out=self._std)  # a rounding below 0 is 0
        self._std /= max(self.n, 1)
        np.sqrt(self._std, out=self._std)
        self._row[-1] = float(self.n)
        return self._row


def prefix_summaries(x: np.ndarray, upto: int | None = None) -> F64:
    """Summaries of the first 1, 2, ..., n steps of x (N, D) (n = min(N, upto)): (n, 5D+1),
    by the same running update the stream uses, so batch equals streaming exactly."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0] if upto is None else min(x.shape[0], upto)
    s = RunningSummary(x.shape[1])
    out = np.empty((n, summary_dim(x.shape[1])))
    for k in range(n):
        s.update(x[k])
        out[k] = s.row()
    return out


try:
    from tatic_core import Forest as RustForest
except ImportError:  # a tatic_core built before the trees kernel: numpy only
    RustForest = None

Backend = Literal["auto", "rust", "numpy"]


class Forest:
    """Flat node arrays of many trees, evaluated together: every split's test in one pass
    over the nodes, then one gather per tree level for every tree at once. Leaves loop to
    themselves, so `depth` gathers bring every tree to its leaf.

    This is the reference; `rust` (a `tatic_core.Forest` of the same weights, when built) is
    the fast path with the same outputs bit for bit (tests/test_intent_trees.py)."""

    def __init__(self, w: dict[str, np.ndarray], n_features: int, n_out: int) -> None:
        missing = sorted(set(TENSORS) - set(w))
        if missing:
            raise TaticError(f"trees weights lack tensors {missing}")
        feat = np.asarray(w["nodes.feature"], dtype=np.int64)
        thr = np.asarray(w["nodes.threshold"], dtype=float)
        left = np.asarray(w["nodes.left"], dtype=np.int64)
        right = np.asarray(w["nodes.right"], dtype=np.int64)
        value = np.asarray(w["nodes.value"], dtype=float)
        ml = np.asarray(w["nodes.missing_left"]).astype(bool)
        leaf = np.asarray(w["nodes.is_leaf"]).astype(bool)
        off = np.asarray(w["trees.offset"], dtype=np.int64)
        out = np.asarray(w["trees.output"], dtype=np.int64)
        base = np.asarray(w["baseline"], dtype=float)
        n = feat.shape[0]
        if any(a.shape != (n,) for a in (thr, left, right, value, ml, leaf)):
            raise TaticError("trees weights: node arrays differ in length")
        if (off.ndim != 1 or off.size < 1 or off[0] != 0 or off[-1] != n
                or np.any(np.diff(off) < 1)):
            raise TaticError("trees weights: trees.offset is not a partition of the nodes")
        n_trees = off.size - 1
        if out.shape != (n_trees,) or (n_trees and (out.min() < 0 or out.max() >= n_out)):
            raise TaticError(f"trees weights: trees.output must name one of {n_out} columns "
                             "per tree")
        if base.shape != (n_out,) or np.isnan(base).any():
            raise TaticError(f"trees weights: baseline must hold {n_out} numbers")
        tree_of = np.repeat(np.arange(n_trees), np.diff(off))
        local = np.arange(n) - off[tree_of]
        size = np.diff(off)[tree_of]
        split = ~leaf
        # Children lie after their parent within the same tree (scikit-learn fills nodes
        # depth first): this bounds every path and rules out cycles in a damaged file.
        if np.any(split & ((left <= local) | (right <= local) | (left >= size)
                           | (right >= size))):
            raise TaticError("trees weights: a split's children are not later nodes of its tree")
        if np.any(split & ((feat < 0) | (feat >= n_features) | np.isnan(thr))):
            raise TaticError(f"trees weights: a split reads a feature outside 0..{n_features - 1}"
                             " or has no threshold")
        if not np.all(np.isfinite(value[leaf])):
            raise TaticError("trees weights: a leaf value is not finite")
        base_idx = off[tree_of]
        self.n_trees, self.n_out, self.n_features = n_trees, n_out, n_features
        self.roots = off[:-1].copy()
        self.feature = np.where(split, feat, 0)
        self.threshold = np.where(split, thr, np.inf)  # x > inf is never true: stay
        self.missing_right = np.where(split, ~ml, False)
        g_left = np.where(split, left + base_idx, np.arange(n))
        g_right = np.where(split, right + base_idx, np.arange(n))
        self.g_left, self.g_right = g_left, g_right
        self.value = np.where(leaf, value, 0.0)
        self.output = out
        self.baseline = base
        # Depth of the deepest leaf, level by level from the roots.
        depth, level = 0, self.roots[split[self.roots]]
        while level.size:
            depth += 1
            kids = np.concatenate([g_left[level], g_right[level]])
            level = kids[split[kids]]
        self.depth = depth
        self.rust = None
        if RustForest is not None:
            try:
                self.rust = RustForest(w, n_features)
            except ValueError as exc:  # its checks are these; a difference is still one line
                raise TaticError(f"trees weights: {exc}") from None

    def raw(self, X: np.ndarray, backend: Backend = "auto") -> F64:
        """Raw scores (n, n_out) of the rows of X (n, n_features): baseline + leaf sums.
        In numpy, row by row through `raw_one`, the streaming step: batch equals streaming
        exactly, and on a busy 2-core box it beat every (rows x nodes) vectorisation tried
        (their large temporaries cost more in page faults than the per-row Python loop)."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise ValueError(f"X must be (n, {self.n_features}), got {X.shape}")
        if self._use_rust(backend):
            return np.asarray(self.rust.raw(np.ascontiguousarray(X)))  # type: ignore[union-attr]
        out = np.empty((X.shape[0], self.n_out))
        for k in range(X.shape[0]):
            out[k] = self.raw_one(X[k])
        return out

    def _use_rust(self, backend: Backend) -> bool:
        if backend == "numpy":
            return False
        if backend == "rust" and self.rust is None:
            raise RuntimeError("backend='rust': this tatic_core has no Forest (rebuild it)")
        if backend not in ("auto", "rust"):
            raise ValueError(f"backend must be 'auto', 'rust' or 'numpy', got {backend!r}")
        return self.rust is not None

    def raw_one(self, x: np.ndarray) -> F64:
        """`raw` of one row x (n_features,) in numpy, the reference streaming step: every
        split's test at once (one pass over all nodes), then one gather per level over the
        trees."""
        v = x[self.feature]
        go = v > self.threshold
        if np.isnan(x).any():
            go = np.where(np.isnan(v), self.missing_right, go)
        nxt = np.where(go, self.g_right, self.g_left)
        idx = self.roots
        for _ in range(self.depth):
            idx = nxt[idx]
        return self.baseline + np.bincount(self.output, weights=self.value[idx],
                                           minlength=self.n_out)


def heads(raw: F64) -> dict[str, Any]:
    """Raw scores (..., 12) -> the TCN kernel's output dict: op = log posteriors (softmax of
    the multiclass scores; a class absent from training has score -inf), tgt = logits
    [0, score] (softmax = scikit-learn's logistic [1 - p, p]), dir unit, scalars in [0, 1]."""
    z = raw[..., 0:5]
    top = np.max(z, axis=-1, keepdims=True)
    op = z - top - np.log(np.sum(np.exp(z - top), axis=-1, keepdims=True))
    s = raw[..., 5:6]
    tgt = np.concatenate([np.zeros_like(s), s], axis=-1)
    d = raw[..., 6:9]
    d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-6)
    sc = np.clip(raw[..., 9:12], 0.0, 1.0)
    return {"op": op, "tgt": tgt, "dir": d, "mag": sc[..., 0], "spd": sc[..., 1],
            "saf": sc[..., 2]}


class TreesStream:
    """Streaming inference: `reset` at each contact onset, one `step` per semantic step.

    backend "rust": summary and forest in one `tatic_core.TreesStream` call (the same float64
    operations as `RunningSummary` and `Forest.raw_one`, so the same bits); "numpy": those
    two, the reference."""

    def __init__(self, model: TreesModel, backend: Backend = "auto") -> None:
        self.model = model
        f = model.forest
        self.backend = "rust" if f._use_rust(backend) else "numpy"
        self.summary: RunningSummary | None = None
        self._rust: Any = None
        if self.backend == "rust":
            self._rust = f.rust.stream(model.spec.dim)  # type: ignore[union-attr]
            self._out = np.empty(N_RAW)
        else:
            self.summary = RunningSummary(model.spec.dim)
        self._n = 0
        self._held: Any = None

    @property
    def steps(self) -> int:
        return self._n

    def reset(self) -> None:
        self._n = 0
        self._held = None
        if self._rust is not None:
            self._rust.reset()
        else:
            self.summary.reset()  # type: ignore[union-attr]

    def step(self, x: np.ndarray) -> Any:
        m = self.model
        xv = np.asarray(x, dtype=float)
        if xv.shape != (m.spec.dim,):
            raise ValueError(f"feature vector has shape {xv.shape}, model expects "
                             f"({m.spec.dim},)")
        self._n += 1
        if self._rust is not None:
            raw = self._rust.step(xv, self._out)
        else:
            self.summary.update(xv)  # type: ignore[union-attr]
            raw = m.forest.raw_one(self.summary.row())  # type: ignore[union-attr]
        h = m.hold_after
        if h is not None and self._n > h:
            raw[HELD] = self._held
        elif h is not None and self._n == h:
            self._held = raw[HELD].copy()
        return m.output_one(raw)


class TreesModel:
    """A trained trees engine with its card: the `IntentModel` interface (spec, decision,
    temperature, model_id, stream(), output(), forward())."""

    kind = KIND

    def __init__(self, card: dict[str, Any], weights: dict[str, np.ndarray]) -> None:
        self.card = card
        self.spec = FeatureSpec.from_dict(card["feature_spec"])
        summ = card.get("summary", {})
        if list(summ.get("stats", [])) != list(SUMMARY_STATS) or not summ.get("count"):
            raise TaticError(f"trees card: summary must be {list(SUMMARY_STATS)} of every "
                             "feature plus the step count")
        if list(summ.get("columns", [])) != list(self.spec.names):
            raise TaticError("trees card: the summary's columns are not the feature spec's "
                             f"{self.spec.dim} features")
        self.forest = Forest(weights, summary_dim(self.spec.dim), N_RAW)
        self.horizons = tuple(int(h) for h in card["horizons"])
        # Past the longest trained horizon the summary (its count, and the statistics of a
        # longer push) lies outside what the trees saw, and their scalar heads extrapolate:
        # on val seed 231 the Slow speed's RMSE at the push's end was 0.19 read on, 0.125
        # held (Guide magnitude 0.197 / 0.178), while the operator posterior and the Guide
        # direction read better on (macro-F1 0.878 / 0.875, direction cosine 0.925 / 0.881).
        # So the scalars (magnitude, speed, margin) hold at that horizon; the rest reads on.
        # The card's `hold_after` (steps; null: never) overrides it.
        hold = card.get("hold_after", max(self.horizons))
        self.hold_after: int | None = None if hold is None else int(hold)
        if self.hold_after is not None and self.hold_after < 1:
            raise TaticError("trees card: hold_after must be >= 1 step or null")
        cal = card["calibration"]
        self.temperature = float(cal["temperature"])
        if not (math.isfinite(self.temperature) and self.temperature > 0):
            raise TaticError("trees card: calibration temperature must be finite and > 0")
        self.decision = DecisionParams(**card["decision"])
        self.abstain_threshold = self.decision.threshold
        self.model_id = str(card["model_id"])

    def stream(self, backend: Backend = "auto") -> TreesStream:
        """backend "auto": Rust when `tatic_core.Forest` exists, else numpy; "rust" fails
        without it."""
        return TreesStream(self, backend)

    def output(self, raw: dict[str, Any]) -> Any:
        from tatic.intent.api import IntentOutput, _softmax

        return IntentOutput(
            probs=_softmax([a / self.temperature for a in np.asarray(raw["op"]).tolist()]),
            target_probs=_softmax(np.asarray(raw["tgt"]).tolist()),
            direction=np.asarray(raw["dir"], dtype=float), magnitude=float(raw["mag"]),
            speed_scale=float(raw["spd"]), safety_margin=float(raw["saf"]))

    def output_one(self, raw: F64) -> Any:
        """`output(heads(raw))` for one step's raw scores (12,), in Python floats: a dozen
        numpy calls on 5-element arrays cost more than the arithmetic. Equal to the numpy
        path to float rounding (tests/test_intent_trees.py)."""
        from tatic.intent.api import IntentOutput, _softmax

        r = raw.tolist()
        z = r[0:5]
        top = max(z)
        lse = top + math.log(sum(math.exp(a - top) for a in z))
        t = self.temperature
        d = r[6:9]
        n = max(math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), 1e-6)
        return IntentOutput(
            probs=_softmax([(a - lse) / t for a in z]), target_probs=_softmax([0.0, r[5]]),
            direction=np.array([d[0] / n, d[1] / n, d[2] / n]),
            magnitude=min(max(r[9], 0.0), 1.0), speed_scale=min(max(r[10], 0.0), 1.0),
            safety_margin=min(max(r[11], 0.0), 1.0))

    def raw(self, S: np.ndarray, backend: Backend = "auto") -> F64:
        """Raw scores (n, 12) of summaries S (n, 5D+1)."""
        return self.forest.raw(S, backend)

    def forward(self, x: np.ndarray, backend: Backend = "auto") -> dict[str, np.ndarray]:
        """Whole contact sequence (N, D) of raw features -> per-step outputs, the output at
        step k read on the summary of steps 0..k (what the stream gives)."""
        x = np.asarray(x, dtype=float)
        if x.shape[0] == 0:
            return heads(np.zeros((0, N_RAW)))
        raw = self.forest.raw(prefix_summaries(x), backend)
        h = self.hold_after
        if h is not None and x.shape[0] > h:  # the scalars hold at the last trained horizon
            raw[h:, HELD] = raw[h - 1, HELD]
        return heads(raw)
