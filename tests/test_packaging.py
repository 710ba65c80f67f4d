"""Everything a command needs at run time ships inside the installed package, so tatic works
after a plain, non-editable `pip install .` from any working directory."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import tatic
import tatic.models
from tatic.estimation import ESTIMATOR_CONFIG


def test_shipped_files_are_inside_the_package() -> None:
    pkg = Path(tatic.__file__).resolve().parent
    for path in (
        tatic.models.urdf_path("panda"),
        tatic.models.robot_file_path("panda"),
        ESTIMATOR_CONFIG,
        pkg / "sim" / "configs" / "profiles" / "v2.toml",
        pkg / "sim" / "configs" / "dataset.toml",
        pkg / "models" / "intent" / "tcn.safetensors",
        pkg / "models" / "intent" / "tcn.json",
        pkg / "sim" / "scenarios" / "default.toml",
        pkg / "daemon" / "configs" / "daemon.toml",
        pkg / "drivers" / "franka.toml",
        pkg / "protocol" / "schemas" / "intent.schema.json",
        pkg / "protocol" / "schemas" / "command.schema.json",
    ):
        assert path.is_file(), path
        assert pkg in path.resolve().parents, f"{path} lies outside the package"
    robot = json.loads(tatic.models.robot_file_path("panda").read_text())
    assert robot["schema"] == "tatic.robot/1"


def test_cli_runs_from_another_directory(tmp_path: Path) -> None:
    result = subprocess.run([sys.executable, "-m", "tatic", "--help"], cwd=tmp_path,
                            capture_output=True, text=True)
    assert result.returncode == 0
    for command in ("dataset", "bench", "train", "evaluate", "reproduce", "daemon", "demo",
                    "sim"):
        assert command in result.stdout


def test_user_mistake_is_one_line_and_exit_2(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "tatic", "dataset", "generate", "--split", "id", "--out",
         str(tmp_path / "o"), "--shard", "5/2"], cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
