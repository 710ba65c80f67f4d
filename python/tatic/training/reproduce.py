"""`tatic reproduce`: the paper's Tables I-IV on tatic's simulated benchmark, end to end.

    tatic reproduce [--out DIR] [--id-data D] [--ood-data D] [--persons-data D]
                    [--extra-data NAME=DIR ...] [--quick] [--seeds N] [--jobs N]

Without data directories it generates the default ID and OOD splits into OUT/data (through
the `tatic dataset generate` command, so this runtime module never imports the simulator).
Every model sees estimated features on the detected stream; figures are episode-level
committed decisions (tatic.training.evaluate). Quick mode: one seed, few epochs (a first look,
<= 10 min on 2 cores); full mode: `--seeds` seeds (default 3), mean +- std.

Writes OUT/reproduce.json (every number) and OUT/tables.md (the tables, beside the paper's).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from tatic.errors import TaticError
from tatic.features.spec import PAPER_BLOCKS, FeatureSpec
from tatic.training.data import load_table

PAPER = {
    "table1": {"guide": .862, "yield": .879, "slow": .926, "stop": .901, "switch": .951,
               "macro_f1": .904, "ece": .041, "ci95": [.887, .922]},
    "table2": {"kin": (.583, .524, .741, .182), "kin+ws": (.712, .557, .803, .149),
               "kin+ws+alg": (.841, .891, .872, .112), "full": (.904, .938, .916, .074)},
    "table3": {"world": (.921, .889, .614, .918, .901, .573),
               "world+se2": (.903, .891, .753, .907, .896, .706),
               "canonical": (.912, .904, .871, .914, .916, .887)},
    "table4": {"guide_direction_cos": (.031, .482, .641, .916, .891),
               "guide_magnitude_rmse": (.213, .156, .124, .074, .098),
               "slow_speed_rmse": (.184, .142, .113, .061, .079),
               "yield_safety_rmse": (.197, .152, .126, .086, .108),
               "switch_target_f1": (.500, .694, .781, .938, .921)},
}

ABLATION = {"kin": ("kin",), "kin+ws": ("kin", "ws"), "kin+ws+alg": ("kin", "ws", "alg")}


def _generate(split: str, out: Path) -> Path:
    if not (out / "manifest.json").is_file():
        print(f"[reproduce] generating the default {split} split into {out}", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "tatic", "dataset", "generate", "--split", split,
                        "--out", str(out)], check=True)
    return out


def _ms(vals: list[float | None]) -> tuple[float | None, float | None]:
    v = [x for x in vals if x is not None]
    if not v:
        return None, None
    return float(np.mean(v)), float(np.std(v))


def _fmt(mean: float | None, std: float | None) -> str:
    if mean is None:
        return "—"
    # A std that rounds to zero (the tree and linear fits do not depend on the seed) is none.
    return f"{mean:.3f}" if not std or std < 5e-4 else f"{mean:.3f} ± {std:.3f}"


def reproduce(out: Path, id_data: str | None = None, ood_data: str | None = None,
              persons_data: str | None = None, quick: bool = False, seeds: int = 3,
              est_config: dict[str, Any] | None = None, train_config: Any = None,
              jobs: int = 1, extra_data: dict[str, str] | None = None) -> dict[str, Any]:
    from tatic.features.estimated import default_estimator_config
    from tatic.training import baselines
    from tatic.training.evaluate import per_class
    from tatic.training.train import TrainConfig

    t_start = time.time()
    out.mkdir(parents=True, exist_ok=True)
    est = est_config or default_estimator_config()
    id_dir = Path(id_data) if id_data else _generate("id", out / "data" / "id")
    ood_dir = Path(ood_data) if ood_data else _generate("ood", out / "data" / "ood")
    pers_dir = Path(persons_data) if persons_data else None
    seed_list = [0] if quick else list(range(seeds))
    extras = dict(extra_data or {})
    clash = set(extras) & {"train", "test", "ood", "persons", "id"}
    if clash:
        raise TaticError(f"--extra-data names {sorted(clash)} are taken by the standard splits")
    # The paper's tables are on the paper's feature vector (Eq. 17), not tatic's default (+ rise).
    base = train_config if train_config is not None else TrainConfig(blocks=PAPER_BLOCKS)
    if quick and train_config is None:
        base = replace(base, epochs=8, patience=8, max_steps=48)
    tables: dict[str, dict[str, Any]] = {}
    for rep in ("canonical", "world"):
        spec = FeatureSpec(representation=rep)
        tables[rep] = {"id": load_table(id_dir, spec, est), "ood": load_table(ood_dir, spec, est)}
        if pers_dir is not None:
            tables[rep]["persons"] = load_table(pers_dir, spec, est)
        for name, d in extras.items():  # also fills the cache the workers read
            tables[rep][name] = load_table(d, spec, est)
    configs = [("full", base)] + [(k, replace(base, blocks=v)) for k, v in ABLATION.items()] + \
        [("world", replace(base, representation="world")),
         ("world+se2", replace(base, representation="world", augment_se2=True))]
    if "acc" not in base.blocks:
        configs.append(("full+acc", replace(base, blocks=tuple(base.blocks) + ("acc",))))
    jobs_list = [(name, replace(cfg, seed=seed), str(out / "models" / f"{name}-s{seed}"))
                 for name, cfg in configs for seed in seed_list]
    data_dirs = {"id": str(id_dir), "ood": str(ood_dir),
                 **({"persons": str(pers_dir)} if pers_dir is not None else {}), **extras}
    runs: dict[str, list[dict[str, Any]]] = {}
    print(f"[reproduce] {len(jobs_list)} TCN trainings on {jobs} process(es)", file=sys.stderr,
          flush=True)
    if jobs <= 1:
        for k, (name, cfg, path) in enumerate(jobs_list, 1):
            print(f"[reproduce] {k}/{len(jobs_list)} {name} seed {cfg.seed} "
                  f"({time.time() - t_start:.0f} s)", file=sys.stderr, flush=True)
            runs.setdefault(name, []).append(_train_and_score(cfg, path, data_dirs, est))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # spawn: torch and fork do not mix; every worker reads the feature cache written above.
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as ex:
            futs = {ex.submit(_train_and_score, cfg, path, data_dirs, est): (name, cfg.seed)
                    for name, cfg, path in jobs_list}
            done: dict[tuple[str, int], dict[str, Any]] = {}
            for k, f in enumerate(as_completed(futs), 1):
                done[futs[f]] = f.result()
                print(f"[reproduce] {k}/{len(jobs_list)} done: {futs[f][0]} seed {futs[f][1]} "
                      f"({time.time() - t_start:.0f} s)", file=sys.stderr, flush=True)
        for name, cfg, _ in jobs_list:
            runs.setdefault(name, []).append(done[(name, cfg.seed)])
    # Non-temporal learners on per-episode summaries of the same estimated features.
    spec = FeatureSpec(blocks=tuple(base.blocks))
    tabs = tables["canonical"]
    base_rows: dict[str, list[dict[str, Any]]] = {}
    for kind in ("trees", "mlp", "lin"):
        for seed in seed_list:
            print(f"[reproduce] baseline {kind} seed {seed} ({time.time() - t_start:.0f} s)",
                  file=sys.stderr, flush=True)
            m, h, info = baselines.fit_classifier(tabs["id"], spec, kind, seed,
                                                  threads=base.threads)
            row = {"seed": seed, "tuning": info}
            for split, tab, idx in (
                    ("train", tabs["id"], np.flatnonzero(tabs["id"].part == "train")),
                    ("test", tabs["id"], np.flatnonzero(tabs["id"].part == "test")),
                    ("ood", tabs["ood"], np.arange(len(tabs["ood"]))),
                    *((("persons", tabs["persons"],
                        np.flatnonzero(tabs["persons"].part == "test")
                        if (tabs["persons"].part == "test").any()
                        else np.arange(len(tabs["persons"]))),) if "persons" in tabs else ()),
                    *((name, tabs[name], np.arange(len(tabs[name]))) for name in extras)):
                pred = baselines.classify(tab, idx, spec, m, h, threads=base.threads)
                row[split] = {"macro_f1": per_class(pred, tab.op[idx])["macro_f1"]}
            if kind == "trees":
                row["regression"] = baselines.regression_table(
                    tabs["id"], spec, h, np.flatnonzero(tabs["id"].part == "test"), seed=seed,
                    threads=base.threads)
            base_rows.setdefault(kind, []).append(row)
    result = {"schema": "tatic.reproduce/1", "simulated": True, "quick": quick,
              "seeds": seed_list, "id_data": str(id_dir), "ood_data": str(ood_dir),
              "persons_data": str(pers_dir) if pers_dir else None, "extra_data": extras,
              "train_config": {"epochs": base.epochs, "patience": base.patience,
                               "max_steps": base.max_steps},
              "tcn": runs, "baselines": base_rows, "paper": PAPER,
              "seconds": time.time() - t_start}
    (out / "reproduce.json").write_text(json.dumps(result, indent=1, default=float) + "\n")
    md = render(result)
    (out / "tables.md").write_text(md)
    print(md)
    print(f"[reproduce] done in {result['seconds'] / 60:.1f} min; wrote {out / 'tables.md'}",
          file=sys.stderr)
    return result


def _train_and_score(cfg: Any, path: str, data_dirs: dict[str, str], est: dict[str, Any]
                     ) -> dict[str, Any]:
    """Train one TCN and score it on every split (a worker process when --jobs > 1)."""
    import torch

    from tatic.intent.api import load
    from tatic.training.evaluate import evaluate
    from tatic.training.train import train

    torch.set_num_threads(max(1, cfg.threads))
    spec = FeatureSpec(representation=cfg.representation)
    tabs = {k: load_table(d, spec, est, progress=False) for k, d in data_dirs.items()}
    train(data_dirs["id"], path, cfg, est, tab=tabs["id"], progress=False)
    model = load(path)
    row: dict[str, Any] = {"seed": cfg.seed, "model": path}
    standard = {"id", "ood", "persons"}
    for split, key, subset in (("train", "id", "train"), ("test", "id", "test"),
                               ("ood", "ood", "test"), ("persons", "persons", "test"),
                               *((k, k, "all") for k in data_dirs if k not in standard)):
        if key not in tabs:
            continue
        res = evaluate(model, None, est, subset=subset, progress=False, tab=tabs[key])
        row[split] = {"macro_f1": res["episode"]["macro_f1"],
                      "per_class": res["episode"]["per_class"],
                      "ci95": res["episode"]["macro_f1_ci95"],
                      "ece_before": res["calibration"]["ece_before"],
                      "ece_after": res["calibration"]["ece_after"],
                      "outcomes": res["episode"]["outcomes"],
                      "latency_ms": res["episode"]["latency_ms"],
                      "params": res["params"]}
    return row


def _get(rows: list[dict[str, Any]], *path: str) -> tuple[float | None, float | None]:
    vals = []
    for r in rows:
        v: Any = r
        for p in path:
            v = None if v is None else v.get(p)
        vals.append(v)
    return _ms(vals)


def _paper(vals: Any) -> str:
    if not vals:
        return "(beyond the paper)"
    return "[" + " / ".join(f"{v:.3f}" for v in vals) + "]"


def render(r: dict[str, Any]) -> str:
    tcn, bl, paper = r["tcn"], r["baselines"], r["paper"]
    n = len(r["seeds"])
    lines = [f"# tatic reproduce ({'quick' if r['quick'] else 'full'}: {n} seed(s), "
             f"{r['seconds'] / 60:.1f} min)", "",
             "Results on tatic's **simulated** benchmark (MuJoCo arm + simulated human), end "
             "to end: estimated features, detected onsets, episode-level committed decisions. "
             "The paper's figures (real arm, its own data) are in brackets.", ""]
    full = tcn["full"]
    lines += ["## Table I: per-class (ID test, full canonical TCN)", "",
              "| operator | precision | recall | F1 [paper] |", "|---|---|---|---|"]
    for op in ("guide", "yield", "slow", "stop", "switch"):
        p = _get(full, "test", "per_class", op, "precision")
        rc = _get(full, "test", "per_class", op, "recall")
        f = _get(full, "test", "per_class", op, "f1")
        lines.append(f"| {op} | {_fmt(*p)} | {_fmt(*rc)} | {_fmt(*f)} "
                     f"[{paper['table1'][op]:.3f}] |")
    lines += [f"| macro | | | {_fmt(*_get(full, 'test', 'macro_f1'))} "
              f"[{paper['table1']['macro_f1']:.3f}] |", "",
              f"ECE after temperature scaling: {_fmt(*_get(full, 'test', 'ece_after'))} "
              f"(before {_fmt(*_get(full, 'test', 'ece_before'))}) [paper {0.041}]; "
              f"trees baseline macro-F1 {_fmt(*_get(bl['trees'], 'test', 'macro_f1'))}.", ""]
    lines += ["## Table II: feature ablation (ID test)", "",
              "| features | op F1 | tgt F1 | dir cos | mag RMSE | paper [op / tgt / cos / rmse] |",
              "|---|---|---|---|---|---|"]
    for name in ("kin", "kin+ws", "kin+ws+alg", "full", "full+acc"):
        rows = tcn.get(name, [])
        if not rows:
            continue
        gt = ("test", "params", "gt_filtered")
        lines.append(f"| {name} | {_fmt(*_get(rows, 'test', 'macro_f1'))} | "
                     f"{_fmt(*_get(rows, *gt, 'switch_target_f1'))} | "
                     f"{_fmt(*_get(rows, *gt, 'guide_direction_cos'))} | "
                     f"{_fmt(*_get(rows, *gt, 'guide_magnitude_rmse'))} | "
                     f"{_paper(paper['table2'].get(name, ()))} |")
    lines.append(f"| trees (full features, summaries) | "
                 f"{_fmt(*_get(bl['trees'], 'test', 'macro_f1'))} | | | | |")
    lines += ["", "## Table III: canonicalization (episode macro-F1; Guide direction cosine)", "",
              "| representation | train F1 | ID test F1 | OOD F1 | train cos | ID cos | OOD cos "
              "| paper [F1 train / ID / OOD, cos train / ID / OOD] |",
              "|---|---|---|---|---|---|---|---|"]
    for name, key in (("world", "world"), ("world+se2", "world+se2"), ("canonical", "full")):
        rows = tcn.get(key, [])
        cs = [_fmt(*_get(rows, s, "params", "gt_filtered", "guide_direction_cos"))
              for s in ("train", "test", "ood")]
        lines.append(f"| {name} | {_fmt(*_get(rows, 'train', 'macro_f1'))} | "
                     f"{_fmt(*_get(rows, 'test', 'macro_f1'))} | "
                     f"{_fmt(*_get(rows, 'ood', 'macro_f1'))} | {' | '.join(cs)} | "
                     f"{_paper(paper['table3'][name])} |")
    for kind in ("trees", "mlp", "lin"):
        lines.append(f"| {kind} (canonical summaries) | "
                     f"{_fmt(*_get(bl[kind], 'train', 'macro_f1'))} | "
                     f"{_fmt(*_get(bl[kind], 'test', 'macro_f1'))} | "
                     f"{_fmt(*_get(bl[kind], 'ood', 'macro_f1'))} | | | | |")
    if any("persons" in x for x in full):
        lines += ["", f"New-persons split: TCN {_fmt(*_get(full, 'persons', 'macro_f1'))}, "
                      f"trees {_fmt(*_get(bl['trees'], 'persons', 'macro_f1'))}."]
    splits = ["test", "ood"] + (["persons"] if any("persons" in x for x in full) else []) + \
        list(r.get("extra_data") or {})
    lines += ["", "## Every split (episode macro-F1)", "",
              "`test`: the ID test split; `ood`, `persons`: those splits' test episodes (all "
              "if they have no test part); extra sets (`--extra-data`): all their episodes.",
              "", "| model | " + " | ".join(splits) + " |",
              "|---|" + "---|" * len(splits)]
    for name in ("full", "kin", "kin+ws", "kin+ws+alg", "world", "world+se2", "full+acc"):
        if tcn.get(name):
            lines.append(f"| TCN {name} | " + " | ".join(
                _fmt(*_get(tcn[name], sp, "macro_f1")) for sp in splits) + " |")
    for kind in ("trees", "mlp", "lin"):
        lines.append(f"| {kind} (canonical summaries) | " + " | ".join(
            _fmt(*_get(bl[kind], sp, "macro_f1")) for sp in splits) + " |")
    lines += ["", "## Table IV: regression (ID test)", "",
              "| target | mean | lin | mlp | trees | TCN GT-filt | TCN E2E | paper [mean / lin / "
              "mlp / GT / E2E] |", "|---|---|---|---|---|---|---|---|"]
    reg = [row.get("regression", {}) for row in bl["trees"]]
    for key in ("guide_direction_cos", "guide_magnitude_rmse", "slow_speed_rmse",
                "yield_safety_rmse", "switch_target_f1"):
        cells = [_fmt(*_ms([g.get(k, {}).get(key) for g in reg]))
                 for k in ("mean", "lin", "mlp", "trees")]
        gt = _fmt(*_get(full, "test", "params", "gt_filtered", key))
        e2e = _fmt(*_get(full, "test", "params", "e2e", key))
        lines.append(f"| {key} | {' | '.join(cells)} | {gt} | {e2e} | "
                     f"{_paper(paper['table4'][key])} |")
    lines.append("")
    return "\n".join(lines)
