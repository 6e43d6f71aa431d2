"""Checks of a world that pydantic cannot express, and the messages of those it can.

Every check returns :class:`~nomad_pymunk.errors.Problem` values naming a key path, so
that one bad key does not hide the others.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from collections.abc import Mapping
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from .. import geometry
from ..errors import Problem
from ..geometry import obstacle_signed_distance
from .schema import BoundsSpec, ObstacleSpec, RobotSpec, Vec2, WorldSpec, is_point
from .writer import toml_value

_M = TypeVar("_M", bound=BaseModel)


def _model_at(path: tuple[Any, ...], root: type[BaseModel] = WorldSpec
              ) -> type[BaseModel] | None:
    model: type[BaseModel] | None = root
    for part in path:
        if model is None:
            return None
        if isinstance(part, int):
            continue
        field = model.model_fields.get(str(part))
        if field is None:
            return None
        model = _submodel(field.annotation)
    return model


def _submodel(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _submodel(arg)
        if found is not None:
            return found
    return None


def key_path(loc: tuple[Any, ...]) -> str:
    """A location as a TOML-style dotted key path; parts that are empty or hold dots,
    spaces or quotes are quoted (``robot."" ``, ``"a.b"``)."""
    parts = []
    for p in loc:
        q = str(p)
        parts.append(q if q and re.fullmatch(r"[A-Za-z0-9_-]+", q) else json.dumps(q))
    return ".".join(parts)


def _pydantic_problems(err: ValidationError, root: type[BaseModel] = WorldSpec,
                       prefix: tuple[str, ...] = ()) -> list[Problem]:
    """One problem per error of ``err`` (a validation of ``root``, whose table sits at the
    key path ``prefix`` of the world file)."""
    out = []
    for e in err.errors():
        loc = tuple(e["loc"])
        path = key_path(prefix + loc)
        if e["type"] == "extra_forbidden":
            parent = _model_at(loc[:-1], root)
            names = list(parent.model_fields) if parent else []
            close = difflib.get_close_matches(str(loc[-1]), names, n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            allowed = f" (allowed: {', '.join(names)})" if names else ""
            out.append(Problem(path, f"unknown key{hint}{allowed}"))
        elif e["type"] == "missing":
            out.append(Problem(path, "required key is missing"))
        elif e["type"] == "finite_number":
            out.append(Problem(path, "must be a finite number (no nan or inf)"))
        elif e["type"] in ("point", "number"):
            out.append(Problem(path, f"{e['msg']}, got {_shown(e.get('input'))}"))
        elif e["type"] == "points":
            out.append(Problem(path, f"{e['msg']}, got {_shown(e.get('input'))}"
                               f"{_paired(e.get('input'))}"))
        elif e["type"] == "list_type" and loc == ("obstacle",):
            out.append(Problem(path, "must be an array of tables: write [[obstacle]] "
                               "(double brackets), once per obstacle"))
        else:
            msg = e["msg"].removeprefix("Value error, ")
            got = repr(e.get("input"))
            got = got if len(got) <= 80 else got[:77] + "..."
            out.append(Problem(path, f"{msg} (got {got})"))
    return out


def _shown(v: Any) -> str:
    """A value as the world file writes it (TOML: ``[6.0]``, ``"far"``), cut at 80
    characters; repr for what TOML cannot hold (a Python caller's None)."""
    try:
        text = toml_value(v)
    except TypeError:
        text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def _paired(v: Any) -> str:
    """For a flat list of an even number of numbers: the list of points it may mean."""
    if not isinstance(v, list | tuple) or len(v) % 2:
        return ""
    pairs = [list(v[i:i + 2]) for i in range(0, len(v), 2)]
    return f"; write it as {_shown(pairs)}"


def geometry_problems(spec: WorldSpec) -> list[Problem]:
    """Checks pydantic cannot express: simple polygons, clear start and goal (placement is
    checked against the obstacles whose outlines are good)."""
    out = polygon_problems(
        [(i, ob.polygon) for i, ob in enumerate(spec.obstacle) if ob.polygon is not None]
    )
    bad = {int(p.path.split(".")[1]) for p in out}
    good = [(i, ob) for i, ob in enumerate(spec.obstacle) if i not in bad]
    return out + _placement(spec.robot, good, spec.bounds)


def params_problems(spec: WorldSpec) -> list[Problem]:
    """The ``[controller.params]`` table checked by the ``controller.kind``'s own ``Params``
    model (the baselines', a custom controller's), as the run would check it: found at load,
    so ``validate`` reports it with its line (``cell_size = "0.1"`` used to pass validate
    and stop the run). A kind with no ``Params`` model takes the table as it is."""
    from ..control import registry

    try:
        model = registry.params_model(registry.resolve(spec.controller.kind))
    except registry.ControllerLookupError:
        return []  # controller.kind's own check has said why
    if model is None:
        return []
    try:
        model.model_validate(spec.controller.params)
    except ValidationError as e:
        return _pydantic_problems(e, model, ("controller", "params"))
    except Exception as e:  # a custom model's own validator failing otherwise
        return [Problem("controller.params", f"{model.__qualname__} cannot check the table: "
                        f"{type(e).__name__}: {e}")]
    return []


def _partial_problems(data: Mapping[str, Any]) -> list[Problem]:
    """Placement problems of a world that failed validation elsewhere, from the sections
    that do validate on their own (so that one bad key does not hide the others)."""
    robot = _known(RobotSpec, data.get("robot"))
    if robot is None:
        return []
    obs = data.get("obstacle")
    good: list[tuple[int, ObstacleSpec]] = []
    bad = {int(p.path.split(".")[1]) for p in polygon_problems(raw_polygons(data))}
    for i, ob in enumerate(obs if isinstance(obs, list) else []):
        spec = _known(ObstacleSpec, ob)
        if spec is not None and i not in bad:
            good.append((i, spec))
    return _placement(robot, good, _known(BoundsSpec, data.get("bounds")))


def _known(model: type[_M], raw: Any) -> _M | None:
    """The section validated with its unknown keys dropped, or None if still invalid."""
    if not isinstance(raw, Mapping):
        return None
    try:
        return model.model_validate({k: v for k, v in raw.items() if k in model.model_fields})
    except ValidationError:
        return None


def raw_polygons(data: Mapping[str, Any]) -> list[tuple[int, list[Vec2]]]:
    """The well-typed polygons of a raw (maybe invalid) world dict, for early checks."""
    obs = data.get("obstacle")
    out = []
    for i, ob in enumerate(obs if isinstance(obs, list) else []):
        poly = ob.get("polygon") if isinstance(ob, dict) else None
        if isinstance(poly, list) and all(
            is_point(v) and all(math.isfinite(c) for c in v) for v in poly
        ):
            out.append((i, [(float(v[0]), float(v[1])) for v in poly]))
    return out


def polygon_problems(polys: list[tuple[int, list[Vec2]]]) -> list[Problem]:
    """At least 3 vertices, non-zero area, a simple outline (shapely: see
    :func:`nomad_pymunk.geometry.self_intersection` for the crossing edges it names)."""
    out: list[Problem] = []
    for i, poly in polys:
        path = f"obstacle.{i}.polygon"
        if len(poly) < 3:
            out.append(Problem(path, f"a polygon needs at least 3 vertices, got {len(poly)}"))
            continue
        hit = geometry.self_intersection(poly)
        if hit is not None:
            a, b = hit
            out.append(
                Problem(path, f"edges {a}-{(a + 1) % len(poly)} and {b}-{(b + 1) % len(poly)} "
                        "cross: the outline must be simple (not self-intersecting)")
            )
        elif geometry.polygon(poly).area < 1e-9:
            out.append(Problem(path, "polygon has zero area (collinear or repeated vertices)"))
    return out


def placement_problems(spec: WorldSpec) -> list[Problem]:
    """Start and goal in free space (by the robot radius), apart, inside the bounds."""
    return _placement(spec.robot, list(enumerate(spec.obstacle)), spec.bounds)


def _placement(
    robot: RobotSpec, obstacles: list[tuple[int, ObstacleSpec]], bounds: BoundsSpec | None
) -> list[Problem]:
    out: list[Problem] = []
    r = robot.radius
    points = [("robot.start", robot.start), ("robot.goal", robot.goal)]
    points += [(f"robot.waypoints.{k}", w) for k, w in enumerate(robot.waypoints)]
    for key, p in points:
        for i, ob in obstacles:
            d = obstacle_signed_distance(p, ob)
            if d < r:
                where = "inside" if d < 0 else f"{d:.3f} m from"
                out.append(
                    Problem(key, f"{where} obstacle.{i}; the robot centre needs at "
                            f"least the robot radius {r} m of free space")
                )
        b = bounds
        if b is not None and not (
            b.min[0] + r <= p[0] <= b.max[0] - r and b.min[1] + r <= p[1] <= b.max[1] - r
        ):
            out.append(Problem(key, "outside the bounds walls (or within the radius)"))
    if math.dist(robot.start, robot.goal) <= robot.goal_tolerance:
        out.append(Problem("robot.goal", "start and goal coincide (within goal_tolerance)"))
    if bounds is not None and not (
        bounds.min[0] < bounds.max[0] and bounds.min[1] < bounds.max[1]
    ):
        out.append(Problem("bounds", "min must be below and left of max"))
    return out
