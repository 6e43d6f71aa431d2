"""Worst-case tuning of the avoidance weight C_OA (the paper's section 5).

The paper's argument: if there is a minimal distance at which an obstacle is detected, the
worst cases are those where it is detected exactly there, because then the planned path
runs longest through the safety region. Choose C_OA so that the fused controller keeps the
safety distance C_s in every worst case; it then keeps it when obstacles are seen earlier.

Here the worst case is the world ``fig5-worst-case`` (or any world whose first obstacle is
a circle): the robot cruises toward a pole its planner first maps at the minimal detection
distance ``detect`` (``controller.map_range = detect - turret radius``). :func:`plan_tuning`
sweeps the pole's lateral offset from the start-goal line and C_OA over a grid, through the
sweep machinery (:mod:`nomad_pymunk.sweep`: local processes or a Dask cluster, resumable),
and :func:`summarise` reports, per C_OA, the worst minimum clearance over the offsets (and
seeds), with the smallest C_OA that keeps ``min_clearance >= C_s`` in every worst case and,
among those, the one of lowest curvature cost.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import UsageError

TABLE = "tuning.csv"
SUMMARY = "tuning.json"
CENTER_KEY = "obstacle.0.circle.center"
C_OA_KEY = "controller.C_OA"


@dataclass(frozen=True)
class Row:
    """One C_OA over all its worst cases. Units: m, 1/m."""

    C_OA: float
    worst_clearance_m: float
    worst_offset_m: float
    mean_curvature_cost: float
    all_reached: bool  # every run's controller believed it reached the goal
    collisions: int
    runs: int
    all_arrived: bool | None = None  # every run truly arrived (None: an old table)

    def safe(self, c_s: float) -> bool:
        """Safe: every run truly arrived (the truth, not the belief), no collision, and the
        worst clearance kept C_s."""
        arrived = self.all_reached if self.all_arrived is None else self.all_arrived
        return arrived and self.collisions == 0 and self.worst_clearance_m >= c_s


def grid_values(text: str) -> list[float]:
    """``"0:1.5:0.1"`` (inclusive) or ``"0.1,0.3"`` -> floats (the sweep's range syntax)."""
    from .sweep import parse_grid

    try:
        values = parse_grid(f"v={text}").values
        return [float(v) for v in values]
    except (ValueError, TypeError) as e:
        raise UsageError(f"{text!r}: {e}") from None


def plan_tuning(world: str, c_oa: list[float], offsets: list[float], detect: float | None,
                seeds: int, noise: bool, sets: list[str] | None = None) -> Any:
    """The sweep of worst cases: C_OA x lateral offset (x seeds), fused controller."""
    from .. import worldfile
    from . import sweep

    spec = worldfile.load_world(world, sets or [])
    if not spec.obstacle or spec.obstacle[0].circle is None:
        raise UsageError(f"{world}: the worst case needs a circle as its first obstacle "
                         "(the point obstacle of Fig. 5)")
    cx, cy0 = spec.obstacle[0].circle.center
    c = spec.controller
    reach = c.safety_distance + c.activation_distance
    far = [o for o in offsets if abs(o) >= reach]
    if far:
        raise UsageError(f"--offsets {far[0]:g} m: a pole that far off the line never comes "
                         f"within d_OA of a robot passing at C_s; no worst case there (keep "
                         f"|offset| < C_s + d_OA = {reach:g} m)")
    if detect is not None and detect <= spec.robot.radius:
        raise UsageError(f"--detect {detect:g} m: inside the {spec.robot.radius:g} m robot; "
                         "give a distance from its centre beyond its radius")
    if detect is not None and detect - spec.robot.radius > spec.sonar.max_range:
        raise UsageError(f"--detect {detect:g} m: beyond the sonar's reach "
                         f"({spec.sonar.max_range:g} m + the {spec.robot.radius:g} m turret)")
    (sx, sy), (gx, gy) = spec.robot.start, spec.robot.goal
    L = math.hypot(gx - sx, gy - sy)
    nx, ny = -(gy - sy) / L, (gx - sx) / L  # left normal of the start-goal line
    # The pole's foot on the line, then offsets along the normal.
    t = (cx - sx) * (gx - sx) / L + (cy0 - sy) * (gy - sy) / L
    fx, fy = sx + t * (gx - sx) / L, sy + t * (gy - sy) / L
    centers = [[round(fx + o * nx, 9), round(fy + o * ny, 9)] for o in offsets]
    fixed = list(sets or []) + [f"sonar.noise={str(noise).lower()}",
                                f"odometry.noise={str(noise).lower()}"]
    if detect is not None:
        fixed.append(f"controller.map_range={detect - spec.robot.radius}")
    axes = [sweep.Axis(C_OA_KEY, tuple(c_oa)), sweep.Axis(CENTER_KEY, tuple(
        tuple(c) for c in centers))]
    return sweep.plan_sweep([world], seeds=seeds, grid=axes, controllers=["fused"], sets=fixed)


def offset_of(center: list[float], plan: Any) -> float:
    """Signed lateral offset (m) of a pole centre from the start-goal line."""
    spec = plan.tasks[0].spec
    (sx, sy), (gx, gy) = spec.robot.start, spec.robot.goal
    L = math.hypot(gx - sx, gy - sy)
    return ((gx - sx) * (center[1] - sy) - (gy - sy) * (center[0] - sx)) / L


def per_run(rows: list[dict[str, str]], plan: Any) -> list[dict[str, Any]]:
    """The sweep's rows as the tuning table: C_OA, offset, seed and the scores."""
    out = []
    for r in rows:
        if r["status"] != "ok":
            raise UsageError(f"run {r['index']} failed: {r['error']}")
        out.append({
            "C_OA": float(r[C_OA_KEY]),
            "offset": round(offset_of(json.loads(r[CENTER_KEY]), plan), 9),
            "seed": int(r["seed"]),
            "min_clearance_m": float(r["min_clearance_m"]),
            "curvature_cost": float(r["curvature_cost"]),
            "reached_goal": r["reached_goal"] == "true",
            "arrived": r.get("arrived", r["reached_goal"]) == "true",
            "collisions": int(r["collisions"]),
        })
    return out


def summarise(table: list[dict[str, Any]]) -> list[Row]:
    """Per C_OA: the worst case over offsets and seeds."""
    out = []
    for c in sorted({t["C_OA"] for t in table}):
        rs = [t for t in table if t["C_OA"] == c]
        worst = min(rs, key=lambda t: t["min_clearance_m"])
        out.append(Row(c, worst["min_clearance_m"], worst["offset"],
                       sum(t["curvature_cost"] for t in rs) / len(rs),
                       all(t["reached_goal"] for t in rs), sum(t["collisions"] for t in rs),
                       len(rs), all(t.get("arrived", t["reached_goal"]) for t in rs)))
    return out


def choose(rows: list[Row], c_s: float) -> tuple[Row | None, Row | None]:
    """(smallest safe C_OA, safe C_OA of lowest mean curvature cost), None if none is safe."""
    safe = [r for r in rows if r.safe(c_s)]
    if not safe:
        return None, None
    return min(safe, key=lambda r: r.C_OA), min(safe, key=lambda r: r.mean_curvature_cost)


def format_table(rows: list[Row], c_s: float) -> str:
    lines = [f"{'C_OA':>6} {'worst clearance':>16} {'at offset':>10} {'curvature':>10} "
             f"{'arrived':>8} {'believed':>8} {'collisions':>10}  verdict (C_s = {c_s} m)"]
    for r in rows:
        arrived = r.all_reached if r.all_arrived is None else r.all_arrived
        lines.append(f"{r.C_OA:6.2f} {r.worst_clearance_m:14.3f} m {r.worst_offset_m:8.2f} m "
                     f"{r.mean_curvature_cost:10.2f} {'all' if arrived else 'NOT':>8} "
                     f"{'all' if r.all_reached else 'NOT':>8} "
                     f"{r.collisions:10d}  {'safe' if r.safe(c_s) else 'unsafe'}")
    return "\n".join(lines)


def write_outputs(out: Path, table: list[dict[str, Any]], rows: list[Row], c_s: float,
                  detect: float | None) -> dict[str, Any]:
    from ..atomicfile import write_text
    from ..sim.rundir import dumps

    cols = ["C_OA", "offset", "seed", "min_clearance_m", "curvature_cost", "reached_goal",
            "arrived", "collisions"]
    lines = [",".join(cols)] + [",".join(
        ("true" if t[c] else "false") if isinstance(t[c], bool) else repr(t[c]) for c in cols)
        for t in sorted(table, key=lambda t: (t["C_OA"], t["offset"], t["seed"]))]
    write_text(out / TABLE, "\n".join(lines) + "\n")
    smallest, smoothest = choose(rows, c_s)
    result = {"safety_distance_m": c_s, "detection_distance_m": detect,
              "smallest_safe_C_OA": smallest.C_OA if smallest else None,
              "lowest_curvature_safe_C_OA": smoothest.C_OA if smoothest else None,
              "rows": [r.__dict__ for r in rows]}
    write_text(out / SUMMARY, dumps(result) + "\n")
    return result


def _values(option: str, spec: str) -> list[float]:
    """``grid_values`` of an option's SPEC, its errors naming the option."""
    try:
        return grid_values(spec)
    except (UsageError, ValueError) as e:
        why = str(e).removeprefix(f"{spec!r}: ").replace("--grid 'v=': ", "")
        raise UsageError(f"{option} {spec!r}: {why}; give start:stop:step or "
                         "v1,v2,...") from None


def cmd_tune(args: argparse.Namespace) -> int:
    from . import sweep

    c_oa = _values("--c-oa", args.c_oa)
    offsets = _values("--offsets", args.offsets)
    plan = plan_tuning(args.world, c_oa, offsets, args.detect, args.seeds, args.noise, args.set)
    out = Path(args.out)
    address = sweep.resolve_scheduler(args.scheduler)
    backend = sweep.DaskBackend(address) if address else None
    outcome = sweep.run_sweep(plan, out / "runs", backend=backend, workers=args.workers,
                              progress=bool(args.progress))
    if not outcome.complete:
        print(f"tuning interrupted; rerun the same command to resume ({out / 'runs'})",
              file=sys.stderr)
        return 130
    table = per_run(sweep.canonical_rows(out / "runs"), plan)
    c_s = plan.tasks[0].spec.controller.safety_distance
    detect = args.detect
    rows = summarise(table)
    result = write_outputs(out, table, rows, c_s, detect)
    print(format_table(rows, c_s))
    if result["smallest_safe_C_OA"] is None:
        print(f"\nno C_OA in the grid keeps C_s = {c_s} m in every worst case")
    else:
        print(f"\nsmallest C_OA keeping C_s in every worst case: {result['smallest_safe_C_OA']}"
              f"\nsafe C_OA with the lowest curvature cost:     "
              f"{result['lowest_curvature_safe_C_OA']}")
    print(f"table: {out / TABLE}   (plot it: nomad-sim plot {out / TABLE} -o tuning.png)")
    return 0


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """Read a tuning.csv back (for plots and tests)."""
    with open(path, encoding="utf-8", newline="") as f:
        return [{k: (v == "true" if v in ("true", "false") else float(v)) for k, v in r.items()}
                for r in csv.DictReader(f)]
