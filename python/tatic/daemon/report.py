"""The demo's report directory: figures, summary.json / summary.md and an index.html."""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from tatic.daemon.explain import explain
from tatic.daemon.judge import Log, judge
from tatic.taxonomy import OPERATORS

COLORS = {"guide": "#1f77b4", "yield": "#2ca02c", "slow": "#ff7f0e", "stop": "#d62728",
          "switch": "#9467bd"}


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _path_figure(out: Path, sim: dict[str, Any], log: Log, res: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2))
    ee = log.vec("ee")
    hw = sim["task"]["hw"]
    for ax, (i, j, lab) in zip(axes, [(0, 1, ("x (m)", "y (m)")), (1, 2, ("y (m)", "z (m)"))],
                               strict=True):
        for k, p in sim["first_paths"].items():
            p = np.asarray(p)
            ax.plot(p[:, i], p[:, j], "--", color="0.55", lw=1.2,
                    label="nominal (as first planned)" if k == min(sim["first_paths"]) else None)
        ax.plot(ee[:, i], ee[:, j], "-", color="k", lw=1.6, label="executed (TCP)")
        for c in sim["task"]["components"]:
            ax.plot(c["position"][i], c["position"][j], "s", color="#4477aa", ms=6)
            if i == 0:
                ax.annotate(c["name"], (c["position"][i], c["position"][j]), fontsize=7,
                            xytext=(3, 3), textcoords="offset points")
        ax.add_patch(plt.Circle((hw["centre"][i], hw["centre"][j]), hw["radius"],
                                color="#e15759", alpha=0.15, label="human space S_hw"))
        for r in res["corrections"]:
            if r["intended"] == "yield" and r["detail"].get("required_m"):
                ax.add_patch(plt.Circle((hw["centre"][i], hw["centre"][j]),
                                        r["detail"]["required_m"], fill=False, ls=":",
                                        color="#2ca02c", label="inflated zone (Yield, Eq. 31)"))
        for r in res["corrections"]:
            if r["t_on"] is None:
                continue
            k = log.at(r["t_on"])
            ok = "o" if r["success"] else "x"
            ax.plot(ee[k, i], ee[k, j], ok, color=COLORS[r["intended"]], ms=9, mew=2,
                    label=f"onset: {r['intended']} ({'ok' if r['success'] else 'failed'})")
        ax.set_xlabel(lab[0])
        ax.set_ylabel(lab[1])
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[0].set_title("top view")
    axes[1].set_title("side view")
    h, lab_ = axes[0].get_legend_handles_labels()
    fig.legend(h, lab_, loc="lower center", ncol=4, fontsize=8)
    fig.suptitle("Nominal vs adapted end-effector path, contact onsets marked "
                 "(simulated arm and person)", fontsize=11)
    fig.tight_layout(rect=(0, 0.1, 1, 0.95))
    fig.savefig(out / "paths.png", dpi=110)
    plt.close(fig)


def force_axis_top(f_true: np.ndarray, f_est: np.ndarray) -> float:
    """The force axis' top: robust to a single outlier. The 99th percentile of the estimates,
    but no more than twice the largest force the person applied (the truth is on the plot,
    so an estimate beyond that is an outlier whatever the sample count), and never below it."""
    true_hi = float(np.max(f_true, initial=0.0))
    hi = true_hi
    if f_est.size:
        p99 = float(np.percentile(f_est, 99))
        hi = max(hi, min(p99, 2.0 * true_hi) if true_hi > 0 else p99)
    return max(1.15 * hi, 1.0)


def _timeline_figure(out: Path, log: Log, contacts: list[dict[str, Any]],
                     events: list[dict[str, Any]], res: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(13.5, 7.5), sharex=True)
    t = log.t
    if contacts:
        tc = np.array([c["stamp"] for c in contacts])
        for op in OPERATORS:
            ax[0].plot(tc, [c["probs"][op] for c in contacts], ".", ms=2.5, color=COLORS[op],
                       label=op)
    for e in events:
        if e["phase"] in ("commit", "uncertain", "resume"):
            ax[0].axvline(e["stamp"], color=COLORS.get(e["operator"], "k"),
                          ls="-" if e["phase"] == "commit" else ":", lw=1)
            ax[0].text(e["stamp"], 1.02, e["phase"][0].upper() + ":" + e["operator"],
                       fontsize=7, rotation=45, color=COLORS.get(e["operator"], "k"))
    ax[0].set_ylabel("operator posterior")
    ax[0].set_ylim(0, 1.15)
    f_true = np.linalg.norm(log.vec("force"), axis=1)
    ax[1].plot(t, f_true, color="k", lw=1, label="applied by the person (sim truth)")
    f_est = np.array([np.linalg.norm(c["force"]) for c in contacts]) if contacts else \
        np.zeros(0)
    top = force_axis_top(f_true, f_est)
    if contacts:
        keep = f_est <= top
        ax[1].plot(tc[keep], f_est[keep], ".", ms=3, color="#e15759",
                   label="estimated (tatic_core fit)")
        if not keep.all():
            # A rare outlier must not squash the pushes: clip it to the top, marked.
            ax[1].plot(tc[~keep], np.full(int((~keep).sum()), top * 0.98), "^", ms=5,
                       color="#e15759", mfc="none",
                       label=f"estimate above {top:.0f} N (clipped; max {f_est.max():.0f} N)")
    ax[1].set_ylim(0, top)
    ax[1].set_ylabel("contact force (N)")
    ax[2].plot(t, log.col("speed"), color="#ff7f0e", label="speed scale executed")
    v_rel = np.linalg.norm(log.vec("vref"), axis=1) / 0.2
    # The axis fits the reference speed (no fixed clip), but not the brief spikes of a path
    # switch: above its 99.5th percentile it is clipped, and the label says so.
    v_hi = float(np.percentile(v_rel, 99.5)) if v_rel.size else 0.0
    speed_top = max(1.1, 1.05 * v_hi, 1.05 * float(np.max(log.col("speed"), initial=0.0)))
    v_max = float(np.max(v_rel, initial=0.0))
    ax[2].plot(t, v_rel, color="0.4", lw=0.8, label="|v_ref| / 0.2 m/s" + (
        f" (clipped at {speed_top:.1f}; max {v_max:.1f})" if v_max > speed_top else ""))
    hold = log.col("hold") > 0.5
    if hold.any():  # no legend entry for a hold that never happened
        ax[2].fill_between(t, 0, speed_top, where=hold, color="#d62728", alpha=0.15,
                           label="hold")
    for r in res["corrections"]:
        if r["t_on"] is None:
            continue
        for a in ax:
            a.axvspan(r["t_on"], r["t_off"], color=COLORS[r["intended"]], alpha=0.08)
    ax[2].set_ylabel("speed")
    ax[2].set_ylim(0, speed_top)
    ax[2].set_xlabel("time (s, robot clock)")
    # Legends outside the axes, so that the commit labels above the posteriors stay visible.
    for a in ax:
        a.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0)
    fig.suptitle("Posteriors, contact force and speed (shaded: scripted pushes; simulated)",
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(out / "timeline.png", dpi=110)
    plt.close(fig)


def build(out_dir: str | Path, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    out = Path(out_dir)
    sim = json.loads((out / "sim.json").read_text())
    z = np.load(out / "sim_log.npz")
    log = Log(z["rows"], [str(c) for c in z["columns"]])
    events = read_jsonl(out / "events.jsonl")
    contacts = read_jsonl(out / "contact.jsonl")
    status = json.loads((out / "status.json").read_text()) if (out / "status.json").is_file() \
        else {}
    res = judge(sim, log, events)
    why = explain(sim, log, events, contacts, res)
    for r in res["corrections"]:
        r["explain"] = why.get(r["index"])
    arm = sim.get("arm")
    summary: dict[str, Any] = {
        "schema": "tatic.demo-summary/1",
        "data": "simulated (MuJoCo arm, simulated person); not a hardware result" if not arm
        else (f"simulated ({arm}'s {str(sim.get('robot', '')).upper()} in MuJoCo behind the "
              "libfranka protocol, driven by tatic driver franka; simulated person); not a "
              "hardware result"),
        "scenario": sim["scenario"], "model_id": status.get("model_id"),
        "ignore_commands": sim["ignore_commands"],
        "success_rate": res["success_rate"], "commit_accuracy": res["commit_accuracy"],
        "final_accuracy": res["final_accuracy"],
        "final_success_rate": res["final_success_rate"], "revisions": res["revisions"],
        "onset_to_commit_ms": res["onset_to_commit_ms"],
        "false_resumes": res["false_resumes"],
        "recovery_taps": res["recoveries"],
        "corrections": res["corrections"],
        "daemon": {k: status.get(k) for k in ("step_ms", "counters", "degraded",
                                              "commit_latency_ms", "rates_hz")},
        "sim": {k: sim[k] for k in ("mode", "samples", "sim_time_s", "wall_s",
                                    "realtime_factor", "jitter_ms", "counts")},
        "intent_events": len(events),
    }
    if extra:
        summary.update(extra)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    try:
        _path_figure(out, sim, log, res)
        _timeline_figure(out, log, contacts, events, res)
        figs = True
    except ImportError:
        figs = False
    (out / "summary.md").write_text(_markdown(summary))
    (out / "index.html").write_text(_html(summary, figs, (out / "video.webp").is_file()))
    return summary


def _committed(r: dict[str, Any]) -> str:
    txt = r["committed"] or "-"
    if r["phase"] not in (None, "commit"):
        txt += f" ({r['phase']})"
    return txt


def _final(r: dict[str, Any]) -> str:
    if r.get("final") is None:
        return "-"
    return r["final"] + (" (revised)" if r.get("revised") else "")


def detail_text(r: dict[str, Any]) -> str:
    """The judge's measurements; where it measured nothing, say why (never an empty cell)."""
    if r["detail"]:
        return ", ".join(f"{k}={v}" for k, v in r["detail"].items())
    if r["t_on"] is None:
        return "not performed (the run ended first)"
    if r["committed"] is None:
        return "no decision during the push: adaptation not judged"
    if r["phase"] == "uncertain":
        return f"abstained (best guess {r['committed']}): adaptation not judged"
    return f"committed {r['committed']}, not {r['intended']}: adaptation not judged"


def _read(r: dict[str, Any]) -> str:
    x = (r.get("explain") or {}).get("read")
    if not x:
        return "-"
    post = " ".join(f"{k} {v:.2f}" for k, v in x["posterior"].items())
    cos = "" if x["force_cos"] is None else f", cos {x['force_cos']:.2f}"
    link = x["link"] or "-"
    if x["link_true"] and x["link"] != x["link_true"]:
        link += f" (pushed {x['link_true']})"
    return (f"posterior {post}; force {x['force_est_n']:.1f} N (applied "
            f"{x['force_true_n']:.1f} N{cos}); link {link}; query {x['query']}")


def _rate(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def _lines(s: dict[str, Any]) -> list[str]:
    """The latency and load lines, shared by summary.md and index.html."""
    d = s["daemon"]
    step = d.get("step_ms") or {}
    c = d.get("counters") or {}
    oc = s["onset_to_commit_ms"] or {}
    return [f"contact onset (person's first force) to commit, robot clock: p50 "
            f"{oc.get('p50')} ms, p95 {oc.get('p95')} ms",
            f"daemon per-semantic-step processing (wall): p50 {_f(step.get('p50'))} ms, "
            f"p95 {_f(step.get('p95'))} ms, p99 {_f(step.get('p99'))} ms",
            f"state samples: {c.get('processed')} processed, queue drops "
            f"{c.get('queue_drops')}, late {c.get('late')}, malformed {c.get('malformed')}, "
            f"non-finite {c.get('nonfinite')}, duplicates {c.get('duplicate')}, "
            f"out of order {c.get('out_of_order')}",
            f"sim: {s['sim']['mode']}, {s['sim']['sim_time_s']:.1f} s simulated in "
            f"{s['sim']['wall_s']:.1f} s wall",
            f"false resumes: {s['false_resumes']}; times the person had to tap a held arm "
            f"back into motion after a misread Stop: {s['recovery_taps']}",
            f"degraded: {'; '.join(d.get('degraded') or []) or 'none'}"]


def robot_line(s: dict[str, Any]) -> str | None:
    """The robot the run was on, when it is not the one the engine was made on."""
    rb = s.get("robot")
    if not rb:
        return None
    made = rb.get("engine_made_on")
    run = str(rb.get("run")).upper()
    same = ("the robot the intent engine was made on" if rb.get("same_robot") else
            f"not the {made} the intent engine was made on (a model trained, the rule "
            f"engine's thresholds fitted, on simulated {made} data)")
    return (f"Robot: {run} ({rb.get('arm')}), {same}: accuracy on the {run}: commit "
            f"{_rate(s['commit_accuracy'])}, success {_rate(s['success_rate'])}")


def _headline(s: dict[str, Any]) -> str:
    rv = s.get("revisions") or {}
    return (f"success_rate = {s['success_rate']:.2f} (committed correctly and adapted), "
            f"commit accuracy {_rate(s['commit_accuracy'])}, accuracy of the final decision "
            f"{_rate(s.get('final_accuracy'))} ({rv.get('n', 0)} revised: {rv.get('fixed', 0)} "
            f"fixed, {rv.get('broke', 0)} broke a right commit), success of the final "
            f"decision {_rate(s.get('final_success_rate'))}")


_COLS = ("#", "intended", "committed", "final", "latency (ms)", "adapted", "success",
         "detail", "read at the decision", "robot then", "miss from")


def _row(r: dict[str, Any]) -> list[str]:
    lat = r.get("latency_s")
    x = r.get("explain") or {}
    miss = "-" if x.get("miss") is None else f"{x['miss']}: {x.get('why', '')}"
    return [str(r["index"]), r["intended"], _committed(r), _final(r),
            "-" if lat is None else f"{1e3 * lat:.0f}", "yes" if r["adapted"] else "no",
            "yes" if r["success"] else "no", detail_text(r), _read(r), x.get("did", "-"), miss]


def _markdown(s: dict[str, Any]) -> str:
    lines = [f"# tatic demo: {s['scenario']}", "",
             f"*{s['data']}.* Intent engine: `{s['model_id']}`"
             + (" — **robot ignoring commands (control run)**" if s["ignore_commands"] else ""),
             "", f"**{_headline(s)}**", ""]
    if robot_line(s):
        lines += [f"**{robot_line(s)}**", ""]
    lines += ["| " + " | ".join(_COLS) + " |", "|" + "---|" * len(_COLS)]
    lines += ["| " + " | ".join(c.replace("|", "/") for c in _row(r)) + " |"
              for r in s["corrections"]]
    lines += ["", "## Latency and load", ""] + [f"- {ln}" for ln in _lines(s)]
    lines += ["", "How each adaptation is judged: `tatic/daemon/judge.py`; where a miss came "
              "from: `tatic/daemon/explain.py` (docs/daemon.md)."]
    return "\n".join(lines) + "\n"


def _f(x: Any) -> str:
    return "-" if x is None else f"{x:.2f}"


def _html(s: dict[str, Any], figs: bool, video: bool = False) -> str:
    e = html.escape
    head = "".join(f"<th>{e(c)}</th>" for c in _COLS)
    rows = "".join(
        f"<tr class='{'ok' if r['success'] else 'bad'}'>"
        + "".join(f"<td>{e(c)}</td>" for c in _row(r)) + "</tr>" for r in s["corrections"])
    load = "".join(f"<li>{e(ln)}</li>" for ln in _lines(s))
    ctrl = " — <b>robot ignoring commands (control run)</b>" if s["ignore_commands"] else ""
    imgs = ('<h2>Paths</h2><img src="paths.png" style="max-width:100%">'
            '<h2>Timeline</h2><img src="timeline.png" style="max-width:100%">') if figs else ""
    if video:  # `tatic demo --video` (tatic.sim.video): an animated WebP plays in an <img>
        imgs = ('<h2>Video</h2><img src="video.webp" alt="the run, re-rendered" '
                'style="max-width:100%"><p>The simulated run re-rendered offscreen: the '
                'person\'s force as a red arrow into the contact point (1 cm per N), the '
                'committed operator as a caption.</p>') + imgs
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>tatic demo</title>"
            f"<style>body{{font-family:sans-serif;max-width:1400px;margin:2em auto}}"
            f"table{{border-collapse:collapse;font-size:0.85em}}"
            f"td,th{{border:1px solid #ccc;padding:0.3em 0.5em;vertical-align:top;"
            f"text-align:left}}th{{background:#f0f0f0}}tr.bad td:nth-child(7){{color:#c00}}"
            f"tr.ok td:nth-child(7){{color:#070}}</style></head><body>"
            f"<h1>tatic demo — success_rate {s['success_rate']:.2f}</h1>"
            f"<p><i>{e(s['data'])}.</i> Scenario <code>{e(str(s['scenario']))}</code>, intent "
            f"engine <code>{e(str(s['model_id']))}</code>{ctrl}.</p>"
            f"<p><b>{e(_headline(s))}</b></p>"
            + (f"<p><b>{e(robot_line(s) or '')}</b></p>" if robot_line(s) else "") +
            f"<h2>Corrections</h2><table><tr>{head}</tr>{rows}</table>"
            f"<p>“read at the decision”: the daemon's top posteriors, its force estimate beside "
            f"the force the simulated person applied at that instant, the contact link and the "
            f"query bit. “miss from”: the estimate (wrong link, force direction or magnitude), "
            f"the model (a good estimate read as another operator or parameter, or no "
            f"decision) or the adaptation (the right commit, the motion missed); a reading of "
            f"the records (<code>tatic/daemon/explain.py</code>), not a counterfactual.</p>"
            f"{imgs}<h2>Latency and load</h2><ul>{load}</ul>"
            f"<p>Files: <a href='summary.json'>summary.json</a>, "
            f"<a href='summary.md'>summary.md</a>, <a href='events.jsonl'>events.jsonl</a>, "
            f"<a href='contact.jsonl'>contact.jsonl</a>, <a href='demo.mcap'>demo.mcap</a></p>"
            f"</body></html>")
