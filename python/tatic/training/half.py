"""A trained TCN with its convolution weights stored as float16.

    python -m tatic.training.half SRC DST

The convolutions hold 98 % of the TCN's weights; one streaming step reads all of them, and on
the float32 model that is more than a core's L2 cache, so the step streams them from L3 and
that bounds it (docs/results.md, Speed). Rounded to float16 (nearest even), they are half the
bytes; the Rust kernel keeps them as halves where the CPU converts halves in hardware (F16C)
and computes every product and sum in float32, as the numpy kernel does on the same values.

The derived model is a new artifact (its own sha256 and model id); its card keeps the
parent's training record and metrics, says they were measured on the parent, and records the
largest change of a logit over a probe sequence. Whether decisions change on real data is a
measurement, not an assumption: `tatic evaluate` both on the same split.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from tatic.errors import TaticError, run_main
from tatic.intent.stream import Kernel, conv_names, round_half


def _probe_change(w32: dict[str, np.ndarray], w16: dict[str, np.ndarray], card: dict[str, Any]
                  ) -> float:
    """Largest |logit change| of the operator head over a fixed random standardised input
    sequence of 200 steps (numpy kernels, both)."""
    arch = card["architecture"]
    k, dil = int(arch["kernel"]), list(arch["dilations"])
    a, b = Kernel(w32, k, dil).stream("numpy"), Kernel(w16, k, dil).stream("numpy")
    rng = np.random.default_rng(0)
    d = w32["enc1.w"].shape[1]
    worst = 0.0
    for _ in range(200):
        x = rng.standard_normal(d).astype(np.float32)
        worst = max(worst, float(np.max(np.abs(a.step(x)["op"] - b.step(x)["op"]))))
    return worst


def convert(src: str | Path, dst: str | Path) -> dict[str, Any]:
    """Write DST (.safetensors + .json) from the TCN at SRC with float16 convolutions."""
    from safetensors.numpy import load_file, save_file

    from tatic.intent.api import load, paths, sha256

    model = load(src)  # checks the card and the weights' digest
    card = json.loads(json.dumps(model.card))
    if card.get("kind", "tcn") != "tcn":
        raise TaticError(f"{src}: a {card.get('kind')} model has no convolutions to halve")
    swp, _ = paths(src)
    w32 = load_file(str(swp))
    if model.kernel.half:
        raise TaticError(f"{src}: its convolution weights are float16 already")
    w16: dict[str, np.ndarray] = dict(w32)
    for name in conv_names(w32):
        w16[name] = round_half(w32[name], name).astype(np.float16)
    wpath, cpath = paths(dst)
    if wpath.resolve() == swp.resolve():
        raise TaticError("DST must differ from SRC (the parent stays as it is)")
    wpath.parent.mkdir(parents=True, exist_ok=True)
    save_file(w16, str(wpath), metadata={"format": "tatic-intent-tcn/1"})
    wpath.chmod(0o644)
    digest = sha256(wpath)
    parent = {"model_id": card["model_id"], "sha256": card["weights"]["sha256"]}
    card["model_id"] = f"tcn-{digest[:12]}"
    card["weights"] = {"file": wpath.name, "sha256": digest, "tensors": sorted(w16),
                       "conv_dtype": "float16",
                       "derived_from": parent | {
                           "how": "convolution weights rounded to float16, nearest even "
                                  "(python -m tatic.training.half)",
                           "max_op_logit_change_on_probe": _probe_change(w32, w16, card)}}
    if card.get("metrics"):
        card["metrics_measured_on"] = parent["model_id"]
    cpath.write_text(json.dumps(card, indent=1, default=float) + "\n")
    return card


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tatic.training.half", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("src", help="a TCN model path (as `tatic evaluate --model` takes)")
    p.add_argument("dst", help="the derived model's path (writes DST.safetensors + .json)")
    a = p.parse_args(argv)
    card = convert(a.src, a.dst)
    d = card["weights"]["derived_from"]
    print(f"wrote {card['weights']['file']} + card ({card['model_id']}, from {d['model_id']}; "
          f"largest operator-logit change on the probe {d['max_op_logit_change_on_probe']:.2e})")
    return 0


if __name__ == "__main__":
    run_main(main)
