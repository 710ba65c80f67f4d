"""The hand-written `.pyi` stubs describe exactly what the extension exports, and the Python
code is ruff-clean."""

from __future__ import annotations

import ast
import shutil
import subprocess
from pathlib import Path

import pytest

import tatic_core as tc

ROOT = Path(__file__).resolve().parents[1]
STUB = ROOT / "python" / "tatic_core" / "__init__.pyi"


def _stub_api() -> dict[str, set[str]]:
    tree = ast.parse(STUB.read_text())
    api: dict[str, set[str]] = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef) and node.name in tc.__all__:
            api[node.name] = {
                n.name for n in node.body
                if isinstance(n, ast.FunctionDef) and not n.name.startswith("_")
            }
        elif isinstance(node, ast.FunctionDef):
            api[node.name] = set()
    return api


def test_stub_matches_extension() -> None:
    api = _stub_api()
    assert set(api) == set(tc.__all__) - {"CONFIG_KEYS"}
    for name, members in api.items():
        obj = getattr(tc, name)
        if isinstance(obj, type):
            runtime = {m for m in dir(obj) if not m.startswith("_")}
            assert members == runtime, f"{name}: stub {members ^ runtime} differs"


def test_config_keys_are_documented() -> None:
    doc = (ROOT / "docs" / "estimator.md").read_text()
    for key in tc.CONFIG_KEYS:
        assert f"`{key}`" in doc, f"config key {key} missing from docs/estimator.md"


def test_ruff_clean() -> None:
    ruff = shutil.which("ruff")
    if ruff is None:
        pytest.skip("ruff not installed (pip install '.[test]')")
    result = subprocess.run(
        [ruff, "check", "python", "tests"], cwd=ROOT, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr
