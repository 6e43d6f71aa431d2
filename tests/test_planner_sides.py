"""Several obstacles at once (issue 13, item 2): a side per obstacle, the cheapest feasible
combination of sides, and no side change without a clear gain (control/planner.py)."""

from __future__ import annotations

import math

import numpy as np

from nomad_pymunk.control.planner import PlanParams, plan


def _blob(cx: float, cy: float, r: float = 0.15, n: int = 8) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


#: Three poles just above the line from (0, 0) to (8.5, 0). One side at a time (the greedy
#: rule before) passes the first below, then judges "below" of the second infeasible
#: because that spline runs into the third, not yet planned around, and takes "above":
#: cost 1.87 1/m, a weave between them. All three below costs 0.168.
ROW = [(3.73, 0.22), (5.03, 0.18), (6.95, 0.09)]


def test_the_cheapest_combination_of_sides_is_found():
    pts = np.vstack([_blob(x, y) for x, y in ROW])
    p = plan(pts, (0.0, 0.0), (8.5, 0.0), PlanParams())
    best = next(c for c in p.candidates if c.side == p.chosen)
    assert best.sides == ("below", "below", "below")
    assert best.feasible and best.cost < 0.2
    s = p.path.sample(400)
    for x, y in ROW:  # every pole kept at C_s from its centre, less the blob's size
        assert np.hypot(s[:, 0] - x, s[:, 1] - y).min() >= 0.5 - 0.02
    ev = best.as_event()
    assert ev["sides"] == ["below", "below", "below"] and "side_changes" not in ev


def test_a_single_obstacle_logs_no_sides():
    p = plan(_blob(3.0, 0.1), (0.0, 0.0), (6.0, 0.0), PlanParams())
    assert all("sides" not in c.as_event() for c in p.candidates)


def _driven_above_the_second() -> np.ndarray:
    """A path being driven (odometry frame, m) that passes the first pole below and the
    second and third above: y = -0.45 m up to x = 4.2, then 0.75 m from x = 4.6 on."""
    x = np.linspace(0.0, 8.5, 200)
    return np.column_stack([x, np.interp(x, [0.0, 3.7, 4.2, 4.6, 8.5],
                                         [0.0, -0.45, -0.45, 0.75, 0.0])])


def test_sides_being_driven_are_kept_unless_another_combination_is_clearly_cheaper():
    pts = np.vstack([_blob(x, y) for x, y in ROW])
    driven = _driven_above_the_second()
    # below-below-below costs 0.168, a tenth of below-above-above: a clear gain, taken,
    # and the plan says for how many obstacles the side changed
    p = plan(pts, (0.0, 0.0), (8.5, 0.0), PlanParams(), prefer="below", driven=driven)
    best = next(c for c in p.candidates if c.side == p.chosen)
    assert best.sides == ("below", "below", "below") and best.changes == 2
    assert best.as_event()["side_changes"] == 2
    # with a hysteresis larger than that gain the driven sides are kept
    p = plan(pts, (0.0, 0.0), (8.5, 0.0), PlanParams(tie=0.95), prefer="below", driven=driven)
    kept = next(c for c in p.candidates if c.side == "below")
    assert kept.sides[:2] == ("below", "above") and kept.changes == 0 and kept.feasible
