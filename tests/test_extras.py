"""Install profiles: `pip install .` is the runtime (no simulator, no torch), extras add the
rest, and a command whose extra is missing says which one in one line."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

from tatic.extras import MODULE_EXTRA, explain

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _names(reqs: list[str]) -> set[str]:
    return {re.split(r"[<>=\[; ]", r, maxsplit=1)[0].lower() for r in reqs}


def test_runtime_has_no_simulator_and_no_torch() -> None:
    runtime = _names(PROJECT["dependencies"])
    assert not runtime & {"mujoco", "torch", "matplotlib", "h5py", "scikit-learn"}
    assert {"numpy", "eclipse-zenoh", "safetensors", "mcap", "rosbags"} <= runtime


def test_extras_cover_every_optional_module_and_test_pulls_all() -> None:
    extras = PROJECT["optional-dependencies"]
    pip_name = {"sklearn": "scikit-learn", "franky": "franky-control",
                "franky_sim": "franky-sim"}
    for module, extra in MODULE_EXTRA.items():
        assert pip_name.get(module, module) in _names(extras[extra]), (module, extra)
    assert "torch" not in _names(extras["sim"])  # the demo needs no torch
    assert extras["all"] == ["tatic[sim,train,baselines,franka]"]
    assert "tatic[all,franka-sim]" in extras["test"]


def test_readme_first_command_installs_the_sim_extra() -> None:
    text = (ROOT / "README.md").read_text()
    first = re.search(r"\*\*1\. Install and run the main job\*\*.*?```bash\n(.*?)```", text,
                      re.S)
    assert first and first.group(1).strip() == 'pip install ".[sim]" && tatic demo'


def test_explain_names_only_known_optional_modules() -> None:
    assert "'sim'" in explain(ModuleNotFoundError(name="mujoco"), "sim")
    assert "'train'" in explain(ModuleNotFoundError(name="torch.nn"), "train")
    assert "'all'" in explain(ModuleNotFoundError(name="torch"), "reproduce")
    assert explain(ModuleNotFoundError(name="tatic.nothing"), "sim") is None


def test_missing_extra_is_one_line_and_exit_2(tmp_path: Path) -> None:
    # A Python where the simulator's modules are not installed (sitecustomize hides them).
    (tmp_path / "sitecustomize.py").write_text(
        "import sys\nfor m in ('mujoco', 'matplotlib', 'h5py', 'torch'):\n"
        "    sys.modules[m] = None\n")
    import os

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(tmp_path)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    for args, extra in ((["sim"], "sim"), (["demo", "--out", str(tmp_path / "d")], "sim"),
                        (["dataset", "evaluate", str(tmp_path)], "sim")):
        r = subprocess.run([sys.executable, "-m", "tatic", *args], capture_output=True,
                           text=True, env=env, cwd=tmp_path, timeout=120)
        assert r.returncode == 2, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and f"'{extra}' extra" in lines[0], r.stderr
        assert f'pip install ".[{extra}]"' in lines[0]
    assert not (tmp_path / "d").exists()  # the demo failed before it started anything


def test_record_and_replay_are_listed_with_help() -> None:
    r = subprocess.run([sys.executable, "-m", "tatic", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "record" in r.stdout and "replay" in r.stdout
    for cmd in ("record", "replay"):
        h = subprocess.run([sys.executable, "-m", "tatic", cmd, "--help"], capture_output=True,
                           text=True)
        assert h.returncode == 0 and "usage: tatic " + cmd in h.stdout
