"""World files: TOML text -> validated :class:`WorldSpec`.

The format is DESIGN.md's: SI units, angles in degrees, unknown keys are errors. Every
section but ``[robot]`` and the top-level ``name`` may be left out; the defaults are the
Nomad 200 and the paper's controller. Errors are collected, not raised one by one, and
each names its key path: :class:`WorldFileError` carries them all.
"""

from __future__ import annotations

import difflib
import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from . import geometry

#: World coordinates, m: bounded so that every distance stays finite in float arithmetic
#: (pymunk's clearance overflows beyond about 1e154 m); 1000 km is room enough.
Coord = Annotated[float, Field(ge=-1e6, le=1e6)]
Vec2 = tuple[Coord, Coord]
_M = TypeVar("_M", bound=BaseModel)
PositiveM = Annotated[float, Field(gt=0.0)]


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RobotSpec(_Spec):
    """The Nomad 200: start, goal and the body's limits (defaults from Player's driver)."""

    start: Vec2 = Field(description="Robot centre at t=0, world frame, m.")
    heading_deg: float = Field(0.0, description="Initial heading, deg, counter-clockwise from +x.")
    goal: Vec2 = Field(description="Goal point for the robot centre, world frame, m.")
    goal_tolerance: PositiveM = Field(0.1, description="Goal reached within this distance, m.")
    radius: PositiveM = Field(0.225, description="Body and sonar-turret radius, m.")
    mass: PositiveM = Field(60.0, description="Body mass, kg.")
    max_speed: PositiveM = Field(0.508, description="Translational speed limit, m/s.")
    max_accel: PositiveM = Field(0.762, description="Translational acceleration limit, m/s^2.")
    max_steer_rate_deg: PositiveM = Field(45.0, description="Steering-rate limit, deg/s.")
    max_steer_accel_deg: PositiveM = Field(30.0, description="Steering acceleration, deg/s^2.")
    traction: PositiveM = Field(
        300.0, description="Largest force the wheels transmit before slipping, N (mu*m*g)."
    )


class ControllerSpec(_Spec):
    """The paper's parameters (eq. numbers from Egerstedt & Hu). The paper prints none of
    the values; the defaults are the ones tuned on this model (see README)."""

    kind: Literal["fused", "switching", "oa-only", "pf-only", "go-to-goal"] = Field(
        "fused", description="Controller: the paper's fused law or a baseline."
    )
    safety_distance: PositiveM = Field(
        0.5, description="C_s: robot centre to obstacle surface, m."
    )
    activation_distance: PositiveM = Field(1.0, description="d_OA of eq. (2), m.")
    C_OA: float = Field(0.9, ge=0.0, description="Obstacle-avoidance weight of eq. (2).")
    eps: PositiveM = Field(0.05, description="epsilon of W_OA in eq. (2), m.")
    step_k: PositiveM = Field(5.0, description="k of the smooth step s(d) of eq. (4).")
    v0: PositiveM = Field(0.3, description="Desired path speed v_0 of eq. (13), m/s.")
    c: PositiveM = Field(1.0, description="c of eq. (13).")
    alpha: float = Field(2.0, ge=0.0, description="alpha of eq. (13), 1/m.")
    gamma: PositiveM = Field(1.0, description="gamma of eq. (15), 1/s.")
    k_phi: PositiveM = Field(2.0, description="Heading gain k of eq. (15), 1/s.")
    # Planner and the two concessions to the body's slow steering (README, "Controller").
    map_range: PositiveM = Field(
        3.0, description="Sonar ranges beyond this are not mapped (detection range), m."
    )
    plan_margin: float = Field(
        0.05, ge=0.0, description="An obstacle blocks when the path is within C_s + this, m."
    )
    cluster_link: PositiveM | None = Field(
        None, description="Echoes closer than this are one obstacle, m (default 2 C_s)."
    )
    replan_tolerance: float = Field(
        0.1, ge=0.0, description="Replan when new echoes come within C_s - this of the path, m."
    )
    switch_ratio: float = Field(
        0.7, gt=0.0, le=1.0,
        description="Switch sides when the other side costs less than this fraction.",
    )
    blend_radius: PositiveM = Field(
        0.1, description="Within this rho the aim turns toward the path tangent, m."
    )
    brake_fraction: float = Field(
        0.5, ge=0.0, le=1.0,
        description="Share of the steering acceleration the heading braking curve may use "
        "(0: the paper's unshaped laws).",
    )
    heading_floor: float = Field(
        0.25, ge=0.0, le=1.0,
        description="Lowest factor on v while facing away from the reference point "
        "(1: the paper's v = gamma rho unscaled).",
    )
    plan_clear_slack: float = Field(
        0.1, ge=0.0, description="Planner (a departure): a side keeping C_s - this wins over "
        "a cheaper side that does not, m (a large value: the paper's choice by cost alone).",
    )
    speed_guard: float = Field(
        0.5, ge=0.0, le=1.0,
        description="Speed guard (a departure): share of max_accel of the braking curve that "
        "caps v by the free distance ahead (0: off, the paper's v = gamma rho).",
    )
    guard_stop: PositiveM | None = Field(
        None, description="Speed guard: no forward motion with an echo this close ahead, m "
        "(robot centre; default C_s).",
    )
    guard_margin: float = Field(
        0.1, ge=0.0, description="Speed guard: the swept strip is the robot radius plus this "
        "on each side, m.",
    )
    guard_near_speed: float = Field(
        0.0, ge=0.0, description="Speed guard: v is capped at this while the nearest echo is "
        "inside C_s, m/s (0: off).",
    )
    oa_tangent: float = Field(
        0.0, ge=0.0, le=180.0,
        description="Tangential bound (a departure): the avoidance heading may turn up to this "
        "far from eq. (3)'s away direction toward the reference point, deg (0: eq. (3)).",
    )
    oa_tangent_band: float = Field(
        0.1, ge=0.0, description="Tangential bound: it fades to 0 as d falls from C_s to "
        "C_s - this, m.",
    )
    oa_tangent_delay: float = Field(
        0.0, ge=0.0, description="Tangential bound: it engages once eq. (2)'s rate and the "
        "path following's have had opposite signs this long, and holds until no echo is "
        "inside d_OA, s (0: from the first tick inside d_OA; 2.5 keeps Fig. 5's margin).",
    )


class SonarSpec(_Spec):
    """16 Polaroid 6500 transducers; each beam a cone sampled by thick sub-rays."""

    noise: bool = Field(True, description="false: exact nearest echo in the cone, no randomness.")
    count: int = Field(16, ge=1, le=64, description="Number of transducers, evenly spaced.")
    fov_deg: PositiveM = Field(30.0, description="Full cone angle of one beam, deg.")
    min_range: float = Field(0.15, ge=0.0, description="Blanking range; closer reads this, m.")
    max_range: PositiveM = Field(6.5, description="No echo reads this, m.")
    rays_per_beam: int = Field(5, ge=1, le=64, description="Sub-rays sampling one cone.")
    ray_radius: float = Field(
        0.05, ge=0.0, description="Sweep radius of each sub-ray, m (thin obstacles)."
    )
    range_noise: float = Field(0.01, ge=0.0, description="Gaussian range sigma, fraction of range.")
    specular_deg: float = Field(
        22.5, gt=0.0, le=90.0,
        description="Incidence beyond this (from the normal) gives no echo, deg.",
    )
    dropout: float = Field(
        0.02, ge=0.0, le=1.0, description="Probability a reading reads max range."
    )
    quantum: float = Field(0.0254, ge=0.0, description="Range resolution with noise on, m (1 in).")
    firing: Literal["simultaneous", "sequential"] = Field(
        "simultaneous", description="All beams every scan, or one after another (real ring)."
    )


class OdometrySpec(_Spec):
    """Dead reckoning from the encoders: systematic plus random error (noise = true)."""

    noise: bool = Field(True, description="false: perfect dead reckoning of the wheel motion.")
    scale_error: float = Field(0.01, description="Systematic distance scale error (0.01 = 1%).")
    heading_bias_deg_per_m: float = Field(
        0.5, description="Systematic heading drift per metre travelled, deg/m."
    )
    sigma_distance: float = Field(
        0.01, ge=0.0, description="Random distance error, m per sqrt(m) travelled."
    )
    sigma_heading_deg: float = Field(
        1.0, ge=0.0, description="Random heading error, deg per sqrt(rad) turned."
    )
    sigma_heading_per_m_deg: float = Field(
        0.5, ge=0.0, description="Random heading error, deg per sqrt(m) travelled."
    )


class SimSpec(_Spec):
    """Loop rates and end conditions."""

    physics_hz: float = Field(100.0, ge=10.0, le=10000.0,
                              description="Physics steps per second, Hz (10 to 10000).")
    control_hz: float = Field(10.0, ge=1.0, description="Sense-and-control rate, Hz (>= 1).")
    time_limit: PositiveM = Field(120.0, description="Run ends after this simulated time, s.")
    stuck_time: PositiveM = Field(
        15.0, description="Run ends as stuck if the robot moved < 5 cm in this long, s."
    )


    @model_validator(mode="after")
    def _rates(self) -> SimSpec:
        ratio = self.physics_hz / self.control_hz
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f"physics_hz / control_hz must be a whole number >= 1 (each "
                             f"control tick holds whole physics steps); got {ratio:.4g}")
        return self

class CircleSpec(_Spec):
    """A disc obstacle."""

    center: Vec2 = Field(description="Centre, world frame, m.")
    radius: PositiveM = Field(description="Radius, m.")


class ObstacleSpec(_Spec):
    """A static obstacle: exactly one of ``polygon`` or ``circle``."""

    polygon: list[Vec2] | None = Field(
        None, description="Vertices [[x, y], ...], m; simple, convex or concave."
    )
    circle: CircleSpec | None = Field(
        None, description="A disc: { center = [x, y], radius = r }, m."
    )

    @model_validator(mode="after")
    def _one_shape(self) -> ObstacleSpec:
        if (self.polygon is None) == (self.circle is None):
            raise ValueError("give exactly one of 'polygon' or 'circle'")
        return self


class BoundsSpec(_Spec):
    """Optional walls around the world (four static segments)."""

    min: Vec2 = Field(description="Lower-left corner, m.")
    max: Vec2 = Field(description="Upper-right corner, m.")


class WorldSpec(_Spec):
    """A whole world file."""

    name: str = Field(min_length=1, description="Short name of the world.")
    description: str = Field("", description="Free text.")
    robot: RobotSpec = Field(description="Start, goal and the Nomad 200 body (required).")
    controller: ControllerSpec = Field(ControllerSpec(), description="The paper's controller.")
    sonar: SonarSpec = Field(SonarSpec(), description="The 16-transducer sonar ring.")
    odometry: OdometrySpec = Field(OdometrySpec(), description="Dead-reckoning errors.")
    sim: SimSpec = Field(SimSpec(), description="Loop rates and end conditions.")
    bounds: BoundsSpec | None = Field(None, description="Walls around the world (optional).")
    obstacle: list[ObstacleSpec] = Field(default_factory=list, description="Static obstacles.")


# --------------------------------------------------------------------------- errors


@dataclass(frozen=True)
class Problem:
    """One thing wrong (or, with ``severity="warning"``, suspicious) in a world file."""

    path: str  # key path, e.g. "obstacle.2.polygon"
    message: str
    line: int | None = None
    severity: Literal["error", "warning"] = "error"

    def format(self, file: str) -> str:
        """``FILE:LINE: key.path: message`` (``warning: message`` for a warning)."""
        where = f"{file}:{self.line}" if self.line else file
        tag = "warning: " if self.severity == "warning" else ""
        return f"{where}: {self.path or '(top)'}: {tag}{self.message}"


class WorldFileError(Exception):
    """A world file that cannot be used; ``problems`` lists every reason."""

    def __init__(self, file: str, problems: list[Problem]):
        self.file = file
        self.problems = problems
        super().__init__("\n".join(p.format(file) for p in problems))


def _model_at(path: tuple[Any, ...]) -> type[BaseModel] | None:
    model: type[BaseModel] | None = WorldSpec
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


def _pydantic_problems(err: ValidationError) -> list[Problem]:
    out = []
    for e in err.errors():
        loc = tuple(e["loc"])
        path = key_path(loc)
        if e["type"] == "extra_forbidden":
            parent = _model_at(loc[:-1])
            names = list(parent.model_fields) if parent else []
            close = difflib.get_close_matches(str(loc[-1]), names, n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            allowed = f" (allowed: {', '.join(names)})" if names else ""
            out.append(Problem(path, f"unknown key{hint}{allowed}"))
        elif e["type"] == "missing":
            out.append(Problem(path, "required key is missing"))
        elif e["type"] == "finite_number":
            out.append(Problem(path, "must be a finite number (no nan or inf)"))
        elif e["type"] == "list_type" and loc == ("obstacle",):
            out.append(Problem(path, "must be an array of tables: write [[obstacle]] "
                               "(double brackets), once per obstacle"))
        else:
            msg = e["msg"].removeprefix("Value error, ")
            got = repr(e.get("input"))
            got = got if len(got) <= 80 else got[:77] + "..."
            out.append(Problem(path, f"{msg} (got {got})"))
    return out


# --------------------------------------------------------------------------- geometry checks


def geometry_problems(spec: WorldSpec) -> list[Problem]:
    """Checks pydantic cannot express: simple polygons, clear start and goal (placement is
    checked against the obstacles whose outlines are good)."""
    out = polygon_problems(
        [(i, ob.polygon) for i, ob in enumerate(spec.obstacle) if ob.polygon is not None]
    )
    bad = {int(p.path.split(".")[1]) for p in out}
    good = [(i, ob) for i, ob in enumerate(spec.obstacle) if i not in bad]
    return out + _placement(spec.robot, good, spec.bounds)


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
            isinstance(v, list) and len(v) == 2
            and all(isinstance(c, int | float) and math.isfinite(c) for c in v)
            for v in poly
        ):
            out.append((i, [(float(v[0]), float(v[1])) for v in poly]))
    return out


def polygon_problems(polys: list[tuple[int, list[Vec2]]]) -> list[Problem]:
    """At least 3 vertices, non-zero area, a simple outline."""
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
        elif abs(geometry.signed_area(poly)) < 1e-9:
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
    for key in ("start", "goal"):
        p = getattr(robot, key)
        for i, ob in obstacles:
            d = obstacle_signed_distance(p, ob)
            if d < r:
                where = "inside" if d < 0 else f"{d:.3f} m from"
                out.append(
                    Problem(f"robot.{key}", f"{where} obstacle.{i}; the robot centre needs at "
                            f"least the robot radius {r} m of free space")
                )
        b = bounds
        if b is not None and not (
            b.min[0] + r <= p[0] <= b.max[0] - r and b.min[1] + r <= p[1] <= b.max[1] - r
        ):
            out.append(Problem(f"robot.{key}", "outside the bounds walls (or within the radius)"))
    if math.dist(robot.start, robot.goal) <= robot.goal_tolerance:
        out.append(Problem("robot.goal", "start and goal coincide (within goal_tolerance)"))
    if bounds is not None and not (
        bounds.min[0] < bounds.max[0] and bounds.min[1] < bounds.max[1]
    ):
        out.append(Problem("bounds", "min must be below and left of max"))
    return out


def obstacle_signed_distance(p: geometry.Point, ob: ObstacleSpec) -> float:
    """Distance in m from p to the obstacle's outline, negative inside."""
    if ob.circle is not None:
        return geometry.circle_signed_distance(p, ob.circle.center, ob.circle.radius)
    assert ob.polygon is not None
    return geometry.polygon_signed_distance(p, ob.polygon)


# --------------------------------------------------------------------------- loading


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
    """Validate a parsed world; raise :class:`WorldFileError` with every problem found."""
    try:
        spec = WorldSpec.model_validate(data)
    except ValidationError as e:
        problems = (
            _pydantic_problems(e) + polygon_problems(raw_polygons(data)) + _partial_problems(data)
        )
        raise WorldFileError(file, sorted(problems, key=lambda p: p.path)) from None
    problems = geometry_problems(spec)
    if problems:
        raise WorldFileError(file, problems)
    return spec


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
    and a bare word that is no TOML value is taken as a string."""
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
    return key, value


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a world file (for editors: completion and typo flags)."""
    schema = WorldSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "nomad_pymunk world file"
    return schema


def to_toml(spec: WorldSpec) -> str:
    """Write a WorldSpec back as TOML (only what differs from the defaults, plus the
    required keys), so that ``load(to_toml(s)) == s``."""
    data = spec.model_dump(exclude_defaults=True, mode="json")
    data.setdefault("robot", {})
    data["robot"]["start"] = list(spec.robot.start)
    data["robot"]["goal"] = list(spec.robot.goal)
    lines = [f"name = {_toml_value(spec.name)}"]
    if spec.description:
        lines.append(f"description = {_toml_value(spec.description)}")
    for section in ("robot", "controller", "sonar", "odometry", "sim", "bounds"):
        if section in data and data[section]:
            lines.append(f"\n[{section}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in data[section].items()]
    for ob in data.get("obstacle", []):
        lines.append("\n[[obstacle]]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in ob.items() if v is not None]
    return "\n".join(lines) + "\n"


_ESCAPES = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r", "\b": "\\b",
            "\f": "\\f", "\x7f": "\\u007F"}
_ESCAPES.update({chr(c): f"\\u{c:04X}" for c in range(0x20) if chr(c) not in _ESCAPES})


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + "".join(_ESCAPES.get(c, c) for c in v) + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} as TOML")
