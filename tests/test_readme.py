"""The README's first command is the demo, and its tatic_core example runs as written."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from tatic.cli import main

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                             capsys: pytest.CaptureFixture[str]) -> None:
    text = README.read_text()
    first = re.search(r"\*\*1\. Install and run the main job\*\*.*?```bash\n(.*?)```", text,
                      re.S)
    assert first and "tatic demo" in first.group(1)
    assert "tatic dataset generate --split id --out tatic-out/id" in text
    monkeypatch.chdir(tmp_path)
    assert main(["dataset", "generate", "--split", "id", "--out", "tatic-out/id",
                 "--episodes", "1", "--quiet"]) == 0
    code = re.search(r"## Using tatic_core.*?```python\n(.*?)```", text, re.S)
    assert code is not None
    exec(compile(code.group(1), str(README), "exec"), {})
    out = capsys.readouterr().out
    assert "contact at" in out and "truth" in out
    assert os.path.isdir("tatic-out/id/episodes")
