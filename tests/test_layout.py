"""The code's layout holds: layers import only downward, ``sim`` has no import cycle, the substep stays short."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOLVER_MAX_LINES = 400


def _sim_imports() -> dict[str, set[str]]:
    """Module (dotted, under sim) -> the sim modules it imports, module-level or not, TYPE_CHECKING ones left out."""
    graph: dict[str, set[str]] = {}
    for path in (ROOT / "sim").rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        name = ".".join(p for p in rel.parts if p != "__init__")
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        tree = ast.parse(path.read_text())
        guarded = [node for node in ast.walk(tree)
                   if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)]
        skip = {id(n) for node in guarded for n in ast.walk(node)}
        deps = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[:len(base) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                    targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
                else:
                    targets = [node.module or ""] + [f"{node.module}.{a.name}" for a in node.names]
                deps.update(t for t in targets if t.startswith("sim"))
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name.startswith("sim"))
        graph[name] = deps
    known = set(graph)
    return {m: {d for d in deps if d in known and d != m} for m, deps in graph.items()}


def test_sim_has_no_import_cycle():
    """No module of sim imports, directly or through others, a module that imports it back (package inits aside)."""
    graph = _sim_imports()
    graph = {m: {d for d in deps if d != "sim"} for m, deps in graph.items() if m != "sim"}
    state: dict[str, int] = {}
    cycles = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                cycles.append(path[path.index(d):] + [d] if d in path else [m, d])
            elif not state.get(d):
                visit(d, path + [d])
        state[m] = 2

    for m in sorted(graph):
        if not state.get(m):
            visit(m, [m])
    assert not cycles, f"import cycles in sim: {cycles}"


def test_sim_imports_no_upper_layer():
    """Importing sim (and its scenes) loads neither gymnasium, the env, the agents, the viewer nor matplotlib."""
    code = ("import sys, sim, sim.scenes; bad = [m for m in ('gymnasium', 'icecarve_env', 'agents', 'icecarve_viz', "
            "'matplotlib', 'torch') if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr


def test_solver_holds_the_substep_in_a_short_file():
    """sim/solver.py, the substep and its passes, stays within its line budget."""
    n = len((ROOT / "sim" / "solver.py").read_text().splitlines())
    assert n <= SOLVER_MAX_LINES, f"sim/solver.py has {n} lines (budget {SOLVER_MAX_LINES})"


def test_only_the_sweep_module_imports_ray():
    """Ray is the optional ``sweep`` extra: no module but agents/sweep.py imports it."""
    users = []
    for pkg in ("sim", "icecarve_env", "icecarve_viz", "agents", "benchmarks"):
        for path in (ROOT / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                    [node.module or ""] if isinstance(node, ast.ImportFrom) else []
                if any(n == "ray" or n.startswith("ray.") for n in names):
                    users.append(str(path.relative_to(ROOT)))
    assert sorted(set(users)) == ["agents/sweep.py"]
