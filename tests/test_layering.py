"""The layers are real: what each subpackage may import, checked on the source and on a fresh interpreter."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pm_mujoco", "controllers")

#: Layer of each first-level package (a package may import its own layer and those below it).
LAYER = {
    "pm_mujoco.core": 0,
    "controllers": 1,
    "pm_mujoco.sim": 2,
    "pm_mujoco.models": 2,
}
#: What the two bottom layers must never load, directly or through what they import.
SIMULATORS = ("mujoco", "dm_control")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            found[_module_name(path)] = path
    return found


def _imports(path: Path, module: str) -> set[str]:
    """Every module that ``path`` imports, anywhere in the file (also inside functions)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            names.add(target)
            names.update(f"{target}.{alias.name}" for alias in node.names)
    return names


def _graph() -> dict[str, set[str]]:
    sources = _sources()
    return {
        module: {name for name in _imports(path, module) if name in sources and name != module}
        for module, path in sources.items()
    }


def _layer_of(module: str) -> int | None:
    for prefix, layer in LAYER.items():
        if module == prefix or module.startswith(prefix + "."):
            return layer
    return None


def test_no_import_circle_between_modules():
    graph = _graph()
    # Tarjan's strongly connected components: any component of two or more modules is a circle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for succ in graph[node]:
            if succ not in index:
                visit(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for node in sorted(graph):
        if node not in index:
            visit(node)
    assert circles == [], f"import circles: {circles}"


def test_core_and_controllers_import_nothing_above_them():
    graph = _graph()
    sources = _sources()
    for module, targets in graph.items():
        layer = _layer_of(module)
        if layer is None or layer > LAYER["controllers"]:
            continue
        above = sorted(t for t in targets if (_layer_of(t) is None or _layer_of(t) > layer))
        assert above == [], f"{module} imports a higher layer: {above}"
        simulators = sorted(name for name in _imports(sources[module], module) if name.split(".")[0] in SIMULATORS)
        assert simulators == [], f"{module} imports the simulator: {simulators}"


def test_the_simulator_does_not_import_design_jobs_envs_views_or_cli():
    for module, targets in _graph().items():
        if _layer_of(module) != LAYER["pm_mujoco.sim"]:
            continue
        above = sorted(t for t in targets if t.startswith("pm_mujoco.") and _layer_of(t) is None)
        assert above == [], f"{module} imports a higher layer: {above}"


def _loaded_after(statement: str) -> list[str]:
    code = f"import sys; {statement}; print(' '.join(sorted(m for m in {SIMULATORS!r} if m in sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    return out.stdout.split()


@pytest.mark.parametrize(
    "statement",
    [
        "import controllers",
        "import pm_mujoco",
        "import pm_mujoco.core.params, pm_mujoco.core.force_law, pm_mujoco.core.references",
        "import pm_mujoco.core.metrics, pm_mujoco.core.sensing, pm_mujoco.core.rig_profile",
        "import pm_mujoco.core.muscle_files, pm_mujoco.core.arrays, pm_mujoco.core.errors",
        "from controllers import make_controller; make_controller('ndobc'); make_controller('pid', preset='rig')",
    ],
)
def test_a_fresh_interpreter_loads_no_simulator(statement):
    assert _loaded_after(statement) == []


def test_import_pm_mujoco_registers_the_gymnasium_ids_and_make_builds_the_env():
    code = (
        "import gymnasium, pm_mujoco; env = gymnasium.make('pm_mujoco/Sine-v0'); obs, info = env.reset(seed=0); "
        "print(env.observation_space.contains(obs), 'mujoco' in __import__('sys').modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "True"]


def test_the_lazy_simulator_names_resolve():
    import pm_mujoco
    from pm_mujoco.sim.model import build_model
    from pm_mujoco.sim.plant import Plant

    assert pm_mujoco.Plant is Plant
    assert pm_mujoco.build_model is build_model
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = pm_mujoco.nope
