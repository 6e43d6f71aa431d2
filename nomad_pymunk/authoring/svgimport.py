"""Obstacles from an SVG drawing (``nomad-sim import-svg``), read with svgelements.

Safety is :mod:`.svgparse`'s: no DOCTYPE or ENTITY, nothing fetched or executed, ``<use>``
only within the file, cycles and reference bombs refused, unsafe elements dropped.

Imported, in user units of the root ``<svg>`` (see ``scale_per`` below):

- ``rect`` (rounded corners ``rx``/``ry`` flattened as arcs), ``polygon``, ``polyline``
  (closed: the last point joins the first), ``path`` (every command: lines, cubic and
  quadratic Beziers, arcs; each subpath is one polygon, closed like a polyline);
- ``circle``: a circle obstacle when its whole transform is a similarity (rotation,
  uniform scale, translation, mirror); otherwise a polygon, and said so;
- ``ellipse``: always a polygon (said so).

Every transform (``matrix translate scale rotate skewX skewY``, nested ``<g>``, ``<use>``
x/y, the root's ``viewBox``/``width``/``height``/``preserveAspectRatio``) and every length
unit (px, mm, cm, in, pt, pc, at 96 px per inch as CSS says) is applied by svgelements.

Curves are flattened to a chord error below ``curve_tolerance`` metres (after scaling) by
:mod:`.svgflatten` (the bound used is in its docstring); an ellipse (or distorted circle)
gets at least ``ellipse_segments`` sides.

Then ``x_m = offset_x + scale * x`` and ``y_m = offset_y + scale * y``, or with
``flip_y`` ``y_m = offset_y + scale * (y_top + y_bottom - y)``: the drawing is mirrored
about its own horizontal mid-line (viewBox ``min_y`` to ``min_y + height``, or 0 to the
``height`` attribute), so that with a viewBox ``0 0 W H`` the drawing's top edge
(``y = 0``) lands at ``y_m = offset_y + scale * H`` and its bottom at ``offset_y``.

``scale_per`` says what one ``scale`` is for: ``"user"`` (default) metres per user unit
of the root (a viewBox unit; a px when there is no viewBox), or ``"px"``, ``"mm"``,
``"cm"``, ``"in"``: metres per that length of the drawing as printed (its ``width`` and
``height``, through the viewBox), e.g. ``scale=0.05, scale_per="mm"`` for a 1:20 plan.

Everything under ``defs``, ``clipPath``, ``mask``, ``symbol`` (unless used),
``marker`` and ``pattern``, and anything ``display:none``, is not imported. Every remark
is a :class:`Note`.
"""

from __future__ import annotations

import argparse
import io
import math
import re
import sys
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import svgelements as se

from .svgflatten import (
    Affine,
    Point,
    affine,
    apply,
    clean_ring,
    collinear,
    compose,
    ellipse_points,
    similarity_scale,
    stretch,
    subpaths,
)
from .svgparse import Note, SvgError, numbers, parse_svg, prepare

PX_PER = {"px": 1.0, "in": 96.0, "mm": 96.0 / 25.4, "cm": 96.0 / 2.54}

SCALE_PER = ("user", *PX_PER)


@dataclass
class Import:
    """Obstacles (world-file dicts, m) and the notes made while importing."""

    obstacles: list[dict[str, Any]] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)  # element of each obstacle
    notes: list[Note] = field(default_factory=list)
    found: Counter[str] = field(default_factory=Counter)  # drawable elements by tag

    def found_text(self) -> str:
        """``"2 <line>, 1 <text>"``: what the drawing holds, or ``"no shapes"``."""
        return ", ".join(f"{n} <{t}>" for t, n in sorted(self.found.items())) or "no shapes"


def _um(v: float) -> float:
    """Round to a micrometre (drops float noise such as 0.30000000000000004)."""
    return round(v, 6) + 0.0


# --------------------------------------------------------------------------- import


def _world_matrix(svg: se.SVG, root: ET.Element, scale: float, flip_y: bool,
                  offset: Point, scale_per: str) -> Affine:
    """Viewport pixels (what svgelements gives) -> world metres."""
    if scale_per == "user":
        vp = affine(se.Matrix(svg.viewbox_transform)) if svg.viewbox is not None else affine(None)
        to_units = np.vstack((vp, [0, 0, 1]))
        to_units = np.linalg.inv(to_units)[:2]
        k = scale
        if svg.viewbox is not None:
            y_top, y_bottom = svg.viewbox.y, svg.viewbox.y + svg.viewbox.height
        else:
            y_top, y_bottom = 0.0, float(svg.height) if root.get("height") else math.nan
    else:
        to_units = affine(None)
        k = scale / PX_PER[scale_per]
        has_height = root.get("height") is not None or svg.viewbox is not None
        y_top, y_bottom = 0.0, float(svg.height) if has_height else math.nan
    if flip_y:
        if not math.isfinite(y_bottom):
            raise ValueError("--flip-y mirrors about the drawing's height, and this SVG has "
                             "neither a viewBox nor a height attribute")
        flip = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, y_top + y_bottom]])
    else:
        flip = affine(None)
    place = np.array([[k, 0.0, offset[0]], [0.0, k, offset[1]]])
    return compose(place, compose(flip, to_units))


def import_svg(text: str, scale: float, flip_y: bool = False, offset: Point = (0.0, 0.0),
               ellipse_segments: int = 32, curve_tolerance: float = 0.01,
               scale_per: str = "user") -> Import:
    """Obstacles in metres from SVG text (see the module docstring)."""
    if not (scale > 0 and math.isfinite(scale)):
        raise ValueError("scale must be a positive number of metres per SVG unit")
    if not (curve_tolerance > 0 and math.isfinite(curve_tolerance)):
        raise ValueError("the curve tolerance must be a positive length in m")
    if scale_per not in SCALE_PER:
        raise ValueError(f"scale_per must be one of {', '.join(SCALE_PER)}, got {scale_per!r}")
    root = parse_svg(text)
    data, notes, found = prepare(root)
    try:
        svg = se.SVG.parse(io.BytesIO(data), reify=False)
    except RecursionError:
        raise SvgError("elements nested too deeply") from None
    except (ValueError, TypeError, ZeroDivisionError) as e:
        raise SvgError(f"svgelements cannot read the drawing: {e}") from None
    result = Import(notes=notes, found=found)
    if not isinstance(svg, se.SVG):
        return result
    try:
        world = _world_matrix(svg, root, scale, flip_y, offset, scale_per)
    except (ZeroDivisionError, np.linalg.LinAlgError):
        raise SvgError("the <svg> has a zero width, height or viewBox size: nothing is "
                       "drawn") from None
    tol_px = curve_tolerance / stretch(world)  # chord error in px that is tol in metres
    counts: Counter[str] = Counter()
    direct: Counter[str] = Counter()  # elements met outside <use> expansions, by tag

    def name_of(el: se.SVGElement, via: str) -> str:
        tag = el.values.get("tag", type(el).__name__.lower())
        counts[tag] += 1
        direct[tag] += not via
        base = f"{tag}#{el.id}" if el.id else f"{tag}[{counts[tag]}]"
        return base + via

    def add(name: str, poly: list[Point]) -> None:
        result.obstacles.append({"polygon": [[_um(x), _um(y)] for x, y in poly]})
        result.sources.append(name)

    def shape(el: se.Shape, name: str) -> None:
        if isinstance(el, se.SimpleLine):
            result.notes.append(Note(name, "<line> ignored (not an area)"))
            return
        if isinstance(el, se.Circle | se.Ellipse):
            full = compose(world, affine(el.transform))
            s = similarity_scale(full)
            if isinstance(el, se.Circle) and s is not None:
                c = apply(full, [(el.cx, el.cy)])[0]
                result.obstacles.append({"circle": {"center": [_um(c[0]), _um(c[1])],
                                                    "radius": _um(el.rx * s)}})
                result.sources.append(name)
                return
            pts = ellipse_points(full, el.cx, el.cy, el.rx, el.ry, curve_tolerance,
                                 ellipse_segments)
            what = "the transform distorts the circle:" if isinstance(el, se.Circle) \
                else "ellipse"
            result.notes.append(Note(name, f"{what} approximated by a {len(pts)}-gon "
                                     f"(chord error <= {curve_tolerance:g} m)"))
            add(name, clean_ring(pts))
            return
        subs, curved = subpaths(el, tol_px)
        polys = [clean_ring(apply(world, sub)) for sub in subs]
        keep = []
        for k, poly in enumerate(polys):
            label = name if len(polys) == 1 else f"{name}.{k}"
            if len(poly) < 3:
                result.notes.append(Note(label, f"skipped: {len(poly)} distinct points, "
                                         "not an area"))
            elif collinear(poly):
                result.notes.append(Note(label, "skipped: not an area (all points on one line)"))
            else:
                keep.append(poly)
        if curved and keep:
            result.notes.append(Note(name, f"curves flattened to {sum(map(len, keep))} "
                                     f"vertices (chord error <= {curve_tolerance:g} m)"))
        for k, poly in enumerate(keep):
            add(name if len(keep) == 1 else f"{name}.{k}", poly)

    def visit(group: se.Group, via: str) -> None:
        for el in group:
            if isinstance(el, se.Use):
                visit(el, f" (via {name_of(el, via)})")
            elif isinstance(el, se.Group):
                visit(el, via)
            elif isinstance(el, se.Shape):
                name = name_of(el, via)
                try:
                    shape(el, name)
                except ValueError as e:
                    result.notes.append(Note(name, f"skipped: {e}"))
            elif isinstance(el, se.Image):
                result.notes.append(Note(name_of(el, via), "<image> ignored (not an area; "
                                         "its href is not opened)"))
            elif isinstance(el, se.Text):
                result.notes.append(Note(name_of(el, via), "<text> ignored (not an area)"))

    visit(svg, "")
    for tag, n in sorted(found.items()):
        missing = n - direct[tag] if tag != "use" else 0
        if missing > 0:
            result.notes.append(Note(f"<{tag}>", f"{missing} element(s) not imported "
                                     "(empty, zero size, or display:none)"))
    return result


# --------------------------------------------------------------------------- command


def _pair(text: str, option: str) -> Point:
    from ..errors import UsageError

    v = numbers(text)
    if len(v) != 2 or not all(math.isfinite(x) for x in v):
        raise UsageError(f"{option} wants X,Y in metres, got {text!r}")
    return v[0], v[1]


#: Most polygon sides ``--ellipse-segments`` asks for (10^8 dropped the ellipse).
MAX_ELLIPSE_SEGMENTS = 10_000


def cmd_import_svg(args: argparse.Namespace) -> int:
    """``nomad-sim import-svg``: the world TOML on stdout or ``-o FILE``, notes on stderr."""
    from .. import worldfile
    from ..atomicfile import write_text
    from ..errors import UsageError
    from ..worldfile import load_world
    from .mapimport import output_path

    out = output_path(args.output)
    if not 3 <= args.ellipse_segments <= MAX_ELLIPSE_SEGMENTS:
        raise UsageError(f"--ellipse-segments {args.ellipse_segments}: give 3 to "
                         f"{MAX_ELLIPSE_SEGMENTS} (a polygon has 3 sides at least)")

    try:
        text = Path(args.svg).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"{args.svg}: cannot read: {e}") from None
    try:
        imp = import_svg(text, args.scale, args.flip_y, _pair(args.offset, "--offset"),
                         args.ellipse_segments, args.curve_tolerance, args.scale_per)
    except (SvgError, ValueError) as e:
        raise UsageError(f"{args.svg}: {e}") from None
    for n in imp.notes:
        print(f"{args.svg}: {n.element}: {n.message}", file=sys.stderr)
    if not imp.obstacles and not args.allow_empty:
        skipped = "; ".join(f"{n.element}: {n.message}" for n in imp.notes) or "nothing"
        raise UsageError(f"{args.svg}: no obstacle imported: the drawing holds "
                         f"{imp.found_text()}; skipped: {skipped}. Give --allow-empty to "
                         "write the world anyway")
    if args.merge:
        # the keys the world sets only: a default written out would count as set
        data = load_world(args.merge).model_dump(mode="json", exclude_unset=True)
        first = len(data["obstacle"])
        data["obstacle"] += imp.obstacles
        if args.name:
            data["name"] = args.name
    else:
        if not (args.robot_start and args.goal):
            raise UsageError("give --robot-start X,Y and --goal X,Y (or --merge WORLD)")
        first = 0
        data = {"name": args.name or Path(args.svg).stem,
                "description": f"Imported from {Path(args.svg).name} at {args.scale} m per "
                               f"{'unit' if args.scale_per == 'user' else args.scale_per}.",
                "robot": {}, "obstacle": imp.obstacles}
    if args.robot_start:
        data["robot"]["start"] = list(_pair(args.robot_start, "--robot-start"))
    if args.goal:
        data["robot"]["goal"] = list(_pair(args.goal, "--goal"))
    try:
        spec = worldfile.from_dict(data, f"{args.svg} (imported)")
    except worldfile.WorldFileError as e:
        raise worldfile.WorldFileError(e.file, [_blame(p, imp.sources, first)
                                                for p in e.problems]) from None
    if out is None:
        print(worldfile.to_toml(spec), end="")
    else:
        write_text(out, worldfile.to_toml(spec), make_folders=True)
    print(f"{args.svg}: {len(imp.obstacles)} obstacle(s) imported"
          + (f", world written to {out}" if out is not None else ""), file=sys.stderr)
    return 0


def _blame(p: Any, sources: list[str], first: int) -> Any:
    """Name the SVG element behind an ``obstacle.N`` problem."""
    from dataclasses import replace

    m = re.match(r"obstacle\.(\d+)", p.path)
    if m and 0 <= int(m.group(1)) - first < len(sources):
        return replace(p, message=f"{p.message} [SVG {sources[int(m.group(1)) - first]}]")
    return p
