"""A 16 s soak (tests/soak.py; the 10-minute one is documented in docs/reliability.md): one
daemon and `tatic sim` in real time at 1 kHz with the scenario's person. Properties only:
the daemon never stalls (`processed` grows between every two polls), never fails, and its
RSS after a 5 s warm-up grows by less than 20 MB in the last 6 s: a gross leak only (one
kept copy of each 1 kHz message would be ~0.4 MB/s); the minutes-long soak measures the rest."""

from __future__ import annotations

from pathlib import Path

from soak import soak
from soak_plot import plot


def test_a_short_soak_has_no_stall_and_no_memory_growth(tmp_path: Path) -> None:
    rep = soak(16.0, poll_s=1.0, warmup_s=5.0)
    print({k: v for k, v in rep.items() if k != "timeline"})
    assert not rep["health_failed"]
    assert rep["processed"] > 0 and rep["longest_stall_s"] <= 1.5, rep["timeline"]
    assert rep["rss_growth_mb"] < 20.0, rep["timeline"]
    plot(rep, tmp_path / "soak.png")  # the plot of a real timeline renders
    assert (tmp_path / "soak.png").stat().st_size > 10_000
