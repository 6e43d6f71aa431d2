"""Time one full MCL update (predict + weight + resample when needed + estimate).

Target: <= 2 ms per update at 1000 particles, so that localisation fits beside the
controller in the 10 Hz loop. The observations are recorded first from a simulated run
(an 8 x 6 m room with pillars and an unmapped box, full sonar and odometry noise), then
replayed through the filter with the sensor update forced on every tick
(``update_min_d = 0``: every update is a full one), so the figure is the filter alone.
It runs twice: with the unexpected-obstacle gate (the default; it marches the few beams
that read short along the distance field) and without it, to show what the gate costs.

Then whole mapped-world runs (``--runs`` for these alone): each shipped world with a map
(warehouse, tb3-sandbox) in a fresh process, timed around the world file's load (its map
import: the floor plan vectorised), ``Simulation(spec, 0, "fused")`` (the set-up; the lazy
imports of the controller's modules count here) and ``run()`` (the loop). Printed: the
set-up split into the likelihood field, the route grid, the walls (the pymunk world), the
sonar ring and the rest; the real-time factor of the loop alone, of set-up + loop, and of
world file + set-up + loop (the figure with the target >= 50x), all from the same run; then
the same run once more in that process (set-up + loop: what each run of a sweep's worker or
of the Python API costs once numba and the package are loaded); and
the whole command as a user types it, ``nomad-sim run WORLD --out DIR`` in its own process
from the interpreter's start to the run directory written (the package's imports, about
0.5 s of numpy, scipy, shapely, pydantic and pymunk, are in this one only). This tree is
run with the map cache off (a first run: the floor plan is vectorised, the grids built) and
warm (a later run: the polygons are read back, :mod:`nomad_pymunk.worldfile.mapcache`, and
for the warehouse its route grid, likelihood field and first grid path too,
:mod:`nomad_pymunk.arraycache`).

    PYTHONPATH=. python tools/bench_mcl.py [--particles 1000] [--ticks 600] [--repeat 3]
    PYTHONPATH=. python tools/bench_mcl.py --runs [--seed 0] [--before /path/to/old/tree]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from nomad_pymunk import worldfile
from nomad_pymunk.control.base import Action, Observation
from nomad_pymunk.localization import (
    LikelihoodField,
    MonteCarloLocalization,
    MotionNoise,
    SensorParams,
    SonarGeometry,
)
from nomad_pymunk.sim import Simulation

TARGET_S = 2e-3
#: Whole mapped-world runs: target real-time factor with the set-up included.
TARGET_RTF = 50.0
ROOT = Path(__file__).resolve().parent.parent
MAPPED_WORLDS = ("warehouse", "tb3-sandbox")

#: One run in a fresh process: constructors timed by wrapping them (the wrapper costs one
#: perf_counter pair per call, a handful of calls).
RUN_ONE = r"""
import json, sys, time
from nomad_pymunk import worldfile
from nomad_pymunk.sim import Simulation, sonar, world
from nomad_pymunk.localization import likelihood
from nomad_pymunk.worldfile import resolve_world
cpu, wall = time.process_time, time.perf_counter
parts = {}
def timed(cls, name):
    init = cls.__init__
    def wrapper(self, *a, **k):
        t = cpu()
        init(self, *a, **k)
        parts[name] = parts.get(name, 0.0) + cpu() - t
    cls.__init__ = wrapper
timed(likelihood.LikelihoodField, "field")
timed(world.World, "walls")
timed(sonar.SonarRing, "sonar")
t0, c0 = wall(), cpu()
spec = worldfile.load(resolve_world(sys.argv[1]))
t1, c1 = wall(), cpu()
import nomad_pymunk.control.route as route  # imported here only to wrap it: timed as set-up
timed(route.RouteMap, "route")
sim = Simulation(spec, int(sys.argv[2]), "fused")
t2, c2 = wall(), cpu()
sim.run()
t3, c3 = wall(), cpu()
first = dict(parts)
again = Simulation(spec, int(sys.argv[2]), "fused")  # the same run once more, this process
again.run()
t4, c4 = wall(), cpu()
print(json.dumps({"load": t1 - t0, "load_cpu": c1 - c0, "setup": t2 - t1, "run": t3 - t2,
                  "setup_cpu": c2 - c1, "run_cpu": c3 - c2, "sim_t": sim.t,
                  "end": sim.end_reason, "again": t4 - t3, "again_cpu": c4 - c3,
                  "again_t": again.t, **first}))
"""


def rect(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


WALLS = [rect(-0.1, -0.1, 8.1, 0.0), rect(-0.1, 6.0, 8.1, 6.1), rect(-0.1, 0.0, 0.0, 6.0),
         rect(8.0, 0.0, 8.1, 6.0)]
PILLARS = [rect(2.6, 2.8, 3.0, 3.2), rect(5.0, 2.8, 5.4, 3.2), rect(0.4, 5.2, 0.8, 5.6),
           rect(7.2, 0.4, 7.6, 0.8)]
UNMAPPED = rect(3.6, 2.6, 4.4, 3.4)


class Loop:
    """Timed rounded rectangle: 3.6 m / 1.6 m straights at 0.3 m/s, 1 m radius turns."""

    name = "loop"

    def __init__(self) -> None:
        q = (math.pi / 2) / 0.3
        self.segments = [12.0, q, 1.6 / 0.3, q]

    def act(self, obs: Observation) -> Action:
        t = obs.t % sum(self.segments)
        for i, d in enumerate(self.segments):
            if t < d:
                return Action(0.3, 0.0 if i % 2 == 0 else 0.3)
            t -= d
        return Action(0.3, 0.0)


def record(ticks: int, seed: int = 0) -> tuple[worldfile.WorldSpec, list[Observation]]:
    """Observations of ``ticks`` control ticks of the benchmark world."""
    spec = worldfile.from_dict({
        "name": "bench-mcl",
        "robot": {"start": [2.2, 1.2], "goal": [7.5, 5.5]},
        "odometry": {"noise": True, "scale_error": 0.03, "heading_bias_deg_per_m": 3.0},
        "sim": {"time_limit": 1e4, "stuck_time": 1e4},
        "obstacle": [{"polygon": [list(v) for v in p]} for p in WALLS + PILLARS + [UNMAPPED]],
    })
    ctrl = Loop()
    sim = Simulation(spec, seed, ctrl)
    out = []
    for _ in range(ticks):
        obs = sim.observe()
        out.append(obs)
        sim.advance(obs, ctrl.act(obs))
    return spec, out


def bench(particles: int, ticks: int, repeat: int, label: str,
          sensor: SensorParams | None = None) -> None:
    spec, obs = record(ticks)
    field = LikelihoodField(WALLS + PILLARS, None, 0.05)
    geo = SonarGeometry.from_observation(obs[0])
    times, cpu_times = [], []
    resampled = rejected = 0
    for r in range(repeat):
        mcl = MonteCarloLocalization(field, geo, MotionNoise.from_odometry(spec.odometry),
                                     particles, obs[0].pose, (0.1, math.radians(5.0)),
                                     np.random.default_rng(r), sensor=sensor,
                                     update_min_d=0.0, update_min_a=0.0)
        for o in obs:
            c0, t0 = time.thread_time(), time.perf_counter()
            est = mcl.update(o.pose, o.ranges, o.fresh)
            times.append(time.perf_counter() - t0)
            cpu_times.append(time.thread_time() - c0)
            resampled += est.resampled
            rejected += est.rejected
    t = np.array(times)
    mean, p99 = float(t.mean()), float(np.percentile(t, 99))
    print(f"MCL full update ({label}), {particles} particles, {len(t)} updates "
          f"({resampled} resampled, {rejected} readings gated out), sensor update every tick:")
    print(f"  mean {mean * 1e3:.3f} ms  median {np.median(t) * 1e3:.3f} ms  "
          f"p99 {p99 * 1e3:.3f} ms")
    print(f"  ratio to the 2 ms target: mean {mean / TARGET_S:.2f}  p99 {p99 / TARGET_S:.2f}")
    c = np.array(cpu_times)  # the thread's CPU time: what a loaded machine's waits leave out
    print(f"  by CPU time: mean {c.mean() * 1e3:.3f} ms  median {np.median(c) * 1e3:.3f} ms  "
          f"p99 {np.percentile(c, 99) * 1e3:.3f} ms (mean / target {c.mean() / TARGET_S:.2f})")


def run_once(tree: Path, name: str, seed: int, cache: dict[str, str]
             ) -> dict[str, float | str]:
    """One whole run of world ``name`` with the code of ``tree``, in a fresh process
    (``cache``: the map cache's environment variables)."""
    env = dict(os.environ, PYTHONPATH=str(tree), **cache)
    out = subprocess.run([sys.executable, "-c", RUN_ONE, name, str(seed)], env=env, cwd=tree,
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.splitlines()[-1])


def cli_once(tree: Path, name: str, seed: int, cache: dict[str, str]) -> dict[str, float]:
    """``nomad-sim run NAME --out DIR`` with the code of ``tree`` in a fresh process, as a
    user runs it: from the interpreter's start to the run directory written (imports, the
    world file's map import, set-up, the loop, the files). CPU s (user + system, from the
    kernel's count for the child) and wall s."""
    env = dict(os.environ, PYTHONPATH=str(tree), **cache)
    with tempfile.TemporaryDirectory() as out:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "nomad_pymunk.cli.main", "run", name, "--seed",
                        str(seed), "--out", out], env=env, cwd=tree, check=True,
                       capture_output=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"cpu": cpu, "wall": wall}


def describe(label: str, r: dict) -> tuple[float, float]:
    """Print one run's set-up split and real-time factors; return (set-up CPU s, whole x
    in CPU time)."""
    t = r["sim_t"]
    rest = r["setup_cpu"] - sum(r.get(k, 0.0) for k in ("field", "route", "walls", "sonar"))
    print(f"  {label}: {t:.1f} s simulated, end {r['end']}; world file load CPU "
          f"{r['load_cpu']:.3f} s (the map import); set-up CPU {r['setup_cpu']:.3f} s "
          f"= field {r.get('field', 0.0):.3f} + route grid {r.get('route', 0.0):.3f} + walls "
          f"{r['walls']:.3f} + sonar {r['sonar']:.3f} + rest (imports, controller, "
          f"particles) {rest:.3f}; loop CPU {r['run_cpu']:.3f} s")
    for clock, load, setup, run in (("wall", r["load"], r["setup"], r["run"]),
                                    ("CPU", r["load_cpu"], r["setup_cpu"], r["run_cpu"])):
        loop_x, whole_x, file_x = t / run, t / (setup + run), t / (load + setup + run)
        print(f"    real-time factor by {clock} time: loop {loop_x:.0f}x, set-up + loop "
              f"{whole_x:.0f}x, world file + set-up + loop {file_x:.0f}x (/ loop "
              f"{file_x / loop_x:.2f}; / the {TARGET_RTF:.0f}x target {file_x / TARGET_RTF:.2f})")
    print(f"    the same run again in that process (set-up + loop; what a sweep's worker or "
          f"the Python API pays a run once numba and the package are loaded): "
          f"{r['again_t'] / r['again_cpu']:.0f}x by CPU time ({r['again_cpu']:.3f} s), "
          f"{r['again_t'] / r['again']:.0f}x by wall time")
    if math.isfinite(r.get("cli_cpu", math.inf)):
        print(f"    the whole command (nomad-sim run {label.split(',')[0]} --out DIR, a fresh "
              f"process: interpreter, imports, map import, set-up, loop, files): "
              f"{t / r['cli_cpu']:.0f}x by CPU time ({r['cli_cpu']:.3f} s), "
              f"{t / r['cli_wall']:.0f}x by wall time ({r['cli_wall']:.3f} s)")
    return r["setup_cpu"] + r["load_cpu"], t / (r["load_cpu"] + r["setup_cpu"] + r["run_cpu"])


def whole_runs(seed: int, before: Path | None, repeat: int) -> None:
    """Real-time factor of whole mapped-world runs, with and without the set-up; with
    ``before``, the same runs of that tree interleaved, and the ratios. This tree runs twice:
    with the map cache off (every run imports its floor plan: a first run, or
    ``NOMAD_PYMUNK_CACHE=0``) and with a warm one (a folder of its own, filled first)."""
    print(f"whole runs, fused controller, MCL, seed {seed}, each in a fresh process "
          f"(best of {repeat} by whole-run CPU time; on a shared machine the CPU time, what "
          f"the run itself spends, is the steadier figure):")
    with tempfile.TemporaryDirectory() as folder:
        off = {"NOMAD_PYMUNK_CACHE": "0"}
        warm = {"NOMAD_PYMUNK_CACHE": "1", "NOMAD_PYMUNK_CACHE_DIR": folder}
        configs = [("before", before, off), ("this tree, map cache off", ROOT, off),
                   ("this tree, map cache warm", ROOT, warm)]
        for name in MAPPED_WORLDS:
            run_once(ROOT, name, seed, warm)  # fills the warm cache
            best: dict[str, dict] = {}
            for _ in range(repeat):
                for label, tree, cache in configs:
                    if tree is None:
                        continue
                    r = run_once(tree, name, seed, cache)
                    c = cli_once(tree, name, seed, cache)
                    key = r["load_cpu"] + r["setup_cpu"] + r["run_cpu"]
                    if label not in best or key < best[label]["key"]:
                        best[label] = dict(r, key=key, cli_cpu=best.get(label, {}).get(
                            "cli_cpu", math.inf), cli_wall=best.get(label, {}).get("cli_wall"))
                    if c["cpu"] < best[label]["cli_cpu"]:
                        best[label]["cli_cpu"], best[label]["cli_wall"] = c["cpu"], c["wall"]
            got = {label: describe(f"{name}, {label}", r) for label, r in best.items()}
            if "before" in got:
                s0, x0 = got["before"]
                for label in ("this tree, map cache off", "this tree, map cache warm"):
                    s1, x1 = got[label]
                    print(f"    {name}, {label}: world file + set-up CPU {s0 / s1:.1f}x "
                          f"shorter, world file + set-up + loop {x1 / x0:.2f}x faster than "
                          f"before (CPU time); the whole command "
                          f"{best['before']['cli_cpu'] / best[label]['cli_cpu']:.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--ticks", type=int, default=600)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--runs", action="store_true", help="only the whole mapped-world runs")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--before", type=Path, help="also run this tree (e.g. a main checkout)")
    ap.add_argument("--run-repeat", type=int, default=1, help="runs per world and tree")
    a = ap.parse_args()
    if not a.runs:
        bench(a.particles, a.ticks, a.repeat, "unexpected-obstacle gate on (the default)")
        bench(a.particles, a.ticks, a.repeat, "gate off",
              SensorParams(short_margin=math.inf, short_clearance=math.inf))
    whole_runs(a.seed, a.before, a.run_repeat)


if __name__ == "__main__":
    main()
