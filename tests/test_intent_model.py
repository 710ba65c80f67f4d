"""The shipped intent models: each loads with one call, without torch, and matches this
runtime; the default (what `load()` and the daemon run) is the engine its card says beat the
other on fresh seeds, and the card records the comparison that made it the default."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from tatic.features.spec import FeatureSpec
from tatic.intent import load
from tatic.intent.api import SHIPPED_NAME, SHIPPED_NAMES, shipped_path


@pytest.mark.parametrize("name", SHIPPED_NAMES)
def test_shipped_model_loads_and_matches_the_runtime_feature_spec(name: str) -> None:
    model = load(name)
    assert model.spec == FeatureSpec()  # what OnlineFeatures computes by default
    assert model.temperature > 0 and 0 < model.abstain_threshold < 1
    card = json.loads(shipped_path(name)[1].read_text())
    assert card.get("kind", "tcn") == name
    if name == "tcn":
        assert 0.60e6 < card["architecture"]["parameters"] < 0.66e6
    else:
        assert card["architecture"]["trees"] == model.forest.n_trees > 100
    # Trained on training splits (an ID split whole as validation): never on OOD or persons.
    assert set(card["training"]["data"]["split"].split("+")) <= {"id", "train", "val"}
    assert card["estimator"]["fingerprint"]
    out = model.stream().step(np.zeros(model.spec.dim))
    assert out.probs.shape == (5,) and abs(out.probs.sum() - 1) < 1e-9
    assert np.isclose(np.linalg.norm(out.direction), 1.0, atol=1e-5)


def test_the_default_engine_is_the_one_that_won_on_fresh_seeds() -> None:
    """The intent-model issue's rule: the TCN is the default only if it beats the trees on
    fresh ID and OOD (paired bootstrap lower bound above 0); otherwise the trees are."""
    assert load().model_id == load(SHIPPED_NAME).model_id
    card = json.loads(shipped_path(SHIPPED_NAME)[1].read_text())
    tcn = load("tcn").model_id
    cmp = card["compared"]["default_engine"]
    assert cmp["other"] == tcn and cmp["simulated"] is True
    splits = cmp["tcn_minus_trees"]
    assert {"id241", "id252", "ood252"} <= set(splits)
    tcn_wins = all(splits[s]["ci95"][0] > 0 for s in ("id241", "id252", "ood252"))
    assert (SHIPPED_NAME == "tcn") == tcn_wins
    for s in splits.values():
        lo, hi = s["ci95"]
        assert lo <= s["diff"] <= hi


def test_inference_path_imports_no_torch() -> None:
    code = ("import sys, numpy as np; from tatic.intent import load\n"
            "for name in (None, 'tcn', 'trees'):\n"
            "    m = load(name); m.stream().step(np.zeros(m.spec.dim))\n"
            "from tatic.features import OnlineFeatures\n"
            "assert 'torch' not in sys.modules and 'sklearn' not in sys.modules, "
            "sorted(k for k in sys.modules if k.startswith(('torch', 'sklearn')))")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_bare_shipped_name_prefers_a_model_in_the_working_directory(
        tmp_path: object, monkeypatch: pytest.MonkeyPatch) -> None:
    from pathlib import Path

    from tatic.errors import TaticError
    from tatic.intent.api import paths

    monkeypatch.chdir(Path(str(tmp_path)))
    assert paths("tcn") == shipped_path("tcn")
    Path("tcn.json").write_text("{}")
    assert paths("tcn")[1] == Path("tcn.json")
    with pytest.raises(TaticError, match="ships"):
        shipped_path("lstm")
