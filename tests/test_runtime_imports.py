"""The layering (DESIGN.md): a real arm runs without tatic.sim and tatic.training, and no lower
layer imports a higher one."""

from __future__ import annotations

import ast
from pathlib import Path

import tatic

ROOT = Path(tatic.__file__).resolve().parent


def _imports(tree: ast.AST, module: str) -> list[str]:
    out = []
    pkg = module.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's package
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.append(name)
            out += [f"{name}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(
                node.func, "id", "")) in ("import_module", "__import__"):
            out += [a.value for a in node.args if isinstance(a, ast.Constant)
                    and isinstance(a.value, str)]
    return out


def test_no_runtime_module_imports_tatic_sim() -> None:
    offenders = []
    files = [p for p in ROOT.rglob("*.py") if "sim" not in p.relative_to(ROOT).parts[:1]]
    assert len(files) > 5
    for path in files:
        rel = path.relative_to(ROOT.parent).with_suffix("")
        module = ".".join(rel.parts)
        if module == "tatic.cli":
            continue  # the switchboard names every area's CLI module, sim's included
        tree = ast.parse(path.read_text(), str(path))
        bad = [n for n in _imports(tree, module) if n == "tatic.sim" or n.startswith("tatic.sim.")]
        if bad:
            offenders.append(f"{module}: {sorted(set(bad))}")
    assert not offenders, "runtime modules import the simulator:\n" + "\n".join(offenders)


def test_the_checker_sees_an_import() -> None:
    tree = ast.parse("from tatic.sim.config import OPERATORS\nimport tatic.sim\n"
                     "from .sim import x\n")
    found = _imports(tree, "tatic.features.blocks")
    assert "tatic.sim.config" in found and "tatic.sim" in found
    assert any(n.startswith("tatic.features.sim") for n in found)


# DESIGN.md's layers, lowest first; a module may import its own layer or lower ones only:
# taxonomy and protocol -> estimation -> features and planner -> intent (the runtime model)
# -> pipeline -> training (the offline tools) -> adapt -> daemon and drivers -> sim. The bottom
# layer also holds the leaf helpers every layer may use (errors, the config loader, shipped
# model files, the extras message, the source commit).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("tatic", "tatic.__version__", "tatic.taxonomy", "tatic.errors", "tatic.config",
     "tatic.protocol", "tatic.models", "tatic.extras", "tatic.provenance"),
    ("tatic.estimation",),
    ("tatic.features", "tatic.planner", "tatic.monitor"),
    ("tatic.intent",),
    ("tatic.pipeline",),
    # Datasets' feature tables, training, evaluation, reproduction, baselines, the model
    # study, their CLI: above the pipeline they run and the runtime model they train.
    ("tatic.training",),
    ("tatic.adapt",),
    ("tatic.daemon", "tatic.drivers", "tatic.ros2", "tatic.record"),
    ("tatic.sim",),
)
# Tools that drive the whole stack from above, imported by none of it: the CLI switchboard
# (it names every area's CLI module) and the benchmarks.
TOOLS = ("tatic.__main__", "tatic.cli", "tatic.bench")
RUNTIME = ("tatic.intent", "tatic.pipeline", "tatic.adapt", "tatic.daemon", "tatic.drivers",
           "tatic.ros2", "tatic.record")


def _inside(module: str, name: str) -> bool:
    return module == name or (name != "tatic" and module.startswith(name + "."))


def _layer(module: str) -> int:
    if any(_inside(module, t) for t in TOOLS):
        return len(LAYERS)
    best, depth = -1, -1
    for i, names in enumerate(LAYERS):
        for n in names:
            if _inside(module, n) and n.count(".") > depth:
                best, depth = i, n.count(".")
    return best


def _modules() -> list[tuple[str, Path]]:
    out = []
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        out.append((".".join(p for p in rel.parts if p != "__init__"), path))
    return out


def test_every_module_has_a_layer() -> None:
    # A new package must be placed in the table, not fall through as a tool or at the top.
    unplaced = sorted(m for m, _ in _modules() if _layer(m) < 0)
    assert not unplaced, f"modules in no layer (add them to LAYERS or TOOLS): {unplaced}"


def test_no_lower_layer_imports_a_higher_one() -> None:
    offenders = []
    for module, path in _modules():
        own = _layer(module)
        if own >= len(LAYERS):
            continue  # a tool above the stack
        tree = ast.parse(path.read_text(), str(path))
        for name in _imports(tree, module):
            if name.startswith("tatic.") and _layer(name) > own:
                offenders.append(f"{module} (layer {own}) imports {name} "
                                 f"(layer {_layer(name)})")
    assert not offenders, "layering (DESIGN.md):\n" + "\n".join(sorted(set(offenders)))


def test_the_runtime_never_imports_the_offline_tools() -> None:
    # The layering implies it; stated on its own, a real arm runs without tatic.training.
    offenders = []
    for module, path in _modules():
        if not any(_inside(module, r) for r in RUNTIME):
            continue
        for name in _imports(ast.parse(path.read_text(), str(path)), module):
            if any(_inside(name, t) for t in ("tatic.training", "tatic.sim", "tatic.bench")):
                offenders.append(f"{module} imports {name}")
    assert not offenders, "\n".join(sorted(set(offenders)))


def test_the_layer_checker_ranks_modules() -> None:
    assert _layer("tatic.taxonomy") == 0 and _layer("tatic.features.blocks") == 2
    assert _layer("tatic.intent.decision") == 3 and _layer("tatic.intent.api") == 3
    assert _layer("tatic.pipeline.core") == 4 and _layer("tatic.training.evaluate") == 5
    assert _layer("tatic.adapt.layer") == 6 and _layer("tatic.daemon.service") == 7
    assert _layer("tatic.sim.human") == 8 and _layer("tatic.sim.robot.cli") == 8
    top = len(LAYERS)
    assert _layer("tatic.cli") == top and _layer("tatic.bench.intent") == top
    assert _layer("tatic.training.rulefit") == 5 and _layer("tatic.training") == 5
    assert _layer("tatic.nothing") == -1


def test_the_offline_tools_left_the_intent_package() -> None:
    # Moved to tatic.training (and the latency bench to tatic.bench.intent); no alias may
    # keep the old paths alive.
    intent = {p.stem for p in (ROOT / "intent").glob("*.py")}
    assert intent == {"__init__", "api", "net", "stream", "decision", "trees", "rules"}
    assert not (ROOT / "daemon" / "rulefit.py").exists()
    training = {p.stem for p in (ROOT / "training").glob("*.py")}
    assert training >= {"data", "train", "evaluate", "reproduce", "baselines", "study",
                        "trees_train", "cli", "rulefit", "threads"}


# The protocol is what a process needs to speak to tatic; it may use the shared vocabulary
# and the error type, and nothing else of tatic, so a driver pulls in no runtime layer.
PROTOCOL_MAY_IMPORT = ("tatic.protocol", "tatic.taxonomy", "tatic.errors")


def test_protocol_imports_only_the_vocabulary() -> None:
    files = list((ROOT / "protocol").rglob("*.py"))
    assert {p.name for p in files} >= {"__init__.py", "wire.py", "net.py"}
    offenders = []
    for path in files:
        rel = path.relative_to(ROOT.parent).with_suffix("")
        module = ".".join(p for p in rel.parts if p != "__init__")
        for name in _imports(ast.parse(path.read_text(), str(path)), module):
            if (name == "tatic" or name.startswith("tatic.")) and not any(
                    name == ok or name.startswith(ok + ".") for ok in PROTOCOL_MAY_IMPORT):
                offenders.append(f"{module} imports {name}")
    assert not offenders, "\n".join(sorted(set(offenders)))


def test_nothing_is_left_of_the_protocol_in_the_daemon() -> None:
    # The wire formats moved to tatic.protocol; no alias may keep the old paths alive.
    daemon = ROOT / "daemon"
    assert not (daemon / "wire.py").exists() and not (daemon / "net.py").exists()
    assert not (daemon / "schemas").exists()
    assert _layer("tatic.protocol.wire") == 0 and _layer("tatic.protocol.net") == 0
