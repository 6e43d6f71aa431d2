"""The package's layers: imports only go down, nothing imports the command line, no
circles. See docs/architecture.md for the picture; this test is its enforcement.

Every ``import`` and ``from ... import`` in every module is read from the source (AST),
including the ones inside functions (a lazy import is still a dependency).
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import networkx as nx
import pytest

import nomad_pymunk

PACKAGE = Path(nomad_pymunk.__file__).parent

#: Rank of each top-level part of the package, lowest first. A module may import a module
#: of a lower rank, or of its own subpackage; never one of a higher rank or of another
#: subpackage at the same rank.
LAYERS: dict[str, int] = {
    "errors": 0, "geometry": 0, "pyhypot": 0, "raster": 0, "arraycache": 0, "pages": 0,
    "atomicfile": 0, "strictmodel": 0,
    "__init__": 0,
    "worlds": 0,
    "control": 1, "localization": 2,
    "worldfile": 2,
    "sim": 3,
    "output": 4,
    "authoring": 5,
    "batch": 6,
    "gym": 7,
    "cli": 8, "__main__": 9,
}
#: Imports of third-party packages that a part must never make.
FORBIDDEN = {"control": ("pymunk", "pygame"), "localization": ("pymunk", "pygame"),
             "worldfile": ("pymunk", "pygame"), "sim": ("pygame",)}


def module_name(root: Path, f: Path) -> str:
    rel = f.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(root: Path, f: Path) -> list[tuple[str, int, bool]]:
    """(imported name relative to the package or absolute third-party name, line,
    internal?) for every import in file f of the package at root."""
    out = []
    mod = module_name(root, f).split(".")
    pkg = mod if f.name == "__init__.py" else mod[:-1]
    if f.name == "__init__.py" and mod == ["__init__"]:
        pkg = []
    for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("nomad_pymunk"):
                    out.append((a.name.removeprefix("nomad_pymunk").lstrip("."), node.lineno,
                                True))
                else:
                    out.append((a.name, node.lineno, False))
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                name = node.module or ""
                if name.startswith("nomad_pymunk"):
                    base = name.removeprefix("nomad_pymunk").lstrip(".")
                    out += [(_join(base, a.name, root), node.lineno, True) for a in node.names]
                else:
                    out.append((name, node.lineno, False))
            else:
                base_parts = pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg
                base = ".".join([*base_parts, *((node.module or "").split(".") if node.module
                                                else [])])
                out += [(_join(base, a.name, root), node.lineno, True) for a in node.names]
    return out


def _join(base: str, name: str, root: Path) -> str:
    """``from base import name``: the module meant, name itself when it is a module."""
    cand = f"{base}.{name}" if base else name
    path = root.joinpath(*cand.split("."))
    if path.with_suffix(".py").exists() or (path / "__init__.py").exists():
        return cand
    return base or "__init__"


def part(name: str) -> str:
    return name.split(".")[0] if name else "__init__"


def violations(root: Path) -> list[str]:
    """Every upward import, import of the CLI from a library module, forbidden third-party
    import and circle between modules, as readable lines."""
    bad: list[str] = []
    graph = nx.DiGraph()
    for f in sorted(root.rglob("*.py")):
        me = module_name(root, f)
        graph.add_node(me)
        my_part = part(me)
        for target, line, internal in imports_of(root, f):
            where = f"{f.relative_to(root)}:{line}"
            if not internal:
                top = target.split(".")[0]
                if top in FORBIDDEN.get(my_part, ()):
                    bad.append(f"{where}: {me} imports {target} (forbidden in {my_part}/)")
                continue
            if target == me:
                continue
            graph.add_edge(me, target)
            tp = part(target)
            if tp == "cli" and my_part not in ("cli", "__main__"):
                bad.append(f"{where}: library module {me} imports the command line ({target})")
            elif tp != my_part and LAYERS.get(tp, 99) >= LAYERS.get(my_part, 99):
                bad.append(f"{where}: {me} (layer {my_part}) imports {target} (layer {tp}): "
                           "imports must go down")
    # a package __init__ re-exporting its own modules is no circle
    for a, b in list(graph.edges):
        if a == b.rsplit(".", 1)[0] or b == a.rsplit(".", 1)[0]:
            graph.remove_edge(a, b)
    bad += [f"circle: {' -> '.join([*c, c[0]])}" for c in nx.simple_cycles(graph)]
    return bad


def test_the_package_keeps_its_layers() -> None:
    assert violations(PACKAGE) == []


def test_every_part_has_a_layer() -> None:
    parts = {part(module_name(PACKAGE, f)) for f in PACKAGE.rglob("*.py")}
    assert parts <= set(LAYERS), parts - set(LAYERS)


@pytest.fixture()
def copy(tmp_path: Path) -> Path:
    dst = tmp_path / "nomad_pymunk"
    shutil.copytree(PACKAGE, dst, ignore=shutil.ignore_patterns("__pycache__", "*.toml",
                                                                "*.pgm", "*.png"))
    assert violations(dst) == []
    return dst


def _plant(f: Path, line: str) -> None:
    f.write_text(f.read_text(encoding="utf-8") + f"\n{line}\n", encoding="utf-8")


def test_a_planted_upward_import_fails(copy: Path) -> None:
    _plant(copy / "sim" / "world.py", "from ..output import render  # planted")
    assert any("sim.world (layer sim) imports output.render" in v for v in violations(copy))


def test_a_planted_cli_import_fails(copy: Path) -> None:
    _plant(copy / "batch" / "report.py", "from ..cli.main import main  # planted")
    assert any("library module batch.report imports the command line" in v
               for v in violations(copy))


def test_a_planted_pygame_import_in_control_fails(copy: Path) -> None:
    _plant(copy / "control" / "fusion.py", "import pygame  # planted")
    assert any("control.fusion imports pygame" in v for v in violations(copy))


def test_a_planted_circle_fails(copy: Path) -> None:
    _plant(copy / "control" / "fusion.py", "from . import hybrid  # planted")
    assert any(v.startswith("circle:") and "control.fusion" in v for v in violations(copy))
