"""Training the TCN (Sec. IV-D4): sequence training, masked multi-task losses, Eq. 21-22.

    tatic train --data DIR --out FILE [--config FILE]

Sequences are detected contact episodes (`data.contact_sequence`); the causal network runs
once over each and every labelled step contributes a loss (the window ending at that step).
Losses: focal cross-entropy (operator), masked cross-entropy (Switch target), the masked
cosine loss of Eq. 21 (Guide direction), masked MSE (magnitude, speed scale, safety margin),
combined by homoscedastic uncertainty weighting (Eq. 22) whose log-variances are excluded
from weight decay. AdamW, cosine schedule, early stopping on the validation split, fixed
seeds; then temperature scaling on validation and the export of BN-folded weights + card.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tatic.config import from_dict, load_toml, to_dict
from tatic.errors import TaticError
from tatic.features.spec import DEFAULT_BLOCKS, FeatureSpec
from tatic.intent.decision import DecisionParams
from tatic.training.data import Table, contact_sequence, load_table, targets

TASKS = ("op", "dir", "mag", "spd", "saf", "tgt")


@dataclass(frozen=True)
class ModelSection:
    channels: int = 128
    levels: int = 6
    kernel: int = 3
    neck: int = 64
    dropout: float = 0.3
    loc_dropout: float = 0.3


@dataclass(frozen=True)
class TrainConfig:
    representation: str = "canonical"
    blocks: tuple[str, ...] = DEFAULT_BLOCKS  # add "acc" for the contact-episode block
    augment_se2: bool = False  # world representation only: random yaw + planar shift
    se2_yaw_deg: float = 180.0  # uniform yaw over the full circle
    se2_shift: float = 0.15  # m
    epochs: int = 40
    batch: int = 32
    lr: float = 1e-3
    weight_decay: float = 5e-2
    focal_gamma: float = 2.0
    patience: int = 10  # epochs without validation improvement before stopping
    max_steps: int = 64  # train on the first 64 steps (1.28 s) of each contact sequence:
    #                      the commit rule decides within 50 steps, later steps cost time only
    seed: int = 0
    threads: int = 1
    time_limit_s: float = 1500.0  # stop training (keep the best epoch) past this
    input_noise: float = 0.0  # std of Gaussian noise on the standardized inputs (training)
    uncertainty_weighting: bool = True  # Eq. 22; False: every task weight 1 (ablation)
    tune_threshold: bool = True  # pick the abstain threshold on val (episode macro-F1)
    model: ModelSection = field(default_factory=ModelSection)
    decision: DecisionParams = field(default_factory=DecisionParams)

    def validate(self, where: str) -> None:
        FeatureSpec(representation=self.representation, blocks=tuple(self.blocks))


def load_config(path: str | Path | None, overrides: dict[str, Any] | None = None
                ) -> TrainConfig:
    from tatic.config import merge

    data: dict[str, Any] = load_toml(path).get("train", {}) if path else {}
    if path and not data:
        raise TaticError(f"train config {path} has no [train] table")
    return from_dict(TrainConfig, merge(data, overrides or {}), "train")


@dataclass
class Batchable:
    """Padded sequences of one split: numpy arrays (S, N, ...)."""

    x: np.ndarray
    valid: np.ndarray
    y: dict[str, np.ndarray]
    episodes: np.ndarray


def sequences(tab: Table, idx: np.ndarray, spec: FeatureSpec, max_steps: int = 10**6
              ) -> Batchable:
    cols = np.asarray(spec.columns)
    seqs = []
    for i in idx:
        _, s = contact_sequence(tab, int(i), spec.release_steps)
        if s is not None:
            stop = min(s.rows.stop, s.rows.start + max_steps)
            if stop - s.rows.start > s.label_from:  # at least one labelled step
                seqs.append(type(s)(s.episode, slice(s.rows.start, stop), s.start_step,
                                    s.label_from))
    if not seqs:
        raise TaticError("no detected contact episodes to train on")
    n = max(s.rows.stop - s.rows.start for s in seqs)
    d = len(cols)
    x = np.zeros((len(seqs), n, d), np.float32)
    valid = np.zeros((len(seqs), n), bool)
    ys: dict[str, np.ndarray] = {}
    for k, s in enumerate(seqs):
        m = s.rows.stop - s.rows.start
        x[k, :m] = tab.x_all[s.rows][:, cols]
        valid[k, :m] = True
        for key, v in targets(tab, s, spec.representation).items():
            if key not in ys:
                ys[key] = np.zeros((len(seqs), n) + v.shape[1:], v.dtype)
            ys[key][k, :m] = v
    return Batchable(x=x, valid=valid, y=ys, episodes=np.array([s.episode for s in seqs]))


def norm_stats(b: Batchable) -> tuple[np.ndarray, np.ndarray]:
    rows = b.x[b.valid].astype(float)
    mean = rows.mean(axis=0)
    std = rows.std(axis=0)
    std = np.where(std < 1e-6, 1.0, std)
    return mean, std


def _yaw(c: float, s: float, v: Any) -> Any:
    out = v.clone()
    out[..., 0] = c * v[..., 0] - s * v[..., 1]
    out[..., 1] = s * v[..., 0] + c * v[..., 1]
    return out


def augment_se2(x: Any, y: dict[str, Any], spec: FeatureSpec, cfg: TrainConfig,
                mean: Any, std: Any, gen: Any) -> tuple[Any, dict[str, Any]]:
    """World representation: rotate / shift the whole layout about the robot's base axis."""
    import torch

    names = list(spec.names)
    b = x.shape[0]
    yaw = (torch.rand(b, generator=gen) * 2 - 1) * math.radians(cfg.se2_yaw_deg)
    shift = (torch.rand(b, 2, generator=gen) * 2 - 1) * cfg.se2_shift
    c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    raw = x * std + mean
    for prefix in ("f_w", "p_ee", "v_hat"):
        if f"{prefix}_x" not in names:
            continue
        ix = [names.index(f"{prefix}_{a}") for a in "xyz"]
        v = raw[..., ix]
        v = _yaw(c, s, v)
        if prefix == "p_ee":
            v[..., 0] += shift[:, None, 0]
            v[..., 1] += shift[:, None, 1]
        raw[..., ix] = v
    y = dict(y)
    y["dir"] = _yaw(c, s, y["dir"])
    return (raw - mean) / std, y


def focal_loss(logits: Any, target: Any, gamma: float) -> Any:
    import torch

    logp = torch.log_softmax(logits, dim=-1)
    lp = logp.gather(-1, target[..., None])[..., 0]
    return -((1 - lp.exp()) ** gamma) * lp


def task_losses(out: dict[str, Any], y: dict[str, Any], gamma: float) -> dict[str, Any]:
    """Batch-reduced loss per task (masked means over labelled steps)."""
    import torch

    def mmean(v: Any, m: Any) -> Any:
        m = m.float()
        return (v * m).sum() / m.sum().clamp_min(1.0)

    ce = torch.nn.functional.cross_entropy
    cos = (out["dir_raw"] * y["dir"]).sum(-1) / (
        out["dir_raw"].norm(dim=-1).clamp_min(1e-6) * y["dir"].norm(dim=-1).clamp_min(1e-6))
    return {
        "op": mmean(focal_loss(out["op"], y["op"], gamma), y["op_mask"]),
        "dir": mmean(1 - cos, y["dir_mask"]),  # Eq. 21
        "mag": mmean((out["mag"] - y["mag"]) ** 2, y["mag_mask"]),
        "spd": mmean((out["spd"] - y["spd"]) ** 2, y["spd_mask"]),
        "saf": mmean((out["saf"] - y["saf"]) ** 2, y["saf_mask"]),
        "tgt": mmean(ce(out["tgt"].transpose(1, 2), y["tgt"], reduction="none"), y["tgt_mask"]),
    }


def _to_torch(b: Batchable, idx: np.ndarray) -> tuple[Any, Any, dict[str, Any]]:
    import torch

    x = torch.from_numpy(b.x[idx])
    valid = torch.from_numpy(b.valid[idx])
    y = {}
    for k, v in b.y.items():
        t = torch.from_numpy(v[idx])
        y[k] = t.float() if t.dtype == torch.float64 else (t.long() if k in ("op", "tgt") else t)
    return x, valid, y


def _macro_f1(pred: np.ndarray, true: np.ndarray, k: int) -> float:
    f1s = []
    for c in range(k):
        tp = np.sum((pred == c) & (true == c))
        fp = np.sum((pred == c) & (true != c))
        fn = np.sum((pred != c) & (true == c))
        f1s.append(2 * tp / max(2 * tp + fp + fn, 1))
    return float(np.mean(f1s))


def evaluate_windows(net: Any, b: Batchable, mean: Any, std: Any) -> tuple[float, float,
                                                                           np.ndarray,
                                                                           np.ndarray]:
    """Validation: (window macro-F1, unweighted loss sum, logits, labels) at labelled steps."""
    import torch

    from tatic.taxonomy import N_OPERATORS

    net.eval()
    with torch.no_grad():
        x, valid, y = _to_torch(b, np.arange(b.x.shape[0]))
        out = net((x - mean) / std, valid)
        loss = sum(task_losses(out, y, 0.0).values())
        m = y["op_mask"]
        logits = out["op"][m].numpy()
        labels = y["op"][m].numpy()
    return _macro_f1(logits.argmax(-1), labels, N_OPERATORS), float(loss), logits, labels


def fit_temperature(logits: np.ndarray, labels: np.ndarray) -> float:
    """Post-hoc temperature scaling: the T minimising validation NLL (golden-section on log T)."""
    def nll(log_t: float) -> float:
        z = logits / math.exp(log_t)
        z = z - z.max(axis=1, keepdims=True)
        lse = np.log(np.exp(z).sum(axis=1))
        return float(np.mean(lse - z[np.arange(z.shape[0]), labels]))

    lo, hi = math.log(0.05), math.log(20.0)
    g = (math.sqrt(5) - 1) / 2
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    for _ in range(60):
        if nll(a) < nll(b):
            hi = b
        else:
            lo = a
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    return math.exp((lo + hi) / 2)


def train(data: str | Path, out: str | Path, cfg: TrainConfig,
          est_config: dict[str, Any] | None = None, tab: Table | None = None,
          progress: bool = True, log: Any = None) -> dict[str, Any]:
    """Train, calibrate and write `out` (.safetensors + .json card). Returns the card."""
    import torch

    from tatic.features.estimated import config_fingerprint, default_estimator_config
    from tatic.intent import net as netmod

    t_start = time.time()
    if log is None:
        log = (lambda msg: print(msg, file=sys.stderr, flush=True)) if progress else \
            (lambda msg: None)
    torch.set_num_threads(max(1, cfg.threads))
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    est_config = est_config or default_estimator_config()
    spec = FeatureSpec(representation=cfg.representation, blocks=tuple(cfg.blocks))
    tab = tab or load_table(data, spec, est_config, progress=progress)
    train_idx = np.flatnonzero(tab.part == "train")
    val_idx = np.flatnonzero(tab.part == "val")
    if train_idx.size == 0 or val_idx.size == 0:
        raise TaticError(f"{data} needs train and val episodes (manifest 'part'); it has "
                         f"{train_idx.size} train and {val_idx.size} val")
    tr = sequences(tab, train_idx, spec, cfg.max_steps)
    va = sequences(tab, val_idx, spec, cfg.max_steps)
    mean_np, std_np = norm_stats(tr)
    mean = torch.from_numpy(mean_np.astype(np.float32))
    std = torch.from_numpy(std_np.astype(np.float32))
    ncfg = netmod.NetConfig(d_in=spec.dim, channels=cfg.model.channels, levels=cfg.model.levels,
                            kernel=cfg.model.kernel, neck=cfg.model.neck,
                            dropout=cfg.model.dropout, loc_dropout=cfg.model.loc_dropout,
                            loc_columns=tuple(spec.loc_columns))
    net = netmod.IntentTCN(ncfg)
    n_params = net.n_params()
    log(f"  TCN: {n_params:,} parameters (C={ncfg.channels}, L={ncfg.levels}, "
        f"k={ncfg.kernel}, receptive field {ncfg.receptive_field} steps); D={spec.dim}; "
        f"{tr.x.shape[0]} train / {va.x.shape[0]} val contact sequences")
    log_var = torch.nn.Parameter(torch.zeros(len(TASKS)))
    opt = torch.optim.AdamW([{"params": net.parameters(), "weight_decay": cfg.weight_decay},
                             {"params": [log_var], "weight_decay": 0.0}], lr=cfg.lr)
    steps_per_epoch = max(1, math.ceil(tr.x.shape[0] / cfg.batch))
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs * steps_per_epoch)
    gen = torch.Generator().manual_seed(cfg.seed)
    best: tuple[float, float] = (-1.0, -1.0)
    best_state: dict[str, Any] | None = None
    best_epoch, stale, history = 0, 0, []
    for epoch in range(1, cfg.epochs + 1):
        net.train()
        perm = torch.randperm(tr.x.shape[0], generator=gen).numpy()
        total = 0.0
        for bi in range(steps_per_epoch):
            idx = perm[bi * cfg.batch:(bi + 1) * cfg.batch]
            x, valid, y = _to_torch(tr, idx)
            xs = (x - mean) / std
            if cfg.augment_se2 and spec.representation == "world":
                xs, y = augment_se2(xs, y, spec, cfg, mean, std, gen)
            if cfg.input_noise > 0:
                xs = xs + cfg.input_noise * torch.randn(xs.shape, generator=gen)
            losses = task_losses(net(xs, valid), y, cfg.focal_gamma)
            if cfg.uncertainty_weighting:
                loss = sum(torch.exp(-log_var[k]) * losses[t] + log_var[k]  # Eq. 22
                           for k, t in enumerate(TASKS))
            else:
                loss = sum(losses.values())
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 5.0)
            opt.step()
            sched.step()
            total += float(loss.detach())
        f1, vloss, _, _ = evaluate_windows(net, va, mean, std)
        ep_f1 = val_episode_f1(net, spec, mean_np, std_np, tab, cfg.decision)
        history.append({"epoch": epoch, "train_loss": total / steps_per_epoch,
                        "val_loss": vloss, "val_window_macro_f1": f1,
                        "val_episode_macro_f1": ep_f1})
        # Early stopping on what is deployed: the committed decisions' macro-F1 on val (best
        # over the threshold grid), then the window-level macro-F1.
        improved = (ep_f1, f1) > best
        if improved:
            best, best_epoch, stale = (ep_f1, f1), epoch, 0
            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
        else:
            stale += 1
        log(f"  epoch {epoch:3d}/{cfg.epochs}  train loss {total / steps_per_epoch:8.4f}  "
            f"val loss {vloss:7.4f}  val macro-F1 window {f1:.3f} episode {ep_f1:.3f}"
            f"{'  *' if improved else ''}  [{time.time() - t_start:5.0f} s]")
        if stale >= cfg.patience:
            log(f"  early stop: no validation improvement for {cfg.patience} epochs")
            break
        if time.time() - t_start > cfg.time_limit_s:
            log(f"  time limit {cfg.time_limit_s:.0f} s reached")
            break
    assert best_state is not None
    net.load_state_dict(best_state)
    _, _, logits, labels = evaluate_windows(net, va, mean, std)
    temperature = fit_temperature(logits, labels)
    log(f"  best epoch {best_epoch} (val episode macro-F1 {best[0]:.3f}, window "
        f"{best[1]:.3f}); "
        f"temperature {temperature:.3f}")
    card = write_model(out, net, spec, mean_np, std_np, temperature, cfg, est_config,
                       config_fingerprint(est_config), tab, n_params,
                       {"best_epoch": best_epoch, "history": history,
                        "train_seconds": time.time() - t_start,
                        "val_episode_macro_f1": best[0], "val_window_macro_f1": best[1]})
    log(f"  abstain threshold {card['decision']['threshold']} (chosen on val episode macro-F1)")
    return card


THRESHOLDS = (0.4, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9)


def val_episode_f1(net: Any, spec: FeatureSpec, mean: np.ndarray, std: np.ndarray, tab: Table,
                   params: DecisionParams) -> float:
    """Validation episode macro-F1 of the current weights (best over the threshold grid)."""
    from tatic.intent import net as netmod

    net.eval()
    weights = {k: v.numpy() for k, v in netmod.export_inference(net).items()}
    card = {"feature_spec": spec.to_dict(), "model_id": "training",
            "architecture": {"kernel": net.cfg.kernel, "dilations": net.cfg.dilations},
            "normalization": {"mean": mean.tolist(), "std": std.tolist()},
            "calibration": {"temperature": 1.0}, "decision": to_dict(params)}
    _, rows = tune_threshold(card, weights, tab, params)
    return max(r["val_episode_macro_f1"] for r in rows)


def tune_threshold(card: dict[str, Any], weights: dict[str, np.ndarray], tab: Table,
                   params: DecisionParams) -> tuple[float, list[dict[str, float]]]:
    """The abstain threshold maximising validation episode macro-F1 (abstentions count as
    errors there, so this trades coverage against committed accuracy on held-out data)."""
    from dataclasses import replace

    from tatic.intent.api import IntentModel
    from tatic.training.evaluate import decide, macro_f1, stream_episodes

    model = IntentModel(card, weights)
    idx = np.flatnonzero(tab.part == "val")
    streams = stream_episodes(model, tab, idx)
    rows = []
    for th in THRESHOLDS:
        dp = replace(params, threshold=th)
        pred = np.array([decide(tab, s, model.temperature, dp, model.spec.semantic_stride).pred
                         for s in streams])
        rows.append({"threshold": th, "val_episode_macro_f1": macro_f1(pred, tab.op[idx])})
    best = max(rows, key=lambda r: (r["val_episode_macro_f1"], r["threshold"]))
    return float(best["threshold"]), rows


def write_model(out: str | Path, net: Any, spec: FeatureSpec, mean: np.ndarray,
                std: np.ndarray, temperature: float, cfg: TrainConfig,
                est_config: dict[str, Any], est_fp: str, tab: Table, n_params: int,
                training: dict[str, Any]) -> dict[str, Any]:
    import hashlib

    from safetensors.torch import save_file

    import tatic_core
    from tatic import __version__
    from tatic.features.estimated import default_robot
    from tatic.intent import net as netmod
    from tatic.intent.api import CARD_SCHEMA, paths, sha256

    wpath, cpath = paths(out)
    wpath.parent.mkdir(parents=True, exist_ok=True)
    tensors = netmod.export_inference(net)
    save_file(tensors, str(wpath), metadata={"format": "tatic-intent-tcn/1"})
    wpath.chmod(0o644)  # safetensors writes 0600; a shipped artifact must be world-readable
    digest = sha256(wpath)
    card = {
        "schema": CARD_SCHEMA,
        "model_id": f"tcn-{digest[:12]}",
        "created_by": f"tatic {__version__}",
        "architecture": net.cfg.to_dict() | {"dilations": net.cfg.dilations,
                                            "receptive_field": net.cfg.receptive_field,
                                            "parameters": n_params,
                                            "batch_norm": "folded into weights (frozen)"},
        "feature_spec": spec.to_dict(),
        # The robot whose (simulated) data the features came from: load_table's default.
        # The daemon compares it with the robot it runs ([service] robot_model).
        "robot": default_robot().name,
        "normalization": {"mean": mean.tolist(), "std": std.tolist()},
        "calibration": {"temperature": temperature, "fitted_on": "val"},
        "decision": to_dict(cfg.decision),
        "estimator": {"config": est_config, "fingerprint": est_fp,
                      "tatic_core_version": tatic_core.__version__},
        "training": {"config": to_dict(cfg),
                     "data": tab.meta,
                     "data_fingerprint": hashlib.sha256(
                         json.dumps(tab.meta, sort_keys=True).encode()).hexdigest()[:16]}
                    | training,
        "weights": {"file": wpath.name, "sha256": digest, "tensors": sorted(tensors)},
        "metrics": {},
    }
    if cfg.tune_threshold:
        th, table = tune_threshold(card, {k: v.numpy() for k, v in tensors.items()}, tab,
                                   cfg.decision)
        card["decision"]["threshold"] = th
        card["calibration"]["threshold_tuning"] = table
    cpath.write_text(json.dumps(card, indent=1, default=float) + "\n")
    return card
