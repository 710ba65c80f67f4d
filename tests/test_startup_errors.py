"""Every start-up mistake is one clear line and a non-zero exit, never a traceback and never a
silent fallback: bad config files, a named model that is missing or corrupted, a card that
does not match its weights or feature spec, a bad task file, a URDF that is not a serial
chain. Only `--engine auto` without `--model` may fall back (to the rule baseline), and that
is reported as degraded."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tatic.cli import main
from tatic.intent import api
from tatic.protocol.net import endpoint, free_port


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    """`tatic daemon ARGS` in this process; a daemon that started instead of failing is a
    test failure after 60 s, not a hang."""
    def late(*_: object) -> None:
        raise AssertionError("the daemon started instead of refusing its input")

    old = signal.signal(signal.SIGALRM, late)
    signal.alarm(60)
    try:
        code = main(["daemon", "--listen", endpoint(free_port()), *args])
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    err = capsys.readouterr().err.strip()
    return code, err


def _one_error_line(code: int, err: str, match: str) -> None:
    assert code == 2, (code, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("tatic daemon: error: "), err
    assert match in lines[0], err


CONFIGS: dict[str, tuple[bytes | None, str]] = {
    "missing": (None, "config file not found"),
    "not toml": (b"service = [", "is not valid TOML"),
    "not utf-8": (b"\xff\xfe\x00 = 1", "not UTF-8"),
    "unknown key": (b"[service]\nstale_ms_typo = 5\n", "unknown key 'service.stale_ms_typo'"),
    "wrong type": (b'[service]\nstale_ms = "fast"\n', "must be a number"),
    "negative": (b"[service]\nstale_ms = -1.0\n", "must be > 0"),
    "nan": (b"[service]\nstale_ms = nan\n", "must be > 0"),
    "bad engine": (b'[service]\nengine = "magic"\n', "engine must be"),
    "table as value": (b"adapt = 3\n", "must be a table"),
    "bad estimator": (b"[estimator]\ntreshold = 1.0\n", "estimator config rejected"),
}


@pytest.mark.parametrize("case", sorted(CONFIGS))
def test_bad_config_file(case: str, tmp_path: Path, capsys) -> None:
    text, match = CONFIGS[case]
    path = tmp_path / "daemon.toml"
    if text is not None:
        path.write_bytes(text)
    code, err = _run(capsys, "--config", str(path))
    _one_error_line(code, err, match)


def _copy_model(tmp_path: Path, name: str = "m", shipped: str = api.SHIPPED_NAME
                ) -> tuple[Path, Path, Path]:
    base = tmp_path / name
    w, c = api.paths(base)
    shutil.copy(api.shipped_path(shipped)[0], w)
    shutil.copy(api.shipped_path(shipped)[1], c)
    return base, w, c


def _card(c: Path) -> dict:
    return json.loads(c.read_text())


MODELS = {
    "missing": "intent model file not found",
    "weights flipped byte": "sha256 differs",
    "weights of another training": "sha256 differs",
    "card not json": "not valid JSON",
    "card not utf-8": "cannot load the intent model",
    "card a list": "cannot load the intent model",
    "card wrong schema": "has schema",
    "card missing its tensor list": "cannot load the intent model",
    "feature spec does not match the weights": "features",
    "weights not safetensors": "cannot read weights",
}


def _break(case: str, tmp_path: Path, shipped: str = api.SHIPPED_NAME) -> Path:
    base, w, c = _copy_model(tmp_path, shipped=shipped)
    if case == "missing":
        w.unlink()
    elif case == "weights flipped byte":
        b = bytearray(w.read_bytes())
        b[-3] ^= 0x01
        w.write_bytes(bytes(b))
    elif case == "weights of another training":
        card = _card(c)
        card["weights"]["sha256"] = "0" * 64
        c.write_text(json.dumps(card))
    elif case == "card not json":
        c.write_text("{model")
    elif case == "card not utf-8":
        c.write_bytes(b"\xff\xfe{}")
    elif case == "card a list":
        c.write_text("[1, 2]")
    elif case == "card wrong schema":
        card = _card(c)
        card["schema"] = "someone.else/9"
        c.write_text(json.dumps(card))
    elif case == "card missing its tensor list":
        card = _card(c)
        del card["weights"]["tensors"]
        c.write_text(json.dumps(card))
    elif case == "feature spec does not match the weights":
        card = _card(c)
        spec = card["feature_spec"]
        spec["blocks"] = [b for b in spec["blocks"] if b != "loc"]
        spec.pop("names", None)
        spec.pop("dim", None)
        c.write_text(json.dumps(card))
    elif case == "weights not safetensors":
        w.write_bytes(b"\x80\x04pickle, not safetensors")
        card = _card(c)
        card["weights"]["sha256"] = api.sha256(w)
        c.write_text(json.dumps(card))
    return base


@pytest.mark.parametrize("shipped", api.SHIPPED_NAMES)
@pytest.mark.parametrize("engine", ["auto", "model"])
@pytest.mark.parametrize("case", sorted(MODELS))
def test_a_named_model_that_cannot_load_is_an_error(case: str, engine: str, shipped: str,
                                                    tmp_path: Path, capsys) -> None:
    """Never the rule baseline in its place: the user chose this model (either kind)."""
    base = _break(case, tmp_path, shipped)
    code, err = _run(capsys, "--engine", engine, "--model", str(base))
    _one_error_line(code, err, MODELS[case])


def test_auto_without_a_model_falls_back_degraded(tmp_path: Path, monkeypatch) -> None:
    """The one allowed fallback: `--engine auto`, no `--model`, and no usable shipped model."""
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon

    monkeypatch.setattr(api, "SHIPPED_DIR", tmp_path)  # an install without its model
    d = Daemon(load_config(None, {"service": {"engine": "auto"}}))
    st = d.status()
    assert st["model_id"] == "rule-baseline/1" and st["health"] == "degraded"
    assert any("rule baseline in use" in r for r in st["degraded"])
    with pytest.raises(Exception, match="not found"):
        Daemon(load_config(None, {"service": {"engine": "model"}}))


@pytest.mark.parametrize("text,match", [
    (None, "cannot read task file"), (b"\xff\xfe", "JSON"), (b"\x80abc", "not a JSON text"),
    (b"[" * 100_000, "not a JSON text"), (b'{"schema": "tatic.task/1"}', "components"),
])
def test_bad_task_file(text: bytes | None, match: str, tmp_path: Path, capsys) -> None:
    path = tmp_path / "task.json"
    if text is not None:
        path.write_bytes(text)
    code, err = _run(capsys, "--engine", "rule", "--task", str(path))
    _one_error_line(code, err, match)


def test_demo_with_a_typo_model_is_an_error_not_a_fallback(tmp_path: Path) -> None:
    """`tatic demo --model /typo` once reported the rule baseline's success and exit 0."""
    out = subprocess.run([sys.executable, "-m", "tatic", "demo", "--model",
                          str(tmp_path / "typo"), "--out", str(tmp_path / "demo"), "--quiet"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and "intent model file not found" in err[0], out.stderr
    assert "Traceback" not in out.stdout + out.stderr
    assert not (tmp_path / "demo" / "summary.json").exists()


def test_generator_urdf_that_is_not_a_serial_chain(tmp_path: Path) -> None:
    """`tatic dataset generate` with a branching URDF: one line, non-zero, before any work."""
    from tatic.sim.robot_files import default_urdf

    urdf = tmp_path / "branch.urdf"
    urdf.write_text(
        "<robot name='x'><link name='a'/><link name='b'/><link name='c'/>"
        "<joint name='j1' type='revolute'><parent link='a'/><child link='c'/>"
        "<axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint>"
        "<joint name='j2' type='revolute'><parent link='b'/><child link='c'/>"
        "<axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint>"
        "</robot>")
    shutil.copy(default_urdf().with_name("panda.tatic.json"), tmp_path / "branch.tatic.json")
    cfg = tmp_path / "gen.toml"
    cfg.write_text(f'[robot]\nurdf = "{urdf}"\n')
    out = subprocess.run([sys.executable, "-m", "tatic", "dataset", "generate", "--split", "id",
                          "--out", str(tmp_path / "data"), "--config", str(cfg),
                          "--episodes", "1"], capture_output=True, text=True, timeout=120)
    assert out.returncode != 0
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and "error" in err[0] and "parent" in err[0], out.stderr
