from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tatic.models
import tatic_core as tc

sys_path_tests = Path(__file__).parent


@pytest.fixture(scope="session")
def panda_urdf() -> Path:
    return tatic.models.urdf_path("panda")


@pytest.fixture(scope="session")
def panda(panda_urdf: Path) -> tc.Robot:
    return tc.Robot.from_urdf(panda_urdf)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real, short `tatic demo` (its report and demo.mcap): the default scenario's first two
    corrections (Guide, Yield), rule engine. Shared by the recording and import tests."""
    pytest.importorskip("mcap")
    pytest.importorskip("mujoco")
    from tatic.daemon.demo import demo
    from tatic.sim.robot.scenario import default_scenario_path

    tmp = tmp_path_factory.mktemp("rec")
    text = default_scenario_path().read_text()
    cut = text.index('[[correction]]\noperator = "slow"')
    scen = tmp / "short.toml"
    scen.write_text(text[:cut])
    out = tmp / "demo"
    assert demo(str(scen), None, str(out), quiet=True, engine="rule") == 0
    return out


SMALL_ID = """
[dataset]
id_trajectories = 3
episodes_per_trajectory = 2
[trajectory]
min_motion_s = 2.6
pre_roll_s = 0.3
post_roll_s = 0.2
[human]
contact_duration = [0.8, 1.2]
"""


@pytest.fixture(scope="session")
def small_id(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real generated ID split of 6 short episodes (3 trajectories x 2), read-only: shared
    by the tests that score or featurize a small dataset."""
    from tatic.cli import main

    root = tmp_path_factory.mktemp("small")
    cfg = root / "small.toml"
    cfg.write_text(SMALL_ID)
    out = root / "id"
    assert main(["dataset", "generate", "--split", "id", "--out", str(out), "--config",
                 str(cfg), "--quiet"]) == 0
    return out
