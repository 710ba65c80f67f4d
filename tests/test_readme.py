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
    # What the prose under the example says it gets right: the true link, confidently.
    m = re.search(r"contact at (\d+) ms \(push began at (\d+) ms\); settled at (\d+) ms on "
                  r"(\w+) \(posterior ([\d.]+); truth (\w+)\)\n"
                  r"contact point ([\d.]+) cm from the truth", out)
    assert m, out
    detect, onset, settled = int(m[1]), int(m[2]), int(m[3])
    assert onset < detect < onset + 300 and detect < settled, out
    assert m[4] == m[6] == "panda_link7", out
    assert float(m[5]) >= 0.9, out  # settle_prob of the shipped config
    assert float(m[7]) < 3.0, out
    assert os.path.isdir("tatic-out/id/episodes")
