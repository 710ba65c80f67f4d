"""The runtime never imports the simulator (DESIGN.md): a real arm runs without tatic.sim."""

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
# taxonomy and protocol -> estimation -> features and planner -> intent -> pipeline -> adapt
# -> daemon and drivers. The bottom layer also holds the leaf helpers every layer may use
# (errors, the config loader, shipped model files, the extras message). Tools that drive the
# whole stack (the CLI switchboard, tatic.bench, the simulator) sit above all of them.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("tatic", "tatic.__version__", "tatic.taxonomy", "tatic.errors", "tatic.config",
     "tatic.protocol", "tatic.models", "tatic.extras"),
    ("tatic.estimation",),
    ("tatic.features", "tatic.planner", "tatic.monitor"),
    ("tatic.intent",),
    # The pipeline, and intent's offline tools that build datasets' features and decide
    # episodes through it (training, evaluation, reproduction, baselines, their CLI): above
    # the runtime model they train and score.
    ("tatic.pipeline", "tatic.intent.data", "tatic.intent.train", "tatic.intent.evaluate",
     "tatic.intent.reproduce", "tatic.intent.baselines", "tatic.intent.cli",
     "tatic.intent.bench", "tatic.intent.trees_train", "tatic.intent.study"),
    ("tatic.adapt",),
    ("tatic.daemon", "tatic.drivers", "tatic.ros2", "tatic.record"),
)


def _layer(module: str) -> int:
    best, depth = len(LAYERS), -1
    for i, names in enumerate(LAYERS):
        for n in names:
            inside = module == n or (n != "tatic" and module.startswith(n + "."))
            if inside and n.count(".") > depth:
                best, depth = i, n.count(".")
    return best


def test_no_lower_layer_imports_a_higher_one() -> None:
    offenders = []
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        module = ".".join(p for p in rel.parts if p != "__init__")
        own = _layer(module)
        if own >= len(LAYERS):
            continue  # a tool above the stack
        tree = ast.parse(path.read_text(), str(path))
        for name in _imports(tree, module):
            if name.startswith("tatic.") and _layer(name) > own:
                offenders.append(f"{module} (layer {own}) imports {name} "
                                 f"(layer {_layer(name)})")
    assert not offenders, "layering (DESIGN.md):\n" + "\n".join(sorted(set(offenders)))


def test_the_layer_checker_ranks_modules() -> None:
    assert _layer("tatic.taxonomy") == 0 and _layer("tatic.features.blocks") == 2
    assert _layer("tatic.intent.decision") == 3 and _layer("tatic.daemon.service") == 6
    assert _layer("tatic.pipeline.core") == 4 and _layer("tatic.intent.evaluate") == 4
    assert _layer("tatic.intent.api") == 3 and _layer("tatic.adapt.layer") == 5
    assert _layer("tatic.sim.human") == len(LAYERS) and _layer("tatic.cli") == len(LAYERS)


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
