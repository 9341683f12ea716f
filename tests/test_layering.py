"""The shape of src/hsc: no import cycle (lazy imports inside functions count too), no module
importing one that stands above it in the layering of docs/architecture.md, no file over 500 lines."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

# bottom up (docs/architecture.md, "The layering"); a module belongs to the first group that names it
# or one of its packages
LAYERS: tuple[tuple[str, ...], ...] = (
    ("hsc.errors", "hsc.validation", "hsc.geometry", "hsc._version"),
    ("hsc.devices.profiles", "hsc.devices.saturation"),
    ("hsc.params",),
    ("hsc.control",),
    ("hsc.devices.master_dynamics", "hsc.devices.sim_master", "hsc.sim"),
    ("hsc.loop", "hsc.trial", "hsc.ros2.run"),
)


def _modules() -> dict[str, Path]:
    out = {}
    for path in (SRC / "hsc").rglob("*.py"):
        parts = path.relative_to(SRC).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the hsc modules it imports anywhere in its text (``from pkg import submodule``
    counts as the submodule; the package itself only for names that are not submodules)."""
    modules = _modules()
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                subs = [f"{source}.{a.name}" for a in node.names if f"{source}.{a.name}" in modules]
                targets = subs + ([source] if len(subs) < len(node.names) else [])
            else:
                continue
            graph[name].update(t for t in targets if t in modules and t != name)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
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
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def layer_of(module: str) -> int | None:
    for level, group in enumerate(LAYERS):
        if any(module == g or module.startswith(g + ".") for g in group):
            return level
    return None


def test_the_import_graph_has_no_cycle():
    assert _cycles(import_graph()) == []


def test_no_module_imports_one_above_it():
    upward = []
    for module, targets in import_graph().items():
        here = layer_of(module)
        if here is None:
            continue
        upward += [f"{module} -> {t}" for t in sorted(targets) if (layer_of(t) or -1) > here]
    assert upward == []


def test_the_checks_see_a_cycle_and_an_upward_import():
    """The two checks above can fail: a made-up graph with a cycle and an upward edge."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]
    assert layer_of("hsc.control.controller") > layer_of("hsc.params") > layer_of("hsc.devices.profiles")
    graph = import_graph()
    assert "hsc.devices.profiles" in graph["hsc.params"]  # the graph is read: params names a device
    assert layer_of("hsc.trial") > layer_of("hsc.sim.plant")


def test_no_source_file_is_over_500_lines():
    long = {str(p.relative_to(SRC)): n for p in (SRC / "hsc").rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 500}
    assert long == {}
