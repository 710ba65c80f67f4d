"""Inference kernels for the TCN: the streaming step and the whole-sequence pass.

Loads the BN-folded weights that `net.export_inference` writes (safetensors), so inference
needs numpy only: no torch import, no GPU. The streaming path keeps, per convolution, a ring
of its last (k-1) d + 1 inputs; its output at each step equals the whole-sequence causal pass
(and the window pass over the last T = receptive-field steps), tested against torch.

`Kernel.stream()` runs the step in Rust (`tatic_core.TcnStream`, one call per step) when the
extension has it, else in numpy; `stream(backend="numpy")` forces the numpy reference. Both
return the same dict of outputs and agree to float32 rounding (tests/test_intent_stream_rust.py).

**Half-precision convolutions.** A model file whose convolution weights are float16
(`python -m tatic.training.half`) runs with them as float16 in the Rust kernel (on a CPU with
F16C; float32 of the same values elsewhere) and as float32 of the same values in numpy: every
product and sum is float32 on both, so they agree as before, while the Rust step reads half
the bytes (what bounds it: docs/results.md, Speed).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

try:
    from tatic_core import TcnStream
except ImportError:  # an extension built before the Rust kernel: numpy only
    TcnStream = None  # type: ignore[assignment,misc]

F32 = NDArray[np.float32]
Backend = Literal["auto", "rust", "numpy"]

# The Rust step's flat output (tatic_core::tcn::OUT_*): op logits, target logits, direction,
# then magnitude, speed scale, safety margin.
OUT_LEN = 13


def rust_available() -> bool:
    return TcnStream is not None


def split_outputs(v: F32) -> dict[str, F32]:
    """The flat (13,) output of `tatic_core.TcnStream.step` as the numpy kernel's dict."""
    return {"op": v[0:5], "tgt": v[5:7], "dir": v[7:10], "mag": v[10], "spd": v[11],
            "saf": v[12]}


def _relu(x: F32) -> F32:
    return np.maximum(x, 0.0, dtype=np.float32)


def _sigmoid(x: F32) -> F32:
    return (1.0 / (1.0 + np.exp(-x))).astype(np.float32)


def conv_names(w: dict[str, np.ndarray]) -> list[str]:
    """The convolution weight tensors (`block{i}.conv{j}.w`): 98 % of a TCN's bytes."""
    return [k for k in w if k.startswith("block") and ".conv" in k and k.endswith(".w")]


def round_half(a: np.ndarray, name: str = "weights") -> F32:
    """float32 values rounded to float16 (nearest even) and back; a ValueError where a value
    is beyond the half range (65504), which would become infinite."""
    with np.errstate(over="ignore"):  # an overflow is reported below, by name
        h = np.asarray(a, dtype=np.float32).astype(np.float16)
    if not np.all(np.isfinite(h)):
        raise ValueError(f"{name}: a weight beyond the half-precision range (|w| > 65504); "
                         "keep this model in float32")
    return h.astype(np.float32)


class Kernel:
    """Immutable weights plus layer geometry; `stream()` makes per-sequence state.

    `half`: None (the default) takes it from the weights, True when every convolution
    weight tensor is float16; True rounds float32 convolution weights to float16 here, so
    numpy and Rust compute on the same values."""

    def __init__(self, w: dict[str, np.ndarray], kernel: int, dilations: list[int],
                 half: bool | None = None) -> None:
        convs = conv_names(w)
        stored = bool(convs) and all(np.asarray(w[k]).dtype == np.float16 for k in convs)
        self.half = stored if half is None else bool(half)
        self.w = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in w.items()}
        if self.half and not stored:
            for k in convs:
                self.w[k] = round_half(self.w[k], k)
        self.k = kernel
        self.dilations = list(dilations)
        # Per conv: (C_out, k*C_in) with taps ordered oldest..newest, for one matvec per step.
        self.conv: list[tuple[F32, F32, int]] = []
        for i, d in enumerate(self.dilations):
            for j in (1, 2):
                wc = self.w[f"block{i}.conv{j}.w"]  # (C_out, C_in, k)
                flat = np.ascontiguousarray(wc.transpose(0, 2, 1).reshape(wc.shape[0], -1))
                self.conv.append((flat, self.w[f"block{i}.conv{j}.b"], d))
        self.channels = self.w["enc2.w"].shape[0]
        w = self.w
        # Fused per-step weights: both necks in one matvec, then the class heads (op 5, tgt 2)
        # and the regression heads (dir 3, scalars 3) each in one.
        self._neck_w = np.concatenate([w["neck_cls.w"], w["neck_reg.w"]])
        self._neck_b = np.concatenate([w["neck_cls.b"], w["neck_reg.b"]])
        self._nc = w["neck_cls.w"].shape[0]
        self._cls_w = np.concatenate([w["head_op.w"], w["head_tgt.w"]])
        self._cls_b = np.concatenate([w["head_op.b"], w["head_tgt.b"]])
        self._reg_w = np.concatenate([w["head_dir.w"], w["head_scalar.w"]])
        self._reg_b = np.concatenate([w["head_dir.b"], w["head_scalar.b"]])

    @property
    def receptive_field(self) -> int:
        return 1 + 2 * (self.k - 1) * sum(self.dilations)

    def _heads(self, h: F32) -> dict[str, F32]:
        w = self.w
        hc = _relu(h @ w["neck_cls.w"].T + w["neck_cls.b"])
        hr = _relu(h @ w["neck_reg.w"].T + w["neck_reg.b"])
        d = hr @ w["head_dir.w"].T + w["head_dir.b"]
        n = np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-6)
        sc = _sigmoid(hr @ w["head_scalar.w"].T + w["head_scalar.b"])
        return {"op": hc @ w["head_op.w"].T + w["head_op.b"],
                "tgt": hc @ w["head_tgt.w"].T + w["head_tgt.b"],
                "dir": (d / n).astype(np.float32), "mag": sc[..., 0], "spd": sc[..., 1],
                "saf": sc[..., 2]}

    def heads_step(self, h: F32) -> dict[str, F32]:
        """`_heads` for one step (1-D h), with the fused weights: fewer numpy calls."""
        n = self._neck_w @ h + self._neck_b
        np.maximum(n, 0.0, out=n)
        c = self._cls_w @ n[:self._nc] + self._cls_b
        r = self._reg_w @ n[self._nc:] + self._reg_b
        d = r[:3] / max(float(np.sqrt(r[:3] @ r[:3])), 1e-6)
        sc = 1.0 / (1.0 + np.exp(-r[3:]))
        return {"op": c[:5], "tgt": c[5:], "dir": d, "mag": sc[0], "spd": sc[1], "saf": sc[2]}

    def _encode(self, x: F32) -> F32:
        w = self.w
        h = _relu(x @ w["enc1.w"].T + w["enc1.b"])
        return _relu(h @ w["enc2.w"].T + w["enc2.b"])

    def forward(self, x: np.ndarray) -> dict[str, F32]:
        """Whole causal sequence: x (N, D) standardized -> per-step outputs (N, ...)."""
        h = self._encode(np.asarray(x, dtype=np.float32))
        n, c = h.shape
        for idx in range(0, len(self.conv), 2):
            res = h
            for flat, b, d in self.conv[idx:idx + 2]:
                pad = np.concatenate([np.zeros(((self.k - 1) * d, c), np.float32), h])
                taps = np.concatenate([pad[j * d:j * d + n] for j in range(self.k)], axis=1)
                h = _relu(taps @ flat.T + b)
            h = _relu(res + h)
        return self._heads(h)

    def stream(self, backend: Backend = "auto", mean: np.ndarray | None = None,
               std: np.ndarray | None = None) -> StreamState | RustStreamState:
        """Per-sequence state. With `mean` and `std`, `step` takes raw features and
        standardises them first as `(x - mean) * (1 / std)` in float64, then float32.

        backend "auto": Rust when `tatic_core.TcnStream` exists, else numpy; "rust" fails
        without it; "numpy" is the reference implementation.
        """
        if backend not in ("auto", "rust", "numpy"):
            raise ValueError(f"backend must be 'auto', 'rust' or 'numpy', got {backend!r}")
        if backend == "numpy" or (backend == "auto" and TcnStream is None):
            return StreamState(self, mean, std)
        if TcnStream is None:
            raise RuntimeError("backend='rust': this tatic_core has no TcnStream (rebuild it)")
        return RustStreamState(self, mean, std)


class StreamState:
    """Per-layer ring buffers: one `step` per semantic step, O(1) work per step."""

    def __init__(self, kernel: Kernel, mean: np.ndarray | None = None,
                 std: np.ndarray | None = None) -> None:
        self.kern = kernel
        if (mean is None) != (std is None):
            raise ValueError("give both mean and std, or neither")
        self._mean = None if mean is None else np.asarray(mean, dtype=float)
        self._inv_std = None if std is None else 1.0 / np.asarray(std, dtype=float)
        self.reset()

    def reset(self) -> None:
        c, k = self.kern.channels, self.kern.k
        self._bufs = [np.zeros(((k - 1) * d + 1, c), np.float32) for _, _, d in self.kern.conv]
        # For ring position p, the rows of the taps t-(k-1)d, ..., t-d, t (oldest first).
        self._taps = [np.array([[(p - (k - 1 - j) * d) % b.shape[0] for j in range(k)]
                                for p in range(b.shape[0])])
                      for (_, _, d), b in zip(self.kern.conv, self._bufs, strict=True)]
        self._pos = [0] * len(self._bufs)
        self.steps = 0

    def step(self, x: np.ndarray) -> dict[str, F32]:
        kern = self.kern
        w = kern.w
        if self._mean is not None:
            x = ((np.asarray(x, dtype=float) - self._mean) * self._inv_std).astype(np.float32)
        h = w["enc1.w"] @ np.asarray(x, dtype=np.float32) + w["enc1.b"]
        np.maximum(h, 0.0, out=h)
        h = w["enc2.w"] @ h + w["enc2.b"]
        np.maximum(h, 0.0, out=h)
        for idx in range(0, len(kern.conv), 2):
            res = h
            for li in (idx, idx + 1):
                flat, b, _ = kern.conv[li]
                buf = self._bufs[li]
                p = self._pos[li]
                buf[p] = h
                self._pos[li] = (p + 1) % buf.shape[0]
                h = flat @ buf[self._taps[li][p]].reshape(-1) + b
                np.maximum(h, 0.0, out=h)
            h = res + h
            np.maximum(h, 0.0, out=h)
        self.steps += 1
        return kern.heads_step(h)


class RustStreamState:
    """`StreamState` with the step in Rust: same outputs (to float32 rounding), one call."""

    def __init__(self, kernel: Kernel, mean: np.ndarray | None = None,
                 std: np.ndarray | None = None) -> None:
        if TcnStream is None:
            raise RuntimeError("this tatic_core has no TcnStream (rebuild it)")
        self.kern = kernel
        self.rust = TcnStream(kernel.w, kernel.k, kernel.dilations, mean, std,
                              half=kernel.half)

    @property
    def steps(self) -> int:
        return self.rust.steps

    def reset(self) -> None:
        self.rust.reset()

    def step(self, x: np.ndarray) -> dict[str, F32]:
        # A fresh output array per step: callers may keep the returned dict's views.
        return split_outputs(self.rust.step(x))
