"""`python -m tatic.training.study --tcn`: the trees are only ever compared with a TCN on the
episodes that TCN was trained on."""

from __future__ import annotations

from pathlib import Path

import pytest

import tatic
from tatic.errors import TaticError
from tatic.training import study

SHIPPED = str(Path(tatic.__file__).parent / "models" / "intent" / "tcn")


def test_given_tcn_trained_on_other_episodes_is_refused(small_id: Path, tmp_path: Path) -> None:
    # The shipped TCN's card says it learned from 20,000 episodes; this split has 6.
    with pytest.raises(TaticError, match="trained on .* episodes"):
        study.main(["--train", str(small_id), "--val", str(small_id),
                    "--test", f"t={small_id}", "--out", str(tmp_path / "s"),
                    "--sizes", "all", "--tcn", SHIPPED])
    assert not (tmp_path / "s" / "study.json").exists()


def test_given_tcn_wants_one_size(small_id: Path, tmp_path: Path) -> None:
    with pytest.raises(TaticError, match="single --sizes"):
        study.main(["--train", str(small_id), "--val", str(small_id),
                    "--test", f"t={small_id}", "--out", str(tmp_path / "s"),
                    "--sizes", "2,all", "--tcn", SHIPPED])
