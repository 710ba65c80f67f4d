"""The shipped intent model: loads with one call, without torch, and matches this runtime."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from tatic.features.spec import FeatureSpec
from tatic.intent import load
from tatic.intent.api import SHIPPED_DIR, SHIPPED_NAME


def test_shipped_model_loads_and_matches_the_runtime_feature_spec() -> None:
    model = load()
    assert model.spec == FeatureSpec()  # what OnlineFeatures computes by default
    assert model.temperature > 0 and 0 < model.abstain_threshold < 1
    card = json.loads((SHIPPED_DIR / f"{SHIPPED_NAME}.json").read_text())
    assert 0.60e6 < card["architecture"]["parameters"] < 0.66e6
    # Trained on training splits (an ID split whole as validation): never on OOD or persons.
    assert set(card["training"]["data"]["split"].split("+")) <= {"id", "train", "val"}
    assert card["estimator"]["fingerprint"]
    out = model.stream().step(model.mean)
    assert out.probs.shape == (5,) and abs(out.probs.sum() - 1) < 1e-9
    assert np.isclose(np.linalg.norm(out.direction), 1.0, atol=1e-5)


def test_inference_path_imports_no_torch() -> None:
    code = ("import sys; from tatic.intent import load; m = load(); s = m.stream(); "
            "s.step(m.mean); from tatic.features import OnlineFeatures; "
            "assert 'torch' not in sys.modules and 'sklearn' not in sys.modules, "
            "sorted(k for k in sys.modules if k.startswith(('torch', 'sklearn')))")
    subprocess.run([sys.executable, "-c", code], check=True)
