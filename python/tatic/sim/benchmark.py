"""Benchmarks of the generator and of tatic_core's estimator on a generated split.

    python -m tatic.sim.benchmark DATA_DIR [--out FILE.json] [--config JSON] [--max N]

Reads episodes with h5py only, runs tatic_core on the measured signals, and scores against the
ground truth. Numbers are from tatic's simulated benchmark, not from the paper's real arm.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from tatic.sim.robot_files import ARM_LINKS, default_urdf, load_robot_files

RELEASE_MARGIN_S = 0.3  # detections this long after release still belong to the contact
FIT_WINDOW = 20  # samples, one semantic step


ESTIMATOR_CONFIG = Path(__file__).resolve().parent / "configs" / "estimator.toml"


def load_estimator_config(arg: str | None) -> dict[str, Any]:
    """None: the shipped config; a JSON object literal; or a .json / .toml file."""
    import tomllib

    from tatic.errors import TaticError

    if arg is None:
        return dict(tomllib.loads(ESTIMATOR_CONFIG.read_text())["estimator"])
    text = arg.strip()
    try:
        if text.startswith("{"):
            cfg = json.loads(text)
        else:
            path = Path(arg)
            if not path.is_file():
                raise TaticError(f"estimator config '{arg}' is neither a JSON object nor a file")
            if path.suffix == ".toml":
                cfg = tomllib.loads(path.read_text())
                cfg = cfg.get("estimator", cfg)
            else:
                cfg = json.loads(path.read_text())
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise TaticError(f"estimator config '{arg}': {exc}") from exc
    if not isinstance(cfg, dict):
        raise TaticError("estimator config must be a JSON object / TOML table")
    return cfg


def _episode_files(data: Path, subset: str) -> list[Path]:
    from tatic.errors import TaticError

    manifest = data / "manifest.json"
    if not manifest.is_file():
        raise TaticError(f"{data} has no manifest.json: not a dataset written by "
                         "`tatic dataset generate`")
    m = json.loads(manifest.read_text())
    return [data / e["file"] for e in m["episodes"]
            if (subset == "all" or e.get("part") == subset) and (data / e["file"]).is_file()]


def evaluate(data: Path, est_config: dict[str, Any], max_episodes: int | None = None,
             subset: str = "all", progress: bool = False) -> dict[str, Any]:
    import tatic_core as tc
    from tatic.errors import TaticError

    robot = tc.Robot.from_urdf(str(default_urdf()))
    segs = load_robot_files().segments
    files = _episode_files(data, subset)[:max_episodes]
    if not files:
        raise TaticError(f"no episodes in {data} (subset {subset})")
    # Fit-based isolation runs alongside: it changes neither detection nor the Eq. 5 pick, so
    # one pass scores both isolation rules on the same detections.
    run_config = dict(est_config) | {"isolation": "fit"}
    try:
        tc.ContactEstimator(robot, run_config)
    except ValueError as exc:
        raise TaticError(f"estimator config: {exc}") from exc
    keys = ("delay", "delay5", "missed", "iso", "iso_ep", "iso_fit", "iso_fit_ep", "pos",
            "pos_axis", "ferr", "frel")
    per_link: dict[int, dict[str, list[float]]] = {j: {k: [] for k in keys} for j in range(7)}
    free_s = 0.0
    false_alarms = 0
    for count, path in enumerate(files, 1):
        if progress and (sys.stderr.isatty() or count % max(len(files) // 10, 1) == 0):
            end = "" if sys.stderr.isatty() else "\n"
            print(f"\r  evaluating {count}/{len(files)}", end=end, file=sys.stderr, flush=True)
        with h5py.File(path, "r") as f:
            q, qd, tau = f["signals/q"][:], f["signals/qd"][:], f["signals/tau_meas"][:]
            tr = f["truth"]
            on, off, link = int(tr.attrs["onset"]), int(tr.attrs["offset"]), int(tr.attrs["link"])
            s_true = float(tr.attrs["s"])
            point, force = tr["point"][:].astype(float), tr["force"][:].astype(float)
            dt = float(f.attrs["dt"])
        out = tc.ContactEstimator(robot, run_config).process(q, qd, tau)
        c = out["contact"].astype(bool)
        n = c.size
        rel = min(n, off + int(RELEASE_MARGIN_S / dt))
        free = np.ones(n, bool)
        free[on:rel] = False
        free[:200] = False  # estimator filters start from rest; skip their first 0.2 s
        rising = np.flatnonzero(c[1:] & ~c[:-1]) + 1
        false_alarms += int(np.sum(free[rising])) + int(c[200] and free[200])
        free_s += float(free.sum()) * dt
        d = per_link[link]
        hit = np.flatnonzero(c[on:off])
        d["missed"].append(float(hit.size == 0))
        if hit.size:
            d["delay"].append(hit[0] * dt)
            # Delay counted from when the push first reaches 5 N: separates the detector
            # from the human's ramp (a person takes 0.1-0.5 s to build up force).
            k5 = np.flatnonzero(np.linalg.norm(force[on:off], axis=1) >= 5.0)
            if k5.size:
                d["delay5"].append(max(hit[0] - k5[0], 0) * dt)
            for key, column in (("iso", "link_rule"), ("iso_fit", "link_fit")):
                lk = out[column][on + hit[0]:off]
                lk = lk[lk >= 0]
                if lk.size:
                    d[key].append(float(np.mean(lk == link)))
                    d[key + "_ep"].append(float(np.bincount(lk, minlength=7).argmax() == link))
        # Force/position on the true link over the contact's middle half, one window per 100 ms.
        tau_ext = out["tau_ext"]
        a, b = on + (off - on) // 4, off - (off - on) // 4
        seg = segs[ARM_LINKS[link]]
        for k in range(a + FIT_WINDOW, b, 100):
            w = slice(k - FIT_WINDOW, k)
            fit = tc.fit_contact(robot, link, q[w], tau_ext[w], f_max=100.0, reg=1e-3)
            # tatic_core estimates tau_ext = J^T f with f the force applied TO the robot.
            f_est = np.asarray(fit["f"])
            f_true = force[k - 1]
            d["pos"].append(float(np.linalg.norm(np.asarray(fit["point"]) - point[k - 1])))
            r, p = robot.link_pose(q[k - 1], link)
            axis_pt = p + r @ seg.point(s_true)
            d["pos_axis"].append(float(np.linalg.norm(np.asarray(fit["point"]) - axis_pt)))
            d["ferr"].append(float(np.linalg.norm(f_est - f_true)))
            d["frel"].append(float(np.linalg.norm(f_est - f_true) / max(np.linalg.norm(f_true),
                                                                         1e-9)))
    rows = {ARM_LINKS[j]: _summary(d) for j, d in per_link.items() if d["missed"]}
    allv = {k: list(itertools.chain.from_iterable(d[k] for d in per_link.values()))
            for k in per_link[0]}
    rows["all"] = _summary(allv)
    if progress and sys.stderr.isatty():
        print(file=sys.stderr)
    return {"data": str(data), "subset": subset, "episodes": len(files),
            "estimator_config": est_config,
            "false_alarms": false_alarms, "free_motion_min": free_s / 60.0,
            "false_alarms_per_min": false_alarms / max(free_s / 60.0, 1e-9), "per_link": rows}


def _summ(vals: list[float], fn: Any) -> float | None:
    return float(fn(vals)) if vals else None


def _summary(d: dict[str, list[float]]) -> dict[str, Any]:
    """One table row from the per-episode / per-window lists of a link (or of all links)."""
    def ms_median(v: list[float]) -> float:
        return 1e3 * float(np.median(v))

    def ms_p95(v: list[float]) -> float:
        return 1e3 * float(np.percentile(v, 95))

    def cm_mean(v: list[float]) -> float:
        return 100 * float(np.mean(v))

    return {
        "episodes": len(d["missed"]),
        "missed": _summ(d["missed"], np.mean),
        "delay_median_ms": _summ(d["delay"], ms_median),
        "delay_p95_ms": _summ(d["delay"], ms_p95),
        "delay5_median_ms": _summ(d["delay5"], ms_median),
        "delay5_p95_ms": _summ(d["delay5"], ms_p95),
        "isolation_sample_acc": _summ(d["iso"], np.mean),
        "isolation_episode_acc": _summ(d["iso_ep"], np.mean),
        "fit_isolation_sample_acc": _summ(d["iso_fit"], np.mean),
        "fit_isolation_episode_acc": _summ(d["iso_fit_ep"], np.mean),
        "position_err_cm_mean": _summ(d["pos"], cm_mean),
        "position_err_axis_cm_mean": _summ(d["pos_axis"], cm_mean),
        "force_err_N_mean": _summ(d["ferr"], np.mean),
        "force_err_pct_median": _summ(d["frel"], lambda v: 100 * np.median(v)),
    }


def table(res: dict[str, Any]) -> str:
    cols = [("episodes", "{:.0f}"), ("missed", "{:.3f}"), ("delay_median_ms", "{:.0f}"),
            ("delay_p95_ms", "{:.0f}"), ("delay5_median_ms", "{:.0f}"),
            ("delay5_p95_ms", "{:.0f}"), ("isolation_sample_acc", "{:.2f}"),
            ("isolation_episode_acc", "{:.2f}"), ("fit_isolation_sample_acc", "{:.2f}"),
            ("fit_isolation_episode_acc", "{:.2f}"), ("position_err_cm_mean", "{:.1f}"),
            ("position_err_axis_cm_mean", "{:.1f}"), ("force_err_N_mean", "{:.1f}"),
            ("force_err_pct_median", "{:.0f}")]
    head = "| link | " + " | ".join(c for c, _ in cols) + " |"
    lines = [f"tatic_core on {res['episodes']} episodes of {res['data']} ({res['subset']}): "
             "simulated data (MuJoCo Panda + simulated human), not a real robot.", "",
             head, "|" + "---|" * (len(cols) + 1)]
    for name, row in res["per_link"].items():
        cells = ["-" if row[c] is None else fmt.format(row[c]) for c, fmt in cols]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append(f"\nfalse alarms: {res['false_alarms']} in {res['free_motion_min']:.1f} min of "
                 f"free motion = {res['false_alarms_per_min']:.3f} / min")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tatic.sim.benchmark")
    ap.add_argument("data", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--config", default=None,
                    help="estimator config: JSON object or file (default: shipped)")
    ap.add_argument("--max", type=int, default=None)
    ap.add_argument("--subset", default="all", choices=["all", "train", "val", "test"])
    a = ap.parse_args(argv)
    res = evaluate(a.data, load_estimator_config(a.config), a.max, subset=a.subset)
    print(table(res))
    if a.out:
        a.out.write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
