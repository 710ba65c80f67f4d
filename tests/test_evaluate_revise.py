"""Offline scoring of the daemon's revise rule (`tatic evaluate --revise`): accuracy stays on
the commit; the final decision, and the fixes and breaks of revisions, are reported beside."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tatic.errors import TaticError
from tatic.intent.decision import DecisionParams, ReviseParams
from tatic.taxonomy import OPERATORS, SLOW, STOP
from tatic.training.cli import _revise_params
from tatic.training.data import Table
from tatic.training.evaluate import Streamed, decide, revision_metrics

N = len(OPERATORS)


def _table(ops: list[int]) -> Table:
    e = len(ops)
    z = np.zeros(e)
    return Table(names=[], part=np.array(["test"] * e), trajectory=np.arange(e),
                 person=np.zeros(e, int), op=np.array(ops), onset_step=np.zeros(e, int),
                 offset_step=np.full(e, 100), cut_step=np.full(e, 100),
                 direction=np.zeros((e, 3)), magnitude=z, speed=z, safety=z,
                 target=np.full(e, -1), start=np.zeros(e + 1, int), x_all=np.zeros((0, 1)),
                 E=np.zeros((0, 3, 3)), contact=np.zeros(0, bool), meta={})


def _logits(first: int, then: int, n_first: int = 6, n_then: int = 30) -> np.ndarray:
    """A push read as `first` for a few steps, then firmly as `then` (logits, T = 1)."""
    z = np.full((n_first + n_then, N), -4.0)
    z[:n_first, first] = 4.0
    z[n_first:, then] = 4.0
    return z


def _stream(i: int, z: np.ndarray) -> Streamed:
    return Streamed(i, [(0, z.shape[0])], [{"op": z}], 0)


def test_a_revision_fixes_a_slow_that_was_a_stop_and_is_counted_apart() -> None:
    tab = _table([STOP, SLOW])
    streams = [_stream(0, _logits(SLOW, STOP)), _stream(1, _logits(SLOW, STOP))]
    rev = ReviseParams(enabled=True, threshold=0.75, margin=0.3, steps=5)
    decs = [decide(tab, s, 1.0, DecisionParams(), 20, rev) for s in streams]
    # Scored on the commit: both read Slow; the rule moves both to Stop while the push lasts.
    assert [d.pred for d in decs] == [SLOW, SLOW]
    assert [d.final for d in decs] == [STOP, STOP]
    m = revision_metrics(decs, tab.op, rev)
    assert (m["revised"], m["fixed"], m["broke"]) == (2, 1, 1)
    # Without the rule (or disabled) the commit is final.
    for r in (None, ReviseParams(enabled=False)):
        d = decide(tab, streams[0], 1.0, DecisionParams(), 20, r)
        assert d.final == d.pred == SLOW
    assert revision_metrics(decs, tab.op, None) == {"enabled": False}


def test_a_stop_is_never_revised_away_and_a_brief_wobble_is_not_a_revision() -> None:
    tab = _table([STOP, SLOW])
    rev = ReviseParams(enabled=True, threshold=0.75, margin=0.3, steps=5)
    stop_then_slow = decide(tab, _stream(0, _logits(STOP, SLOW)), 1.0, DecisionParams(), 20,
                            rev)
    assert stop_then_slow.pred == stop_then_slow.final == STOP
    # Two steps of Stop inside a Slow: shorter than the rule's `steps`, no revision.
    z = _logits(SLOW, SLOW)
    z[10:12] = -4.0
    z[10:12, STOP] = 4.0
    d = decide(tab, _stream(1, z), 1.0, DecisionParams(), 20, rev)
    assert d.pred == d.final == SLOW


def test_revise_params_come_from_a_daemon_config(tmp_path: Path) -> None:
    shipped = _revise_params("default")
    assert shipped.enabled and 0.5 < shipped.threshold < 1.0
    f = tmp_path / "d.toml"
    f.write_text("[revise]\nenabled = false\nthreshold = 0.9\nsteps = 7\n")
    p = _revise_params(str(f))
    assert (p.enabled, p.threshold, p.steps) == (True, 0.9, 7)
    f.write_text("[service]\nengine = 'rule'\n")
    with pytest.raises(TaticError, match="no \\[revise\\] table"):
        _revise_params(str(f))
    f.write_text("[revise]\nthreshhold = 0.9\n")
    with pytest.raises(TaticError, match="unknown key"):
        _revise_params(str(f))
    assert _revise_params(None) is None


def test_revise_table_that_excludes_models_is_refused(tmp_path) -> None:
    # `tatic evaluate --revise` runs the daemon's rule on a model's commits: a table whose
    # engines leave the model out would score a rule the daemon never applies.
    cfg = tmp_path / "d.toml"
    cfg.write_text('[revise]\nenabled = false\nengines = ["rule"]\n')
    with pytest.raises(TaticError, match="does not include"):
        _revise_params(str(cfg))
    cfg.write_text('[revise]\nenabled = false\ninto = ["stop"]\n')
    got = _revise_params(str(cfg))
    assert got.enabled and got.into == ("stop",)
    shipped = _revise_params("default")
    assert shipped.enabled and shipped.into == ("stop",)  # into Switch broke Yields (daemon.md)
