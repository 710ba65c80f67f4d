"""Plot a soak's timeline (`tests/soak.py --json soak.json`) over time:

    python tests/soak_plot.py soak.json soak.png

Three panels against the soak's wall time: the daemon's RSS; the semantic step's p50 and p99
(the daemon's status: over its last 5000 steps, about 100 s at 50 Hz, so a trailing window,
not per poll); and, per poll interval, the samples late (> one semantic step after arrival),
lost (seq holes) and shed (queue drops), from the status counters' differences.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any


def plot(report: dict[str, Any], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tl = report["timeline"]
    t = [p["t"] / 60.0 for p in tl]
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    ax[0].plot(t, [p["rss_mb"] for p in tl])
    ax[0].set_ylabel("daemon RSS (MB)")
    for key, label in (("step_p50_ms", "p50"), ("step_p99_ms", "p99")):
        if any(p.get(key) is not None for p in tl):
            ax[1].plot(t, [p.get(key) for p in tl], label=label)
    ax[1].set_ylabel("semantic step (ms)")
    ax[1].set_yscale("log")
    ax[1].legend(loc="upper left")
    for key in ("late", "lost", "queue_drops"):
        v = [p["counters"].get(key, 0) for p in tl]
        ax[2].step(t[1:], [b - a for a, b in zip(v, v[1:], strict=False)], where="post",
                   label=key)
    ax[2].set_ylabel("samples per poll")
    ax[2].set_xlabel("soak time (min)")
    ax[2].legend(loc="upper left")
    fig.suptitle(f"soak: {report['seconds'] / 60:.0f} min, {report['sim_runs']} sim runs, "
                 f"RSS {report['rss_growth_mb']:+.1f} MB after warm-up")
    fig.tight_layout()
    fig.savefig(out, dpi=100)


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__.split("\n\n")[1].strip(), file=sys.stderr)
        return 2
    plot(json.loads(Path(sys.argv[1]).read_text()), Path(sys.argv[2]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
