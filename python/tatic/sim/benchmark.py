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

from tatic.estimation.config import load_estimator_config
from tatic.sim.robot_files import ARM_LINKS, default_urdf, load_robot_files

RELEASE_MARGIN_S = 0.3  # detections this long after release still belong to the contact
FIT_WINDOW = 20  # samples, one semantic step



def _episode_files(data: Path, subset: str) -> list[Path]:
    from tatic.errors import TaticError

    manifest = data / "manifest.json"
    if not manifest.is_file():
        raise TaticError(f"{data} has no manifest.json: not a dataset written by "
                         "`tatic dataset generate`")
    m = json.loads(manifest.read_text())
    return [data / e["file"] for e in m["episodes"]
            if (subset == "all" or e.get("part") == subset) and (data / e["file"]).is_file()]


def contact_end(truth: Any) -> int:
    """The last sample anybody touches the arm: the main contact's offset, or the end of the
    last tap after it (benchmark-v2 episodes add taps after the main push). Used only to
    cut a recording into touched and untouched parts, as an operator's log would."""
    end = int(truth.attrs["offset"])
    taps = truth.attrs.get("tap_offsets")
    if taps is not None and np.size(taps):
        end = max(end, int(np.max(taps)))
    return end


ISOLATION_RULES = (("iso", "link_rule"), ("iso_fit", "link_fit"), ("iso_post", "link_post"))
KEYS = ("delay", "delay5", "missed", "iso", "iso_ep", "iso_fit", "iso_fit_ep", "iso_post",
        "iso_post_ep", "iso_post_final", "pos", "pos_axis", "ferr", "frel", "e2e_pos",
        "e2e_frel", "e2e_link", "ambiguous")


def evaluate(data: Path, est_config: dict[str, Any], max_episodes: int | None = None,
             subset: str = "all", progress: bool = False,
             thresholds: list[float] | None = None) -> dict[str, Any]:
    """Scores the estimator with `est_config` exactly as given (the fit's F_max and reg too)
    against the ground truth. Isolation by all three rules on the same detections: Eq. 5
    (`link_rule`), the fit rule (`link_fit`) and the posterior (`link_post`)."""
    import tatic_core as tc
    from tatic.errors import TaticError
    from tatic.estimation.config import config_error

    robot = tc.Robot.from_urdf(str(default_urdf()))
    segs = load_robot_files().segments
    files = _episode_files(data, subset)[:max_episodes]
    if not files:
        raise TaticError(f"no episodes in {data} (subset {subset})")
    # Detection, the end-to-end estimate and the Eq. 5 pick come from the config as given.
    # The fit rule and the posterior change neither detection nor each other, so a second
    # pass with the posterior (and the fit rule beside it) scores them on the same detections
    # when the given config does not run both.
    run_config = dict(est_config)
    try:
        effective = tc.ContactEstimator(robot, run_config).config
    except ValueError as exc:
        raise config_error(exc) from None
    both = effective["isolation"] == "posterior" and effective["fit_rule"]
    rules_config = None if both else run_config | {"isolation": "posterior", "fit_rule": True}
    f_max, reg = float(effective["F_max"]), float(effective["reg"])
    temperature = float(effective["posterior_temperature"])
    per_link: dict[int, dict[str, list[float]]] = {j: {k: [] for k in KEYS} for j in range(7)}
    free_s = 0.0
    false_alarms = 0
    traces: list[tuple[np.ndarray, np.ndarray, int, int, int]] = []
    for count, path in enumerate(files, 1):
        if progress and (sys.stderr.isatty() or count % max(len(files) // 10, 1) == 0):
            end = "" if sys.stderr.isatty() else "\n"
            print(f"\r  evaluating {count}/{len(files)}", end=end, file=sys.stderr, flush=True)
        with h5py.File(path, "r") as f:
            q, qd, tau = f["signals/q"][:], f["signals/qd"][:], f["signals/tau_meas"][:]
            tr = f["truth"]
            on, off, link = int(tr.attrs["onset"]), int(tr.attrs["offset"]), int(tr.attrs["link"])
            touched_end = contact_end(tr)
            s_true = float(tr.attrs["s"])
            point, force = tr["point"][:].astype(float), tr["force"][:].astype(float)
            dt = float(f.attrs["dt"])
        out = tc.ContactEstimator(robot, run_config).process(q, qd, tau)
        if rules_config is not None:
            other = tc.ContactEstimator(robot, rules_config).process(q, qd, tau)
            for key in ("link_fit", "link_post", "evidence"):
                out[key] = other[key]
        c = out["contact"].astype(bool)
        n = c.size
        rel = min(n, touched_end + int(RELEASE_MARGIN_S / dt))
        free = np.ones(n, bool)
        free[on:rel] = False
        free[:200] = False  # estimator filters start from rest; skip their first 0.2 s
        k5_all = np.flatnonzero(np.linalg.norm(force[on:off], axis=1) >= 5.0)
        traces.append((out["eta_bar"], free, on, off, on + int(k5_all[0]) if k5_all.size else on))
        rising = np.flatnonzero(c[1:] & ~c[:-1]) + 1
        false_alarms += int(np.sum(free[rising])) + int(c[200] and free[200])
        free_s += float(free.sum()) * dt
        if link < 0:  # a free-motion episode: nothing else to score
            continue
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
            for key, column in ISOLATION_RULES:
                lk = out[column][on + hit[0]:off]
                lk = lk[lk >= 0]
                if lk.size:
                    d[key].append(float(np.mean(lk == link)))
                    d[key + "_ep"].append(float(np.bincount(lk, minlength=7).argmax() == link))
            post = out["link_post"][on + hit[0]:off]
            post = post[post >= 0]
            if post.size:
                d["iso_post_final"].append(float(post[-1] == link))
            # Observability: at the contact's last window, is a second link within one
            # tempered noise unit of the best? Then no rule can tell them apart from torques.
            ev = out["evidence"][on + hit[0]:off]
            ev = ev[np.isfinite(ev).all(axis=1)]
            if len(ev):
                e = np.sort(ev[-1])
                d["ambiguous"].append(float(e[1] - e[0] < temperature))
        # End to end: the estimator's own fit (its link, its point, its force) at every new
        # window in the contact's middle half, wrong links included.
        a, b = on + (off - on) // 4, off - (off - on) // 4
        for k in np.flatnonzero(out["fit_new"][a:b]) + a:
            if out["fit_link"][k] < 0:
                continue
            f_true = force[k]
            d["e2e_pos"].append(float(np.linalg.norm(out["fit_point"][k] - point[k])))
            d["e2e_frel"].append(float(np.linalg.norm(out["fit_f"][k] - f_true)
                                       / max(np.linalg.norm(f_true), 1e-9)))
            d["e2e_link"].append(float(out["fit_link"][k] == link))
        # The paper's fit on the true link over the middle half, one window per 100 ms, with
        # the config's F_max and reg.
        tau_ext = out["tau_ext"]
        seg = segs[ARM_LINKS[link]]
        for k in range(a + FIT_WINDOW, b, 100):
            w = slice(k - FIT_WINDOW, k)
            fit = tc.fit_contact(robot, link, q[w], tau_ext[w], f_max=f_max, reg=reg)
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
    sub = {k: list(itertools.chain.from_iterable(per_link[j][k] for j in range(2, 7)))
           for k in per_link[0]}
    rows["links 3-7"] = _summary(sub)
    if progress and sys.stderr.isatty():
        print(file=sys.stderr)
    theta = float(effective["threshold"])
    grid = thresholds or [theta * x for x in (0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.25, 1.5, 2.0)]
    curve = tradeoff(traces, grid, int(effective["N_on"]), int(effective["N_off"]), dt)
    return {"data": str(data), "subset": subset, "episodes": len(files),
            "estimator_config": est_config,
            "false_alarms": false_alarms, "free_motion_min": free_s / 60.0,
            "false_alarms_per_min": false_alarms / max(free_s / 60.0, 1e-9), "per_link": rows,
            "tradeoff": curve}


def _detections(above: np.ndarray, n_on: int, n_off: int) -> list[int]:
    """Onsets of the Eq. 4 persistence detector on a boolean `above` trace (run lengths)."""
    onsets = []
    edges = np.flatnonzero(np.diff(np.r_[0, above.astype(np.int8), 0]))
    starts, ends = edges[::2], edges[1::2]
    in_contact, last_end = False, -1
    for st, en in zip(starts, ends, strict=True):
        if in_contact and st - last_end >= n_off:
            in_contact = False
        if not in_contact and en - st >= n_on:
            onsets.append(int(st + n_on - 1))
            in_contact = True
        if in_contact:
            last_end = int(en)
    return onsets


def tradeoff(traces: list[tuple[np.ndarray, np.ndarray, int, int, int]],
             thresholds: list[float], n_on: int, n_off: int,
             dt: float) -> list[dict[str, float]]:
    """Detection delay (from the 5 N crossing, like delay5) against false alarms per minute
    as theta_tau moves. Replays each episode's eta_bar (which does not depend on theta_tau,
    except through the bias estimate freezing in contact, which this ignores)."""
    curve = []
    free_min = sum(float(t[1].sum()) for t in traces) * dt / 60.0
    for th in thresholds:
        fa, delays, missed, contacts = 0, [], 0, 0
        for eta_bar, free, on, off, k5 in traces:
            ons = _detections(eta_bar > th, n_on, n_off)
            fa += sum(1 for k in ons if free[k])
            if off > on:
                contacts += 1
                hits = [k for k in ons if on <= k < off]
                if hits:
                    delays.append(max(hits[0] - k5, 0) * dt)
                else:
                    missed += 1
        curve.append({"threshold": th, "false_alarms_per_min": fa / max(free_min, 1e-9),
                      "delay_median_ms": 1e3 * float(np.median(delays)) if delays else None,
                      "delay_p95_ms": 1e3 * float(np.percentile(delays, 95)) if delays else None,
                      "missed": missed / max(contacts, 1)})
    return curve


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
        "post_isolation_sample_acc": _summ(d["iso_post"], np.mean),
        "post_isolation_episode_acc": _summ(d["iso_post_ep"], np.mean),
        "post_isolation_final_acc": _summ(d["iso_post_final"], np.mean),
        "e2e_link_acc": _summ(d["e2e_link"], np.mean),
        "e2e_position_err_cm_median": _summ(d["e2e_pos"], lambda v: 100 * np.median(v)),
        "e2e_force_err_pct_median": _summ(d["e2e_frel"], lambda v: 100 * np.median(v)),
        "ambiguous": _summ(d["ambiguous"], np.mean),
    }


def table(res: dict[str, Any]) -> str:
    cols = [("episodes", "{:.0f}"), ("missed", "{:.3f}"), ("delay_median_ms", "{:.0f}"),
            ("delay_p95_ms", "{:.0f}"), ("delay5_median_ms", "{:.0f}"),
            ("delay5_p95_ms", "{:.0f}"), ("isolation_sample_acc", "{:.2f}"),
            ("isolation_episode_acc", "{:.2f}"), ("fit_isolation_sample_acc", "{:.2f}"),
            ("fit_isolation_episode_acc", "{:.2f}"), ("position_err_cm_mean", "{:.1f}"),
            ("position_err_axis_cm_mean", "{:.1f}"), ("force_err_N_mean", "{:.1f}"),
            ("force_err_pct_median", "{:.0f}"), ("post_isolation_sample_acc", "{:.2f}"),
            ("post_isolation_episode_acc", "{:.2f}"), ("post_isolation_final_acc", "{:.2f}"),
            ("e2e_link_acc", "{:.2f}"), ("e2e_position_err_cm_median", "{:.1f}"),
            ("e2e_force_err_pct_median", "{:.0f}"), ("ambiguous", "{:.2f}")]
    head = "| link | " + " | ".join(c for c, _ in cols) + " |"
    lines = [f"tatic_core on {res['episodes']} episodes of {res['data']} ({res['subset']}): "
             "simulated data (MuJoCo Panda + simulated human), not a real robot.", "",
             head, "|" + "---|" * (len(cols) + 1)]
    for name, row in res["per_link"].items():
        cells = ["-" if row[c] is None else fmt.format(row[c]) for c, fmt in cols]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append(f"\nfalse alarms: {res['false_alarms']} in {res['free_motion_min']:.1f} min of "
                 f"free motion = {res['false_alarms_per_min']:.3f} / min")
    lines.append("\ndetection trade-off (theta_tau: false alarms / min, delay from 5 N median / "
                 "p95 ms, missed):")
    for pt in res.get("tradeoff", []):
        med, p95 = pt["delay_median_ms"], pt["delay_p95_ms"]
        lines.append(f"  {pt['threshold']:.3g}: {pt['false_alarms_per_min']:.3f}, "
                     f"{'-' if med is None else f'{med:.0f}'} / "
                     f"{'-' if p95 is None else f'{p95:.0f}'}, {pt['missed']:.3f}")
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
