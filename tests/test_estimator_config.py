"""The runtime's estimator config (tatic.estimation): shipped file, loader, error messages."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import tatic_core as tc
from tatic.errors import TaticError
from tatic.estimation import ESTIMATOR_CONFIG, load_estimator_config, make_estimator


def test_shipped_config_builds_the_streaming_estimator(panda: tc.Robot) -> None:
    cfg = load_estimator_config()
    est = make_estimator(panda, cfg)
    eff = est.config
    assert eff["isolation"] == "posterior" and eff["observer"] == "momentum"
    assert eff["bias_time"] > 0 and ESTIMATOR_CONFIG.is_file()
    # Every key of the shipped file is one tatic_core knows (it would raise otherwise).


def test_loader_reads_json_toml_and_literals(tmp_path: Path, panda: tc.Robot) -> None:
    j = tmp_path / "c.json"
    j.write_text(json.dumps({"threshold": 3.0}))
    t = tmp_path / "c.toml"
    t.write_text("[estimator]\nthreshold = 4.0\n")
    flat = tmp_path / "flat.toml"
    flat.write_text("threshold = 5.0\n")
    assert load_estimator_config(str(j)) == {"threshold": 3.0}
    assert load_estimator_config(t) == {"threshold": 4.0}
    assert load_estimator_config(str(flat)) == {"threshold": 5.0}
    assert load_estimator_config('{"N_on": 3}') == {"N_on": 3}
    with pytest.raises(TaticError, match="neither a JSON object nor a file"):
        load_estimator_config(str(tmp_path / "missing.toml"))
    with pytest.raises(TaticError, match="estimator config"):
        load_estimator_config("{bad")


def test_errors_are_one_line_say_config_once_and_echo_the_value(panda: tc.Robot) -> None:
    with pytest.raises(TaticError) as exc:
        make_estimator(panda, {"treshold": 1.0})
    msg = str(exc.value)
    assert "\n" not in msg and msg.count("config") == 1, msg
    for key in tc.CONFIG_KEYS:
        assert key in msg
    with pytest.raises(TaticError, match=r"estimator config 'N_on': .*got 'ten'"):
        make_estimator(panda, {"N_on": "ten"})
    with pytest.raises(TaticError, match=r"'isolation_weighted': expected true or false, got 1"):
        make_estimator(panda, {"isolation_weighted": 1})


def test_the_runtime_package_does_not_import_the_simulator() -> None:
    code = ("import sys, tatic.estimation; "
            "sys.exit(any(m.startswith('tatic.sim') for m in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
