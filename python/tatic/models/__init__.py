"""Robot descriptions and model artifacts that ship with tatic, found after a plain install."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent
ROBOTS = ROOT / "robots"


def robot_dir(name: str = "panda") -> Path:
    path = ROBOTS / name
    if not path.is_dir():
        from tatic.errors import TaticError

        known = ", ".join(sorted(p.name for p in ROBOTS.iterdir() if p.is_dir()))
        raise TaticError(f"unknown robot '{name}' (shipped: {known})")
    return path


def urdf_path(name: str = "panda") -> Path:
    """The shipped URDF of a robot; its `<stem>.tatic.json` sits next to it."""
    return robot_dir(name) / f"{name}.urdf"


def robot_file_path(name: str = "panda") -> Path:
    return robot_dir(name) / f"{name}.tatic.json"
