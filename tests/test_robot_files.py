"""The simulator reads the robot description through tatic_core's parser, never a second one."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import tatic_core as tc
from tatic.errors import TaticError
from tatic.sim.robot_files import default_urdf, load_robot_files


def _copy_robot(tmp_path: Path) -> tuple[Path, Path]:
    src = default_urdf()
    urdf = tmp_path / src.name
    shutil.copy(src, urdf)
    meta = tmp_path / (src.stem + ".tatic.json")
    shutil.copy(src.with_name(src.stem + ".tatic.json"), meta)
    return urdf, meta


def test_an_edited_robot_file_reaches_sim_and_estimator_alike(tmp_path: Path) -> None:
    urdf, meta = _copy_robot(tmp_path)
    data = json.loads(meta.read_text())
    data["contact"]["panda_link4"]["radius"] = 0.0777
    data["friction"]["viscous"][2] = 0.4242
    meta.write_text(json.dumps(data))
    files = load_robot_files(urdf)
    robot = tc.Robot.from_urdf(str(urdf))
    a, b, r = robot.contact_segment("panda_link4")
    assert files.segments["panda_link4"].radius == pytest.approx(0.0777) == r
    np.testing.assert_array_equal(files.segments["panda_link4"].a, a)
    np.testing.assert_array_equal(files.segments["panda_link4"].b, b)
    assert files.viscous[2] == pytest.approx(0.4242)


def test_a_broken_robot_file_is_one_clear_error(tmp_path: Path) -> None:
    urdf, meta = _copy_robot(tmp_path)
    meta.write_text('{"schema": "tatic.robot/1", "contact": ')
    with pytest.raises(TaticError, match="tatic.json"):
        load_robot_files(urdf)
    meta.unlink()
    with pytest.raises(TaticError, match="metadata not found"):
        load_robot_files(urdf)
