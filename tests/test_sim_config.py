"""Config loading, CLI errors and the split plan (no simulation needed)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from tatic.errors import TaticError
from tatic.sim import dataset
from tatic.sim.config import OPERATORS, GeneratorConfig, load_config


def test_shipped_toml_mirrors_dataclass_defaults() -> None:
    assert load_config() == GeneratorConfig()


def test_partial_user_file_overrides_one_key(tmp_path: Path) -> None:
    p = tmp_path / "c.toml"
    p.write_text("[dataset]\nid_trajectories = 3\n[human.yield]\nforce = [1.0, 2.0]\n")
    cfg = load_config(p)
    assert cfg.dataset.id_trajectories == 3
    assert cfg.human.yield_.force == (1.0, 2.0)
    assert cfg.human.guide == GeneratorConfig().human.guide


@pytest.mark.parametrize("text, needle", [
    ("[dataset]\nidtrajectories = 3\n", "unknown key 'dataset.idtrajectories'"),
    ("[robot]\nstiffness = [1.0]\n", "must have 7"),
    ("[dataset]\nsplit = [0.5, 0.5, 0.5]\n", "sum"),
    ("[human.guide]\ndirection = 'x'\n", "lateral, guide, escape, goal or oppose"),
    ("[context]\nfar_committed = [1.0, 0.0, 0.0, 0.0, 0.0]\n", "at least 3 operators"),
    ("[context]\nnear_committed = [0.3, 0.3, 0.2, 0.1, 0.1]\n", "Switch needs an undecided"),
    ("[dataset\n", "not valid TOML"),
])
def test_config_errors_are_one_clear_line(tmp_path: Path, text: str, needle: str) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(TaticError) as exc:
        load_config(p)
    assert needle in str(exc.value)
    assert "\n" not in str(exc.value)


def test_cli_reports_user_mistakes_with_exit_2(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    from tatic.cli import main

    p = tmp_path / "bad.toml"
    p.write_text("[nope]\nx = 1\n")
    assert main(["dataset", "generate", "--split", "id", "--out", str(tmp_path / "o"),
                 "--config", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown key 'nope'" in err[0]
    assert main(["dataset", "generate", "--split", "id", "--out", str(tmp_path / "o"),
                 "--shard", "3/2"]) == 2


@pytest.mark.parametrize("text", ["1", "a/b", "2/2", "-1/3", "0/0"])
def test_bad_shard_specs(text: str) -> None:
    with pytest.raises(TaticError):
        dataset.parse_shard(text)


def test_default_plan_sizes_split_and_parts() -> None:
    cfg = GeneratorConfig()
    specs, parts = dataset.plan_split(cfg, "id")
    assert len(specs) == 500 and len({s.trajectory for s in specs}) == 100
    assert [len(parts[k]) for k in ("train", "val", "test")] == [70, 15, 15]
    assert sorted(parts["train"] + parts["val"] + parts["test"]) == list(range(100))
    for split, nt in (("ood", 50), ("persons", 50)):
        other, oparts = dataset.plan_split(cfg, split)
        assert len(other) == 5 * nt and oparts["test"] == list(range(nt))


def test_v2_profile_keeps_v2s_exact_operator_balance() -> None:
    cfg = load_config("v2")
    assert not cfg.context.enabled and cfg.human.guide.direction == "lateral"
    specs, _ = dataset.plan_split(cfg, "id")
    assert Counter(s.operator for s in specs) == {op: 100 for op in OPERATORS}
    kinds = dataset.trajectory_kinds(cfg, "id")
    sw = [s for s in specs if s.operator == "switch"]
    assert all(kinds[s.trajectory] == "ambiguous" for s in sw)
    assert Counter(s.target for s in sw) == {0: len(sw) // 2, 1: len(sw) // 2}


@pytest.mark.parametrize("split", ["id", "ood", "persons"])
def test_v3_draws_the_context_first_and_the_operator_from_its_table(split: str) -> None:
    cfg = GeneratorConfig()
    kinds = dataset.trajectory_kinds(cfg, split)
    specs, _ = dataset.plan_split(cfg, split)
    # A Switch only where the planner is undecided, a Yield only near O_hw; each operator
    # occurs (about a fifth each in expectation), every state holds at least 3 operators.
    assert all(kinds[s.trajectory] == "ambiguous" for s in specs if s.operator == "switch")
    assert all(s.near == 1 for s in specs if s.operator == "yield")
    assert all(s.target in (0, 1) for s in specs if s.operator == "switch")
    assert all(s.target == -1 for s in specs if s.operator != "switch")
    counts = Counter(s.operator for s in specs)
    assert set(counts) == set(OPERATORS) and min(counts.values()) >= 0.1 * len(specs)
    states: dict[tuple[int, bool], set[str]] = {}
    for s in specs:
        states.setdefault((s.near, kinds[s.trajectory] == "ambiguous"), set()).add(s.operator)
    assert len(states) == 4 and all(len(v) >= 3 for v in states.values())


def test_context_table_rows_are_normalised_and_late_reweighted() -> None:
    c = GeneratorConfig().context
    early, late = c.row(True, True, False), c.row(True, True, True)
    assert abs(sum(early) - 1) < 1e-12 and abs(sum(late) - 1) < 1e-12
    stop = OPERATORS.index("stop")
    assert late[stop] > early[stop]  # late_weight 1.2 on Stop


def test_evaluate_rejects_a_negative_max(capsys: pytest.CaptureFixture[str]) -> None:
    from tatic.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["dataset", "evaluate", "somewhere", "--max", "-2"])
    assert exc.value.code == 2
    assert "must be >= 1" in capsys.readouterr().err


def test_shards_are_disjoint_and_cover_the_split() -> None:
    cfg = GeneratorConfig()
    specs, _ = dataset.plan_split(cfg, "id")
    seen: set[str] = set()
    for i in range(3):
        mine = {s.name for s in specs if s.trajectory % 3 == i}
        assert not (mine & seen)
        seen |= mine
    assert seen == {s.name for s in specs}
