"""The package's layers import only downward (docs/architecture.md), and no module cycle exists."""

from __future__ import annotations

import ast
import re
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


#: a string naming a module of the package, alone or as ``module:attribute`` (registry entries,
#: plugin lists, entry points: modules loaded through importlib)
_MODULE_STRING = re.compile(r"^(?:patrol_env|baselines|agents)(?:\.\w+)*(?::\w+)?$")


def _runtime_imports(path: Path) -> set[str]:
    """Absolute module names imported by ``path`` anywhere (functions too), except in
    ``if TYPE_CHECKING:`` blocks (annotations only, never executed); :func:`_loaded_imports`
    adds the modules it loads by name."""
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
    return out | _loaded_imports(tree)


def _loaded_imports(tree: ast.AST) -> set[str]:
    """Modules loaded by name: the string argument of ``importlib.import_module(...)``,
    ``__import__(...)`` or ``importlib.util.find_spec(...)``, and every string constant that
    names a module of the package (``"baselines.cyclic:CyclicGenericGraph"``)."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and node.args:
            fn = ast.unparse(node.func)
            arg = node.args[0]
            if (
                (fn.endswith(("import_module", "find_spec")) or fn == "__import__")
                and isinstance(arg, ast.Constant)
                and isinstance(arg.value, str)
            ):
                out.add(arg.value.split(":")[0])
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and _MODULE_STRING.match(node.value)
        ):
            name = node.value.split(":")[0]
            if name in MODULES:
                out.add(name)
    return out


MODULES = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def _imports_of(prefix: str) -> dict[str, set[str]]:
    return {
        m: _runtime_imports(p)
        for m, p in MODULES.items()
        if m == prefix or m.startswith(prefix + ".")
    }


def _top(name: str) -> str:
    return name.split(".")[0]


def test_sim_imports_no_env_layer_pettingzoo_or_gymnasium():
    """patrol_env.sim imports only the standard library, numpy, scipy, itself and the maps."""
    for mod, imps in _imports_of("patrol_env.sim").items():
        for name in imps:
            if _top(name) in ("pettingzoo", "gymnasium", "baselines", "agents"):
                pytest.fail(f"{mod} imports {name}")
            if _top(name) == "patrol_env":
                assert name.startswith(("patrol_env.sim", "patrol_env.maps")), (
                    f"{mod} imports {name} (the simulator may import only sim and maps)"
                )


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
    """Baselines use the env's public API: no simulator, env or study modules, and nothing of
    the agents (learned models are resolved by patrol_env.policies), by import or by name."""
    for mod, imps in _imports_of("baselines").items():
        for name in imps:
            if _top(name) in ("patrol_env", "agents"):
                pytest.fail(f"{mod} imports {name}")


def _layer(mod: str) -> int:
    """The layer of a module (docs/architecture.md), bottom 0 to top 7."""
    if mod.endswith(".cli") or mod == "patrol_env.cliargs":
        return 7
    for prefix, rank in (
        ("patrol_env.maps", 0),
        ("patrol_env.sim", 1),
        ("patrol_env.study", 6),
        ("patrol_env.policies", 5),
        ("agents", 4),
        ("baselines", 3),
        ("patrol_env", 2),
    ):
        if mod == prefix or mod.startswith(prefix + "."):
            return rank
    raise AssertionError(f"no layer for {mod}")


#: upward references by name that are part of a documented mechanism, not imports: the
#: Gymnasium entry point of the decision view (loaded by gymnasium.make) and the CLI plugins
UPWARD_BY_NAME = {("patrol_env.registration", "agents.decision_env")}


@pytest.mark.slow
def test_every_import_points_down_or_sideways():
    """No module imports (statically, through importlib, or by a registry string) a module of
    a higher layer: maps < sim < env layer < baselines < agents < policy registry < study <
    command line.  So no import loop can hide behind importlib."""
    bad = []
    for mod, path in MODULES.items():
        for name in _runtime_imports(path):
            target = next((m for m in (name, name.rsplit(".", 1)[0]) if m in MODULES), None)
            if target is None or (mod, target) in UPWARD_BY_NAME:
                continue
            if _layer(target) > _layer(mod):
                bad.append(f"{mod} (layer {_layer(mod)}) imports {target} (layer {_layer(target)})")
    assert not bad, "\n".join(bad)


def test_loaded_imports_are_seen():
    """The scanner sees modules loaded by importlib and named in registry strings."""
    tree = ast.parse(
        "import importlib\n"
        "def f():\n    return importlib.import_module('agents')\n"
        "T = {'X': 'baselines.cyclic:CyclicGenericGraph'}\n"
    )
    assert _loaded_imports(tree) == {"agents", "baselines.cyclic"}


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
