"""Half-precision convolution weights: the Rust kernel rounds them exactly as numpy does and
then equals the numpy and torch references on the rounded values (the same 1e-5 as float32
weights); the rounding itself is small but real; a converted model is a new, checked
artifact; weights beyond the half range are refused, not turned into infinities."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from intent_nets import D
from safetensors.numpy import load_file
from test_intent_stream_rust import KEYS, _compare, _random_kernel, _torch_folded

import tatic_core as tc
from tatic.errors import TaticError
from tatic.intent import load
from tatic.intent.api import paths
from tatic.intent.stream import Kernel, conv_names
from tatic.training.half import convert


def _half_of(kern: Kernel) -> Kernel:
    return Kernel({k: v.copy() for k, v in kern.w.items()}, kern.k, kern.dilations, half=True)


def test_rust_rounds_like_numpy_and_equals_numpy_and_torch_on_the_rounded_weights() -> None:
    _, full = _random_kernel(5)
    half = _half_of(full)
    assert half.half and not full.half
    for name in conv_names(full.w):  # numpy's rounding, nearest even, held as float32
        np.testing.assert_array_equal(half.w[name],
                                      full.w[name].astype(np.float16).astype(np.float32))
    # The Rust kernel gets the float32 weights and rounds them itself (`half=True`): had it
    # rounded otherwise (truncation: one half-ulp, ~5e-4 relative, on half the weights) it
    # would differ from numpy by ~1e-4, ten times the tolerance.
    rust_own = tc.TcnStream(full.w, full.k, full.dilations, half=True)
    assert rust_own.half  # halves in memory only where the CPU has F16C: fewer bytes or equal
    assert rust_own.weight_bytes <= tc.TcnStream(full.w, full.k, full.dilations).weight_bytes
    x = np.random.default_rng(3).normal(size=(300, D))
    _compare(half, x, _torch_folded(half, x))
    npy = half.stream("numpy")
    for t in range(x.shape[0]):
        a, b = rust_own.step(x[t]), npy.step(x[t])
        np.testing.assert_allclose(a[:5], b["op"], atol=1e-5, rtol=0)
    # ... and the rounding is not nothing: float32 weights give other outputs.
    f, h = full.stream("numpy"), half.stream("numpy")
    worst = max(float(np.max(np.abs(f.step(xt)["op"] - h.step(xt)["op"]))) for xt in x)
    assert 1e-5 < worst < 1e-2, worst


def _float32_parent(tmp_path) -> Path:
    """A float32 TCN with a full card: the shipped model's weights, its convolutions nudged
    off the float16 grid (relative 1e-3), so that converting it rounds for real."""
    from safetensors.numpy import save_file

    from tatic.intent.api import sha256

    wpath, cpath = paths("tcn")
    w = {k: v.astype(np.float32) for k, v in load_file(str(wpath)).items()}
    rng = np.random.default_rng(0)
    for k in conv_names(w):
        w[k] = (w[k] * (1 + 1e-3 * rng.standard_normal(w[k].shape))).astype(np.float32)
    save_file(w, str(tmp_path / "parent.safetensors"))
    card = json.loads(cpath.read_text())
    digest = sha256(tmp_path / "parent.safetensors")
    card["model_id"] = f"tcn-{digest[:12]}"
    card["weights"] = {"file": "parent.safetensors", "sha256": digest, "tensors": sorted(w)}
    card.pop("metrics_measured_on", None)
    (tmp_path / "parent.json").write_text(json.dumps(card))
    return tmp_path / "parent"


def test_a_converted_model_is_a_new_checked_artifact(tmp_path) -> None:
    parent = load(_float32_parent(tmp_path))
    assert not parent.kernel.half
    card = convert(tmp_path / "parent", tmp_path / "half")
    child = load(tmp_path / "half")
    assert child.kernel.half
    assert child.model_id == card["model_id"] != parent.model_id
    d = card["weights"]["derived_from"]
    assert d["model_id"] == parent.model_id and 0 < d["max_op_logit_change_on_probe"] < 1e-2
    stored = load_file(str(tmp_path / "half.safetensors"))
    convs = set(conv_names(stored))
    assert len(convs) == 12 and all(stored[k].dtype == np.float16 for k in convs)
    assert all(v.dtype == np.float32 for k, v in stored.items() if k not in convs)
    assert json.loads((tmp_path / "half.json").read_text())["metrics_measured_on"] == \
        parent.model_id
    # The same decision machinery, the same calibrated outputs to well under a percent.
    a, b = parent.stream(), child.stream()
    raw = np.random.default_rng(4).normal(size=(260, parent.spec.dim)) * parent.std + \
        parent.mean
    worst = max(float(np.max(np.abs(a.step(x).probs - b.step(x).probs))) for x in raw)
    assert 0 < worst < 5e-3, worst
    with pytest.raises(TaticError, match="float16 already"):
        convert(tmp_path / "half", tmp_path / "again")


def test_the_shipped_model_runs_half_convolutions_and_says_where_it_came_from() -> None:
    model = load("tcn")
    assert model.kernel.half
    d = model.card["weights"]["derived_from"]
    assert d["model_id"] != model.model_id
    # Its metrics were measured on it, or copied from the parent whose decisions it repeats.
    assert model.card["metrics_measured_on"] in (d["model_id"], model.model_id)
    # Held as halves where this CPU converts them in hardware: about half the bytes.
    rust = model.stream()._state.rust  # type: ignore[union-attr]
    f32 = tc.TcnStream(model.kernel.w, model.kernel.k, model.kernel.dilations)
    assert rust.half and rust.weight_bytes <= f32.weight_bytes
    # The same values held as float32 give the same outputs (only the storage differs).
    x = np.random.default_rng(2).normal(size=(120, model.spec.dim))
    out_h, out_f = np.empty(13, np.float32), np.empty(13, np.float32)
    for xt in x:
        rust.step(xt * model.std + model.mean, out_h)
        f32.step(xt, out_f)
        np.testing.assert_allclose(out_h, out_f, atol=1e-5, rtol=0)


def test_weights_beyond_the_half_range_are_refused() -> None:
    _, full = _random_kernel(2)
    w = {k: v.copy() for k, v in full.w.items()}
    w["block1.conv2.w"][0, 0, 0] = 7e4
    with pytest.raises(ValueError, match="block1.conv2.w.*half"):
        Kernel(w, full.k, full.dilations, half=True)
    with pytest.raises(ValueError, match="block1.conv2.w.*half"):
        tc.TcnStream(w, full.k, full.dilations, half=True)
    for k in KEYS:  # the float32 kernel still takes them
        assert k in full.stream("rust").step(np.zeros(D))
