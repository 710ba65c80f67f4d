"""A randomly initialised intent TCN with non-trivial frozen batch-norm statistics, so that
folding BN into the weights is really exercised (shared by the kernel-equality tests)."""

from __future__ import annotations

import torch

from tatic.intent.net import IntentTCN, MaskedBatchNorm, NetConfig

D = 19  # the default canonical feature spec


def random_net(seed: int = 0, channels: int = 128) -> IntentTCN:
    torch.manual_seed(seed)
    net = IntentTCN(NetConfig(d_in=D, channels=channels, loc_columns=tuple(range(11, 19))))
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, MaskedBatchNorm):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
    return net.eval()
