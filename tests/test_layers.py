"""nmsctl's layers hold: every import of an nmsctl module (at module level or inside a function)
goes to the same layer or a lower one, no two modules import each other (directly or round a
cycle), and every module is placed in a layer. The order is declared once, here and in
docs/architecture.md:

    core -> io -> setup -> numerics -> pipeline -> calibration / batch -> report -> cli
"""
from __future__ import annotations

import ast
from pathlib import Path

from conftest import REPO

PACKAGE = REPO / "nmsctl"

#: Layer of every module or package of nmsctl (the longest matching prefix wins).
LAYERS = {
    # core: errors, value checks, safe XML, plain data; no numerics, no file formats
    "nmsctl": 0, "nmsctl._version": 0, "nmsctl.errors": 0, "nmsctl.check": 0, "nmsctl.safexml": 0,
    "nmsctl.model": 0, "nmsctl.specs": 0, "nmsctl.curvesets": 0, "nmsctl.interrupts": 0,
    "nmsctl.provenance": 0, "nmsctl.examples": 0,
    # io: data files in and out (tables, EMG, results, atomic writes)
    "nmsctl.io": 1,
    # setup: XML setups and models into validated plain data
    "nmsctl.setup": 2,
    # numerics: pure functions on arrays
    "nmsctl.excitation": 3, "nmsctl.activation": 3, "nmsctl.kinematics": 3, "nmsctl.mtu": 3,
    "nmsctl.joints": 3, "nmsctl.metrics": 3, "nmsctl.closedloop": 3, "nmsctl.decomposition": 3,
    "nmsctl.analysis": 3, "nmsctl.simulate": 3, "nmsctl.cycles": 3,
    # pipeline: the stages composed; model import (OpenSim, CEINMS-RT)
    "nmsctl.pipeline": 4, "nmsctl.importers": 4, "nmsctl.opensim_bridge": 4,
    # built on the pipeline
    "nmsctl.calibration": 5, "nmsctl.batch": 5, "nmsctl.warmup": 5,
    "nmsctl.report": 6,
    "nmsctl.cli": 7, "nmsctl.__main__": 7,
}
NAMES = ["core", "io", "setup", "numerics", "pipeline", "calibration/batch", "report", "cli"]


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _layer(module: str) -> int | None:
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        key = ".".join(parts[:n])
        if key in LAYERS:
            return LAYERS[key]
    return None


def _imports() -> dict[str, list[tuple[str, int]]]:
    """``{module: [(imported nmsctl module, line), ...]}`` for every module of the package."""
    out: dict[str, list[tuple[str, int]]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        module = _module_name(path)
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        found = []
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.Import):
                found += [(a.name, node.lineno) for a in node.names if a.name.split(".")[0] == "nmsctl"]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.split(".")[0] == "nmsctl":
                    # "from nmsctl.x import y" may import the submodule nmsctl.x.y
                    found += [(f"{target}.{a.name}" if (PACKAGE.parent / f"{target}.{a.name}".replace(".", "/")).is_dir()
                               or (PACKAGE.parent / (f"{target}.{a.name}".replace(".", "/") + ".py")).is_file()
                               else target, node.lineno) for a in node.names]
        out[module] = list(dict.fromkeys(found))
    return out


IMPORTS = _imports()


def test_every_module_has_a_layer():
    unplaced = sorted(m for m in IMPORTS if _layer(m) is None)
    assert not unplaced, f"modules without a layer (add them to LAYERS and docs/architecture.md): {unplaced}"


def upward_imports(imports: dict[str, list[tuple[str, int]]]) -> list[str]:
    """Every import of a module from a higher layer, as a sentence."""
    return [f"{m} ({NAMES[_layer(m)]}) imports {d} ({NAMES[_layer(d)]}) at line {line}"
            for m, deps in imports.items() for d, line in deps
            if _layer(m) is not None and _layer(d) is not None and _layer(d) > _layer(m)]


def import_cycles(imports: dict[str, list[tuple[str, int]]]) -> list[list[str]]:
    """The groups of modules that import each other, directly or round a cycle."""
    graph = {m: {d for d, _ in deps if d in imports and d != m} for m, deps in imports.items()}
    # a package's __init__ importing its own submodules (re-exports) is not a cycle
    for m in graph:
        graph[m] = {d for d in graph[m] if not d.startswith(m + ".")}
    index, low, stack, on_stack, cycles, counter = {}, {}, [], set(), [], [0]

    def strongconnect(v):  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            strongconnect(v)
    return cycles


def test_no_import_goes_up_a_layer():
    upward = upward_imports(IMPORTS)
    assert not upward, "imports against the declared order:\n" + "\n".join(upward)


def test_no_import_cycles():
    cycles = import_cycles(IMPORTS)
    assert not cycles, f"modules importing each other (directly or round a cycle): {cycles}"


def test_the_checks_see_what_they_look_for():
    """On a made-up package: an io reader importing the pipeline (inside a function too), and two
    numerics modules importing each other, are both caught; a downward import is not."""
    fake = {"nmsctl.io.sto": [("nmsctl.pipeline", 12)], "nmsctl.pipeline": [("nmsctl.io.sto", 3)],
            "nmsctl.mtu.curves": [("nmsctl.mtu.analytic", 5)], "nmsctl.mtu.analytic": [("nmsctl.mtu.curves", 9)]}
    assert upward_imports(fake) == ["nmsctl.io.sto (io) imports nmsctl.pipeline (pipeline) at line 12"]
    assert import_cycles(fake) == [["nmsctl.io.sto", "nmsctl.pipeline"], ["nmsctl.mtu.analytic", "nmsctl.mtu.curves"]]
