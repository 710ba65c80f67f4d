"""The demo's video: the recorded run re-rendered offscreen with MuJoCo (`tatic demo --video`).

    python -m tatic.sim.video REPORT_DIR [--fps 10] [--width 480 --height 360]

Reads what the demo recorded: the arm's measured joint positions (`demo.mcap`, the state
stream), the force the simulated person applied (`sim_log.npz`) and where (`sim.json`: the
link and the contact point at the push's onset, carried with the link), and the intent events
(`events.jsonl`). Each frame shows the arm at that instant, the person's force as a red arrow
pointing into the contact point (1 cm per N), and a caption: the time, what the person is doing
(the script's operator, during the push) and what tatic committed (from the commit to 1 s after
its release). Writes `video.webp` (animated WebP: every browser plays it in an <img>).

Needs an OpenGL backend for offscreen rendering: MUJOCO_GL=egl (the default here) or osmesa.
Without one it exits 3 with one line, and the demo goes on without a video.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

ARROW_M_PER_N = 0.01
CAPTION_HOLD_S = 1.0  # a commit's caption stays this long after its release
ARROW_RGBA = np.array([0.9, 0.1, 0.1, 1.0], np.float32)
NO_GL = 3  # exit code: no offscreen OpenGL backend


def _states(out: Path) -> tuple[np.ndarray, np.ndarray]:
    from tatic.protocol import wire
    from tatic.record.mcap_file import read

    rec = np.concatenate([wire.decode_state(m.data) for m in read(out / "demo.mcap",
                                                                   ["tatic/arm0/state"])])
    return rec["stamp"], rec["q"]


def _captions(events: list[dict[str, Any]]) -> list[tuple[float, float, str]]:
    """(from, to, text) of each decision: commit (or revise) to release + CAPTION_HOLD_S."""
    out: list[tuple[float, float, str]] = []
    release = {e.get("onset_stamp"): float(e["stamp"]) for e in events
               if e["phase"] == "release"}
    for e in events:
        if e["phase"] in ("commit", "revise"):
            end = release.get(e.get("onset_stamp"), float(e["stamp"])) + CAPTION_HOLD_S
            word = "committed" if e["phase"] == "commit" else "revised to"
            out.append((float(e["stamp"]), end,
                        f"tatic {word}: {e['operator'].upper()} ({e['confidence']:.2f})"))
        elif e["phase"] == "resume":
            out.append((float(e["stamp"]), float(e["stamp"]) + CAPTION_HOLD_S,
                        "tatic: RESUME (taps)"))
    return out


def render(out: Path, fps: float = 10.0, width: int = 480, height: int = 360) -> Path:
    import mujoco
    from PIL import Image, ImageDraw

    from tatic.sim.config import load_config
    from tatic.sim.scene import MAX_COMPONENTS, build_scene

    sim = json.loads((out / "sim.json").read_text())
    z = np.load(out / "sim_log.npz")
    cols = [str(c) for c in z["columns"]]
    rows = z["rows"].astype(float)
    t_log = rows[:, cols.index("t")]
    force = rows[:, cols.index("force_x"):cols.index("force_z") + 1]
    human_link = rows[:, cols.index("human_link")].astype(int)
    stamps, Q = _states(out)
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines() if x]
    captions = _captions(events)
    pushes = [c for c in sim["corrections"] if c.get("t_off") is not None]

    scene = build_scene(load_config(None))
    m = scene.model
    m.vis.headlight.ambient[:] = 0.45
    m.vis.headlight.diffuse[:] = 0.6
    d = mujoco.MjData(m)
    task = sim["task"]
    for k in range(MAX_COMPONENTS):
        comps = task["components"]
        d.mocap_pos[scene.component_mocap[k]] = (
            np.asarray(comps[k]["position"], float) + [0, 0, 0.015] if k < len(comps)
            else [0, 0, -5])
    d.mocap_pos[scene.hw_mocap] = task["hw"]["centre"]
    m.geom_size[scene.hw_geom, 0] = task["hw"]["radius"]

    def pose(i: int, link: int) -> tuple[np.ndarray, np.ndarray]:
        d.qpos[:7] = Q[i]
        mujoco.mj_kinematics(m, d)
        b = scene.link_body[link]
        return d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()

    # Each push's point in its link's frame, from where it was at the onset.
    local = []
    for c in pushes:
        i = min(int(np.searchsorted(stamps, c["t_on"])), stamps.size - 1)
        p, r = pose(i, int(c["link"]))
        local.append(r.T @ (np.asarray(c["point_on"], float) - p))

    renderer = mujoco.Renderer(m, height, width)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = [0.35, 0.0, 0.2]
    cam.distance, cam.azimuth, cam.elevation = 1.7, 200.0, -28.0
    frames = []
    t_end = float(min(stamps[-1], t_log[-1]))
    for t in np.arange(float(stamps[0]), t_end, 1.0 / fps):
        i = min(int(np.searchsorted(stamps, t)), stamps.size - 1)
        j = min(int(np.searchsorted(t_log, t)), t_log.size - 1)
        d.qpos[:7] = Q[i]
        mujoco.mj_forward(m, d)
        renderer.update_scene(d, cam)
        f = force[j]
        person = ""
        if np.linalg.norm(f) > 0 and human_link[j] >= 0:
            k = next((n for n, c in enumerate(pushes) if c["t_on"] <= t_log[j] <= c["t_off"]),
                     None)
            b = scene.link_body[human_link[j]]
            rot = d.xmat[b].reshape(3, 3)
            if k is not None:
                point = d.xpos[b] + rot @ local[k]
            else:
                # A tap's point is not logged: its tip at the link's surface, roughly (8 cm
                # out from the link's origin, against the force), so that it shows.
                point = d.xpos[b] - 0.08 * f / np.linalg.norm(f)
            if k is not None:
                person = f"person: {pushes[k]['operator'].upper()} push, {np.linalg.norm(f):.0f} N"
            else:
                person = "person: tap"
            if renderer.scene.ngeom < renderer.scene.maxgeom:
                g = renderer.scene.geoms[renderer.scene.ngeom]
                mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3),
                                    np.zeros(9), ARROW_RGBA)
                mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, 0.012,
                                     point - ARROW_M_PER_N * f, point)
                renderer.scene.ngeom += 1
        img = Image.fromarray(renderer.render())
        draw = ImageDraw.Draw(img)
        said = next((txt for a, b_, txt in reversed(captions) if a <= t <= b_), "")
        draw.text((8, 6), f"t = {t:5.1f} s   (simulated)", fill=(255, 255, 255))
        if person:
            draw.text((8, 22), person, fill=(255, 120, 120))
        if said:
            draw.text((8, 38), said, fill=(120, 255, 120))
        frames.append(img)
    renderer.close()
    path = out / "video.webp"
    tmp = path.with_name("video.part.webp")
    frames[0].save(tmp, save_all=True, append_images=frames[1:], duration=int(1000 / fps),
                   loop=0, quality=55, method=4)
    os.replace(tmp, path)
    return path


def gl_available() -> str | None:
    """None if an offscreen MuJoCo renderer can be made here, else why not (one line)."""
    try:
        import mujoco

        m = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
        mujoco.Renderer(m, 8, 8).close()
    except Exception as exc:  # any backend failure: no GL here, said in one line
        return f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tatic.sim.video", description=__doc__.split(
        "\n\n")[0])
    p.add_argument("report", type=Path, help="a `tatic demo` report directory")
    p.add_argument("--fps", type=float, default=10.0)
    p.add_argument("--width", type=int, default=480)
    p.add_argument("--height", type=int, default=360)
    a = p.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    why = gl_available()
    if why is not None:
        print(f"tatic video: no offscreen OpenGL (MUJOCO_GL={os.environ['MUJOCO_GL']}): {why}",
              file=sys.stderr)
        return NO_GL
    path = render(a.report, a.fps, a.width, a.height)
    print(f"tatic video: wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
