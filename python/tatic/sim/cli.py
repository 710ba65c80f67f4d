"""`tatic dataset generate / evaluate / calibrate / audit / import`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tatic.sim.config import load_config


def register(sub: Any) -> None:
    ds = sub.add_parser("dataset", help="simulated pHRI datasets, and recordings as datasets",
                        description="Generate, score and audit simulated pHRI datasets; "
                        "import a recorded session as one.")
    ds_sub = ds.add_subparsers(dest="dataset_command", metavar="SUBCOMMAND")
    gen = ds_sub.add_parser("generate", help="generate the ID, OOD or new-persons split (MuJoCo "
                            "+ simulated human), HDF5 episodes + manifest.json")
    gen.add_argument("--split", required=True, choices=["id", "ood", "persons", "train"],
                     help="id: 100 trajectories x 5; ood: 50 reconfigured layouts x 5; persons: "
                     "50 x 5 by persons never seen in id; train: a training split of any size "
                     "(--episodes N, default 10,000) from the ID layout distribution, its own "
                     "trajectories and 120 persons of its own, stored compactly")
    gen.add_argument("--out", required=True, type=Path, help="output directory")
    gen.add_argument("--config", type=Path, default=None,
                     help="TOML overriding the shipped defaults (tatic/sim/configs/dataset.toml)")
    gen.add_argument("--episodes", type=int, default=None,
                     help="id/ood/persons: only the first N episodes of the split (the split "
                     "plan is unchanged); train: the split's size. An interrupted run with the "
                     "same arguments goes on where it stopped")
    gen.add_argument("--seed", type=int, default=None, help="overrides [dataset] seed")
    gen.add_argument("--workers", type=int, default=1, help="parallel processes")
    gen.add_argument("--shard", default=None, metavar="I/N",
                     help="generate trajectories with index %% N == I (disjoint slices)")
    gen.add_argument("--robot", choices=["none", "daemon"], default=None,
                     help="overrides [reaction] robot: none (the default, benchmark v3's "
                     "recording: the nominal reference whatever the push) or daemon (the arm "
                     "reacts as deployed, through the daemon's code, and the person responds "
                     "to what it did; docs/dataset.md, 'Episodes with a reacting robot')")
    gen.add_argument("--engine", choices=["rule", "model"], default=None,
                     help="with --robot daemon: the daemon's engine (overrides [reaction] "
                     "engine; default rule)")
    gen.add_argument("--quiet", action="store_true", help="no progress on stderr")
    gen.add_argument("--force", action="store_true",
                     help="write into a non-empty directory that holds no tatic dataset "
                     "(an earlier tatic dataset there is always replaced cleanly)")
    gen.set_defaults(handler=_generate)
    ev = ds_sub.add_parser("evaluate", help="score tatic_core's contact estimator on a generated "
                           "split against its ground truth (detection, isolation, fit)")
    ev.add_argument("data", type=Path, help="a directory written by `tatic dataset generate`")
    ev.add_argument("--config", default=None,
                    help="estimator config: a JSON object or a JSON/TOML file (default: the "
                    "shipped tatic/estimation/estimator.toml)")
    ev.add_argument("--out", type=Path, default=None, help="also write the results as JSON")
    ev.add_argument("--table", type=Path, default=None,
                    help="write the full per-link table (Markdown) here (default: beside "
                    "--out as .md, else tatic-out/evaluate-DATA-SUBSET.md)")
    ev.add_argument("--max", type=_positive, default=None, help="only the first N episodes")
    ev.add_argument("--subset", choices=["all", "train", "val", "test"], default="all",
                    help="trajectory-level subset from the manifest (default: all)")
    ev.set_defaults(handler=_evaluate)
    cal = ds_sub.add_parser("calibrate", help="set the detector's thresholds from the free "
                            "motion of a generated split (noise per joint)")
    cal.add_argument("data", type=Path)
    cal.add_argument("--observer", choices=["residual", "momentum"], default="residual")
    cal.add_argument("--subset", choices=["all", "train", "val", "test"], default="train")
    cal.add_argument("--k-tau", type=float, default=3.0,
                     help="Eq. 5 threshold per joint, in RMS units of its free-motion residual")
    cal.add_argument("--margin", type=float, default=1.25,
                     help="theta_tau = margin x the largest free-motion eta_bar")
    cal.add_argument("--max", type=_positive, default=None)
    cal.add_argument("--out", type=Path, default=None, help="write the config as TOML here")
    cal.set_defaults(handler=_calibrate)
    au = ds_sub.add_parser("audit", help="benchmark card of a generated split: per-class cues, "
                           "pairwise leaks, a feature-block ablation and Switch-target baselines "
                           "(needs scikit-learn)")
    au.add_argument("data", type=Path, nargs="+",
                    help="ID split(s) (`tatic dataset generate` directories); several, e.g. one "
                    "per generator seed, are audited one by one and summarised together")
    au.add_argument("--ood", type=Path, nargs="+", default=None,
                    help="OOD split(s), one per DATA: train on DATA, test here")
    au.add_argument("--persons", type=Path, nargs="+", default=None,
                    help="new-persons split(s), one per DATA: train on DATA, test here")
    au.add_argument("--out", type=Path, default=None,
                    help="write audit.json and audit.md (the card's tables) into this directory")
    au.add_argument("--card", type=Path, default=None,
                    help="also put the tables into this markdown file, between the lines "
                    "'<!-- audit:begin -->' and '<!-- audit:end -->' (e.g. docs/benchmark-card.md)")
    au.add_argument("--scaling", type=Path, nargs=2, default=None, metavar=("TRAIN", "TEST"),
                    help="also the scaling row: the full-feature learner trained on the first "
                    "500, 1,000, 2,000, 4,000 and 8,000 episodes of TRAIN (as many as it "
                    "holds; e.g. --split train), scored on TEST (a fresh seed)")
    au.add_argument("--features", choices=["truth", "estimated"], default="truth",
                    help="truth: cues of the ground-truth push (default); estimated: the same "
                    "cues from what the robot measures, through the runtime's estimator "
                    "(tatic.pipeline, the shipped estimator config): the detected contact "
                    "episode, its estimated force, point and link; a missed push is an error")
    au.add_argument("--workers", type=_positive, default=1,
                    help="processes reading episodes (and running the estimator)")
    au.add_argument("--folds", type=_positive, default=5, help="trajectory-grouped CV folds")
    au.add_argument("--seed", type=int, default=0, help="the learner's seed")
    au.add_argument("--threads", type=int, default=1,
                    help="threads of every scikit-learn fit (default 1; 0: every core)")
    au.set_defaults(handler=_audit)
    im = ds_sub.add_parser(
        "import", help="turn a recording (tatic record / tatic demo .mcap) into episodes of "
        "the dataset format, labelled from an annotations file or the daemon's decisions",
        description="One episode per labelled contact: the recorded state from --pre-roll "
        "before the contact to --post-roll after it, as recorded. A session has no ground "
        "truth: the labels come from --labels (see docs/recording.md, 'Import'); what only a "
        "simulator knows (the force, point, link, parameters) is absent, not filled in.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    im.add_argument("recording", type=Path, help="an .mcap file from `tatic record` or "
                    "`tatic demo`")
    im.add_argument("--out", required=True, type=Path, help="output dataset directory")
    im.add_argument("--labels", required=True, metavar="FILE.csv|daemon",
                    help="an annotations CSV (header t_start,t_end,operator[,target]; times "
                    "on the robot's clock, the state's stamp), or 'daemon': the recorded "
                    "daemon's own commits, marked label_source = daemon (not ground truth)")
    im.add_argument("--pre-roll", type=float, default=1.0, metavar="S",
                    help="seconds of state before each contact (the estimator settles there)")
    im.add_argument("--post-roll", type=float, default=0.5, metavar="S",
                    help="seconds of state after each contact")
    im.add_argument("--config", default=None, help="the recorded daemon's TOML config, for "
                    "the task context at each contact (replayed as `tatic replay` does)")
    im.add_argument("--engine", choices=("auto", "model", "rule"), default=None,
                    help="the recorded daemon's engine (default: the recording's metadata)")
    im.add_argument("--model", default=None, help="the recorded daemon's model (default: the "
                    "recording's metadata, else the shipped one)")
    im.add_argument("--force", action="store_true",
                    help="write into a non-empty directory that holds no tatic dataset")
    im.set_defaults(handler=_import)
    ds.set_defaults(handler=lambda a: (ds.print_help(), 2)[1])


def _import(args: argparse.Namespace) -> int:
    from tatic.extras import require
    from tatic.record.importer import import_recording

    require("dataset", "h5py")
    man = import_recording(args.recording, args.out, args.labels, args.pre_roll,
                           args.post_roll, args.config, args.engine, args.model, args.force)
    ops = ", ".join(e["operator"] for e in man["episodes"])
    ctx = man["task_context"]
    print(f"wrote {len(man['episodes'])} episodes to {args.out} (labels: "
          f"{man['label_source']}; {ops})" + (f"; {len(man['skipped'])} daemon episode(s) "
                                             "without a commit left out"
                                             if man["skipped"] else ""))
    if not ctx["replay_identical"]:
        print("  note: replaying the recording did not reproduce its intent stream (another "
              "config, engine or model?); the task contexts are the replay's", file=sys.stderr)
    return 0


def _simulated_only(data: Path, command: str) -> None:
    """Estimator scoring and audits compare with the simulator's truth (force, point, link,
    parameters): an imported recording has none of it."""
    import json

    from tatic.errors import TaticError

    try:
        man = json.loads((data / "manifest.json").read_text())
    except (OSError, ValueError):
        return  # the command's own checks say what is wrong
    if isinstance(man, dict) and man.get("ground_truth") is False:
        raise TaticError(f"{data} is an imported recording (labels: "
                         f"{man.get('label_source')}), with no ground-truth force, point or "
                         f"link: `tatic dataset {command}` needs a generated split; "
                         "`tatic evaluate --data` scores a model on it")


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _audit(args: argparse.Namespace) -> int:
    import json

    from tatic.errors import TaticError
    from tatic.sim import audit

    for d in [*args.data, *(args.ood or []), *(args.persons or [])]:
        _simulated_only(d, "audit")
    oods = args.ood or [None] * len(args.data)
    if len(oods) != len(args.data):
        raise TaticError(f"--ood needs one directory per DATA ({len(args.data)}), "
                         f"got {len(oods)}")
    persons = args.persons or [None] * len(args.data)
    if len(persons) != len(args.data):
        raise TaticError(f"--persons needs one directory per DATA ({len(args.data)}), "
                         f"got {len(persons)}")
    results = [audit.audit(d, o, folds=args.folds, seed=args.seed, persons=p,
                           features=args.features, workers=args.workers,
                           threads=args.threads)
               for d, o, p in zip(args.data, oods, persons, strict=True)]
    text = audit.report(results)
    extra: dict[str, Any] = {}
    if args.scaling:
        extra["scaling"] = audit.scaling(args.scaling[0], args.scaling[1], seed=args.seed,
                                         workers=args.workers, threads=args.threads,
                                         features=args.features)
        text += "\n\n" + audit.scaling_markdown(extra["scaling"])
    if results:
        fit = results[0]["probes"]["rules_fit"]
        extra["rules_toml"] = (f"# fitted by tatic dataset audit on {results[0]['data']}, "
                               f"{results[0]['feature_source']}\n[rule]\n"
                               + "".join(f"{k} = {v}\n" for k, v in fit.items()))
    print(text)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "audit.json").write_text(json.dumps(results, indent=1) + "\n")
        if "scaling" in extra:
            (args.out / "scaling.json").write_text(json.dumps(extra["scaling"], indent=1)
                                                   + "\n")
        (args.out / "audit.md").write_text(text + "\n")
        # The rule engine's thresholds fitted on this data, as a daemon config fragment.
        if "rules_toml" in extra:
            (args.out / "rules.toml").write_text(extra["rules_toml"])
    if args.card:
        audit.write_card(args.card, text)
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import json

    from tatic.estimation import load_estimator_config
    from tatic.sim import benchmark

    _simulated_only(args.data, "evaluate")
    cfg = load_estimator_config(args.config)
    res = benchmark.evaluate(args.data, cfg, args.max, subset=args.subset, progress=True)
    # The full 22-column table wraps in a terminal: a short summary here, the table in a file.
    table = args.table or (args.out.with_suffix(".md") if args.out else
                           Path("tatic-out") / f"evaluate-{args.data.name}-{args.subset}.md")
    table.parent.mkdir(parents=True, exist_ok=True)
    table.write_text(benchmark.table(res) + "\n")
    print(evaluate_summary(res, table))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(res, indent=1) + "\n")
    return 0


def evaluate_summary(res: dict[str, Any], table: Path) -> str:
    """A few lines that fit a terminal: the `all` row's headline metrics, the end-to-end link
    accuracy per link, and where the full table went."""
    def f(x: Any, fmt: str) -> str:
        return "-" if x is None else fmt.format(x)

    a = res["per_link"].get("all") or {}
    links = {k: v for k, v in res["per_link"].items() if k not in ("all", "links 3-7")}
    return "\n".join([
        f"tatic_core on {res['episodes']} episodes ({res['subset']}) of {res['data']}",
        "  simulated data (MuJoCo Panda + simulated human), not a real robot",
        f"  detection: missed {f(a.get('missed'), '{:.3f}')}, delay from 5 N median "
        f"{f(a.get('delay5_median_ms'), '{:.0f}')} ms (p95 "
        f"{f(a.get('delay5_p95_ms'), '{:.0f}')}), false alarms "
        f"{res['false_alarms_per_min']:.3f} / min",
        f"  isolation (episodes): Eq. 5 {f(a.get('isolation_episode_acc'), '{:.2f}')}, fit "
        f"{f(a.get('fit_isolation_episode_acc'), '{:.2f}')}, posterior "
        f"{f(a.get('post_isolation_episode_acc'), '{:.2f}')}",
        f"  end to end: link {f(a.get('e2e_link_acc'), '{:.2f}')}, position error median "
        f"{f(a.get('e2e_position_err_cm_median'), '{:.1f}')} cm, force error median "
        f"{f(a.get('e2e_force_err_pct_median'), '{:.0f}')} %",
        "  end-to-end link accuracy per link: " + ", ".join(
            f"{k.removeprefix('panda_')} {f(v.get('e2e_link_acc'), '{:.2f}')}"
            for k, v in links.items()),
        f"  full table ({len(res['per_link'])} rows x 21 metrics; README: Reading `tatic "
        f"dataset evaluate`):", f"  {table}"])


def _calibrate(args: argparse.Namespace) -> int:
    from tatic.sim.calibrate import calibrate, to_toml

    _simulated_only(args.data, "calibrate")
    cfg = calibrate(args.data, observer=args.observer, subset=args.subset,
                    max_episodes=args.max, k_tau=args.k_tau, margin=args.margin)
    text = to_toml(cfg)
    print(text, end="")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 0


def _generate(args: argparse.Namespace) -> int:
    import dataclasses

    from tatic.sim import dataset

    cfg = load_config(args.config)
    if args.seed is not None:
        cfg = dataclasses.replace(cfg, dataset=dataclasses.replace(cfg.dataset, seed=args.seed))
    react = {k: v for k, v in (("robot", args.robot), ("engine", args.engine)) if v is not None}
    if react:
        cfg = dataclasses.replace(cfg, reaction=dataclasses.replace(cfg.reaction, **react))
        cfg.reaction.validate("reaction")
    shard = dataset.parse_shard(args.shard)
    summary = dataset.generate(cfg, args.split, args.out, episodes=args.episodes,
                               workers=args.workers, shard=shard, progress=not args.quiet,
                               force=args.force)
    n = len(summary["episodes"]) - summary["dropped"]
    if summary["dropped"]:
        print(f"{summary['dropped']} episode(s) dropped: no closed loop could be recorded "
              "(each has a .dropped marker that says why)", file=sys.stderr)
    rt = summary["realtime_factor_per_core"]
    mb = summary["bytes"] / 1e6
    print(f"wrote {n} episodes to {args.out} ({mb:.1f} MB, "
          f"{rt:.1f}x real time per core)" if rt else f"wrote {n} episodes to {args.out}",
          file=sys.stderr)
    return 0
