"""Module boundaries: no private name crosses a module, no import circle, the discretisation layer stands alone."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sma_opt", "mpc")


def _modules() -> dict[str, Path]:
    modules = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """``(line, module, names)`` of every import in the file, function-level ones included (absolute only)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                raise AssertionError(f"{path}:{node.lineno}: relative import (the scan expects absolute imports)")
            found.append((node.lineno, node.module, [alias.name for alias in node.names]))
        elif isinstance(node, ast.Import):
            found += [(node.lineno, alias.name, []) for alias in node.names]
    return found


def test_no_private_name_is_imported_from_another_module():
    offenders = []
    for name, path in _modules().items():
        tree = ast.parse(path.read_text(), str(path))
        module_aliases = {alias.asname or alias.name.split(".")[0]
                          for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
        for line, module, names in _imports(path):
            offenders += [f"{path.relative_to(ROOT)}:{line}: from {module} import {n}" for n in names
                          if _is_private(n) and module != name]
        for node in ast.walk(tree):  # module._name through "import a.b as m"
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                    and node.value.id in module_aliases and _is_private(node.attr):
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.value.id}.{node.attr}")
    assert offenders == []


def _import_graph() -> dict[str, set[str]]:
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        targets = set()
        for _, module, names in _imports(path):
            for imported in names or [""]:
                full = f"{module}.{imported}" if imported else module
                if full in modules:
                    targets.add(full)
                elif module in modules:
                    targets.add(module)
        targets.discard(name)
        graph[name] = targets
    return graph


def test_fit_and_shooting_do_not_import_each_other_and_nothing_imports_in_a_circle():
    graph = _import_graph()
    assert "sma_opt.identify.fit" not in graph["sma_opt.identify.shooting"]
    # every module reachable from a module must not lead back to it (imports inside functions count)
    circles = []
    for start in graph:
        seen, stack = set(), list(graph[start])
        while stack:
            current = stack.pop()
            if current == start:
                circles.append(start)
                break
            if current not in seen:
                seen.add(current)
                stack.extend(graph.get(current, ()))
    assert circles == []


def test_the_statespace_layer_imports_without_identify_sensing_or_mpc():
    code = ("import sys\n"
            "import sma_opt.statespace, sma_opt.statespace.locked, sma_opt.statespace.radau, sma_opt.statespace.step\n"
            "bad = sorted(m for m in sys.modules if m.startswith(('sma_opt.identify', 'sma_opt.sensing', 'mpc')))\n"
            "print(sma_opt.statespace.__file__)\n"
            "assert not bad, bad\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert Path(done.stdout.strip()).is_relative_to(ROOT)  # this tree's copy was the one imported
