"""Where this tatic runs from: the commit of a source checkout, for records that must name it.

A leaf helper (the bottom layer), so that any layer may stamp what it measured with it: the
benchmark records (`tatic.bench.record`) and the closed-loop evaluation's per-run records
(`tatic.daemon.closed_loop`).
"""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any


def git_commit(root: Path | None = None) -> dict[str, Any] | None:
    """The commit of the tatic source tree this runs from (None outside a git checkout)."""
    root = root or Path(__file__).resolve().parents[2]
    if not (root / "crates" / "tatic-core").is_dir() or not (root / "python" / "tatic").is_dir():
        return None  # an installed package: whatever git repository encloses it is not tatic's
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=5)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=5)
        branch = subprocess.run(["git", "-C", str(root), "rev-parse", "--abbrev-ref", "HEAD"],
                                capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head.stdout.strip(), "dirty": bool(dirty.stdout.strip()),
            "branch": branch.stdout.strip() or None}
