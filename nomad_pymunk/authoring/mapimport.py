"""``nomad-sim import-map``: a world file from an occupancy map (ROS map_server YAML or a
plain bitmap).

The raster work is :mod:`nomad_pymunk.worldfile.occupancy` (exact pixel outlines with
shapely, topology-preserving simplification, holes cut so every piece is simple; its
docstring says why those libraries); this module only adds what a *world* needs:

- a start and a goal, both required (a world has no default for them) and both checked in
  the map's cells before anything is vectorised: outside the map, in an occupied cell (or an
  unknown one while unknown counts as occupied), or (with the fill on) in free space not
  4-connected to the start, is a usage error naming the option, with the nearest free cell;
- the obstacles, as ``mapped = true`` polygons (the building's walls, known to the robot),
  either written inline (the default) or, with ``reference``, NAMED as ``[map] file`` so the
  world is loaded from the map at load time.

Default inline, and why: the world file is then self-contained (it can be moved, mailed,
sent to a Dask worker, opened in the editor and edited polygon by polygon without the map
beside it), and what a run used is in the file whose sha256 a sweep records. ``--reference``
suits big maps (the warehouse inline is 97 polygons / 2885 vertices, 50 KB of TOML;
named, ten lines) and keeps the map the single source of truth; the map's import options go
into ``[map]`` so the load-time import is the same one. A plain bitmap has no YAML to name,
so ``--reference`` needs a map YAML.

The world is validated (``worldfile.from_dict``, the same code ``nomad-sim validate`` runs)
before a byte is written; ``-o FILE`` is written atomically (a temporary file in the same
folder, then ``os.replace``; missing folders are made then), so a failure leaves no file
(and no folder) behind. Units: m, m^2.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..atomicfile import write_text
from ..errors import UsageError
from ..worldfile import mapserver, occupancy
from ..worldfile.mapserver import MapError, OccupancyGrid
from ..worldfile.occupancy import ImportReport

Point = tuple[float, float]
#: Decimals of the written vertices (0.1 mm), as the load-time map import rounds them.
DECIMALS = 4


@dataclass(frozen=True)
class MapWorld:
    """A world made from a map: its TOML text, the import report, and how it names the map
    (``reference`` is the ``[map] file`` value, or None when the polygons are inline)."""

    text: str
    report: ImportReport
    reference: str | None


# --------------------------------------------------------------------------- arguments


def parse_pair(text: str, option: str, source: str, positive: bool = False) -> Point:
    """``"X,Y"`` -> (x, y) floats; UsageError naming the file and the option otherwise."""
    parts = text.split(",")
    try:
        v = [float(p) for p in parts]
    except ValueError:
        v = []
    what = "W,H" if positive else "X,Y"
    if len(v) != 2 or not all(math.isfinite(x) for x in v):
        raise UsageError(f"{source}: {option}: wants {what} in metres (two numbers and a "
                         f"comma, e.g. {'20,12' if positive else '1.5,-2'}), got {text!r}")
    if positive and not (v[0] > 0 and v[1] > 0):
        raise UsageError(f"{source}: {option}: {text!r}; width and height must be > 0 m")
    return v[0], v[1]


# --------------------------------------------------------------------------- checks


def blocked_cells(grid: OccupancyGrid, unknown_occupied: bool) -> np.ndarray:
    """Cells that are obstacles before any fill: occupied, and unknown unless told free."""
    return grid.occupied | grid.unknown if unknown_occupied else grid.occupied


def check_point(grid: OccupancyGrid, blocked: np.ndarray, p: Point, option: str) -> tuple[int,
                                                                                         int]:
    """The cell (row, col) of a point that must be in free space; UsageError otherwise."""
    cell = grid.cell_of(*p)
    if cell is None:
        x0, y0, x1, y1 = grid.extent()
        raise UsageError(f"{grid.source}: {option}: ({p[0]:g}, {p[1]:g}) m is outside the map "
                         f"(x {x0:.3f}..{x1:.3f}, y {y0:.3f}..{y1:.3f} m); give a free point "
                         "inside it")
    if blocked[cell]:
        from scipy import ndimage

        if blocked.all():
            raise UsageError(f"{grid.source}: {option}: the map has no free cell at all")
        _, (ri, ci) = ndimage.distance_transform_edt(blocked, return_indices=True)
        near = grid.cell_centre(int(ri[cell]), int(ci[cell]))
        kind = "occupied" if grid.occupied[cell] else "unknown (counted as occupied)"
        raise UsageError(f"{grid.source}: {option}: ({p[0]:g}, {p[1]:g}) m is in {kind} space "
                         f"(cell row {cell[0]}, column {cell[1]}); give a point in free space, "
                         f"e.g. the nearest free cell centre ({near[0]:.3f}, {near[1]:.3f})")
    return cell


def check_same_region(grid: OccupancyGrid, blocked: np.ndarray, start: tuple[int, int],
                      goal: tuple[int, int], goal_xy: Point) -> None:
    """With the fill on, the goal must be in the start's 4-connected free region (else it
    would be filled, i.e. inside an obstacle)."""
    from scipy import ndimage

    labels, _ = ndimage.label(~blocked, structure=ndimage.generate_binary_structure(2, 1))
    if labels[start] != labels[goal]:
        raise UsageError(f"{grid.source}: --goal: ({goal_xy[0]:g}, {goal_xy[1]:g}) m is free "
                         "but not connected to --robot-start through free cells, so the fill "
                         "of unreachable space would bury it; move it, or give --no-fill")


# --------------------------------------------------------------------------- the world


def read_grid(map_yaml: str | None, image: str | None, size: Point | None,
              resolution: float | None, origin: Point) -> OccupancyGrid:
    """The map's cells (MapError for a bad map)."""
    if map_yaml is not None:
        return mapserver.read_map_yaml(map_yaml)
    assert image is not None
    return mapserver.read_bitmap(image, size=size, resolution=resolution, origin=origin)


def reference_path(map_yaml: Path, out: Path | None) -> str:
    """The ``[map] file`` value: the YAML relative to the output file's folder (to the
    current folder when writing to stdout), with forward slashes."""
    base = (out.parent if out is not None else Path(".")).resolve()
    return Path(os.path.relpath(map_yaml.resolve(), base)).as_posix()


def map_world(grid: OccupancyGrid, start: Point, goal: Point, name: str, *,
              tolerance: float = 0.03, unknown_occupied: bool = True, fill: bool = True,
              reference: str | None = None, out: Path | None = None,
              description: str | None = None) -> MapWorld:
    """Check start and goal, vectorise, build and validate the world; nothing is written.

    ``reference``: the ``[map] file`` value to write instead of inline polygons (relative
    to ``out``'s folder, where it is resolved for the validation).
    """
    blocked = blocked_cells(grid, unknown_occupied)
    s_cell = check_point(grid, blocked, start, "--robot-start")
    g_cell = check_point(grid, blocked, goal, "--goal")
    if fill:
        check_same_region(grid, blocked, s_cell, g_cell, goal)
    imp = occupancy.vectorise(grid, tolerance=tolerance, unknown_occupied=unknown_occupied,
                              fill_unreachable=fill, fill_from=start if fill else None)
    src = Path(grid.source).name
    how = (f"tolerance {tolerance:g} m, unknown cells {'occupied' if unknown_occupied else 'free'}"
           f", fill {'on' if fill else 'off'}")
    raw: dict[str, Any] = {
        "name": name,
        "description": description or f"Imported from the occupancy map {src} "
                                      f"(nomad-sim import-map: {how}).",
        "robot": {"start": list(start), "goal": list(goal)},
    }
    if reference is not None:
        section: dict[str, Any] = {"file": reference}
        if tolerance != 0.03:
            section["tolerance"] = tolerance
        if not unknown_occupied:
            section["unknown_occupied"] = False
        if not fill:
            section["fill_unreachable"] = False
        raw["map"] = section
    else:
        raw["obstacle"] = [{"polygon": [[round(x, DECIMALS) + 0.0, round(y, DECIMALS) + 0.0]
                                        for x, y in ring], "mapped": True}
                           for ring in imp.polygons]
    text = _validated_text(raw, src, out)
    return MapWorld(text, imp.report, reference)


def _validated_text(raw: dict[str, Any], src: str, out: Path | None) -> str:
    """Validate the world as ``nomad-sim validate`` would and return its canonical TOML."""
    from .. import worldfile

    file = str(out) if out is not None else str(Path.cwd() / f"{raw['name']}.toml")
    try:
        spec = worldfile.from_dict(raw, file)
    except worldfile.WorldFileError as e:
        raise worldfile.WorldFileError(f"{src} (imported)", e.problems) from None
    text = worldfile.to_toml(spec)
    if worldfile.loads(text, file) != spec:
        raise RuntimeError("the imported world does not load back as built")
    return text


def summary_lines(source: str, world: MapWorld, fill: bool, where: str) -> list[str]:
    """What was done, for stderr (m, m^2)."""
    r = world.report
    lines = [f"{source}: {r.polygons} polygon(s), {r.vertices} vertices; outline within "
             f"{r.hausdorff_m:.4f} m of the pixels (Hausdorff; tolerance {r.tolerance_m:g} m, "
             f"simplified at {r.simplify_tolerance_m:.4g} m)"]
    if fill:
        lines.append(f"{source}: free space unreachable from the start filled: "
                     f"{r.unreachable_area_m2:.3f} m^2")
    else:
        lines.append(f"{source}: no fill (--no-fill): unreachable free space left as is")
    lines.append(f"{source}: unknown cells ({r.unknown_area_m2:.3f} m^2) counted as "
                 f"{'occupied' if r.unknown_occupied else 'free'}; {r.holes_cut} hole(s) cut")
    how = (f"naming the map ([map] file = {world.reference!r})" if world.reference
           else "with the polygons inline (mapped = true)")
    lines.append(f"{source}: world written to {where}, {how}")
    return lines


def output_path(arg: str | None) -> Path | None:
    """The ``-o FILE`` of an import command, checked before any work (None: stdout): not a
    folder, and no file where one of its folders should be. A missing folder is no error:
    :func:`..atomicfile.write_text` makes it, as every command's output does (README), once
    the world is built and valid, so an import that fails leaves no folder behind."""
    out = Path(arg) if arg else None
    if out is not None and out.is_dir():
        raise UsageError(f"{out}: -o: is a folder; give a file name such as {out / 'world.toml'}")
    there = next((p for p in (out.parents if out is not None else ()) if p.exists()), None)
    if there is not None and not there.is_dir():
        raise UsageError(f"{out}: -o: {there} is a file, not a folder; give a file name in a "
                         "folder")
    return out


def cmd_import_map(args: argparse.Namespace) -> int:
    """``nomad-sim import-map``: the world on stdout or ``-o FILE``; the report on stderr."""
    if (args.map is None) == (args.image is None):
        raise UsageError("give a map YAML (nomad-sim import-map MAP.yaml) or --image FILE, "
                         "not both and not neither")
    source = args.map or args.image
    if args.image is not None:
        if (args.size is None) == (args.resolution is None):
            raise UsageError(f"{source}: --image needs exactly one of --size W,H (m) or "
                             "--resolution M (m per pixel)")
        if args.reference:
            raise UsageError(f"{source}: --reference names a map_server YAML; a plain bitmap "
                             "has none: write a YAML beside it (image, resolution, origin) or "
                             "drop --reference")
    elif args.size is not None or args.resolution is not None or args.origin is not None:
        raise UsageError(f"{source}: --size, --resolution and --origin are for --image; a "
                         "map YAML gives its own resolution and origin")
    if args.robot_start is None or args.goal is None:
        raise UsageError(f"{source}: give --robot-start X,Y and --goal X,Y (m, world frame): "
                         "a world needs both, and they are checked to be in free space")
    start = parse_pair(args.robot_start, "--robot-start", source)
    goal = parse_pair(args.goal, "--goal", source)
    size = parse_pair(args.size, "--size", source, positive=True) if args.size else None
    origin = parse_pair(args.origin, "--origin", source) if args.origin else (0.0, 0.0)
    if not (args.tolerance >= 0 and math.isfinite(args.tolerance)):
        raise UsageError(f"{source}: --tolerance: {args.tolerance} m; must be >= 0")
    out = output_path(args.output)
    try:
        grid = read_grid(args.map, args.image, size, args.resolution, origin)
        reference = reference_path(Path(args.map), out) if args.reference else None
        world = map_world(grid, start, goal, args.name or Path(source).stem,
                          tolerance=args.tolerance, unknown_occupied=not args.unknown_free,
                          fill=not args.no_fill, reference=reference, out=out)
    except MapError as e:
        raise UsageError(str(e)) from None
    if out is None:
        sys.stdout.write(world.text)
    else:
        write_text(out, world.text, make_folders=True)
    for line in summary_lines(source, world, not args.no_fill,
                              str(out) if out is not None else "stdout"):
        print(line, file=sys.stderr)
    return 0
