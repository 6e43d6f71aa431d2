"""The paper's claims on its scenarios (the shipped fig* worlds), noise off and on.

Each (world, controller, noise, seed) is run once and shared between the tests.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
import shapely

from nomad_pymunk.sim import Simulation
from nomad_pymunk.sim.odometry import drift_bound
from nomad_pymunk.worldfile import load, resolve_world

NOISY_SEEDS = (0, 1, 2)
CASES = [(False, 0)] + [(True, s) for s in NOISY_SEEDS]
C_S = 0.5


@cache
def run(world: str, controller: str = "fused", noise: bool = False, seed: int = 0) -> dict:
    """The summary, plus ``path``: the true (x, y) of every tick."""
    spec = load(resolve_world(world), {"sonar.noise": noise, "odometry.noise": noise})
    path: list[tuple[float, float]] = []
    s = Simulation(spec, seed, controller).run(on_record=lambda r, ev: path.append((r.x, r.y)))
    return {**s, "path": path, "spec": spec}


def y_passing(s: dict, x_ob: float) -> float:
    """The true path's y where it passes the obstacle's x (first crossing), m."""
    for (x0, y0), (x1, y1) in zip(s["path"], s["path"][1:], strict=False):
        if x0 <= x_ob <= x1:
            return y0 + (y1 - y0) * (x_ob - x0) / (x1 - x0) if x1 > x0 else y0
    raise AssertionError("the path never passed the obstacle")


def final_side(summary: dict) -> str | None:
    plans = summary["plans"]
    return plans[-1]["chosen"] if plans else None


@pytest.mark.parametrize("noise, seed", CASES)
@pytest.mark.parametrize("world", ["fig2a-above", "fig2b-below", "fig3-hidden-extent",
                                   "fig5-worst-case", "fig6-noisy", "point-obstacle", "box",
                                   "several"])
def test_fused_reaches_goal_keeping_the_safety_distance(world, noise, seed):
    s = run(world, "fused", noise, seed)
    assert s["reached_goal"], s["end_reason"]
    assert s["collisions"] == 0
    assert s["min_clearance_m"] >= C_S - 0.02
    # It stopped at its own idea of the goal; the truth is off by no more than the drift.
    spec = s["spec"]
    drift, _ = drift_bound(spec.odometry, s["odometry_distance_m"], s["odometry_turned_rad"])
    assert s["final_goal_error_true_m"] <= spec.robot.goal_tolerance + drift + 0.03


@pytest.mark.parametrize("noise, seed", CASES)
@pytest.mark.parametrize("world, side", [("fig2a-above", "above"), ("fig2b-below", "below")])
def test_fig2_picks_the_side_that_bends_less(world, side, noise, seed):
    s = run(world, "fused", noise, seed)
    assert final_side(s) == side
    last = s["plans"][-1]["costs"]
    other = "below" if side == "above" else "above"
    assert last[side] < last[other]
    # And the robot really went that way round the obstacle.
    (cx, cy) = s["spec"].obstacle[0].circle.center
    assert (y_passing(s, cx) > cy + C_S) if side == "above" else (y_passing(s, cx) < cy - C_S)


def fig3_replans(noise: bool, seed: int) -> list[dict]:
    """Run fig3 with the fused controller and return, for every replan, its reason and the
    echoes that can have triggered it: those the planner newly mapped since the plan before
    that lie within C_s - replan_tolerance of that plan's path, as rows (x, y, distance from
    the robot when heard; odometry frame, m), and each one's distance to the nearest echo
    of the map at that plan (how far it is from what that plan had seen, m). The planner's
    echo map is read only to score."""
    spec = load(resolve_world("fig3-hidden-extent"),
                {"sonar.noise": noise, "odometry.noise": noise})
    sim = Simulation(spec, seed, "fused")
    ctl = sim.controller
    reach = spec.controller.safety_distance - spec.controller.replan_tolerance
    since: list[np.ndarray] = []
    out: list[dict] = []
    path, known = None, np.zeros((0, 2))
    while sim.end_reason is None:
        pl = ctl.planner
        if pl is not None and "add" not in vars(pl.echo_map):
            add = pl.echo_map.add

            def recording(pts, rng, robot, sig=None, firm=None, add=add):
                new = add(pts, rng, robot, sig, firm)
                # each new point with its distance from the robot (m)
                since.append(np.column_stack([new, np.hypot(*(new - robot).T)]))
                return new

            pl.echo_map.add = recording
        obs = sim.observe()
        action = ctl.act(obs)
        sim.advance(obs, action)
        for ev in action.events:
            if ev["type"] not in ("plan", "replan"):
                continue
            if ev["type"] == "replan":
                new = np.vstack(since) if since else np.zeros((0, 3))
                trig = new[shapely.distance(path, shapely.points(new[:, :2])) < reach]
                seen = (shapely.distance(shapely.MultiPoint(known), shapely.points(trig[:, :2]))
                        if len(known) else np.full(len(trig), np.inf))
                out.append({"t": ev["t"], "reason": ev["reason"], "echoes": trig,
                            "unseen": seen})
            chosen = next(c for c in ev["candidates"] if c["side"] == ev["chosen"])
            path, known = shapely.LineString(chosen["points"]), ctl.planner.echo_map.points()
            since.clear()
    assert sim.end_reason == "goal"
    return out


@pytest.mark.parametrize("noise, seed", CASES)
def test_fig3_hidden_extent_is_replanned(noise, seed):
    """Fig. 3(b): "replanning is needed since the whole obstacle cannot be seen by the
    sonars". Every replan is for new echoes near the path (the planner's reason
    "new echoes ... m from the path", not "other side cheaper" or anything else), and the
    echoes that triggered it (new since the plan before, within C_s - replan_tolerance of
    its path) are all echoes of the box and include some of a part of it that plan had
    not seen (about a map cell, 0.09 m, from every echo it was made with: a cell's point is
    the mean of its echoes, so the points of two neighbouring 0.1 m cells can be a little
    nearer than 0.1 m).

    "Of the box": within half a cone (15 deg) of it at the echo's distance, plus 5 cm of
    range noise, the most a placement can be off (control/echomap.py); that is all a world
    with one obstacle lets us say. Measured on the code before issue 11's echo placement
    change: within 0.11 m of the box's outline, 0.10 to 0.86 m from the echoes already
    seen; with the head-on face put at its foot (noise off): three replans, each for echoes
    of the front face further down (y = -0.105, -0.204 m) or of its lower corner, 0.099 to
    0.149 m from the echoes already seen."""
    box = shapely.box(3.0, -0.25, 5.5, 0.9)
    replans = fig3_replans(noise, seed)
    assert replans
    for r in replans:
        assert r["reason"].startswith("new echoes"), r["reason"]
        trig = r["echoes"]
        assert len(trig), f"t={r['t']}: no new echo near the path"
        off_box = shapely.distance(box, shapely.points(trig[:, :2]))
        bound = trig[:, 2] * math.tan(math.radians(15.0)) + 0.05
        assert np.all(off_box <= bound), f"t={r['t']}: {trig.tolist()}"
        assert r["unseen"].max() >= 0.09, f"t={r['t']}: {r['unseen'].tolist()}"


# Switching / fused, measured (noise off, then noise on with seeds 0, 1, 2), on the code
# before and during issue 11's change to echo placement:
#   curvature cost: fig5 1.62 2.41 2.12 2.69; fig3 4.91 3.45 4.37 3.86, then 6.55 3.07 5.96
#                   2.65; fig6 3.99 3.67 1.66 1.90, then 3.72 1.00 3.46 1.00
#   time to goal:   fig5 1.024 1.127 1.066 1.232; fig3 1.132 1.124 1.147 1.190, then 1.160
#                   1.067 1.161 1.028; fig6 1.098 1.092 1.112 1.109, then 1.094 1.000 1.105
#                   1.000
# The 1.00s are runs in which the robot never came within d_OA (minimum clearance 1.003 and
# 1.008 m): there switching and fused are the same law and the runs are identical. Pinned
# with a margin: where the avoidance acted, switching bends at least this much more, and
# takes at least this much longer.
SWITCHING_COST = {"fig5-worst-case": (1.4, 1.0), "fig3-hidden-extent": (2.2, 1.0),
                  "fig6-noisy": (1.4, 1.05)}


@pytest.mark.parametrize("noise, seed", CASES)
@pytest.mark.parametrize("world", sorted(SWITCHING_COST))
def test_switching_is_curvier_and_slower_than_fused(world, noise, seed):
    curvier, slower = SWITCHING_COST[world]
    f, sw = run(world, "fused", noise, seed), run(world, "switching", noise, seed)
    assert sw["reached_goal"] and sw["collisions"] == 0
    d_oa = f["spec"].controller.activation_distance
    if min(f["min_clearance_m"], sw["min_clearance_m"]) >= d_oa:  # avoidance never acted
        assert sw["curvature_cost"] == pytest.approx(f["curvature_cost"], rel=0.01)
        assert sw["time_s"] == f["time_s"]
        return
    assert sw["curvature_cost"] >= curvier * f["curvature_cost"]
    assert sw["time_s"] >= slower * f["time_s"]


def test_switching_costs_more_curvature_on_average():
    worlds = ["fig5-worst-case", "fig3-hidden-extent", "fig6-noisy"]
    fused = [run(w, "fused", n, s)["curvature_cost"] for w in worlds for n, s in CASES]
    switching = [run(w, "switching", n, s)["curvature_cost"] for w in worlds for n, s in CASES]
    assert sum(switching) > 1.3 * sum(fused)


def test_pf_only_cuts_the_safety_region_in_the_worst_case():
    # Fig. 5: the path planned at the minimal detection distance runs through the safety
    # region; following it alone violates C_s, the fused avoidance keeps the robot out.
    pf, fused = run("fig5-worst-case", "pf-only"), run("fig5-worst-case", "fused")
    assert pf["min_clearance_m"] < C_S - 0.05
    assert fused["min_clearance_m"] >= C_S


@pytest.mark.parametrize("noise, seed", CASES)
def test_fig1_avoidance_alone_passes_the_point_obstacle(noise, seed):
    s = run("fig1-avoidance-only", "oa-only", noise, seed)
    assert s["controller"] == "oa-only" and s["plans"] == []
    assert s["reached_goal"] and s["collisions"] == 0
    # Avoidance alone holds no planned distance: it swerves and comes back.
    assert 0.25 < s["min_clearance_m"] < 1.0


def test_world_files_name_their_default_controller():
    assert load(resolve_world("fig1-avoidance-only")).controller.kind == "oa-only"
    assert load(resolve_world("fig5-worst-case")).controller.kind == "fused"
