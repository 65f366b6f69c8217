"""The package's layers import downwards only (docs/architecture.md).

Each subpackage (or top-level module) has a rank; a module may import from its own
layer and from lower ones, never from a higher one.  The core is what every FMU
bundles: it imports nothing of the package outside itself and no third-party
package but numpy and scipy.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

import asteroid_hover

PACKAGE = Path(asteroid_hover.__file__).parent

#: Lowest first; equal ranks are peers.
LAYERS = {
    "io": 0, "core": 1, "coupling": 2, "codegen": 3, "compiled": 4, "analysis": 5, "sim": 6, "fmu": 7, "cosim": 8,
    "studies": 9, "report": 9, "cli": 10,
}
CORE_THIRD_PARTY = {"numpy", "scipy"}


def _modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        if parts and parts[0] in ("models",) or rel.parts[:2] == ("fmu", "slaves"):
            continue  # data and slave sources, not package code
        out.append((".".join(("asteroid_hover",) + parts), path))
    return out


def _imports(module: str, path: Path) -> set[str]:
    """Absolute names of everything ``module`` imports (package-internal relative ones resolved)."""
    is_pkg = path.name == "__init__.py"
    package = module if is_pkg else module.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if node.module is None or target == "asteroid_hover":
                found.update(f"{target}.{a.name}" for a in node.names)
            else:
                found.add(target)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return found


def _layer(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "asteroid_hover" else None


MODULES = _modules()


def test_every_module_has_a_layer():
    unknown = {_layer(m) for m, _ in MODULES if _layer(m) is not None} - set(LAYERS)
    assert not unknown, f"add {sorted(unknown)} to LAYERS here and to docs/architecture.md"


@pytest.mark.parametrize("module,path", MODULES, ids=[m for m, _ in MODULES])
def test_imports_point_down(module, path):
    own = _layer(module)
    if own is None:
        return  # the top-level __init__: the public API imports from every layer
    bad = sorted(t for t in _imports(module, path)
                 if _layer(t) in LAYERS and LAYERS[_layer(t)] > LAYERS[own])
    assert not bad, f"{module} (layer {own}) imports from a higher layer: {bad}"
    assert "asteroid_hover" not in _imports(module, path), f"{module} imports the top-level package"


@pytest.mark.parametrize("module,path", [(m, p) for m, p in MODULES if _layer(m) == "core"],
                         ids=[m for m, _ in MODULES if _layer(m) == "core"])
def test_core_is_self_contained(module, path):
    """What the FMUs bundle needs nothing but itself, numpy, scipy and the standard library."""
    for name in _imports(module, path):
        top = name.split(".")[0]
        if _layer(name) is not None:
            assert _layer(name) == "core", f"{module} imports {name}: the FMU bundle holds only core"
        else:
            assert top in CORE_THIRD_PARTY or top in sys.stdlib_module_names or top == "__future__", \
                f"{module} imports {name}, which the FMUs do not carry"


def test_no_private_imports_from_other_packages():
    """Private modules of other packages (``scipy.integrate._ivp``) break on their next release."""
    bad = []
    for module, path in MODULES:
        for name in _imports(module, path):
            if _layer(name) is None and any(p.startswith("_") and p != "__future__" for p in name.split(".")):
                bad.append(f"{module}: {name}")
    assert not bad, bad


def _function_lengths() -> list[tuple[int, str]]:
    """(lines, place) of every function of the package and the FMU slaves (fmu_src/)."""
    roots = [PACKAGE, PACKAGE.parents[2] / "fmu_src"]
    rows = []
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    rows.append((node.end_lineno - node.lineno + 1, f"{path.name}:{node.lineno} {node.name}"))
    return sorted(rows, reverse=True)


def test_functions_are_short():
    """No function over 150 lines and at most three over 100 (docstrings included): long
    functions that mix jobs are split (issue 12)."""
    rows = _function_lengths()
    assert rows and not [r for r in rows if r[0] > 150], rows[:3]
    assert len([r for r in rows if r[0] > 100]) <= 3, rows[:5]


def test_no_pyplot_and_no_backend_chosen():
    """Figures are Figure objects drawn without pyplot: importing the package selects no backend
    and keeps no global figure state (a host application keeps its own)."""
    bad = [f"{m}: {n}" for m, p in MODULES for n in _imports(m, p) if n in ("matplotlib.pyplot", "pylab")]
    bad += [m for m, p in MODULES if "matplotlib.use(" in p.read_text(encoding="utf-8")]
    assert not bad, bad
