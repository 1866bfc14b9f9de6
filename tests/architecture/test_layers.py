"""The floor plan as a test: protocol ← runtime ← robot ← services ← console/tools, no cycles.

Every Python file of every distribution is parsed (``ast``, nothing is imported) and each
``import kagami.X`` / ``from kagami.X import`` — top level or inside a function — is an edge from
the file's package to ``kagami.X``. A service may import the protocol, the runtime, the robot
package and itself (retarget also its compiled step), never another service; the console and the
tools sit on top; and the module graph of the whole tree has no cycle.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SERVICES = ("perception", "speech", "sync", "retarget", "servo", "sim")
LAYER = {"protocol": 0, "runtime": 1, "cli": 1, "robot": 2, **{s: 3 for s in SERVICES},
         "retarget_native": 3, "console": 4, "recorder": 4, "clip": 4}
"""Package (the name after ``kagami.``) -> layer; a package may import only lower layers or itself."""
OWNER = {"retarget_native": "retarget", "cli": "runtime"}
"""Packages that belong to another's distribution (the compiled step is retarget's; the CLI ships with the runtime)."""


def _sources() -> list[Path]:
    roots = [ROOT / "protocol", ROOT / "runtime", ROOT / "robot", ROOT / "console",
             *sorted((ROOT / "services").iterdir()), *sorted((ROOT / "tools").iterdir())]
    return [p for r in roots if r.is_dir() for p in sorted(r.rglob("kagami/**/*.py"))
            if ".venv" not in p.parts and "build" not in p.parts]


def _module(path: Path) -> str:
    parts = path.with_suffix("").parts
    i = max(i for i, p in enumerate(parts) if p == "kagami")
    mod = ".".join(parts[i:])
    return mod.removesuffix(".__init__")


def _imports(path: Path, module: str) -> set[tuple[str, tuple[str, ...]]]:
    """(module named, names imported from it) for every kagami import of a file."""
    tree = ast.parse(path.read_text(), str(path))
    out: set[tuple[str, tuple[str, ...]]] = set()
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update((a.name, ()) for a in node.names if a.name.startswith("kagami."))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_pkg else 0)]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            if name.startswith("kagami."):
                out.add((name, tuple(a.name for a in node.names)))
    return out


def _graph() -> dict[str, set[str]]:
    files = {_module(p): p for p in _sources()}
    graph: dict[str, set[str]] = defaultdict(set)
    for mod, path in files.items():
        for name, names in _imports(path, mod):
            # ``from kagami.x import y``: an edge to the module kagami.x.y where y is one, else to kagami.x
            subs = {f"{name}.{n}" for n in names} & files.keys()
            targets = subs | ({name} if len(subs) < len(names) or not names else set())
            for target in targets:
                while target not in files and target.count(".") > 1:
                    target = target.rsplit(".", 1)[0]
                if target in files and target != mod:
                    graph[mod].add(target)
    return graph


def _package(module: str) -> str:
    return module.split(".")[1]


def test_every_package_has_a_layer() -> None:
    unknown = sorted({_package(m) for m in map(_module, _sources())} - LAYER.keys())
    assert not unknown, f"packages without a layer in this test: {unknown}"


def test_no_service_imports_another_and_layers_point_down() -> None:
    bad = []
    for mod, targets in _graph().items():
        src = _package(mod)
        for t in targets:
            dst = _package(t)
            if OWNER.get(dst, dst) == OWNER.get(src, src):
                continue
            if LAYER[dst] >= LAYER[src]:
                bad.append(f"{mod} -> {t}")
    assert not bad, "imports against the floor plan:\n" + "\n".join(sorted(bad))


def test_the_module_graph_has_no_cycle() -> None:
    graph = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                cycles.append(" -> ".join([*stack[stack.index(t):], t]))
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


@pytest.mark.parametrize("module", ["kagami.servo", "kagami.sim", "kagami.console", "kagami.recorder"])
def test_robot_side_packages_do_not_need_retarget(module: str) -> None:
    """What a robot is comes from kagami.robot: servo, sim, console and recorder read no retarget module."""
    graph = _graph()
    reached = {t for m, ts in graph.items() if m.startswith(module) for t in ts}
    assert not [t for t in reached if _package(t) == "retarget"], sorted(reached)
