"""`tatic driver franka` user mistakes are one line and exit 2, with or without franky."""

from __future__ import annotations

import sys

import pytest

from tatic.cli import main


def test_without_franky_the_driver_says_which_extra_to_install(monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "franky", None)  # as if the franka extra were missing
    assert main(["driver", "franka", "--robot-ip", "127.0.0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'tatic[franka]'" in err[0], err


def test_no_robot_ip_is_one_line(capsys) -> None:
    assert main(["driver", "franka"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--robot-ip" in err[0], err


def test_a_bad_config_value_is_one_line(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('realtime = "sometimes"\n')
    assert main(["driver", "franka", "--robot-ip", "127.0.0.1", "--config", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "realtime" in err[0], err


@pytest.mark.parametrize("argv", [["driver"], ["driver", "nosuchrobot"]])
def test_driver_needs_a_known_robot(argv, capsys) -> None:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2


def test_the_driver_stays_on_loopback_unless_told_and_then_only_with_tls(tmp_path) -> None:
    from tatic.drivers.cli import load_franka_config
    from tatic.errors import TaticError

    base = {"robot_ip": "127.0.0.1"}
    with pytest.raises(TaticError, match="not on this machine"):
        load_franka_config(None, {**base, "network": {"connect": ["tcp/10.1.2.3:7447"]}})
    with pytest.raises(TaticError, match="must be tls/"):
        load_franka_config(None, {**base, "network": {"connect": ["tcp/10.1.2.3:7447"],
                                                      "allow_remote": True}})
    with pytest.raises(TaticError, match="no \\[network.tls\\] root_ca_certificate"):
        load_franka_config(None, {**base, "network": {"connect": ["tls/10.1.2.3:7447"],
                                                      "allow_remote": True}})
    files = {k: str(tmp_path / f"{k}.pem") for k in
             ("root_ca_certificate", "connect_certificate", "connect_private_key")}
    cfg = load_franka_config(None, {**base, "network": {
        "connect": ["tls/10.1.2.3:7447"], "allow_remote": True, "tls": files}})
    assert cfg.network.security.allow_remote and cfg.network.security.tls.configured
