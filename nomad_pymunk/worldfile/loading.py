"""Loading world files: TOML text or a shipped name -> overrides -> validated WorldSpec.

Errors are collected, not raised one by one, and each names its key path and line:
:class:`~nomad_pymunk.errors.WorldFileError` carries them all. Resolving a world argument
(a path or a shipped name) and ``--set KEY=VALUE`` overrides live here, not in the CLI.
"""

from __future__ import annotations

import contextlib
import difflib
import functools
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ..errors import Problem, UsageError, WorldFileError
from .checks import (
    _partial_problems,
    _pydantic_problems,
    geometry_problems,
    key_path,
    params_problems,
    polygon_problems,
    raw_polygons,
)
from .schema import MapSpec, WorldSpec, is_point


def parse_toml(text: str, file: str = "<string>") -> dict[str, Any]:
    """TOML text -> dict, or :class:`WorldFileError` naming the line."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"line (\d+)", str(e))
        line = int(m.group(1)) if m else max(1, text.count("\n") + (not text.endswith("\n")))
        return _raise(file, [Problem("", f"TOML syntax error: {e}", line)])


def _raise(file: str, problems: list[Problem]):
    raise WorldFileError(file, problems)


def from_dict(data: Mapping[str, Any], file: str = "<dict>") -> WorldSpec:
    """Validate a parsed world; raise :class:`WorldFileError` with every problem found.

    A ``[map] file`` (relative to ``file``'s folder) is read here and its polygons are
    appended to the obstacles as mapped ones (after the file's own, so that the file's
    obstacle indices keep their meaning)."""
    data, n_map = _with_map(data, file)
    try:
        spec = WorldSpec.model_validate(data)
    except ValidationError as e:
        problems = (
            _pydantic_problems(e) + polygon_problems(raw_polygons(data)) + _partial_problems(data)
        )
        raise WorldFileError(file, sorted(problems, key=lambda p: p.path)) from None
    problems = geometry_problems(spec) + params_problems(spec)
    if problems:
        raise WorldFileError(file, problems)
    spec._from_map = n_map
    return spec


def _with_map(data: Mapping[str, Any], file: str) -> tuple[Mapping[str, Any], int]:
    """The raw world with the ``[map] file``'s polygons appended as mapped obstacles."""
    try:
        section = MapSpec.model_validate(data["map"]) if "map" in data else None
    except ValidationError:
        section = None
    if section is None:
        return data, 0  # absent, or malformed: the world's validation names the key
    base = Path(file).parent if not file.startswith("<") else Path.cwd()
    path = (base / section.file).resolve()
    robot = data.get("robot") if isinstance(data.get("robot"), Mapping) else {}
    start = robot.get("start")
    start = tuple(float(c) for c in start) if is_point(start) else None
    try:
        polygons = map_polygons(str(path), section.tolerance, section.unknown_occupied,
                                section.fill_unreachable, start)
    except (OSError, ValueError, TypeError) as e:
        raise WorldFileError(file, [Problem("map.file", f"cannot use the map: {e}")]) from None
    obstacles = data.get("obstacle", [])
    obstacles = list(obstacles) if isinstance(obstacles, list) else obstacles
    if isinstance(obstacles, list):
        obstacles += [{"polygon": [list(v) for v in poly], "mapped": True} for poly in polygons]
    return {**data, "obstacle": obstacles}, len(polygons)


def map_polygons(path: str, tolerance: float, unknown_occupied: bool, fill_unreachable: bool,
                 start: tuple[float, float] | None) -> tuple[tuple[tuple[float, float], ...], ...]:
    """The simple polygons (m, world frame) of a map_server map, cached per file version in
    the process (a sweep loads the same floor plan for every run) and on disk by content
    (:mod:`.mapcache`: a later process reads them back instead of vectorising again).
    Raises ValueError (a MapError) for a bad map, OSError for an unreadable one."""
    st = Path(path).stat()
    return _map_polygons(path, st.st_mtime_ns, st.st_size, tolerance, unknown_occupied,
                         fill_unreachable, start)


@functools.lru_cache(maxsize=8)
def _map_polygons(path: str, mtime_ns: int, size: int, tolerance: float,
                  unknown_occupied: bool, fill_unreachable: bool,
                  start: tuple[float, float] | None) -> tuple[tuple[tuple[float, float], ...], ...]:
    from . import mapcache

    params = (tolerance, unknown_occupied, fill_unreachable, start)
    name = mapcache.key(Path(path), params) if mapcache.enabled() else None
    if name is not None and (hit := mapcache.load(name)) is not None:
        return hit
    from .mapserver import read_map_yaml
    from .occupancy import MapError, vectorise

    try:  # occupancy.import_map, in its two steps (the grid names the image file read)
        grid = read_map_yaml(path)
        result = vectorise(grid, tolerance=tolerance, unknown_occupied=unknown_occupied,
                           fill_unreachable=fill_unreachable,
                           fill_from=start if fill_unreachable else None)
    except MapError as e:
        raise ValueError(str(e)) from None
    polygons = tuple(tuple((round(x, 4), round(y, 4)) for x, y in poly)
                     for poly in result.polygons)
    if name is not None and grid.image is not None:
        mapcache.store(name, Path(grid.image), polygons)
    return polygons


def load(path: str | Path, overrides: Mapping[str, Any] | None = None) -> WorldSpec:
    """Read, override (``{"controller.C_OA": 0.5}``) and validate a world file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise WorldFileError(str(path), [Problem("", f"cannot read the file: {e}")]) from None
    return loads(text, str(path), overrides)


def loads(
    text: str, file: str = "<string>", overrides: Mapping[str, Any] | None = None
) -> WorldSpec:
    """Parse, override and validate world-file text; every problem gets the line of its
    key (or of the nearest enclosing key) where the text has one, sorted by line."""
    data = parse_toml(text, file)
    if overrides:
        data = apply_overrides(data, overrides, file)
    try:
        return from_dict(data, file)
    except WorldFileError as e:
        raise WorldFileError(file, with_lines(e.problems, text, overrides)) from None


def with_lines(
    problems: list[Problem], text: str, overrides: Mapping[str, Any] | None = None
) -> list[Problem]:
    """The problems with ``line`` filled in from the TOML text, sorted by line. A problem
    under an overridden key is marked as coming from the override instead."""
    from .tomlpos import Locator

    where = Locator(text)
    out = []
    for p in problems:
        over = next((k for k in overrides or () if p.path == k or p.path.startswith(k + ".")),
                    None)
        if over is not None:
            out.append(replace(p, message=f"{p.message} (from override {over})"))
        elif p.line is None:
            out.append(replace(p, line=where.line(p.path)))
        else:
            out.append(p)
    return sorted(out, key=lambda p: (p.line or 0, p.path))


def apply_overrides(
    data: Mapping[str, Any], overrides: Mapping[str, Any], file: str = "<overrides>"
) -> dict[str, Any]:
    """Return a copy of the raw world dict with ``a.b.c = value`` overrides set."""
    out: dict[str, Any] = _deepcopy(data)
    for key, value in overrides.items():
        parts = key.split(".")
        if not all(parts):
            _raise(file, [Problem(key_path(tuple(parts)), f"override key {key!r} has an empty "
                                  "part; write a dotted key path such as controller.C_OA")])
        node: Any = out
        for i, part in enumerate(parts[:-1]):
            nxt = _index(node, part)
            if nxt is None and isinstance(node, list):
                _raise(file, [Problem(".".join(parts[: i + 1]), f"no element {part} in a list "
                                      f"of {len(node)}; cannot set '{key}'")])
            if nxt is None:
                node[part] = {}
                nxt = node[part]
            elif not isinstance(nxt, dict | list):
                _raise(file, [Problem(".".join(parts[: i + 1]), "is not a table; cannot set "
                                      f"'{key}'")])
            node = nxt
        last = parts[-1]
        if isinstance(node, list):
            if not last.isdigit() or int(last) >= len(node):
                _raise(file, [Problem(key, f"no element {last} in a list of {len(node)}")])
            node[int(last)] = value
        else:
            node[last] = value
    return out


def _index(node: Any, part: str) -> Any:
    if isinstance(node, list):
        return node[int(part)] if part.isdigit() and int(part) < len(node) else None
    return node.get(part)


def _deepcopy(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {k: _deepcopy(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_deepcopy(v) for v in x]
    return x


def parse_override(text: str) -> tuple[str, Any]:
    """``"controller.C_OA=0.5"`` -> ``("controller.C_OA", 0.5)``; values are TOML literals,
    a number TOML does not write but Python does (``.5``, ``5.``) is that number, and a
    bare word that is no TOML value is taken as a string."""
    if "=" not in text:
        raise ValueError(f"override {text!r} must look like key.path=value")
    key, _, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not key:
        raise ValueError(f"override {text!r} has no key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
        with contextlib.suppress(ValueError):
            value = float(raw) if raw.lower() not in ("nan", "inf", "+inf", "-inf",
                                                       "infinity") else raw
    return key, value




# --------------------------------------------------------------------------- world arguments


def shipped_worlds() -> dict[str, Path]:
    """Name -> path of every world file that ships inside the package."""
    root = resources.files("nomad_pymunk") / "worlds"
    return {p.name[:-5]: Path(str(p)) for p in root.iterdir() if p.name.endswith(".toml")}


def resolve_world(arg: str) -> Path:
    """A world argument is a path, or the name of a shipped world (with or without .toml)."""
    p = Path(arg)
    if p.is_file():
        return p
    worlds = shipped_worlds()
    name = p.name[:-5] if p.name.endswith(".toml") else p.name
    if name in worlds and (p.parent == Path(".") or not p.exists()):
        return worlds[name]
    close = difflib.get_close_matches(name, list(worlds), n=1)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    raise UsageError(f"{arg}: no such file and no shipped world of that name{hint} "
                     "(`nomad-sim worlds` lists them)")


def parse_sets(sets: Sequence[str]) -> dict[str, Any]:
    """``--set KEY=VALUE`` arguments -> ``{key path: value}`` (UsageError if malformed)."""
    overrides = {}
    for s in sets:
        try:
            key, value = parse_override(s)
        except ValueError as e:
            raise UsageError(f"--set: {e}") from None
        overrides[key] = value
    return overrides


def load_world(arg: str, sets: Sequence[str] = ()) -> WorldSpec:
    """Resolve, read, override and validate a world (WorldFileError on bad input)."""
    return load(resolve_world(arg), parse_sets(sets))
