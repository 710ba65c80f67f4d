"""`tatic bench --json` writes a record that validates against its JSON Schema and covers the
suite (estimator, fit, feature step, TCN step, daemon end to end), and `--compare` /
`--baseline` compute new / old per benchmark and flag regressions (exit code only with
--fail-on-regression). One `--quick` run (a few seconds of CPU); no timing is asserted."""

from __future__ import annotations

import copy
import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from tatic.bench import record
from tatic.cli import main

jsonschema = pytest.importorskip("jsonschema")

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = json.loads(record.SCHEMA_PATH.read_text())
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)

# What issue 15 asks the record to hold, by stable id (one each at least).
REQUIRED_IDS = ("estimator.step.residual", "estimator.step_block.contact", "fit.fit_contact",
                "features.step.push", "tcn.step_alone.numpy", "daemon.worker.push",
                "daemon.roundtrip.push")


def _old_record() -> dict[str, Any]:
    """A baseline no real run can match: rnea in a picosecond, and a benchmark that is gone."""
    def bench(bid: str, median: float) -> dict[str, Any]:
        return {"id": bid, "name": bid, "group": "dynamics", "unit": "us", "median": median,
                "p95": median, "n": 3, "reference": None, "ratio": None}

    return {"schema": "tatic.bench/1", "created": "2024-01-01T00:00:00Z", "git": None,
            "machine": {"cpu_count": 2, "python": "3.11.7", "numpy": "2.0", "torch": None,
                        "pinocchio": None, "tatic_core": "0.1.0"},
            "quick": True, "duration_s": 1.0,
            "benchmarks": [bench("dynamics.rnea", 1e-6), bench("dynamics.retired", 1.0)]}


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[subprocess.CompletedProcess[str],
                                                          dict[str, Any]]:
    d = tmp_path_factory.mktemp("bench")
    old = d / "old.json"
    old.write_text(json.dumps(_old_record()))
    new = d / "new.json"
    proc = subprocess.run([sys.executable, "-m", "tatic", "bench", "--quick", "--json",
                           str(new), "--baseline", str(old), "--fail-on-regression"],
                          capture_output=True, text=True, timeout=120, cwd=d)
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert new.is_file(), proc.stderr[-3000:]
    return proc, json.loads(new.read_text())


def test_the_synthetic_baseline_is_a_valid_record() -> None:
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    VALIDATOR.validate(_old_record())


def test_quick_json_validates_and_covers_the_suite(run: Any) -> None:
    _, rec = run
    VALIDATOR.validate(rec)
    ids = [b["id"] for b in rec["benchmarks"]]
    assert len(ids) == len(set(ids))
    for bid in REQUIRED_IDS:
        assert bid in ids, bid
    assert {b["group"] for b in rec["benchmarks"]} == set(
        SCHEMA["$defs"]["benchmark"]["properties"]["group"]["enum"])
    assert rec["quick"] is True and rec["schema"] == "tatic.bench/1"
    m = rec["machine"]
    assert m["cpu_count"] >= 1 and m["python"] == ".".join(map(str, sys.version_info[:3]))
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True)
    import tatic

    from_checkout = Path(tatic.__file__).resolve().is_relative_to(ROOT.resolve())
    if head.returncode == 0 and from_checkout:
        assert rec["git"]["commit"] == head.stdout.strip()
    elif not from_checkout:
        # An installed copy (CI's `pip install .`) names no commit: the repository around
        # site-packages, if any, is not tatic's.
        assert rec["git"] is None
    for b in rec["benchmarks"]:
        assert 0 < b["min"] <= b["median"] <= b["p95"] <= b["max"], b
        if b["reference"] is None:
            assert b["ratio"] is None
        else:
            assert b["ratio"] == pytest.approx(b["median"] / b["reference"]["median"], rel=1e-12)
    by_id = {b["id"]: b for b in rec["benchmarks"]}
    if importlib.util.find_spec("pinocchio") is not None:
        assert by_id["dynamics.rnea"]["reference"]["name"] == "pinocchio rnea"
        assert m["pinocchio"] is not None
    # The daemon rows ran the whole stream: the in-process worker and the real process agree
    # on the engine, and the push was committed on both.
    w, rt = by_id["daemon.worker.push"]["params"], by_id["daemon.roundtrip.push"]["params"]
    assert w["engine"] == rt["engine"] and w["commits"] >= 1 and rt["commits"] >= 1


def test_baseline_flags_the_regression_and_fails_only_when_asked(run: Any) -> None:
    proc, _ = run
    assert proc.returncode == 1, proc.stdout[-3000:]  # --fail-on-regression, rnea regressed
    rows = {line.split("|")[1].strip(): line for line in proc.stdout.splitlines()
            if line.startswith("| ")}
    assert "REGRESSION" in rows["dynamics.rnea"]
    assert rows["dynamics.retired"].rstrip().endswith("| gone |")
    assert "| new |" in rows["fit.fit_contact"]


def _with(rec: dict[str, Any], bid: str, **scale: float) -> dict[str, Any]:
    out = copy.deepcopy(rec)
    b = next(b for b in out["benchmarks"] if b["id"] == bid)
    for k, f in scale.items():
        b[k] *= f
    return out


def test_compare_computes_ratios_and_flags(run: Any, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    _, old = run
    new = _with(old, "fit.fit_contact", median=1.6, p95=1.6)  # a synthetic regression
    new = _with(new, "dynamics.crba", median=1.2)  # within the threshold
    new = _with(new, "estimator.step_block.free", median=0.5)  # faster
    # The same time in other units compares equal.
    sb = next(b for b in new["benchmarks"] if b["id"] == "estimator.step_block.contact")
    for k in ("median", "p95", "p99", "mean", "min", "max"):
        sb[k] /= 1000.0
    sb["unit"] = "ms"
    VALIDATOR.validate(new)
    changes = {c.id: c for c in record.compare(old, new)}
    assert changes["fit.fit_contact"].status == "regression"
    assert changes["fit.fit_contact"].ratio == pytest.approx(1.6, rel=1e-12)
    assert changes["dynamics.crba"].status == "same"
    assert changes["dynamics.crba"].ratio == pytest.approx(1.2, rel=1e-12)
    assert changes["estimator.step_block.free"].status == "improved"
    assert changes["estimator.step_block.contact"].ratio == pytest.approx(1.0, rel=1e-12)
    assert changes["estimator.step_block.contact"].unit == "ms"
    regressed = {c.id for c in changes.values() if c.status == "regression"}
    assert regressed == {"fit.fit_contact"}
    # A looser threshold lets it pass; p95 sees it too.
    assert not any(c.status == "regression" for c in record.compare(old, new, threshold=1.7))
    assert {c.id for c in record.compare(old, new, metric="p95")
            if c.status == "regression"} == {"fit.fit_contact"}

    # On the ratio to the same-run reference: only rows with one, and load cancels.
    ref_new = _with(old, "dynamics.rnea", ratio=1.5)
    ref = {c.id: c for c in record.compare(old, ref_new, metric="ref")}
    assert ref["dynamics.rnea"].status == "regression"
    assert ref["dynamics.rnea"].ratio == pytest.approx(1.5, rel=1e-12)
    assert ref["fit.fit_contact"].status == "no reference"

    a, b = tmp_path / "old.json", tmp_path / "new.json"
    a.write_text(json.dumps(old))
    b.write_text(json.dumps(new))
    assert main(["bench", "--compare", str(a), str(b)]) == 0  # timings never gate by default
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("| fit.fit_contact "))
    assert "| 1.60 |" in line and "REGRESSION" in line
    assert "1 regression(s) beyond 1.25x: fit.fit_contact" in out
    assert main(["bench", "--compare", str(a), str(b), "--fail-on-regression"]) == 1
    assert main(["bench", "--compare", str(a), str(a), "--fail-on-regression"]) == 0
    assert main(["bench", "--compare", str(a), str(b), "--fail-on-regression",
                 "--threshold", "2"]) == 0
    capsys.readouterr()


def test_compare_refuses_what_is_not_a_record(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    good = tmp_path / "good.json"
    good.write_text(json.dumps(_old_record()))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"core": [], "intent": []}))  # the old --out JSON
    assert main(["bench", "--compare", str(good), str(bad)]) == 2
    assert "not a tatic.bench/1 record" in capsys.readouterr().err
    broken = _old_record()
    del broken["benchmarks"][0]["median"]
    with pytest.raises(jsonschema.ValidationError):
        VALIDATOR.validate(broken)
    bad.write_text(json.dumps(broken))
    assert main(["bench", "--compare", str(good), str(bad)]) == 2
    assert main(["bench", "--compare", str(good), str(good), "--threshold", "0.9"]) == 2
    # A ratio without its reference is not a record either.
    lying = _old_record()
    lying["benchmarks"][0]["ratio"] = 0.5
    with pytest.raises(jsonschema.ValidationError):
        VALIDATOR.validate(lying)
