"""`tatic demo --video`: the run re-rendered offscreen, the person's push drawn as an arrow
exactly while the simulator applied it, embedded in index.html. Skipped where this machine
has no offscreen OpenGL backend (CI need not have one)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")
PIL = pytest.importorskip("PIL")


def _gl() -> str | None:
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    r = subprocess.run([sys.executable, "-c", "from tatic.sim.video import gl_available; "
                        "w = gl_available(); print(w or '')"], capture_output=True, text=True,
                       env=env, timeout=120)
    return (r.stdout.strip() or None) if r.returncode == 0 else r.stderr.strip()[-200:]


def test_video_draws_the_push_while_it_lasts(short_run, tmp_path) -> None:
    why = _gl()
    if why:
        pytest.skip(f"no offscreen OpenGL here: {why}")
    from PIL import Image

    run = tmp_path / "run"
    shutil.copytree(short_run, run)
    fps = 5.0
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    r = subprocess.run([sys.executable, "-m", "tatic.sim.video", str(run), "--fps", str(fps),
                        "--width", "320", "--height", "240"], capture_output=True, text=True,
                       env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    z = np.load(run / "sim_log.npz")
    cols = [str(c) for c in z["columns"]]
    rows = z["rows"].astype(float)
    t_log = rows[:, cols.index("t")]
    f = np.linalg.norm(rows[:, cols.index("force_x"):cols.index("force_z") + 1], axis=1)
    import json

    pushes = json.loads((run / "sim.json").read_text())["corrections"]
    im = Image.open(run / "video.webp")
    t_frames = np.arange(0.0, t_log[-1], 1.0 / fps)
    assert abs(im.n_frames - t_frames.size) <= 1
    pushing, quiet = [], []
    per_push: dict[int, list[int]] = {}
    for k in range(im.n_frames):
        t = k / fps
        j = min(int(np.searchsorted(t_log, t)), t_log.size - 1)
        im.seek(k)
        a = np.asarray(im.convert("RGB")).astype(int)
        red = int(((a[..., 0] > 170) & (a[..., 1] < 60) & (a[..., 2] < 60)).sum())
        near = np.abs(t_log - t) < 0.3
        which = [n for n, c in enumerate(pushes) if c["t_on"] <= t <= c["t_off"]]
        if f[j] > 5.0 and which:
            pushing.append(red)
            per_push.setdefault(which[0], []).append(red)
        elif not f[near].any():
            quiet.append(red)
    assert pushing and quiet
    # An arrow while the person pushes (> 5 N): in every push, and in most of its frames (the
    # fixed camera sees some pushes from behind the arm, which then hides part of the arrow).
    assert all(max(v) > 0 for v in per_push.values()), per_push
    assert np.mean(np.asarray(pushing) > 0) >= 0.6, pushing
    assert max(quiet) == 0, quiet  # ... and none when nobody touches the arm
    from tatic.daemon.report import build

    build(run, {})
    assert 'src="video.webp"' in (run / "index.html").read_text()
