"""The package's layers import only downward (docs/architecture.md), and no module cycle exists."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("patrol_env", "baselines", "agents")


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _runtime_imports(path: Path) -> set[str]:
    """Absolute module names imported by ``path`` anywhere (functions too), except in
    ``if TYPE_CHECKING:`` blocks (annotations only, never executed)."""
    tree = ast.parse(path.read_text(), str(path))
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for b in node.body for n in ast.walk(b))
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


MODULES = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def _imports_of(prefix: str) -> dict[str, set[str]]:
    return {m: _runtime_imports(p) for m, p in MODULES.items()
            if m == prefix or m.startswith(prefix + ".")}


def _top(name: str) -> str:
    return name.split(".")[0]


def test_sim_imports_no_env_layer_pettingzoo_or_gymnasium():
    """patrol_env.sim imports only the standard library, numpy, scipy, itself and the maps."""
    for mod, imps in _imports_of("patrol_env.sim").items():
        for name in imps:
            if _top(name) in ("pettingzoo", "gymnasium", "baselines", "agents"):
                pytest.fail(f"{mod} imports {name}")
            if _top(name) == "patrol_env":
                assert name.startswith(("patrol_env.sim", "patrol_env.maps")), \
                    f"{mod} imports {name} (the simulator may import only sim and maps)"


def test_maps_import_nothing_above_them():
    """patrol_env.maps is the bottom layer: it imports no other part of the package."""
    for mod, imps in _imports_of("patrol_env.maps").items():
        for name in imps:
            if _top(name) in PACKAGES:
                assert name.startswith("patrol_env.maps"), f"{mod} imports {name}"


def test_study_and_env_layer_never_import_the_cli():
    """Only command-line modules import a command-line module."""
    for mod, path in MODULES.items():
        if mod.endswith(".cli"):
            continue
        for name in _runtime_imports(path):
            assert not name.endswith(".cli") and ".cli." not in name, f"{mod} imports {name}"


def test_baselines_import_no_env_internals():
    """Baselines use the env's public API: no simulator, env or study modules."""
    for mod, imps in _imports_of("baselines").items():
        for name in imps:
            if _top(name) == "patrol_env":
                pytest.fail(f"{mod} imports {name}")


def test_no_import_cycle_at_module_level():
    """The graph of module-level imports between the package's modules has no cycle."""
    graph: dict[str, set[str]] = {}
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text())
        deps: set[str] = set()
        for node in tree.body:  # module level only: function-level imports run later
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            deps.update(n for n in names if n in MODULES and n != mod)
        graph[mod] = deps
    # a package's __init__ importing its own submodules is the normal structure, not a cycle
    state: dict[str, int] = {}

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for d in graph[m]:
            if m.startswith(d + ".") or d.startswith(m + "."):
                continue  # parent <-> child package edges
            if state.get(d) == 1:
                pytest.fail("import cycle: " + " -> ".join(stack + [m, d]))
            if d not in state:
                visit(d, stack + [m])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [])


def test_sim_files_stay_small():
    """Each simulator module stays readable in one sitting (about 450 lines at most)."""
    for p in (ROOT / "patrol_env" / "sim").glob("*.py"):
        n = len(p.read_text().splitlines())
        assert n <= 460, f"{p.name} has {n} lines"
