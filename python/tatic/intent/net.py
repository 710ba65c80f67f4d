"""The causal multi-task TCN of Sec. IV-D (Eq. 18-20), in torch (training and reference).

x[t] -> MLP encoder (Eq. 18) -> L residual blocks of two causal dilated convolutions
(kernel k, dilations 1, 2, 4, ...) -> last-step pooling (Eq. 19: the causal output at t) ->
decoupled classification and regression necks (Eq. 20) -> the heads of the model map (Eq. 9):
operator logits (5), target logits (2), direction (3, normalised), magnitude, speed scale,
safety margin (each squashed into its [0, 1] domain by a sigmoid).

Run on a whole sequence (B, N, D), the output at every step t is that of the window ending
at t (causal padding), so one pass trains every window. Batch norm is masked (padding never
enters its statistics) and frozen at inference (eval mode uses the running statistics).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import Tensor, nn

from tatic.taxonomy import N_OPERATORS, N_TARGETS

HEADS = ("op", "tgt", "dir", "mag", "spd", "saf")


@dataclass(frozen=True)
class NetConfig:
    d_in: int
    channels: int = 128
    levels: int = 6
    kernel: int = 3
    neck: int = 64
    dropout: float = 0.1
    loc_dropout: float = 0.3  # probability of zeroing the whole localization subvector
    loc_columns: tuple[int, ...] = ()

    @property
    def dilations(self) -> list[int]:
        return [2**i for i in range(self.levels)]

    @property
    def receptive_field(self) -> int:
        # Two convolutions per block, each reaching (k - 1) * d steps back.
        return 1 + 2 * (self.kernel - 1) * sum(self.dilations)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["loc_columns"] = list(self.loc_columns)
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> NetConfig:
        d = dict(d)
        d["loc_columns"] = tuple(d.get("loc_columns", ()))
        return NetConfig(**d)


class MaskedBatchNorm(nn.BatchNorm1d):
    """BatchNorm over channels of (B, C, N) whose training statistics skip padded steps."""

    def forward(self, x: Tensor, mask: Tensor | None = None) -> Tensor:  # type: ignore[override]
        if not self.training or mask is None:
            return super().forward(x)
        m = mask[:, None, :].to(x.dtype)  # (B, 1, N)
        n = m.sum().clamp_min(1.0)
        mean = (x * m).sum(dim=(0, 2)) / n
        var = (((x - mean[None, :, None]) ** 2) * m).sum(dim=(0, 2)) / n
        with torch.no_grad():
            mom = self.momentum if self.momentum is not None else 0.1
            unbiased = var * n / (n - 1).clamp_min(1.0)
            self.running_mean.mul_(1 - mom).add_(mom * mean)
            self.running_var.mul_(1 - mom).add_(mom * unbiased)
            self.num_batches_tracked.add_(1)
        y = (x - mean[None, :, None]) / torch.sqrt(var[None, :, None] + self.eps)
        return y * self.weight[None, :, None] + self.bias[None, :, None]


class CausalConv(nn.Conv1d):
    """Conv1d with left padding only: output t sees inputs t - (k-1) d .. t."""

    def __init__(self, c: int, k: int, d: int) -> None:
        super().__init__(c, c, k, dilation=d)
        self.left = (k - 1) * d

    def forward(self, x: Tensor) -> Tensor:  # type: ignore[override]
        return super().forward(nn.functional.pad(x, (self.left, 0)))


class Block(nn.Module):
    def __init__(self, c: int, k: int, d: int, dropout: float) -> None:
        super().__init__()
        self.conv1, self.bn1 = CausalConv(c, k, d), MaskedBatchNorm(c)
        self.conv2, self.bn2 = CausalConv(c, k, d), MaskedBatchNorm(c)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, mask: Tensor | None) -> Tensor:
        h = self.drop(torch.relu(self.bn1(self.conv1(x), mask)))
        h = self.drop(torch.relu(self.bn2(self.conv2(h), mask)))
        return torch.relu(x + h)


class IntentTCN(nn.Module):
    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        self.cfg = cfg
        c = cfg.channels
        self.enc1, self.enc_bn1 = nn.Linear(cfg.d_in, c), MaskedBatchNorm(c)
        self.enc2, self.enc_bn2 = nn.Linear(c, c), MaskedBatchNorm(c)
        self.blocks = nn.ModuleList(Block(c, cfg.kernel, d, cfg.dropout) for d in cfg.dilations)
        self.neck_cls = nn.Linear(c, cfg.neck)
        self.neck_reg = nn.Linear(c, cfg.neck)
        self.head_op = nn.Linear(cfg.neck, N_OPERATORS)
        self.head_tgt = nn.Linear(cfg.neck, N_TARGETS)
        self.head_dir = nn.Linear(cfg.neck, 3)
        self.head_scalar = nn.Linear(cfg.neck, 3)  # magnitude, speed scale, safety margin
        loc = torch.zeros(cfg.d_in, dtype=torch.bool)
        loc[list(cfg.loc_columns)] = True
        self.register_buffer("loc_mask", loc, persistent=False)

    def n_params(self) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    def _enc_bn(self, lin: nn.Linear, bn: MaskedBatchNorm, x: Tensor, mask: Tensor | None
                ) -> Tensor:
        h = lin(x).transpose(1, 2)  # (B, C, N)
        return torch.relu(bn(h, mask)).transpose(1, 2)

    def forward(self, x: Tensor, mask: Tensor | None = None) -> dict[str, Tensor]:
        """x (B, N, D) standardized features; mask (B, N) valid steps. Outputs per step."""
        if self.training and self.cfg.loc_dropout > 0 and bool(self.loc_mask.any()):
            # Independent dropout of the localization subvector [j, s], per sample and step.
            drop = torch.rand(x.shape[:2], device=x.device) < self.cfg.loc_dropout
            x = torch.where(drop[..., None] & self.loc_mask, torch.zeros_like(x), x)
        h = self._enc_bn(self.enc1, self.enc_bn1, x, mask)
        h = self._enc_bn(self.enc2, self.enc_bn2, h, mask).transpose(1, 2)  # (B, C, N)
        for blk in self.blocks:
            h = blk(h, mask)
        h = h.transpose(1, 2)  # (B, N, C): position t is last-step pooling of X[t] (Eq. 19)
        return heads(self, h)


def heads(net: IntentTCN, h: Tensor) -> dict[str, Tensor]:
    hc = torch.relu(net.neck_cls(h))
    hr = torch.relu(net.neck_reg(h))
    d = net.head_dir(hr)
    sc = torch.sigmoid(net.head_scalar(hr))
    return {"op": net.head_op(hc), "tgt": net.head_tgt(hc),
            "dir_raw": d, "dir": d / d.norm(dim=-1, keepdim=True).clamp_min(1e-6),
            "mag": sc[..., 0], "spd": sc[..., 1], "saf": sc[..., 2]}


def _fold_bn(w: Tensor, b: Tensor, bn: nn.BatchNorm1d) -> tuple[Tensor, Tensor]:
    """Fold eval-mode BN after a linear/conv map into its weights (output channel first)."""
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    shape = (-1,) + (1,) * (w.dim() - 1)
    return w * scale.reshape(shape), (b - bn.running_mean) * scale + bn.bias


@torch.no_grad()
def export_inference(net: IntentTCN) -> dict[str, Tensor]:
    """Weights for inference, batch norm folded in (the frozen-BN model), float32."""
    out: dict[str, Tensor] = {}
    out["enc1.w"], out["enc1.b"] = _fold_bn(net.enc1.weight, net.enc1.bias, net.enc_bn1)
    out["enc2.w"], out["enc2.b"] = _fold_bn(net.enc2.weight, net.enc2.bias, net.enc_bn2)
    for i, blk in enumerate(net.blocks):
        for j, (conv, bn) in enumerate(((blk.conv1, blk.bn1), (blk.conv2, blk.bn2)), 1):
            w, b = _fold_bn(conv.weight, conv.bias, bn)  # w (C_out, C_in, k)
            out[f"block{i}.conv{j}.w"], out[f"block{i}.conv{j}.b"] = w, b
    for name in ("neck_cls", "neck_reg", "head_op", "head_tgt", "head_dir", "head_scalar"):
        mod = getattr(net, name)
        out[f"{name}.w"], out[f"{name}.b"] = mod.weight, mod.bias
    return {k: v.detach().float().contiguous().clone() for k, v in out.items()}
