"""control/ is pure: no pymunk, no pygame, by source and at import time."""

import ast
import pathlib
import subprocess
import sys

import nomad_pymunk.control as control

FORBIDDEN = ("pymunk", "pygame")
CONTROL = pathlib.Path(control.__file__).parent


def _imports(f: pathlib.Path) -> tuple[list[str], list[pathlib.Path]]:
    """Absolute module names imported by f, and the package files it imports relatively."""
    names, local = [], []
    for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                names.append(node.module or "")
            else:
                base = f.parent
                for _ in range(node.level - 1):
                    base = base.parent
                mod = base.joinpath(*(node.module or "").split(".")) if node.module else base
                local += [p for p in (mod.with_suffix(".py"), mod / "__init__.py") if p.exists()]
    return names, local


def test_no_forbidden_imports_in_the_sources():
    """Every control module, and every package module they pull in (geometry), imports
    neither pymunk nor pygame."""
    todo = sorted(CONTROL.glob("*.py"))
    assert len(todo) >= 6
    seen: set[pathlib.Path] = set()
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        names, local = _imports(f)
        for n in names:
            assert n.split(".")[0] not in FORBIDDEN, f"{f.name} imports {n}"
        todo += local
    assert CONTROL.parent / "geometry.py" in seen


def test_importing_the_controllers_loads_neither():
    # control/kernels.py and control/plankernels.py need numba, an optional extra: without
    # it, they are the modules that may fail to import (and then for numba, nothing else)
    code = ("import sys, pkgutil, importlib, nomad_pymunk.control as c\n"
            "for m in pkgutil.iter_modules(c.__path__):\n"
            "    try:\n"
            "        importlib.import_module('nomad_pymunk.control.' + m.name)\n"
            "    except ModuleNotFoundError as e:\n"
            "        assert m.name in ('kernels', 'plankernels') and e.name == 'numba', "
            "(m.name, e.name)\n"
            "import nomad_pymunk.control.hybrid\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('pymunk', 'pygame')]\n"
            "assert not bad, bad\n")
    root = CONTROL.parent.parent
    subprocess.run([sys.executable, "-c", code], check=True, cwd=root)
