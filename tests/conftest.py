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
