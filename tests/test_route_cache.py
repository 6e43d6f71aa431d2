"""The route maps kept per process (``route._BUILT``): a sweep worker's next run of the same
floor plan reuses the built grid, field and graph. A kept map gives the same plans and the
same run, bit for bit, as a fresh build; nothing a run does reaches the next one (the kept
arrays are read-only, a plan around blocked regions copies the weights); another floor
plan or another parameter is another map."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from helpers import tick_trace

from nomad_pymunk.control import route
from nomad_pymunk.control.route import RouteMap

ROOMS = ((-5.0, -4.0), (5.0, 4.0))
WALL = [[(-5.0, -0.05), (-0.4, -0.05), (-0.4, 0.05), (-5.0, 0.05)],
        [(0.4, -0.05), (5.0, -0.05), (5.0, 0.05), (0.4, 0.05)]]  # a 0.8 m door at x = 0


@pytest.fixture(autouse=True)
def _fresh_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(route, "_BUILT", type(route._BUILT)())


def _digest(m: RouteMap, blocked: list[shapely.Geometry] = ()) -> str:
    r = m.plan((-2.0, -2.0), (2.0, 2.5), blocked)
    pts = np.random.default_rng(0).uniform(-6.0, 6.0, (2000, 2))
    return repr((r, m.narrow_spans(r.waypoints, 1.0), m.clearance_at(pts).tobytes(),
                 m.sdf.tobytes(), m._graph.data.tobytes()))


def test_a_kept_map_plans_as_a_fresh_one() -> None:
    fresh = _digest(RouteMap(WALL, ROOMS))
    again = RouteMap(WALL, ROOMS)
    assert len(route._BUILT) == 1 and again.sdf is RouteMap(WALL, ROOMS).sdf  # kept
    assert _digest(again) == fresh
    route._BUILT.clear()
    assert _digest(RouteMap(WALL, ROOMS)) == fresh


def test_another_plan_or_parameter_is_another_map() -> None:
    a = RouteMap(WALL, ROOMS)
    moved = [[(x + 0.5, y) for x, y in p] for p in WALL]  # the door half a metre on
    assert RouteMap(moved, ROOMS).sdf is not a.sdf
    assert RouteMap(WALL, ROOMS, margin=0.15).free is not a.free
    assert RouteMap(WALL, ((-5.0, -4.0), (5.0, 4.5))).sdf is not a.sdf
    assert RouteMap(WALL, ROOMS, resolution=0.1).sdf.shape != a.sdf.shape
    assert len(route._BUILT) == route._BUILT_KEPT  # and only the last few are kept


def test_a_run_cannot_change_the_kept_map() -> None:
    m = RouteMap(WALL, ROOMS)
    before = _digest(RouteMap(WALL, ROOMS))
    box = shapely.box(-1.3, -1.3, -0.9, -0.9)  # on the way to the door: a detour
    detour = m.plan((-2.0, -2.0), (2.0, 2.5), [box])
    assert detour != m.plan((-2.0, -2.0), (2.0, 2.5))
    for name in ("sdf", "free", "cell_cost", "occupied"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(m, name)[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        m._graph.data[0] = 0.0
    m.sdf = np.zeros_like(m.sdf)  # an attribute of this map only
    assert _digest(RouteMap(WALL, ROOMS)) == before


def test_a_mapped_run_after_others_is_the_same_as_alone() -> None:
    """Office seed 3 with a fresh cache, then after runs of other seeds, controllers and
    another floor plan in the same process: the same records and events, bit for bit."""
    from nomad_pymunk import worldfile
    from nomad_pymunk.sim import Simulation

    over = {"sim.time_limit": 15.0, "sonar.noise": True, "odometry.noise": True}
    office = worldfile.load(worldfile.resolve_world("office"), over)
    other = worldfile.load(worldfile.resolve_world("tb3-sandbox"), over)

    def run(spec: object, seed: int, controller: str) -> list[str]:
        return tick_trace(Simulation(spec, seed, controller))

    alone = run(office, 3, "fused")
    assert len(route._BUILT) == 1
    run(office, 4, "switching")
    run(other, 3, "fused")
    assert len(route._BUILT) == 2
    assert run(office, 3, "fused") == alone
