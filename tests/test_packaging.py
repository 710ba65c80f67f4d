"""Everything a command needs at run time ships inside the installed package, so tatic works
after a plain, non-editable `pip install .` from any working directory."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import tatic
import tatic.models
from tatic.estimation import ESTIMATOR_CONFIG
from tatic.extras import COMMAND_EXTRA, MODULE_EXTRA

ROOT = Path(__file__).resolve().parents[1]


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
        pkg / "protocol" / "schemas" / "bench.schema.json",
        pkg / "bench" / "task.json",
    ):
        assert path.is_file(), path
        assert pkg in path.resolve().parents, f"{path} lies outside the package"
    robot = json.loads(tatic.models.robot_file_path("panda").read_text())
    assert robot["schema"] == "tatic.robot/1"


# Every subcommand of `tatic`, by name: adding or losing one must show up here.
SUBCOMMANDS = ("bench", "dataset", "train", "evaluate", "reproduce", "daemon", "demo", "record",
               "replay", "sim", "driver")
# ... and their own subcommands.
NESTED = {"dataset": ("generate", "evaluate", "calibrate", "audit", "import"),
          "driver": ("franka",)}


def test_cli_runs_from_another_directory(tmp_path: Path) -> None:
    result = subprocess.run([sys.executable, "-m", "tatic", "--help"], cwd=tmp_path,
                            capture_output=True, text=True)
    assert result.returncode == 0
    listed = re.findall(r"^    ([a-z]+)\b", result.stdout, re.M)  # one line per subcommand
    assert sorted(listed) == sorted(SUBCOMMANDS), result.stdout


# Runs in a child Python: each `tatic <sub> --help`, its exit code and what it printed.
_HELP_ALL = """
import contextlib, io, json, sys
from tatic.cli import main
out = {}
for sub in sys.argv[1:]:
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        try:
            rc = main([sub, "--help"])
        except SystemExit as exc:
            rc = exc.code
    out[sub] = [rc, o.getvalue(), e.getvalue()]
print(json.dumps(out))
"""


def _help_all(tmp_path: Path, hide: tuple[str, ...] = ()) -> dict[str, list]:
    # `hide`: optional modules made unimportable in the child (sitecustomize), as on an
    # install without their extra.
    (tmp_path / "sitecustomize.py").write_text(
        "import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in hide))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(tmp_path)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    r = subprocess.run([sys.executable, "-c", _HELP_ALL, *SUBCOMMANDS], capture_output=True,
                       text=True, env=env, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    return dict(json.loads(r.stdout.strip().splitlines()[-1]))


def _check_help(results: dict[str, list]) -> None:
    for sub in SUBCOMMANDS:
        rc, out, err = results[sub]
        if rc == 0:
            assert out.startswith(f"usage: tatic {sub}"), (sub, out)
        else:
            # Only a missing extra may stop `--help`, and the one line says which to install.
            extra = COMMAND_EXTRA.get(sub)
            assert extra and f"'{extra}' extra" in err and f'pip install ".[{extra}]"' in err, \
                (sub, rc, err)


def test_every_subcommand_has_help(tmp_path: Path) -> None:
    results = _help_all(tmp_path)
    _check_help(results)
    assert all(results[s][0] == 0 for s in SUBCOMMANDS)  # here every extra is installed


def test_every_subcommand_stays_listed_without_the_extras(tmp_path: Path) -> None:
    hidden = tuple(MODULE_EXTRA)
    results = _help_all(tmp_path, hidden)
    _check_help(results)
    (tmp_path / "sitecustomize.py").write_text(
        "import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in hidden))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(tmp_path)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    r = subprocess.run([sys.executable, "-m", "tatic", "--help"], capture_output=True,
                       text=True, env=env, cwd=tmp_path, timeout=120)
    assert r.returncode == 0, r.stderr
    for sub in SUBCOMMANDS:
        assert re.search(rf"^\s+{sub}\b", r.stdout, re.M), (sub, r.stdout)


def test_switchboard_lists_the_same_subcommands() -> None:
    from tatic.cli import NESTED as BOARD_NESTED
    from tatic.cli import SUBCOMMANDS as BOARD

    assert sorted(c for _, cs in BOARD for c in cs) == sorted(SUBCOMMANDS)
    assert BOARD_NESTED == NESTED


def test_every_nested_subcommand_is_listed_with_help(tmp_path: Path) -> None:
    for sub, names in NESTED.items():
        r = subprocess.run([sys.executable, "-m", "tatic", sub, "--help"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        listed = re.findall(r"^    ([a-z]+)\b", r.stdout, re.M)
        assert sorted(listed) == sorted(names), (sub, r.stdout)
    # Each one's own --help (in one child Python: the imports are paid once).
    code = ("import contextlib, io, sys\nfrom tatic.cli import main\nfor a in sys.argv[1:]:\n"
            "    o = io.StringIO()\n    with contextlib.redirect_stdout(o):\n        try:\n"
            "            main([*a.split(), '--help'])\n        except SystemExit as e:\n"
            "            assert e.code == 0, (a, e.code)\n"
            "    assert o.getvalue().startswith('usage: tatic ' + a), (a, o.getvalue())\n")
    args = [f"{s} {n}" for s, names in NESTED.items() for n in names]
    r = subprocess.run([sys.executable, "-c", code, *args], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr


def test_a_module_registering_other_nested_names_than_listed_is_an_error(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from tatic.cli import main

    body = ("def register(sub):\n    p = sub.add_parser('dataset')\n"
            "    p.add_subparsers().add_parser('generate')\n")
    _fake_cli(tmp_path, monkeypatch, "fake_nested_cli", body, ("dataset",))
    with pytest.raises(RuntimeError, match="tatic.cli.NESTED"):
        main(["--help"])


def _fake_cli(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, body: str,
              commands: tuple[str, ...]) -> None:
    (tmp_path / f"{name}.py").write_text(body)
    monkeypatch.syspath_prepend(str(tmp_path))
    import tatic.cli

    monkeypatch.setattr(tatic.cli, "SUBCOMMANDS", ((name, commands),))


def test_a_cli_module_missing_its_extra_keeps_its_subcommand(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
) -> None:
    from tatic.cli import main

    monkeypatch.setitem(sys.modules, "franky", None)  # the 'franka' extra is not installed
    _fake_cli(tmp_path, monkeypatch, "fake_driver_cli", "import franky\n", ("driver",))
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert re.search(r"^\s+driver\s+unavailable: needs the 'franka' extra", out, re.M), out
    assert main(["driver", "franka", "--help"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'franka' extra" in err[0] and 'pip install ".[franka]"' in err[0]


def test_any_other_import_error_of_a_cli_module_surfaces(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from tatic.cli import main

    _fake_cli(tmp_path, monkeypatch, "fake_broken_cli", "import tatic.no_such_module\n",
              ("broken",))
    with pytest.raises(ModuleNotFoundError, match="tatic.no_such_module"):
        main(["--help"])
    _fake_cli(tmp_path, monkeypatch, "fake_bad_cli", "from tatic.errors import NoSuchName\n",
              ("bad",))
    with pytest.raises(ImportError, match="NoSuchName"):
        main(["--help"])
    # A CLI module itself missing (a renamed module the switchboard still names) surfaces too.
    import tatic.cli

    monkeypatch.setattr(tatic.cli, "SUBCOMMANDS", (("tatic.no_such_cli", ("x",)),))
    with pytest.raises(ModuleNotFoundError):
        main(["--help"])


def test_a_module_registering_other_names_than_listed_is_an_error(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from tatic.cli import main

    _fake_cli(tmp_path, monkeypatch, "fake_drift_cli",
              "def register(sub):\n    sub.add_parser('renamed')\n", ("original",))
    with pytest.raises(RuntimeError, match="renamed"):
        main(["--help"])


def test_user_mistake_is_one_line_and_exit_2(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "tatic", "dataset", "generate", "--split", "id", "--out",
         str(tmp_path / "o"), "--shard", "5/2"], cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_documented_python_m_modules_exist() -> None:
    # Modules moved (tatic.bench, tatic.protocol) must not leave a dead command in the docs.
    texts = [ROOT / "README.md", *(ROOT / "docs").glob("*.md"),
             *Path(tatic.__file__).resolve().parent.rglob("*.py")]
    found = {m for p in texts for m in re.findall(r"python3? -m (tatic[\w.]*)", p.read_text())}
    assert "tatic.bench.estimator_study" in found
    for module in sorted(found):
        assert importlib.util.find_spec(module) is not None, module
