"""The TCN: streaming == whole-sequence == window pass; numpy kernel == torch; heads, BN.

Tolerance: float32 throughout; outputs agree to 2e-5 absolute (logits of order 1-10), the
accumulated rounding of 12 convolutions computed in a different order.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from intent_nets import D, random_net

from tatic.intent.net import IntentTCN, MaskedBatchNorm, NetConfig, export_inference
from tatic.intent.stream import Kernel

ATOL = 2e-5


def _net(seed: int = 0, channels: int = 128) -> IntentTCN:
    return random_net(seed, channels)


def _torch_out(net: IntentTCN, x: np.ndarray) -> dict[str, np.ndarray]:
    with torch.no_grad():
        out = net(torch.from_numpy(x[None].astype(np.float32)))
    return {k: v[0].numpy() for k, v in out.items()}


@pytest.fixture(scope="module")
def setup() -> tuple[IntentTCN, Kernel, np.ndarray]:
    net = _net()
    kern = Kernel({k: v.numpy() for k, v in export_inference(net).items()}, 3,
                  net.cfg.dilations)
    x = np.random.default_rng(3).normal(size=(300, D))
    return net, kern, x


def test_parameter_count_is_the_papers() -> None:
    n = _net().n_params()
    assert 0.60e6 < n < 0.66e6, n  # paper: about 0.63 M


def test_numpy_kernel_equals_torch_on_the_whole_sequence(setup) -> None:
    net, kern, x = setup
    ref = _torch_out(net, x)
    got = kern.forward(x)
    for key in ("op", "tgt", "dir", "mag", "spd", "saf"):
        np.testing.assert_allclose(got[key], ref[key], atol=ATOL, rtol=0, err_msg=key)


def test_streaming_equals_the_full_pass_at_every_step(setup) -> None:
    net, kern, x = setup
    ref = _torch_out(net, x)
    st = kern.stream()
    for t in range(x.shape[0]):
        out = st.step(x[t])
        np.testing.assert_allclose(out["op"], ref["op"][t], atol=ATOL, rtol=0)
        np.testing.assert_allclose(out["dir"], ref["dir"][t], atol=ATOL, rtol=0)
    st.reset()  # after reset the stream restarts from zero state, as a new sequence
    np.testing.assert_allclose(st.step(x[0])["op"], ref["op"][0], atol=ATOL, rtol=0)


def test_window_of_receptive_field_equals_full_history(setup) -> None:
    net, _, x = setup
    rf = net.cfg.receptive_field
    assert rf == 253
    ref = _torch_out(net, x)
    t = x.shape[0] - 1
    win = _torch_out(net, x[t - rf + 1:t + 1])
    np.testing.assert_allclose(win["op"][-1], ref["op"][t], atol=ATOL, rtol=0)
    # The receptive field is exact: the oldest input of the window still matters, the one
    # before it does not (float64, so rounding cannot hide or fake an influence).
    net64 = _net().double()
    with torch.no_grad():
        base = net64(torch.from_numpy(x[None]))["op"][0, t]
        for k, matters in ((t - rf + 1, True), (t - rf, False)):
            y = x.copy()
            y[k] += 50.0
            delta = float((net64(torch.from_numpy(y[None]))["op"][0, t] - base).abs().max())
            assert (delta > 1e-9) if matters else (delta < 1e-12), (k, delta)


def test_causal_future_never_changes_the_past(setup) -> None:
    net, _, x = setup
    y = x.copy()
    y[150:] += 5.0
    a, b = _torch_out(net, x), _torch_out(net, y)
    np.testing.assert_array_equal(a["op"][:150], b["op"][:150])
    assert np.abs(a["op"][150] - b["op"][150]).max() > 1e-4


def test_heads_live_in_their_domains(setup) -> None:
    _, kern, x = setup
    out = kern.forward(x * 10)
    for key in ("mag", "spd", "saf"):
        assert out[key].min() >= 0.0 and out[key].max() <= 1.0
    np.testing.assert_allclose(np.linalg.norm(out["dir"], axis=1), 1.0, atol=1e-5)


def test_masked_batch_norm_ignores_padding() -> None:
    torch.manual_seed(0)
    bn = MaskedBatchNorm(4).train()
    x = torch.randn(2, 4, 10)
    mask = torch.ones(2, 10, dtype=torch.bool)
    mask[1, 6:] = False
    padded = x.clone()
    padded[1, :, 6:] = 1000.0  # garbage in the padded steps
    y1 = bn(x.clone(), mask)
    bn2 = MaskedBatchNorm(4).train()
    y2 = bn2(padded, mask)
    torch.testing.assert_close(y1[0], y2[0])
    torch.testing.assert_close(bn.running_mean, bn2.running_mean)


def test_localization_dropout_only_in_training() -> None:
    net = _net(channels=16)
    net.cfg = NetConfig(d_in=D, channels=16, loc_dropout=1.0, loc_columns=tuple(range(11, 19)))
    x = torch.randn(1, 20, D)
    x2 = x.clone()
    x2[..., 11:] = 0.0
    net.train()
    torch.manual_seed(1)
    a = net(x)["op"]
    torch.manual_seed(1)
    b = net(x2)["op"]
    torch.testing.assert_close(a, b)  # the subvector was dropped entirely
    net.eval()
    assert not torch.allclose(net(x)["op"], net(x2)["op"])
