"""Navigation benchmark (issue 13): the route-aware fused controller on generated families
and on world files, full noise, default parameters.

    python tools/bench_navigation.py --kinds office corridor scattered maze-lite \
        --worlds 10 --seeds 5 --workers 2 [--files path/*.toml]
    python tools/bench_navigation.py --families office,scattered --worlds 10 --seeds 5
    python tools/bench_navigation.py --families scattered --worlds 10 --seeds 5 \
        --set controller.navigation.passage_refresh=true     # a parameter tried on every run

Per family: arrived rate, collisions (runs with any, and total), share of runs keeping the
C_s in force minus 0.05 m (``min_safety_margin_m >= -0.05``), localisation error median and
p95 over the runs' medians/p95s (MCL runs), end reasons, and the median of time to goal over
route length / v0 (arrived runs; the route length is the first route event's).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from nomad_pymunk import worldfile  # noqa: E402
from nomad_pymunk.authoring.generate import KINDS, generate  # noqa: E402
from nomad_pymunk.errors import UsageError  # noqa: E402
from nomad_pymunk.sim import Simulation  # noqa: E402


def run_spec(what: str, sets: dict, index: int = 0) -> worldfile.WorldSpec:
    """The world file ``what`` (a ``.toml`` path), or world ``index`` of generator kind
    ``what``, with the ``--set`` overrides ``sets`` (WorldFileError on a bad one)."""
    if what.endswith(".toml"):
        return worldfile.load(what, sets)
    spec = generate(what, 0, index)
    if not sets:
        return spec
    # only the keys the generator set: a key written out is one the world "sets" (the
    # navigator keeps its leg departures only for keys a world leaves out)
    raw = worldfile.apply_overrides(spec.model_dump(mode="json", exclude_unset=True), sets)
    return worldfile.from_dict(raw, f"{spec.name} with --set")


def run_one(job: tuple[str, str, int, int, dict]) -> dict:
    """One run: (family, kind-or-file, index, seed, --set overrides) -> figures."""
    family, what, index, seed, sets = job
    spec = run_spec(what, sets, index)
    sim = Simulation(spec, seed)
    route_len = None
    t0 = time.perf_counter()
    rec = None
    while sim.end_reason is None:
        rec = sim.tick()
        if route_len is None:
            ev = next((e for e in sim.events if e.get("type") == "route"), None)
            if ev is not None:
                route_len = ev["length"]
        sim.events.clear()
    s = sim.summary(time.perf_counter() - t0)
    v0 = spec.controller.v0 if getattr(spec.controller, "v0", None) else 0.3
    return {"family": family, "world": spec.name, "seed": seed, "arrived": s["arrived"],
            "end": s["end_reason"], "collisions": s["collisions"],
            "margin": s["min_safety_margin_m"], "lowered": s["safety_lowered_s"],
            "loc_med": s.get("localization_error_median_m"),
            "loc_p95": s.get("localization_error_p95_m"),
            "time": s["time_s"], "route": route_len, "v0": v0,
            "err_true": s["final_goal_error_true_m"],
            # the pose the controller was handed last (the MCL estimate where there is one)
            "err_belief": math.dist((rec.est_x, rec.est_y), spec.robot.goal) if rec else math.nan,
            "controller": type(sim.controller).__name__, "wall": s["wall_time_s"]}


def report(rows: list[dict]) -> None:
    fams = sorted({r["family"] for r in rows})
    print(f"{'family':<12} {'runs':>4} {'arrived':>8} {'coll.runs':>9} {'coll':>5} "
          f"{'C_s-0.05':>8} {'loc med':>8} {'loc p95':>8} {'t/(L/v0)':>8}  end reasons")
    for f in [*fams, "ALL"]:
        rs = [r for r in rows if f in ("ALL", r["family"])]
        n = len(rs)
        arr = sum(r["arrived"] for r in rs)
        coll_runs = sum(r["collisions"] > 0 for r in rs)
        coll = sum(r["collisions"] for r in rs)
        keep = sum(r["margin"] >= -0.05 for r in rs)
        med = [r["loc_med"] for r in rs if r["loc_med"] is not None]
        p95 = [r["loc_p95"] for r in rs if r["loc_p95"] is not None]
        ratio = [r["time"] / (r["route"] / r["v0"]) for r in rs
                 if r["arrived"] and r["route"]]
        ends = Counter(r["end"] for r in rs)
        print(f"{f:<12} {n:>4} {arr / n:>8.0%} {coll_runs:>9} {coll:>5} {keep / n:>8.0%} "
              f"{np.median(med) if med else float('nan'):>8.3f} "
              f"{np.median(p95) if p95 else float('nan'):>8.3f} "
              f"{np.median(ratio) if ratio else float('nan'):>8.2f}  "
              + ", ".join(f"{k} {v}" for k, v in ends.most_common()))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", nargs="*", default=["office", "corridor", "scattered",
                                                   "maze-lite"])
    ap.add_argument("--worlds", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--first-world", type=int, default=0,
                    help="generated worlds first-world .. + worlds - 1")
    ap.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. + seeds - 1")
    ap.add_argument("--families", default=None,
                    help="comma-separated kinds, e.g. office,scattered (overrides --kinds)")
    ap.add_argument("--files", nargs="*", default=[], help="world files (their own family)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--failures", action="store_true", help="list the runs that did not arrive")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a world key in every run, as nomad-sim run --set, e.g. "
                    "controller.navigation.leg_map_range=2.0")
    a = ap.parse_args()
    try:
        sets = worldfile.parse_sets(a.set)
    except UsageError as e:
        ap.error(str(e))
    kinds = [k for k in (a.families.split(",") if a.families else a.kinds) if k]
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        ap.error(f"--kinds/--families: no generator {', '.join(map(repr, bad))}; "
                 f"one of {', '.join(KINDS)} (none: --kinds with no value)")
    missing = [f for f in a.files if not Path(f).is_file()]
    if missing:
        ap.error(f"--files: no such world file {', '.join(missing)}")
    if sets and (kinds or a.files):  # a bad key or value: a usage error, not a worker's
        try:
            run_spec(kinds[0] if kinds else a.files[0], sets)
        except worldfile.WorldFileError as e:
            ap.error(f"--set: {e}")
    for name in ("worlds", "seeds", "workers"):
        if getattr(a, name) < 1:
            ap.error(f"--{name}: {getattr(a, name)}; at least 1")
    if not kinds and not a.files:
        ap.error("nothing to run: --kinds with no value needs --files")
    seeds = range(a.first_seed, a.first_seed + a.seeds)
    jobs = [(k, k, i, s, sets) for k in kinds
            for i in range(a.first_world, a.first_world + a.worlds) for s in seeds]
    jobs += [(Path(f).stem, f, 0, s, sets) for f in a.files for s in seeds]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.workers) as ex:
        rows = list(ex.map(run_one, jobs))
    report(rows)
    print(f"{len(rows)} runs, {time.perf_counter() - t0:.0f} s wall, "
          f"controllers: {dict(Counter(r['controller'] for r in rows))}")
    if a.failures:
        for r in rows:
            if not r["arrived"] or r["collisions"] or r["margin"] < -0.05:
                print(f"  {r['world']} seed {r['seed']}: {r['end']} t={r['time']:.0f} s "
                      f"collisions {r['collisions']} margin {r['margin']:.3f} goal error "
                      f"true {r['err_true']:.2f} m, believed {r['err_belief']:.2f} m, "
                      f"localisation error p95 {r['loc_p95'] or float('nan'):.2f} m")
        drift = [r for r in rows if r["end"] == "goal" and not r["arrived"]]
        print(f"drift (goal believed reached, true error > arrival tolerance): {len(drift)} of "
              f"{sum(not r['arrived'] for r in rows)} failures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
