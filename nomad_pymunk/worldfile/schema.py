"""The world-file schema: one pydantic model per TOML section, :class:`WorldSpec` whole.

SI units, angles in degrees, unknown keys are errors. Every section but ``[robot]`` and the
top-level ``name`` may be left out; the defaults are the Nomad 200 and the paper's
controller. Field descriptions are what ``nomad-sim schema`` and ``nomad-sim new`` print.
"""

from __future__ import annotations

import numbers
from typing import Annotated, Any, ClassVar, Literal, TypeVar

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    StrictBool,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from ..strictmodel import StrictNumbers

#: World coordinates, m: bounded so that every distance stays finite in float arithmetic
#: (pymunk's clearance overflows beyond about 1e154 m); 1000 km is room enough.
Coord = Annotated[float, Field(ge=-1e6, le=1e6)]


def _numbers(v: Any) -> bool:
    """Whether ``v`` is a list or tuple of numbers only (ints or floats; not a bool, not a
    string such as "1.5", which pydantic's lax mode converts)."""
    return isinstance(v, list | tuple) and all(
        isinstance(c, numbers.Real) and not isinstance(c, bool) for c in v)


def is_point(v: Any) -> bool:
    """Whether ``v`` has a point's shape: exactly two numbers (:func:`_numbers`)."""
    return _numbers(v) and len(v) == 2


def _as_list(v: Any) -> Any:
    """A numpy array (a Python caller's point or points) as nested lists, else ``v``."""
    return v.tolist() if isinstance(v, np.ndarray) else v


def _point(v: Any) -> Any:
    """Every point-valued key's shape check, before pydantic's own: a point with one
    coordinate read ``robot.goal.1: required key is missing`` (pydantic's per-item
    wording), three ``Tuple should have at most 2 items``, and ``[true, 1]`` or
    ``["0", "1"]`` were taken as numbers. One error for the whole point instead, formatted
    by :func:`.checks._pydantic_problems`. Range and finiteness stay per coordinate
    (``robot.goal.0: must be a finite number``)."""
    v = _as_list(v)
    if not is_point(v):
        raise PydanticCustomError("point", "a point needs two numbers [x, y] in m")
    return v


def _points(v: Any) -> Any:
    """A list of points written as a flat list of numbers (``polygon = [0, 0, 1, 0, 1,
    1]``, ``waypoints = [2.0, 3.0]``): one error for the list, not one per number."""
    v = _as_list(v)
    if v and _numbers(v):
        raise PydanticCustomError("points", "a list of points [[x, y], ...] in m is needed")
    return v


#: A point, m: every point-valued key (start, goal, waypoints, bounds, polygon vertices,
#: circle centres) is one, so that a wrong shape reads the same everywhere.
Vec2 = Annotated[tuple[Coord, Coord], BeforeValidator(_point)]
#: A list of points (polygon vertices, waypoints).
Vec2List = Annotated[list[Vec2], BeforeValidator(_points)]
_M = TypeVar("_M", bound=BaseModel)
PositiveM = Annotated[float, Field(gt=0.0)]


class _Spec(StrictNumbers):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RobotSpec(_Spec):
    """The Nomad 200: start, goal and the body's limits (defaults from Player's driver)."""

    start: Vec2 = Field(description="Robot centre at t=0, world frame, m.")
    heading_deg: float = Field(0.0, description="Initial heading, deg, counter-clockwise from +x.")
    goal: Vec2 = Field(description="Goal point for the robot centre, world frame, m.")
    goal_tolerance: PositiveM = Field(0.1, description="Goal reached within this distance, m.")
    arrival_tolerance: PositiveM = Field(
        0.5, description="`arrived` needs the TRUE final position this close to the goal, m "
        "(the robot itself stops at goal_tolerance of its own estimate)."
    )
    waypoints: Vec2List = Field(
        default_factory=list, description="Optional intermediate goals [[x, y], ...], world "
        "frame, m, visited in order before the goal (for worlds without a map)."
    )
    radius: PositiveM = Field(0.225, description="Body and sonar-turret radius, m.")
    mass: PositiveM = Field(60.0, description="Body mass, kg.")
    max_speed: PositiveM = Field(0.508, description="Translational speed limit, m/s.")
    max_accel: PositiveM = Field(0.762, description="Translational acceleration limit, m/s^2.")
    max_steer_rate_deg: PositiveM = Field(45.0, description="Steering-rate limit, deg/s.")
    max_steer_accel_deg: PositiveM = Field(30.0, description="Steering acceleration, deg/s^2.")
    traction: PositiveM = Field(
        300.0, description="Largest force the wheels transmit before slipping, N (mu*m*g)."
    )


class NavigationSpec(_Spec):
    """[controller.navigation]: the building navigator (routes on the known map, doorways,
    recovery), in force when a world has mapped obstacles or waypoints."""

    route_margin: float = Field(0.1, ge=0.0, description="Route inflation beyond the robot "
                                "radius, m.")
    route_resolution: PositiveM = Field(0.05, le=0.5, description="Route grid cell, m.")
    route_clearance_weight: float = Field(
        1.0, ge=0.0, description="The route's cost per metre is 1 + this x ((C - d) / (C - "
        "r_i))^2 at a distance d from the map below C = max(C_s, d_OA) (r_i: the radius + "
        "route_margin); 0: the shortest route for the inflated disc."
    )
    pass_radius: PositiveM = Field(0.5, description="The next leg begins this near a "
                                   "waypoint, m.")
    passage_speed: PositiveM = Field(0.2, description="Speed on a passage (door) leg, m/s.")
    min_margin: float = Field(0.1, ge=0.0, description="The C_s in force is never below the "
                              "robot radius + this, m.")
    passage_slack: float = Field(0.05, ge=0.0, description="C_s in a passage = half its width "
                                 "- this, m.")
    passage_lead: float = Field(0.6, ge=0.0, description="A passage leg starts and ends this "
                                "before and after the narrow span, m.")
    passage_guard_margin: float = Field(0.02, ge=0.0, description="The speed guard's strip "
                                        "beyond the radius in a passage, m.")
    unmapped_tolerance: PositiveM = Field(0.2, description="An echo this far from the map is "
                                          "unmapped, m.")
    block_interval: PositiveM = Field(1.0, description="Blocked-leg check period, s.")
    block_lookahead: PositiveM = Field(3.0, description="Route length checked ahead for "
                                       "blocking echoes, m.")
    leg_map_range: PositiveM = Field(1.5, description="The legs' planner maps sonar readings "
                                     "up to this range only (or controller.map_range if "
                                     "shorter), m: a gap between furniture heard from farther "
                                     "is filled by echoes across the cone.")
    passage_refresh: bool = Field(False, description="The first recovery (stalled, looping, "
                                  "no progress): re-judge the remaining route's passages (a "
                                  "lower C_s, the passage speed) with the furniture heard "
                                  "since it was planned; a gap between furniture, or "
                                  "furniture and a wall, narrower than 2 C_s is then driven "
                                  "as a doorway.")
    stall_time: PositiveM = Field(6.0, description="No net progress this long: a stall "
                                  "(judged on the pose estimate), s.")
    stall_distance: PositiveM = Field(0.15, description="Stall: moved less than this, m.")
    loop_time: PositiveM = Field(8.0, description="Loop window of the navigator's own "
                                 "recovery (shorter than sim.loop_time), s.")
    loop_radius: PositiveM = Field(0.5, description="Loop: back within this, m.")
    loop_travel: PositiveM = Field(1.0, description="Loop: at least this driven, m.")
    escape_time: PositiveM = Field(15.0, description="Longest wall-following escape, s.")
    escape_stall: float = Field(3.0, ge=0.0, description="A wall-following escape that has "
                                "not moved stall_distance for this long ends, s (0: never).")
    max_recoveries: int = Field(8, ge=0, le=100, description=(
        "Recoveries before giving up; the ladder (other side, re-route, wall-following "
        "right, then left) repeats."))
    progress_reset: PositiveM = Field(1.0, description="Route shrunk this much since the last "
                                      "recovery: the recovery count resets, m.")
    lag_restart: PositiveM = Field(0.8, description="Reference point this far ahead (rho) for "
                                   "lag_time: the leg restarts, m.")
    lag_time: PositiveM = Field(1.0, description="See lag_restart, s.")
    lag_interval: PositiveM = Field(3.0, description="Shortest time between two restarts, s.")
    keep_slack: float = Field(
        0.02, description="The C_s guard: the speed is capped so that no straight drive "
        "brings the robot centre nearer than the C_s in force less this to any echo (each "
        "reading anywhere on its cone's arc), m; negative: off."
    )
    keep_floor: float = Field(
        0.045, ge=0.0, description="The C_s guard: an echo already within C_s in force less "
        "keep_slack is approached at most keep_rate x the depth left to C_s in force less "
        "this, so the robot slides along it but goes no deeper, m."
    )
    keep_rate: PositiveM = Field(2.0, description="See keep_floor, 1/s.")
    keep_memory: float = Field(
        0.5, ge=0.0, description="The C_s guard also keeps the echoes of the last this many "
        "seconds (a reading lost to a dropout or a grazing face still counts), s."
    )
    carry_turn_deg: float = Field(
        20.0, le=180.0, description="A leg begun where the route turns by at most this starts "
        "its reference point as far ahead as the passed leg's was (else at the robot, where "
        "eq. (15) gives v = 0), deg; negative: never."
    )
    steer_brake: float = Field(
        0.8, ge=0.0, le=1.0, description="While tracking leads (s(d) < 0.5) the turn toward "
        "the reference point is capped at sqrt(2 a |e_phi|), a = this x the body's steering "
        "acceleration, so that the steering can stop by that heading; 0: off."
    )


class ControllerSpec(_Spec):
    """The paper's parameters (eq. numbers from Egerstedt & Hu). The paper prints none of
    the values; the defaults are the ones tuned on this model (see README)."""

    kind: str = Field(
        "fused", description="Controller: a built-in name (fused, switching, oa-only, "
        "pf-only, go-to-goal, vfh+, potential-field, bug2; `nomad-sim controllers` lists "
        "them), an installed entry point of the group nomad_pymunk.controllers, or an import "
        "path package.module:Class.",
        examples=["fused", "switching", "go-to-goal", "vfh+", "mypkg.module:MyController"],
    )
    params: dict[str, Any] = Field(
        default_factory=dict, description="[controller.params]: the parameters of a custom "
        "or baseline controller, validated by its own Params model when it has one."
    )
    navigation: NavigationSpec = Field(NavigationSpec(), description="The building "
                                       "navigator's parameters.")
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
    # The planner's and the echo map's remaining settings (control/planner.py, echomap.py):
    # they were constants, so that summary.params now names everything in force.
    plan_lateral: PositiveM = Field(
        4.0, description="Planner: echoes farther than this from the start-to-goal line are "
        "left out of a plan, m."
    )
    plan_max_obstacles: int = Field(
        4, ge=1, description="Planner: at most this many obstacles (echo clusters) are passed "
        "in one plan, a side each; every combination of sides is searched (at most "
        "2^(this - 1) per side of the first, branch and bound)."
    )
    plan_feasible_fraction: float = Field(
        0.5, ge=0.0, description="Planner: a candidate path nearer than this fraction of C_s to "
        "an echo is infeasible (a feasible side wins over an infeasible one whatever the cost)."
    )
    plan_skip: float = Field(
        0.3, ge=0.0, description="Planner: the first metres of a candidate path are not scored "
        "for clearance (the robot is on them), and no plan is made within twice this of the "
        "goal, m."
    )
    plan_samples: int = Field(
        80, ge=2, description="Planner: samples of a candidate path for its clearance checks."
    )
    plan_tie: float = Field(
        0.15, ge=0.0, description="Planner (a departure): two sides of the same class whose "
        "costs differ by at most this fraction of the larger are a near-tie: the side being "
        "driven is kept and the choice stays tentative (0: no near-ties)."
    )
    replan_min_interval: float = Field(
        0.5, ge=0.0, description="Planner: at most one plan per this long; a tentative choice "
        "is re-evaluated this often, s."
    )
    replan_eval_interval: float = Field(
        1.0, ge=0.0, description="Planner: after new echoes the other side is re-evaluated at "
        "most this often, s."
    )
    echo_vague_ratio: float = Field(
        0.5, ge=0.0, description="Echo map (a departure): an echo this many times better "
        "localised (lateral uncertainty) deletes the vague cells whose cone it lies in, and a "
        "vague reading it explains is not mapped (0: off)."
    )
    echo_cell: PositiveM = Field(
        0.1, description="Echo map: grid cell size; one echo point per cell, m."
    )
    echo_capacity: int = Field(
        4000, ge=16, description="Echo map: at most this many cells; when full, the quarter "
        "farthest from the robot is dropped."
    )
    echo_replace_cone_deg: float = Field(
        15.0, gt=0.0, le=90.0, description="Echo map: half-angle of the cone in which a "
        "well-localised echo replaces or explains a vague one, deg (the beam's half-angle)."
    )
    echo_same_abs: float = Field(
        0.03, ge=0.0, description="Echo placement: two overlapping beams read the same echo "
        "when their ranges differ by at most this plus echo_same_rel times the range, m."
    )
    echo_same_rel: float = Field(
        0.02, ge=0.0, description="Echo placement: the range-proportional part of that "
        "tolerance (0.02 = 2% of the range)."
    )
    echo_face_margin: float = Field(
        0.02, ge=0.0, description="Echo placement: two beams that read the same echo are "
        "taken for a flat face (the nearer one's echo at the face's foot) when the farther "
        "reads longer than one point in their overlap would by more than this, m, plus the "
        "sonar's noise (3 sigma and its resolution): 0.02 m covers round poles up to 0.2 m "
        "across 0.8-3.2 m (measured at most 0.017 m). Large values turn it off."
    )
    echo_hedge_step: float = Field(
        0.15, ge=0.0, description="Echo placement: when two beams' same reading may be a "
        "point or a flat face, the nearer beam's cone also gets face hypotheses (points the "
        "planner plans around, never echoes that trigger a replan) this far apart along the "
        "arc from the farthest foot the readings allow to the overlap, m; 0 turns it off."
    )
    echo_hedge_memory: float = Field(
        0.5, ge=0.0, description="Planner: the first plan goes round the face hypotheses of "
        "the scans less than this old, s (a pair of beams reads the same in one scan and not "
        "in the next); 0: this scan's only."
    )
    echo_edge_ratio: float = Field(
        0.15, ge=0.0, le=1.0, description="Echo placement: a beam whose two neighbours both "
        "read shorter gets a guess at its cone's edge toward each neighbour whose reading is "
        "within this fraction of its own (that surface may run on to it there), else one on "
        "its axis; 0: always on the axis."
    )
    carve_tol_abs: float = Field(
        0.05, ge=0.0, description="Echo map: a cell in a fresh beam's cone nearer than its "
        "reading by more than this plus carve_tol_rel times the reach is deleted, m."
    )
    carve_tol_rel: float = Field(
        0.03, ge=0.0, description="Echo map: the range-proportional part of that margin "
        "(0.03 = 3%)."
    )


    @field_validator("kind")
    @classmethod
    def _known_kind(cls, kind: str) -> str:
        from ..control import registry

        problem = registry.check_kind(kind)
        if problem is not None:
            raise ValueError(problem)
        return kind


class SonarSpec(_Spec):
    """16 Polaroid 6500 transducers; each beam a cone sampled by thick sub-rays."""

    noise: bool = Field(True, description="false: exact nearest echo in the cone, no randomness.")
    count: int = Field(16, ge=1, le=64, description="Number of transducers, evenly spaced.")
    fov_deg: PositiveM = Field(30.0, le=180.0, description="Full cone angle of one beam, deg "
                               "(a cone wider than a half plane is no sonar beam).")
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

    @model_validator(mode="after")
    def _ranges(self) -> SonarSpec:
        if self.min_range >= self.max_range:
            raise ValueError(f"min_range {self.min_range} m must be below max_range "
                             f"{self.max_range} m (the blanking range is where readings "
                             "start)")
        return self


class OdometrySpec(_Spec):
    """Dead reckoning from the encoders: systematic plus random error (noise = true).

    ``profile`` names a set of error terms measured with UMBmark (Borenstein and Feng, IEEE
    Trans. Robotics and Automation 12(6), 1996: a 4 x 4 m square driven 5 times each way,
    E_max,syst the larger distance of the two clusters' centres of gravity from the start):
    ``uncalibrated`` and ``calibrated`` reproduce the TRC LabMate's E_max,syst before and
    after calibration (about 317 mm and 21 mm; ``python tools/umbmark.py --profile NAME``
    measures it), ``custom`` (the default) leaves every key at its own default. A key given
    explicitly beside a profile overrides the profile's value. The defaults are an
    uncalibrated-class robot (402 mm systematic; 340-490 mm measured over 8 sets of 5 + 5
    runs) with a random spread about six times the LabMate's.
    """

    #: Values a profile sets for the keys not given explicitly. The heading bias carries
    #: E_max,syst (about 2 sqrt(2) b L^2 for L = 4 m, so 0.4 deg/m -> 320 mm, 0.02 deg/m ->
    #: 20 mm); the random terms are the defaults / 10, a per-run spread of about 20 mm, near
    #: the LabMate's (about 25 mm): under the defaults' spread (about 150-190 mm) the
    #: centre-of-gravity noise alone exceeds 21 mm. scale_error is left alone: a closed square
    #: is blind to it.
    PROFILES: ClassVar[dict[str, dict[str, float]]] = {
        "uncalibrated": {"heading_bias_deg_per_m": 0.4, "sigma_distance": 0.001,
                         "sigma_heading_deg": 0.1, "sigma_heading_per_m_deg": 0.05},
        "calibrated": {"heading_bias_deg_per_m": 0.02, "sigma_distance": 0.001,
                       "sigma_heading_deg": 0.1, "sigma_heading_per_m_deg": 0.05},
    }

    profile: Literal["custom", "uncalibrated", "calibrated"] = Field(
        "custom", description="Named error terms from UMBmark: uncalibrated (E_max,syst about "
        "317 mm), calibrated (about 21 mm), or custom (every key at its own default). Keys "
        "given explicitly override the profile."
    )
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

    @model_validator(mode="before")
    @classmethod
    def _profile(cls, data: Any) -> Any:
        """Fill the keys a named profile sets and the table leaves out."""
        if isinstance(data, dict) and data.get("profile") in cls.PROFILES:
            return {**cls.PROFILES[data["profile"]], **data}
        return data


class SimSpec(_Spec):
    """Loop rates and end conditions."""

    physics_hz: float = Field(100.0, ge=10.0, le=10000.0,
                              description="Physics steps per second, Hz (10 to 10000).")
    control_hz: float = Field(10.0, ge=1.0, description="Sense-and-control rate, Hz (>= 1).")
    time_limit: PositiveM = Field(120.0, description="Run ends after this simulated time, s.")
    stuck_time: PositiveM = Field(
        15.0, description="Run ends `stuck` if the robot moved less than stuck_distance in this "
        "long, s (judged on the true position: the harness, not the controller)."
    )
    stuck_distance: PositiveM = Field(
        0.05, description="Stuck: net displacement over stuck_time below this, m."
    )
    loop_time: PositiveM = Field(
        30.0, description="Run ends `looping` if over this long the robot drove at least "
        "loop_travel but ended within loop_radius of where it was, s."
    )
    loop_radius: PositiveM = Field(0.5, description="Looping: back within this of where it "
                                   "was loop_time ago, m.")
    loop_travel: PositiveM = Field(1.0, description="Looping: at least this driven (path "
                                   "length) over loop_time, m; less is `stuck`.")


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

    polygon: Vec2List | None = Field(
        None, description="Vertices [[x, y], ...], m; simple, convex or concave."
    )
    circle: CircleSpec | None = Field(
        None, description="A disc: { center = [x, y], radius = r }, m."
    )
    mapped: StrictBool = Field(
        False, description="true: part of the robot's prior map (a wall of the floor plan, "
        "known to the localisation and the route planner); false (default): unknown, found by "
        "the sonar only, as the paper's obstacles."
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
    mapped: StrictBool = Field(
        False, description="true: the walls are part of the robot's prior map (a room whose "
        "walls the robot knows). They are also known whenever any obstacle is mapped."
    )


class MapSpec(_Spec):
    """A ROS map_server map (YAML + PGM/PNG) whose occupied cells become mapped obstacles."""

    file: str = Field(min_length=1, description="The map's YAML, relative to the world file.")
    tolerance: PositiveM = Field(0.03, description="Outline simplification tolerance, m.")
    unknown_occupied: StrictBool = Field(True, description="Unknown cells count as occupied.")
    fill_unreachable: StrictBool = Field(
        True, description="Free space not reachable from robot.start is filled as occupied."
    )


class LocalizationSpec(_Spec):
    """Where the controller's pose comes from: dead reckoning, or Monte Carlo localisation
    on the mapped obstacles from the sonar ranges and the odometry increments."""

    kind: Literal["odometry", "mcl"] | None = Field(
        None, description="odometry | mcl; default: mcl when any obstacle is mapped, else "
        "odometry (the paper's worlds)."
    )
    particles: int = Field(1000, ge=500, le=2000, description="MCL particles (500 to 2000).")
    start_sigma_xy: float = Field(
        0.05, ge=0.0, le=5.0, description="Start position uncertainty (1 sigma), m."
    )
    start_sigma_theta_deg: float = Field(
        3.0, ge=0.0, le=180.0, description="Start heading uncertainty (1 sigma), deg."
    )
    resolution: PositiveM = Field(0.05, le=0.5, description="Likelihood-field cell, m.")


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
    map: MapSpec | None = Field(None, description="A floor-plan map loaded as mapped "
                                "obstacles (optional).")
    localization: LocalizationSpec = Field(LocalizationSpec(), description="Pose estimation.")
    obstacle: list[ObstacleSpec] = Field(default_factory=list, description="Static obstacles.")

    @property
    def localization_kind(self) -> str:
        """The localisation in force: the explicit kind, else mcl iff anything is mapped."""
        if self.localization.kind is not None:
            return self.localization.kind
        return "mcl" if self.has_map else "odometry"

    @property
    def has_map(self) -> bool:
        """Whether the robot is given a prior map: a mapped obstacle, or mapped bounds."""
        return (self.bounds is not None and self.bounds.mapped) or any(
            ob.mapped for ob in self.obstacle)

    @property
    def map_obstacle_count(self) -> int:
        """How many of the last obstacles came from ``[map] file`` (not from the file's own
        ``[[obstacle]]`` tables); the writer and the run summary leave them out."""
        return self._from_map

    _from_map: int = PrivateAttr(0)

    @model_validator(mode="after")
    def _mcl_needs_a_map(self) -> WorldSpec:
        if self.localization.kind == "mcl" and not self.has_map:
            raise ValueError("localization.kind = 'mcl' needs a map (a [map] file, obstacles "
                             "with mapped = true, or bounds.mapped = true); use 'odometry' "
                             "otherwise")
        return self


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a world file (for editors: completion and typo flags)."""
    schema = WorldSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "nomad_pymunk world file"
    return schema
