"""Loading and running a trained intent model: the inference path the daemon uses.

    from tatic.intent import load
    model = load()                      # the shipped model (python/tatic/models/intent/)
    stream = model.stream()             # reset it at every detected contact onset
    out = stream.step(x)                # x: OnlineFeatures(model.spec).step(...).x
    out.probs, out.direction, ...

Imports numpy and safetensors only (the TCN runs on BN-folded weights in the Rust kernel of
`tatic_core`, or in the numpy reference kernel of `stream.py`): it loads on any machine, no
GPU, no torch needed at run time.
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from tatic.errors import TaticError
from tatic.features.spec import FeatureSpec
from tatic.intent.decision import DecisionParams
from tatic.intent.stream import Backend, Kernel, RustStreamState, StreamState

if TYPE_CHECKING:
    from tatic.intent.trees import TreesModel

CARD_SCHEMA = "tatic.intent-model/1"
SHIPPED_DIR = Path(__file__).resolve().parents[1] / "models" / "intent"
SHIPPED_TCN = "tcn"
SHIPPED_TREES = "trees"
SHIPPED_NAME = SHIPPED_TREES  # the default engine: what load() and the daemon run
SHIPPED_NAMES = (SHIPPED_TCN, SHIPPED_TREES)

F64 = NDArray[np.float64]


@dataclass
class IntentOutput:
    """One semantic step's estimate (Eq. 9), calibrated, parameters in their domains."""

    probs: F64  # (5,) operator posterior, tatic.taxonomy.OPERATORS order (temperature-scaled)
    target_probs: F64  # (2,) posterior over the two candidate targets
    direction: F64  # (3,) unit Guide direction in the canonical frame E[t] (world if the
    #                 model's representation is "world")
    magnitude: float  # Guide m in [0, 1]
    speed_scale: float  # Slow alpha_v in [0, 1]
    safety_margin: float  # Yield r_s in [0, 1]


def _softmax(z: list[float]) -> F64:
    """Softmax of a handful of logits in Python floats: per step, a dozen numpy calls on
    5-element arrays cost more than the arithmetic (~20 us on a loaded box, vs ~3 here).
    Every argument of exp is <= 0 or NaN, so it cannot overflow; NaN gives all-NaN as numpy
    does."""
    top = max(z)
    e = [math.exp(a - top) for a in z]
    total = sum(e)
    return np.array([a / total for a in e])


class IntentStream:
    """Streaming inference: one `step` per semantic step; `reset` at each contact onset.

    `backend`: see `Kernel.stream` ("auto": the Rust kernel when built, else numpy). The
    kernel standardises the raw features itself, exactly as `(x - mean) * (1 / std)` here
    would, so a Rust step is one call.
    """

    def __init__(self, model: IntentModel, backend: Backend = "auto") -> None:
        self.model = model
        self._state: StreamState | RustStreamState = model.kernel.stream(
            backend, mean=model.mean, std=model.std)

    @property
    def backend(self) -> str:
        return "rust" if isinstance(self._state, RustStreamState) else "numpy"

    def reset(self) -> None:
        self._state.reset()

    def step(self, x: np.ndarray) -> IntentOutput:
        m = self.model
        xv = np.asarray(x, dtype=float)
        if xv.shape != (m.spec.dim,):
            raise ValueError(f"feature vector has shape {xv.shape}, model expects "
                             f"({m.spec.dim},)")
        return m.output(self._state.step(xv))


class IntentModel:
    """A trained TCN with its card: feature spec, normalisation, calibration, decision rule."""

    def __init__(self, card: dict[str, Any], weights: dict[str, np.ndarray]) -> None:
        self.card = card
        self.spec = FeatureSpec.from_dict(card["feature_spec"])
        arch = card["architecture"]
        self.kernel = Kernel(weights, int(arch["kernel"]), list(arch["dilations"]))
        norm = card["normalization"]
        self.mean = np.asarray(norm["mean"], dtype=float)
        self.std = np.asarray(norm["std"], dtype=float)
        self.inv_std = 1.0 / self.std
        if self.mean.shape != (self.spec.dim,) or self.std.shape != (self.spec.dim,):
            raise TaticError("model card: normalization statistics do not match the feature "
                             f"spec's {self.spec.dim} features")
        if not (np.all(np.isfinite(self.mean)) and np.all(np.isfinite(self.std))
                and np.all(self.std > 0)):
            raise TaticError("model card: normalization mean must be finite and std finite "
                             "and > 0")
        cal = card["calibration"]
        self.temperature = float(cal["temperature"])
        self.decision = DecisionParams(**card["decision"])
        self.abstain_threshold = self.decision.threshold
        self.model_id = str(card["model_id"])

    def stream(self, backend: Backend = "auto") -> IntentStream:
        return IntentStream(self, backend)

    def output(self, raw: dict[str, np.ndarray]) -> IntentOutput:
        return IntentOutput(
            probs=_softmax([a / self.temperature for a in np.asarray(raw["op"]).tolist()]),
            target_probs=_softmax(np.asarray(raw["tgt"]).tolist()),
            direction=np.asarray(raw["dir"], dtype=float), magnitude=float(raw["mag"]),
            speed_scale=float(raw["spd"]), safety_margin=float(raw["saf"]))

    def forward(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Whole sequence (N, D) of raw features -> raw per-step outputs (numpy)."""
        return self.kernel.forward((np.asarray(x, dtype=float) - self.mean) / self.std)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def shipped_path(name: str = SHIPPED_NAME) -> tuple[Path, Path]:
    """(weights, card) of a model that ships with tatic: "tcn" or "trees"."""
    if name not in SHIPPED_NAMES:
        raise TaticError(f"no shipped intent model {name!r}: tatic ships {list(SHIPPED_NAMES)}")
    base = SHIPPED_DIR / name
    return base.with_suffix(".safetensors"), base.with_suffix(".json")


def paths(path: str | Path | None) -> tuple[Path, Path]:
    """(weights .safetensors, card .json) for a model path given either way, or the shipped
    default (None). A bare shipped name ("tcn", "trees") names the shipped model of that
    kind unless a model of that name lies in the working directory."""
    if path is None:
        return shipped_path()
    p = Path(path)
    base = p.with_suffix("") if p.suffix in (".safetensors", ".json") else p
    w, c = base.with_suffix(".safetensors"), base.with_suffix(".json")
    if str(path) in SHIPPED_NAMES and not (w.is_file() or c.is_file()):
        return shipped_path(str(path))
    return w, c


def load(path: str | Path | None = None, estimator_config: dict[str, Any] | None = None
         ) -> IntentModel | TreesModel:
    """Load a model (None: the shipped one). Clear TaticError on any mismatch.

    The card's `kind` says what the weights are: "tcn" (the default, `IntentModel`) or
    "trees" (`tatic.intent.trees.TreesModel`, gradient-boosted trees on running summaries);
    both stream the same `IntentOutput` and carry spec, decision, temperature and model_id.

    With `estimator_config`, warns when it differs from the one the training features came
    from (the model then sees features from a different estimator than it was trained on).
    """
    from safetensors.numpy import load_file

    wpath, cpath = paths(path)
    for p in (wpath, cpath):
        if not p.is_file():
            raise TaticError(f"intent model file not found: {p}")
    try:
        card = json.loads(cpath.read_text())
    except json.JSONDecodeError as exc:
        raise TaticError(f"model card {cpath} is not valid JSON: {exc}") from None
    if card.get("schema") != CARD_SCHEMA:
        raise TaticError(f"model card {cpath} has schema {card.get('schema')!r}, "
                         f"expected {CARD_SCHEMA!r}")
    digest = sha256(wpath)
    if card.get("weights", {}).get("sha256") != digest:
        raise TaticError(f"weights {wpath.name} do not match the card {cpath.name} "
                         "(sha256 differs): the two files are from different trainings")
    try:
        weights = load_file(str(wpath))
    except Exception as exc:  # safetensors raises its own error types
        raise TaticError(f"cannot read weights {wpath}: {exc}") from None
    expected = set(card["weights"]["tensors"])
    if set(weights) != expected:
        raise TaticError(f"weights {wpath.name} hold tensors {sorted(set(weights) ^ expected)} "
                         "the card does not describe")
    kind = card.get("kind", "tcn")
    model: IntentModel | TreesModel
    if kind == "trees":
        from tatic.intent.trees import TreesModel

        model = TreesModel(card, weights)
    elif kind == "tcn":
        model = IntentModel(card, weights)
        d_in = weights["enc1.w"].shape[1]
        if d_in != model.spec.dim:
            raise TaticError(f"weights take {d_in} features, the card's feature spec has "
                             f"{model.spec.dim}")
    else:
        raise TaticError(f"model card {cpath} has kind {kind!r}; this tatic runs 'tcn' and "
                         "'trees'")
    if estimator_config is not None:
        from tatic.features.estimated import config_fingerprint

        trained = card.get("estimator", {}).get("fingerprint")
        if trained is not None and trained != config_fingerprint(estimator_config):
            warnings.warn(f"intent model {model.model_id} was trained on features from a "
                          "different estimator config; its figures may not hold",
                          stacklevel=2)
    return model
