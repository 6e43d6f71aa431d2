"""Warnings for world files that are legal but likely wrong.

``lint(spec, text)`` returns :class:`~nomad_pymunk.worldfile.Problem` objects with
``severity="warning"`` (and the line of their key when the TOML text is given):

- the goal is unreachable by any collision-free path for the robot's radius (checked on a
  grid by :mod:`nomad_pymunk.passage`), or reachable only closer than the safety distance;
- an obstacle beyond the sonar's range of every point the robot can reach (it can never
  be seen), or of everything along the straight start-goal line (it matters only if the
  robot strays that far);
- overlapping obstacles, obstacles outside the bounds walls;
- controller and sonar parameters that contradict each other.

Mapped obstacles (``mapped = true``: the floor plan the robot knows) get neither sonar-range
warning: the robot knows them from its map whether its sonar reaches them or not, and a
floor plan's hundreds of far walls only buried the warnings that matter (796 over 75
floor-plan files, against 12 useful ones). Unmapped obstacles are measured from the
polyline start - waypoints - goal when the world has waypoints.

Each warning has a kind (:data:`KINDS`); :func:`lint` puts the goal warnings (unreachable,
reachable only through tight gaps) first, and :func:`condense` keeps the first few of each
kind and counts the rest, for ``nomad-sim validate``.

Units: metres.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .. import geometry
from ..errors import Problem
from . import passage
from .schema import ObstacleSpec, WorldSpec

_EPS = 1e-9


#: Warning kinds, most important first: (kind, what ``condense`` calls it).
KINDS: tuple[tuple[str, str], ...] = (
    ("unreachable", "goal unreachable"),
    ("tight", "goal reachable only closer than C_s"),
    ("parameters", "contradicting parameters"),
    ("span", "world too large to check"),
    ("overlap", "overlapping obstacles"),
    ("bounds", "outside the bounds walls"),
    ("never-seen", "the robot can never see it"),
    ("far", "far from the start-goal line"),
)
_RANK = {k: i for i, (k, _) in enumerate(KINDS)}
#: Kinds always shown, first, and never counted away.
FIRST = ("unreachable", "tight")


@dataclass(frozen=True)
class Finding:
    """One lint warning and its kind (a key of :data:`KINDS`)."""

    kind: str
    problem: Problem


def findings(spec: WorldSpec, text: str | None = None) -> list[Finding]:
    """Every warning with its kind: the goal warnings first, then by line when ``text`` is
    given (else in the order found)."""
    out = parameter_warnings(spec) + reachability_warnings(spec) + overlap_warnings(spec)
    out += bounds_warnings(spec)
    out = [replace(f, problem=replace(f.problem, severity="warning")) for f in out]
    if text is not None:
        from .loading import with_lines

        lined = with_lines([f.problem for f in out], text)
        # with_lines sorts by line; keep each finding's kind by matching its problem back
        kinds: dict[tuple[str, str], list[str]] = {}
        for f in out:
            kinds.setdefault((f.problem.path, f.problem.message), []).append(f.kind)
        out = [Finding(kinds[(p.path, p.message)].pop(0), p) for p in lined]
    return sorted(out, key=lambda f: f.kind not in FIRST)  # stable: lines kept within


def lint(spec: WorldSpec, text: str | None = None) -> list[Problem]:
    """Every warning for a valid world: the goal warnings (unreachable, tight gaps) first,
    then sorted by line when ``text`` is given."""
    return [f.problem for f in findings(spec, text)]


def condense(found: Sequence[Finding], limit: int = 5) -> tuple[list[Problem], list[str]]:
    """The warnings to list and the notes for the rest: at most ``limit`` of each kind
    (the goal warnings all), in the given order, and for every kind with more a note
    ``... and 791 more 'far from the start-goal line' warnings``."""
    names = dict(KINDS)
    seen: Counter[str] = Counter()
    shown = []
    for f in found:
        seen[f.kind] += 1
        if f.kind in FIRST or seen[f.kind] <= limit:
            shown.append(f.problem)
    notes = []
    for kind, n in sorted(seen.items(), key=lambda kv: _RANK.get(kv[0], len(_RANK))):
        if kind not in FIRST and n > limit:
            more = n - limit
            notes.append(f"... and {more} more '{names.get(kind, kind)}' "
                         f"warning{'s' if more > 1 else ''}")
    return shown, notes


# --------------------------------------------------------------------------- parameters


def parameter_warnings(spec: WorldSpec) -> list[Finding]:
    """Parameters that contradict each other."""
    out = []
    c, r = spec.controller, spec.robot.radius
    if c.safety_distance <= r:
        out.append(Finding("parameters", Problem(
            "controller.safety_distance",
            f"C_s = {c.safety_distance} m is not more than the robot radius {r} m: it is "
            "measured from the robot centre, so it allows contact")))
    if spec.sonar.max_range < c.activation_distance:
        out.append(Finding("parameters", Problem(
            "sonar.max_range", f"{spec.sonar.max_range} m is below activation_distance "
            f"{c.activation_distance} m: avoidance cannot see that far")))
    if c.params and _reads_no_params(c.kind):
        out.append(Finding("parameters", Problem(
            "controller.params", f"the {c.kind} controller reads no [controller.params] "
            "(its parameters are keys of [controller] itself, e.g. controller.C_OA); the "
            "table is used only by a controller given with --controller")))
    return out


def _reads_no_params(kind: str) -> bool:
    """Whether ``kind`` is a built-in controller without a ``Params`` model (the paper's
    controllers and go-to-goal): a custom controller may read its table as a dict."""
    from ..control import registry

    return kind in registry.BUILTIN and registry.params_model(registry.resolve(kind)) is None


# --------------------------------------------------------------------------- reachability


#: Worlds wider than this (m) are not searched on a grid (the cells would be meaningless).
MAX_SPAN = 1e5


def reachability_warnings(spec: WorldSpec) -> list[Finding]:
    """Goal unreachable (or only through tight gaps), obstacles the sonar cannot reach.

    One clearance grid serves both searches (robot radius, then C_s): sampling it is
    nearly all of the time on a floor plan (the warehouse map: about 1.7 s a grid)."""
    x0, y0, x1, y1 = geometry.world_extent(spec, 1.0, bounds_only=True)
    span = max(x1 - x0, y1 - y0)
    if not span <= MAX_SPAN:
        return [Finding("span", Problem(
            "robot", f"the world spans {span:.3g} m, more than {MAX_SPAN:.0f} m: "
            "reachability and sonar-range checks skipped (units are metres)"))]
    out = []
    res = passage.search(spec)
    h = res.grid.h
    c_s = spec.controller.safety_distance
    if not res.connected:
        out.append(Finding("unreachable", Problem(
            "robot.goal",
            f"unreachable: no collision-free path for the robot disc (radius "
            f"{spec.robot.radius} m) joins start and goal (checked on a {h:.3g} m grid; gaps "
            f"narrower than about {2 * spec.robot.radius + h * math.sqrt(2):.2f} m count as "
            "closed)")))
    elif c_s > spec.robot.radius and not _connected_at(spec, res.grid, c_s):
        out.append(Finding("tight", Problem(
            "robot.goal",
            "reachable only through gaps where the robot comes closer than "
            f"safety_distance {c_s} m to an obstacle: the controller is likely to stall or "
            "collide")))
    out += sonar_range_warnings(spec, res)
    return out


def _connected_at(spec: WorldSpec, grid: passage.Grid, radius: float) -> bool:
    """Start and goal joined for a disc of ``radius`` m, on ``grid`` if its cap allows."""
    if radius + grid.h * math.sqrt(2) / 2 <= grid.cap:
        return passage.search(spec, radius, grid.h, grid=grid).connected
    return passage.connected(spec, radius, grid.h)


def _route(spec: WorldSpec) -> list[tuple[float, float]]:
    """Start, waypoints, goal (m): the line the robot is meant to drive along."""
    return [tuple(spec.robot.start), *map(tuple, spec.robot.waypoints),
            tuple(spec.robot.goal)]


def sonar_range_warnings(spec: WorldSpec, res: passage.Search) -> list[Finding]:
    """Unmapped obstacles farther than the sonar reaches from where the robot can be, or
    from everything along its start - waypoints - goal line (mapped ones: never, see the
    module docstring).

    A transducer sits on the rim, so the robot centre sees up to ``max_range + radius``.
    """
    unmapped = [(i, ob) for i, ob in enumerate(spec.obstacle) if not ob.mapped]
    if not unmapped:
        return []
    from scipy import ndimage

    reach = spec.sonar.max_range + spec.robot.radius
    grid = res.grid
    reached = res.reached.copy()
    reached[grid.cell(spec.robot.start)] = True
    far = ndimage.distance_transform_edt(~reached) * grid.h  # m to the nearest reached cell
    route = _route(spec)
    line = "start-goal line" if len(route) == 2 else "start-waypoints-goal line"
    out = []
    for i, ob in unmapped:
        d_reach = _grid_distance(far, grid, ob)
        d_line = min(geometry.segment_obstacle_distance(a, b, ob)
                     for a, b in zip(route, route[1:], strict=False))
        if d_reach > reach + grid.h:
            out.append(Finding("never-seen", Problem(
                f"obstacle.{i}",
                f"about {d_reach:.1f} m from every point the robot can reach, beyond the "
                f"sonar's max_range {spec.sonar.max_range} m: the robot can never see it")))
        elif d_line > reach:
            out.append(Finding("far", Problem(
                f"obstacle.{i}",
                f"{d_line:.1f} m from the straight {line}, beyond the sonar's max_range "
                f"{spec.sonar.max_range} m of everything along it: it matters only if the "
                "robot strays that far")))
    return out


def _grid_distance(far: np.ndarray, grid: passage.Grid, ob: ObstacleSpec) -> float:
    """Smallest ``far`` value over cells on the obstacle's outline, m."""
    pts = _outline(ob, grid.h)
    ny, nx = far.shape
    ix = np.clip(np.round((pts[:, 0] - grid.x0) / grid.h).astype(int), 0, nx - 1)
    iy = np.clip(np.round((pts[:, 1] - grid.y0) / grid.h).astype(int), 0, ny - 1)
    return float(far[iy, ix].min())


def _outline(ob: ObstacleSpec, step: float) -> np.ndarray:
    """Points along the obstacle's outline, at most ``step`` m apart, shape (n, 2)."""
    if ob.circle is not None:
        (cx, cy), r = ob.circle.center, ob.circle.radius
        n = max(8, int(math.ceil(2 * math.pi * r / step)))
        a = np.linspace(0, 2 * math.pi, n, endpoint=False)
        return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], 1)
    assert ob.polygon is not None
    poly = ob.polygon
    chunks = []
    for k in range(len(poly)):
        a, b = np.array(poly[k]), np.array(poly[(k + 1) % len(poly)])
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        t = np.linspace(0, 1, n, endpoint=False)[:, None]
        chunks.append(a + t * (b - a))
    return np.concatenate(chunks)


# --------------------------------------------------------------------------- overlaps


def overlap_warnings(spec: WorldSpec) -> list[Finding]:
    """Pairs of obstacles whose interiors overlap (touching is fine)."""
    boxes = [geometry.obstacle_bbox(ob) for ob in spec.obstacle]
    out = []
    for j, b in enumerate(spec.obstacle):
        for i in range(j):
            (ax0, ay0, ax1, ay1), (bx0, by0, bx1, by1) = boxes[i], boxes[j]
            if ax0 >= bx1 or bx0 >= ax1 or ay0 >= by1 or by0 >= ay1:
                continue
            if obstacles_overlap(spec.obstacle[i], b):
                out.append(Finding("overlap", Problem(
                    f"obstacle.{j}",
                    f"overlaps obstacle.{i}: merge them into one polygon or move them apart "
                    "(the sonar and the truth then disagree on which surface is outside)")))
    return out


def obstacles_overlap(a: ObstacleSpec, b: ObstacleSpec) -> bool:
    """True if the interiors of two obstacles share an area."""
    if a.circle is not None and b.circle is not None:
        return (math.dist(a.circle.center, b.circle.center)
                < a.circle.radius + b.circle.radius - _EPS)
    if a.circle is not None or b.circle is not None:
        circle, poly = (a, b) if a.circle is not None else (b, a)
        assert circle.circle is not None and poly.polygon is not None
        return (geometry.polygon_signed_distance(circle.circle.center, poly.polygon)
                < circle.circle.radius - _EPS)
    assert a.polygon is not None and b.polygon is not None
    return geometry.polygons_overlap(a.polygon, b.polygon, _EPS)


# --------------------------------------------------------------------------- bounds


def bounds_warnings(spec: WorldSpec) -> list[Finding]:
    """Obstacles partly or wholly outside the bounds walls."""
    if spec.bounds is None:
        return []
    (x0, y0), (x1, y1) = spec.bounds.min, spec.bounds.max
    out = []
    for i, ob in enumerate(spec.obstacle):
        bx0, by0, bx1, by1 = geometry.obstacle_bbox(ob)
        if bx1 <= x0 or bx0 >= x1 or by1 <= y0 or by0 >= y1:
            out.append(Finding("bounds", Problem(f"obstacle.{i}",
                                                 "lies entirely outside the bounds walls")))
        elif bx0 < x0 - _EPS or bx1 > x1 + _EPS or by0 < y0 - _EPS or by1 > y1 + _EPS:
            out.append(Finding("bounds", Problem(f"obstacle.{i}",
                                                 "reaches through the bounds walls")))
    return out
