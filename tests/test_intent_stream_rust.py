"""The Rust streaming kernel (tatic_core.TcnStream): == numpy stream == torch, at every step.

Sequences are longer than the receptive field (253), so every ring buffer wraps. Tolerance:
float32 throughout, the three compute the same sums in different orders; outputs agree to
ATOL = 1e-5 absolute. Observed: random weights (logits ~0.3) <= 4e-7 on logits, 1.3e-6 on
the direction; the shipped model (logits up to ~9) <= 3e-6 on logits, 6e-7 on the direction.
The input standardisation is the same float64 operations on both paths: compared bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from intent_nets import D, random_net

import tatic_core as tc
from tatic.intent import load
from tatic.intent.net import IntentTCN, export_inference
from tatic.intent.stream import Kernel, RustStreamState, StreamState, split_outputs

ATOL = 1e-5
KEYS = ("op", "tgt", "dir", "mag", "spd", "saf")


def _random_kernel(seed: int = 0) -> tuple[IntentTCN, Kernel]:
    net = random_net(seed)
    w = {k: v.numpy() for k, v in export_inference(net).items()}
    return net, Kernel(w, net.cfg.kernel, net.cfg.dilations)


def _torch_folded(kern: Kernel, x: np.ndarray) -> dict[str, np.ndarray]:
    """Whole-window causal forward in torch on the folded weights (conv1d, left padding)."""
    t = {k: torch.from_numpy(v) for k, v in kern.w.items()}
    with torch.no_grad():
        h = torch.relu(F.linear(torch.from_numpy(x.astype(np.float32)), t["enc1.w"], t["enc1.b"]))
        h = torch.relu(F.linear(h, t["enc2.w"], t["enc2.b"])).T[None]  # (1, C, N)
        for i, d in enumerate(kern.dilations):
            res = h
            for j in (1, 2):
                h = F.conv1d(F.pad(h, ((kern.k - 1) * d, 0)), t[f"block{i}.conv{j}.w"],
                             t[f"block{i}.conv{j}.b"], dilation=d)
                h = torch.relu(h)
            h = torch.relu(res + h)
        h = h[0].T
        hc = torch.relu(F.linear(h, t["neck_cls.w"], t["neck_cls.b"]))
        hr = torch.relu(F.linear(h, t["neck_reg.w"], t["neck_reg.b"]))
        d = F.linear(hr, t["head_dir.w"], t["head_dir.b"])
        sc = torch.sigmoid(F.linear(hr, t["head_scalar.w"], t["head_scalar.b"]))
        out = {"op": F.linear(hc, t["head_op.w"], t["head_op.b"]),
               "tgt": F.linear(hc, t["head_tgt.w"], t["head_tgt.b"]),
               "dir": d / d.norm(dim=-1, keepdim=True).clamp_min(1e-6),
               "mag": sc[:, 0], "spd": sc[:, 1], "saf": sc[:, 2]}
    return {k: v.numpy() for k, v in out.items()}


def _compare(kern: Kernel, x: np.ndarray, ref: dict[str, np.ndarray], rtol: float = 0.0
             ) -> float:
    """Steps both streams through x; asserts Rust == numpy == ref (ATOL, plus `rtol` against
    ref); returns the worst diff."""
    rust, npy = kern.stream("rust"), kern.stream("numpy")
    assert isinstance(rust, RustStreamState) and isinstance(npy, StreamState)
    worst = 0.0
    for t in range(x.shape[0]):
        a, b = rust.step(x[t]), npy.step(x[t])
        for key in KEYS:
            np.testing.assert_allclose(a[key], b[key], atol=ATOL, rtol=0, err_msg=f"{key} {t}")
            np.testing.assert_allclose(a[key], ref[key][t], atol=ATOL, rtol=rtol,
                                       err_msg=f"{key} {t}")
            worst = max(worst, float(np.max(np.abs(a[key] - ref[key][t]))))
    assert rust.steps == npy.steps == x.shape[0]
    return worst


def test_rust_equals_numpy_equals_torch_on_random_weights() -> None:
    net, kern = _random_kernel()
    assert tc.TcnStream(kern.w, kern.k, kern.dilations).receptive_field == 253
    x = np.random.default_rng(3).normal(size=(400, D))
    with torch.no_grad():
        out = net(torch.from_numpy(x[None].astype(np.float32)))
    ref = {k: v[0].numpy() for k, v in out.items()}
    _compare(kern, x, ref)
    # The folded torch reference used for the shipped model agrees with the BN module too.
    folded = _torch_folded(kern, x)
    np.testing.assert_allclose(folded["op"], ref["op"], atol=ATOL, rtol=0)


def test_rust_equals_numpy_equals_torch_on_the_shipped_model() -> None:
    model = load("tcn")
    rng = np.random.default_rng(1)
    raw = rng.normal(size=(300, model.spec.dim)) * model.std * 2 + model.mean
    z = (raw - model.mean) / model.std
    # Logits reach 27 on these inputs, where a float32 ulp is 1.9e-6: torch sums them in
    # another order (the shipped float32 parent reached 8.6e-6 here, its float16 child 1.05e-5).
    _compare(model.kernel, z, _torch_folded(model.kernel, z), rtol=2e-6)


def test_intent_stream_is_the_same_on_both_backends() -> None:
    model = load("tcn")
    rust, npy = model.stream(), model.stream(backend="numpy")
    assert (rust.backend, npy.backend) == ("rust", "numpy")
    raw = np.random.default_rng(2).normal(size=(280, model.spec.dim)) * model.std + model.mean
    for x in raw:
        a, b = rust.step(x), npy.step(x)
        np.testing.assert_allclose(a.probs, b.probs, atol=ATOL, rtol=0)
        np.testing.assert_allclose(a.target_probs, b.target_probs, atol=ATOL, rtol=0)
        np.testing.assert_allclose(a.direction, b.direction, atol=ATOL, rtol=0)
        for f in ("magnitude", "speed_scale", "safety_margin"):
            assert abs(getattr(a, f) - getattr(b, f)) <= ATOL, f
        assert type(a.magnitude) is float and a.direction.dtype == np.float64


def test_standardisation_is_bit_identical_to_the_numpy_formula() -> None:
    model = load("tcn")
    k = model.kernel
    inside = tc.TcnStream(k.w, k.k, k.dilations, model.mean, model.std)
    outside = tc.TcnStream(k.w, k.k, k.dilations)
    inv = 1.0 / model.std
    for x in np.random.default_rng(4).normal(size=(50, model.spec.dim)) * model.std + model.mean:
        np.testing.assert_array_equal(inside.step(x),
                                      outside.step(((x - model.mean) * inv).astype(np.float32)))


def test_reset_restores_the_initial_state() -> None:
    _, kern = _random_kernel(1)
    x = np.random.default_rng(5).normal(size=(60, D))
    s = tc.TcnStream(kern.w, kern.k, kern.dilations)
    first = np.stack([s.step(v) for v in x])
    assert s.steps == 60
    s.reset()
    assert s.steps == 0
    np.testing.assert_array_equal(np.stack([s.step(v) for v in x]), first)
    st = kern.stream()
    for v in x[:10]:
        st.step(v)
    st.reset()
    assert st.steps == 0
    np.testing.assert_array_equal(st.step(x[0])["op"], first[0, 0:5])


def test_out_buffer_and_output_layout() -> None:
    _, kern = _random_kernel(2)
    s, n = tc.TcnStream(kern.w, kern.k, kern.dilations), kern.stream("numpy")
    out = np.full(13, np.nan, np.float32)
    x = np.random.default_rng(6).normal(size=D)
    got = s.step(x, out)
    assert got is out and out.dtype == np.float32 and np.all(np.isfinite(out))
    ref = n.step(x)
    for key, v in split_outputs(out).items():
        np.testing.assert_allclose(v, ref[key], atol=ATOL, rtol=0, err_msg=key)
    # Every step's dict owns its values: keeping one does not see the next step.
    rs = kern.stream("rust")
    a = rs.step(x)
    kept = a["op"].copy()
    rs.step(-x)
    np.testing.assert_array_equal(a["op"], kept)


def test_non_finite_features_propagate_as_in_numpy() -> None:
    _, kern = _random_kernel(3)
    x = np.zeros(D)
    x[4] = np.nan
    a, b = kern.stream("rust").step(x), kern.stream("numpy").step(x)
    assert np.all(np.isnan(a["op"])) and np.all(np.isnan(b["op"]))


def _raises(match: str, fn, *args, **kw) -> None:
    with pytest.raises(ValueError, match=match):
        fn(*args, **kw)


def test_bad_shapes_raise_value_error() -> None:
    _, kern = _random_kernel(4)
    w, k, dil = kern.w, kern.k, kern.dilations
    bad = dict(w, **{"enc2.w": w["enc2.w"][:, :64]})
    _raises(r"tensor 'enc2\.w' has shape \[128, 64\], expected \[128, 128\]",
            tc.TcnStream, bad, k, dil)
    bad = dict(w, **{"block3.conv1.w": w["block3.conv1.w"][..., :2]})
    _raises(r"'block3\.conv1\.w' has shape \[128, 128, 2\], expected \[128, 128, 3\]",
            tc.TcnStream, bad, k, dil)
    _raises(r"missing tensor 'head_tgt\.b'", tc.TcnStream,
            {n: v for n, v in w.items() if n != "head_tgt.b"}, k, dil)
    _raises(r"missing tensor 'block6\.conv1\.w'", tc.TcnStream, w, k, dil + [64])
    _raises(r"not part of a 5-block TCN", tc.TcnStream, w, k, dil[:5])
    _raises(r"expected \[128, 128, 2\]", tc.TcnStream, w, 2, dil)
    _raises("kernel must be >= 1", tc.TcnStream, w, 0, dil)
    _raises("dilations must be >= 1, got -1", tc.TcnStream, w, k, [1, -1, 4, 8, 16, 32])
    _raises("NaN or Inf", tc.TcnStream, dict(w, **{"enc1.b": np.full(128, np.inf, np.float32)}),
            k, dil)
    _raises("expected an array of float32 numbers", tc.TcnStream, dict(w, **{"enc1.b": "x"}),
            k, dil)
    _raises("mean and std", tc.TcnStream, w, k, dil, np.zeros(D))
    _raises("mean: expected 19 values, got 18", tc.TcnStream, w, k, dil, np.zeros(18),
            np.ones(18))
    _raises("std must be > 0", tc.TcnStream, w, k, dil, np.zeros(D), np.zeros(D))
    s = tc.TcnStream(w, k, dil)
    _raises(r"x: expected shape \(19,\), got \[18\]", s.step, np.zeros(18))
    _raises(r"x: expected shape \(19,\), got \[1, 19\]", s.step, np.zeros((1, D)))
    _raises(r"out: expected a writable contiguous float32 array of shape \(13,\)", s.step,
            np.zeros(D), np.zeros(13))
    _raises(r"out: expected", s.step, np.zeros(D), np.zeros(12, np.float32))
    ro = np.zeros(13, np.float32)
    ro.flags.writeable = False
    _raises(r"out: expected", s.step, np.zeros(D), ro)
    assert s.steps == 0  # refused steps leave the state alone
    _raises("backend must be", kern.stream, "cuda")
