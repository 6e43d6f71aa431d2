"""Benchmarks: ratios measured in one process run, stable on a noisy machine.

    python tools/bench.py            # everything
    python tools/bench.py tick       # one section: tick | sonar | scaling | memory | help |
                                     #   controller | render | sweep

The ``irsim`` section compares whole go-to-goal runs with IR-SIM's on the same corridor, the
two simulators taking turns in this process (what each side does: ``section_irsim``).

The tick is compared with the bare pymunk work it needs, measured in the same run: the
same physics steps and the same sonar ray casts in a tight loop, once through pymunk's
public API (``Space.segment_query_first``) and once through Chipmunk's C query itself.
Targets (issue 2): tick <= 1.5x the public-API floor; cost nearly flat from 10 to 1000
obstacles; peak memory of a headless run < 200 MB and flat in simulated time; ``nomad-sim
--help`` < 0.5 s.
"""

from __future__ import annotations

import gc
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from timing import best_of, best_of_each  # noqa: E402

from nomad_pymunk import worldfile  # noqa: E402
from nomad_pymunk.sim import Simulation  # noqa: E402


def clutter(n: int, size: float = 20.0, seed: int = 1) -> worldfile.WorldSpec:
    """n small obstacles (boxes and poles, 0.1-0.3 m) scattered over a size x size m area,
    keeping a 1.5 m clear disc around the start (centre) and the goal."""
    rng = np.random.default_rng(seed)
    start, goal = (size / 2, size / 2), (size / 2 + 6.0, size / 2)
    obs: list[dict[str, Any]] = []
    while len(obs) < n:
        x, y = rng.uniform(0.5, size - 0.5, 2)
        if min(math.dist((x, y), start), math.dist((x, y), goal)) < 1.5:
            continue
        h = rng.uniform(0.05, 0.15)
        if len(obs) % 2:
            obs.append({"circle": {"center": [x, y], "radius": h}})
        else:
            obs.append({"polygon": [[x - h, y - h], [x + h, y - h], [x + h, y + h],
                                    [x - h, y + h]]})
    return worldfile.from_dict({
        "name": f"clutter-{n}", "robot": {"start": list(start), "goal": list(goal)},
        "controller": {"kind": "go-to-goal"}, "obstacle": obs,
        "bounds": {"min": [0.0, 0.0], "max": [size, size]},
    })


def _best(fn: Any, reps: int = 5, number: int = 200) -> float:
    return best_of(fn, reps, number)


def tick_costs(spec: worldfile.WorldSpec, controller: str | None = None,
               reps: int = 9, number: int = 40) -> dict[str, float]:
    """Seconds per control tick: ours, the public-API floor and the C-level floor, the
    three measured in turns (``timing.best_of_each``) so that load bursts hit all of them."""
    import tempfile

    import pymunk
    from pymunk._chipmunk_cffi import ffi, lib

    from nomad_pymunk.sim.rundir import RunWriter
    from nomad_pymunk.sim.world import SENSE_FILTER

    sim = Simulation(spec, 0, controller)
    for _ in range(5):
        sim.tick()
    logdir = tempfile.TemporaryDirectory()
    writer = RunWriter(logdir.name, spec.sonar.count)  # the logging is part of the tick

    def ours() -> None:
        if sim.end_reason is not None:
            sim.end_reason = None
        writer.tick(sim.tick())

    # The same work bare: substeps physics steps + every sub-ray of the ring, same geometry.
    ring, space, dt, n_steps = sim.sonar, sim.world.space, sim.dt, sim.substeps
    x, y, th = sim.robot.pose
    c, s = math.cos(th), math.sin(th)
    rot = np.array([[c, s], [-s, c]])
    mount = ring._mount @ rot + (x, y)
    dirs = ring._dir @ rot
    starts = [tuple(p) for p in mount[ring._beam_of_ray].tolist()]
    ends = [tuple(p) for p in (mount[ring._beam_of_ray] + dirs * spec.sonar.max_range).tolist()]
    rays = list(zip(starts, ends, strict=True))
    r = spec.sonar.ray_radius
    filt = pymunk.ShapeFilter(mask=SENSE_FILTER.mask)
    info = ffi.new("cpSegmentQueryInfo *")

    def public() -> None:
        for _ in range(n_steps):
            space.step(dt)
        for a, b in rays:
            space.segment_query_first(a, b, r, filt)

    def clevel() -> None:
        for _ in range(n_steps):
            space.step(dt)
        for a, b in rays:
            lib.cpSpaceSegmentQueryFirst(space._space, a, b, r, SENSE_FILTER, info)

    def rays_only() -> None:
        for a, b in rays:
            space.segment_query_first(a, b, r, filt)

    t = best_of_each({"tick": ours, "public": public, "c": clevel, "rays": rays_only},
                     reps, number)
    writer.finish({})
    logdir.cleanup()
    return {"tick": t["tick"], "public": t["public"], "c": t["c"],
            "rays_share": t["rays"] / t["public"], "n_rays": len(rays), "steps": n_steps}


def act_share(spec: worldfile.WorldSpec, controller: str | None = None,
              seeds: int = 2) -> dict[str, float]:
    """Whole runs of ``spec``, every tick and every ``act()`` timed: act's share of the tick
    time (sum over sum), its median and p99 (s), and the median and p99 tick (s)."""
    acts: list[float] = []
    ticks: list[float] = []
    for seed in range(seeds):
        sim = Simulation(spec, seed, controller)
        inner = sim.controller.act

        def timed(obs: Any, inner: Any = inner) -> Any:
            t0 = time.perf_counter()
            a = inner(obs)
            acts.append(time.perf_counter() - t0)
            return a

        sim.controller.act = timed  # type: ignore[method-assign]
        while sim.end_reason is None:
            t0 = time.perf_counter()
            sim.tick()
            ticks.append(time.perf_counter() - t0)
    a, t = np.array(acts), np.array(ticks)
    return {"share": a.sum() / t.sum(), "act_median": float(np.median(a)),
            "act_p99": float(np.percentile(a, 99)), "tick_median": float(np.median(t)),
            "tick_p99": float(np.percentile(t, 99)), "ticks": len(t)}


def _ratio_line(label: str, k: dict[str, float], target: str) -> str:
    return (f"  {label:34s} {k['tick'] * 1e3:6.3f} ms / floor {k['public'] * 1e3:6.3f} ms "
            f"= {k['tick'] / k['public']:5.2f}x   (target {target})")


def section_tick() -> None:
    """The go-to-goal and the fused tick against the public-API floor (10 physics steps and
    80 sub-ray queries through pymunk's API, same geometry, measured in turns with the
    tick), on 'several' and on 100 obstacles; the fused act()'s share of the tick."""
    spec = clutter(100)
    several = worldfile.load(ROOT / "worlds" / "several.toml")
    k = tick_costs(spec)
    print("== tick: ours vs the public-API floor, measured in turns in this run ==")
    print(f"  floor: {k['steps']} steps + {k['n_rays']} rays through pymunk's API (rays "
          f"{k['rays_share']:.0%} of it); C-level floor {k['c'] * 1e3:.3f} ms "
          f"(tick / C floor {k['tick'] / k['c']:.2f}x)")
    print(_ratio_line("go-to-goal, 100 obstacles", k, "<= 1.5x"))
    print(_ratio_line("go-to-goal, 'several'", tick_costs(several, "go-to-goal"), "<= 1.5x"))
    print(_ratio_line("fused, 'several'", tick_costs(several, "fused"), "<= 1.5x"))
    print(_ratio_line("fused, 100 obstacles", tick_costs(spec, "fused"), "<= 1.5x"))
    for name, w in (("'several'", several), ("100 obstacles", spec)):
        a = act_share(w, "fused")
        print(f"  fused act() on {name}: {a['share']:.0%} of the tick time (target <= 33%); "
              f"act median {a['act_median'] * 1e3:.3f} ms, p99 {a['act_p99'] * 1e3:.3f} ms "
              f"= {a['act_p99'] / a['tick_median']:.0%} of the median tick "
              f"{a['tick_median'] * 1e3:.3f} ms (target <= 33%; {a['ticks']} ticks)")
    t0 = time.perf_counter()
    s = Simulation(several, 0).run()
    wall = time.perf_counter() - t0
    print(f"  standard run 'several' ({s['controller']}): {s['time_s']:.1f} s simulated in "
          f"{wall:.3f} s wall = {s['time_s'] / wall:.0f}x real time")


def section_sonar() -> None:
    """One sonar scan on the compiled path (``sim/raycast.py``, numba) against Chipmunk's
    queries, the same pose and readings, timed in turns in this process: on the
    100-obstacle corridor and on 'several', after 150 go-to-goal ticks."""
    from timing import best_of_each

    print("== sonar scan: compiled (sim/raycast.py) vs Chipmunk's queries, in turns ==")
    for name, spec in (("100-obstacle corridor", corridor_spec(corridor(100))),
                       ("'several'", worldfile.load(ROOT / "worlds" / "several.toml"))):
        sim = Simulation(spec, 0, "go-to-goal")
        for _ in range(150):
            sim.tick()
        ring, pose = sim.sonar, sim.robot.pose
        if not ring.use_raycast():
            print(f"  {name}: the space holds a shape the compiled path does not model")
            continue
        try:
            import numba  # noqa: F401
        except ImportError:
            print("  numba not installed ('fast' extra): the compiled path runs as plain "
                  "Python, skipped")
            return
        other = Simulation(spec, 0, "go-to-goal").sonar
        other.use_raycast(False)
        other.rng.bit_generator.state = ring.rng.bit_generator.state  # the same noise
        same = ring.scan(*pose)[0].tobytes() == other.scan(*pose)[0].tobytes()
        t = best_of_each({"new": lambda r=ring, p=pose: r.scan(*p),
                          "old": lambda r=other, p=pose: r.scan(*p)}, 9, 300)
        print(f"  {name:24s} compiled {t['new'] * 1e6:6.1f} us, Chipmunk {t['old'] * 1e6:6.1f}"
              f" us: {t['old'] / t['new']:4.2f}x faster (same readings: {same})")


def section_mcl() -> None:
    """A mapped world with Monte Carlo localisation (1000 particles) against its floor."""
    print("== MCL: mapped world, 1000 particles, tick vs the public-API floor ==")
    for name in ("tb3-sandbox", "warehouse"):
        spec = worldfile.load(ROOT / "worlds" / f"{name}.toml",
                              {"localization.kind": "mcl", "localization.particles": 1000})
        k = tick_costs(spec, reps=7, number=20)
        print(_ratio_line(f"{name} ({spec.controller.kind}, MCL)", k, "<= 3x"))


def corridor(n: int = 100, length: float = 30.0, width: float = 6.0,
             seed: int = 2) -> dict[str, Any]:
    """A ``length`` x ``width`` m corridor (its bounds walls) with ``n`` small obstacles
    (boxes and poles, 0.1-0.3 m) kept 0.9 m off its centre line, where the robot drives
    from 1 m to ``length`` - 1 m: the world the IR-SIM comparison builds in both simulators.
    Plain data: start, goal (m), obstacles as ("circle", x, y, r) or ("box", x, y, half)."""
    rng = np.random.default_rng(seed)
    obs: list[tuple[str, float, float, float]] = []
    while len(obs) < n:
        x, y = rng.uniform(0.5, length - 0.5), rng.uniform(0.3, width - 0.3)
        if abs(y - width / 2) < 0.9:
            continue
        h = float(rng.uniform(0.05, 0.15))
        obs.append(("circle" if len(obs) % 2 else "box", float(x), float(y), h))
    return {"start": (1.0, width / 2), "goal": (length - 1.0, width / 2), "size": (length, width),
            "obstacles": obs}


def corridor_spec(c: dict[str, Any]) -> worldfile.WorldSpec:
    """:func:`corridor` as our world (go-to-goal)."""
    obs: list[dict[str, Any]] = []
    for kind, x, y, h in c["obstacles"]:
        obs.append({"circle": {"center": [x, y], "radius": h}} if kind == "circle" else
                   {"polygon": [[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h]]})
    return worldfile.from_dict({
        "name": "corridor-100", "controller": {"kind": "go-to-goal"}, "obstacle": obs,
        "robot": {"start": list(c["start"]), "goal": list(c["goal"])},
        "bounds": {"min": [0.0, 0.0], "max": list(c["size"])},
    })


def irsim_world(c: dict[str, Any], speed: float, radius: float, beams: int,
                max_range: float) -> dict[str, Any]:
    """:func:`corridor` as an IR-SIM world (its YAML as a dict): a circular diff-drive robot
    of ``radius`` m driving to the goal at ``speed`` m/s with IR-SIM's ``dash`` behaviour,
    a ``beams``-beam 2D lidar (``max_range`` m, no noise) on our sonar ring's bearings
    (k * 360 / beams deg; IR-SIM spreads its beams symmetrically about the heading, so the
    mount is turned by half a spacing), the obstacles, and the corridor's bounds as one
    closed linestring obstacle (our world has them as walls the sonar hears), 10 Hz steps
    with collision checks (``collision_mode: stop``)."""
    length, width = c["size"]
    walls = [[0.0, 0.0], [length, 0.0], [length, width], [0.0, width], [0.0, 0.0]]
    return {
        "world": {"height": width, "width": length, "step_time": 0.1, "sample_time": 0.1,
                  "offset": [0, 0], "collision_mode": "stop", "control_mode": "auto"},
        "robot": [{"kinematics": {"name": "diff"}, "shape": {"name": "circle",
                                                            "radius": radius},
                   "state": [*c["start"], 0.0], "goal": [*c["goal"], 0.0],
                   "vel_max": [speed, 1.0], "behavior": {"name": "dash"},
                   "goal_threshold": 0.1,
                   "sensors": [{"name": "lidar2d", "range_min": 0.0, "range_max": max_range,
                                "angle_range": 2 * math.pi * (beams - 1) / beams,
                                "number": beams, "noise": False,
                                "offset": [0.0, 0.0, math.pi / beams]}]}],
        "obstacle": [
            *({"shape": ({"name": "circle", "radius": h} if kind == "circle" else
                         {"name": "rectangle", "length": 2 * h, "width": 2 * h}),
               "state": [x, y, 0.0]}
              for kind, x, y, h in c["obstacles"]),
            {"shape": {"name": "linestring", "vertices": walls}, "state": [0.0, 0.0, 0.0]}],
    }


class _Turns:
    """One simulator's runs, advanced a slice of control steps at a time and timed per
    slice: ``make()`` builds a fresh run (not timed), ``step()`` advances it one 0.1 s
    step, ``done()`` says it has ended. ``sim_s``, ``cpu_s`` (``time.process_time``),
    ``wall_s`` and ``gc_s`` (the garbage collector's passes, every generation, within this
    side's slices) sum over the slices since :meth:`reset`."""

    def __init__(self, make: Any, step: Any, done: Any, dt: float = 0.1):
        self.make, self._step, self._done, self.dt = make, step, done, dt
        self.run: Any = None
        self.last: Any = None  # the run that ended last
        self._gc0 = 0.0
        self.reset()

    def reset(self) -> None:
        self.sim_s = self.cpu_s = self.wall_s = self.gc_s = 0.0
        self.ended = 0  # runs ended

    def _gc(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._gc0 = time.process_time()
        else:
            self.gc_s += time.process_time() - self._gc0

    def slice(self, n: int) -> bool:
        """Advance the current run by up to ``n`` steps; True while it has not ended."""
        if self.run is None:
            self.run = self.make()
        step, done, run = self._step, self._done, self.run
        k = 0
        gc.callbacks.append(self._gc)
        c0, w0 = time.process_time(), time.perf_counter()
        while k < n and not done(run):
            step(run)
            k += 1
        self.cpu_s += time.process_time() - c0
        self.wall_s += time.perf_counter() - w0
        gc.callbacks.remove(self._gc)
        self.sim_s += k * self.dt
        if done(run):
            self.run, self.last = None, run
            self.ended += 1
            return False
        return True


def _ours_step(sim: Any) -> None:
    sim.tick()  # Simulation.run()'s loop without a run directory or callback
    sim.events.clear()


def irsim_turns(c: dict[str, Any], spec: worldfile.WorldSpec, rounds: int = 5,
                ours_slice: int = 10_000, ir_slice: int = 100) -> dict[str, Any] | None:
    """Our go-to-goal and IR-SIM's ``dash`` on :func:`corridor`, in turns within this
    process: ``ours_slice`` of our ticks (by default the rest of the run: one whole run,
    about 0.2 s of CPU), then ``ir_slice`` of IR-SIM's steps (100: about as much CPU), and
    so on until IR-SIM's run has ended; that is a round (about ten of our runs and one of
    IR-SIM's). Slices of about equal time let a burst of load hit both sides alike; slices
    much shorter than a run cost the side whose slice follows the other's cache misses
    and garbage collections (measured: 10-step slices took our real-time factor from about
    570x to 420x and IR-SIM's not at all). The first round warms both up (imports, numba's
    kernels, caches) and is not counted; each of the next ``rounds`` rounds gives both
    real-time factors (simulated s per CPU s, and per wall s). None when IR-SIM is not
    installed."""
    import os

    os.environ.setdefault("MPLBACKEND", "Agg")  # IR-SIM imports pyplot; no display here
    try:
        import irsim
    except ImportError:
        return None
    import tempfile

    import yaml

    world = irsim_world(c, spec.controller.v0, spec.robot.radius, spec.sonar.count,
                        spec.sonar.max_range)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "corridor.yaml"
        path.write_text(yaml.safe_dump(world), encoding="utf-8")

        def make_ir() -> Any:
            # headless: no figure at all (display=False still builds an Agg one)
            return irsim.make(str(path), headless=True, log_level="ERROR")

        ours = _Turns(lambda: Simulation(spec, 0, "go-to-goal"), _ours_step,
                      lambda s: s.end_reason is not None, 1.0 / spec.sim.control_hz)
        ir = _Turns(make_ir, lambda e: e.step(), lambda e: bool(e.done()), 0.1)
        per_round: list[dict[str, float]] = []
        for r in range(rounds + 1):
            ours.reset()
            ir.reset()
            going = True
            while going:
                ours.slice(ours_slice)
                going = ir.slice(ir_slice)
            if r == 0:
                continue
            per_round.append({
                "ours_cpu": ours.sim_s / ours.cpu_s, "ir_cpu": ir.sim_s / ir.cpu_s,
                "ours_wall": ours.sim_s / ours.wall_s, "ir_wall": ir.sim_s / ir.wall_s,
                "ours_runs": ours.ended, "ours_sim": ours.last.t, "ir_sim": ir.sim_s,
                "ours_gc": ours.gc_s / ours.cpu_s, "ir_gc": ir.gc_s / ir.cpu_s})
    return {"rounds": per_round, "end_reason": ours.last.end_reason}


def section_irsim() -> None:
    """Go-to-goal real-time factor against IR-SIM's on the same 100-obstacle corridor, the
    two simulators taking turns in this process (:func:`irsim_turns`).

    The same world: :func:`corridor` (30 x 6 m, 50 boxes and 50 poles of 0.1-0.3 m, the
    four bounds as walls), the same start, goal (28 m straight along the centre line; the
    obstacles' centres are kept 0.9 m off it) and path speed (v0, 0.3 m/s), 16 range beams
    on the same bearings (k * 22.5 deg from the heading), 6.5 m range, 10 Hz control steps;
    no rendering, plotting, display, run directory or log output on either side; each
    side's run built outside the timing. Both runs take about 930 steps to the goal.

    The figure is the median over rounds of (our simulated s per CPU s) / (IR-SIM's), each
    round timed in slices that alternate (:func:`irsim_turns`); the wall-time figure
    beside it is the same ratio on ``time.perf_counter``. ``GC`` is the share of each
    side's CPU spent in the garbage collector during its own slices.

    Ours, per 0.1 s tick (``Simulation.tick``, as ``Simulation.run`` without a run
    directory): the sonar ring's scan from the true pose (16 cones of 30 deg, each 5 thick
    sub-rays of 0.05 m radius through Chipmunk or the compiled cast, exact cone geometry
    for poles and thin pieces, range noise, 1 in quantum, dropouts, specular loss), the
    observation, the go-to-goal controller, the tick's record (kept by nobody), then 10
    physics steps of 0.01 s (motor ramps, Chipmunk's rigid-body step with collision
    detection, noisy odometry integration, the true clearance by a point query) and the
    path length, curvature and stuck/loop watch.

    IR-SIM 2.12, per 0.1 s step (``env.step()`` then ``env.done()``, ``headless=True``:
    no figure is built; ``display=False`` still builds a Matplotlib one): the ``dash``
    behaviour's velocity, one kinematic diff-drive step, the rebuild of its STRtree of the
    102 objects, the robot's trajectory sample, one 16-beam 2D lidar scan (thin rays,
    intersected with the boundary segments of the objects the STRtree returns; no noise),
    and the batched collision and arrival check.

    IR-SIM does less work per step than we do: 16 thin rays against our 80 thick sub-rays
    and cone geometry, no range or odometry noise, one kinematic step against 10 rigid-body
    physics steps, no clearance tracking. (IR-SIM's lidar noise only adds one Gaussian per
    hit beam.) The bench measured before this one compared best-of-3 whole runs timed one
    after the other (a load burst hit one side), with our run's set-up inside the timing
    and IR-SIM's outside, IR-SIM's Matplotlib figure built, no bounds walls in IR-SIM's
    world (its lidar heard nothing at 3 m to the sides) and its beams half a spacing off
    ours. Measured in turns, the walls cost IR-SIM about 17% of its real-time factor
    (53-61x without, 44-51x with, in one run), the figure nothing measurable."""
    c = corridor(100)
    spec = corridor_spec(c)
    r = irsim_turns(c, spec)
    print("== go-to-goal vs IR-SIM: 100-obstacle corridor 30 x 6 m, 16 beams, 10 Hz, "
          "in turns ==")
    if r is None:
        print("  IR-SIM not installed, skipped (pip install ir-sim, or the 'bench' extra)")
        return
    rounds = r["rounds"]
    print(f"  a run: ours {rounds[0]['ours_sim']:.1f} s simulated ({r['end_reason']}), "
          f"IR-SIM {rounds[0]['ir_sim']:.1f} s; {len(rounds)} rounds after a warm-up round, "
          f"each one IR-SIM run and {rounds[0]['ours_runs']} of ours")
    for q in rounds:
        print(f"  CPU: ours {q['ours_cpu']:5.0f}x  IR-SIM {q['ir_cpu']:4.0f}x  ratio "
              f"{q['ours_cpu'] / q['ir_cpu']:5.2f}x   wall: ours {q['ours_wall']:5.0f}x  "
              f"IR-SIM {q['ir_wall']:4.0f}x  ratio {q['ours_wall'] / q['ir_wall']:5.2f}x   "
              f"GC {q['ours_gc']:.0%} / {q['ir_gc']:.0%} of CPU")
    cpu = float(np.median([q["ours_cpu"] / q["ir_cpu"] for q in rounds]))
    wall = float(np.median([q["ours_wall"] / q["ir_wall"] for q in rounds]))
    print(f"  ours / IR-SIM real-time factor, median of the rounds: {cpu:5.2f}x on CPU time, "
          f"{wall:5.2f}x on wall time   (target >= 10x)")


SAFETY_ARGS = ["safety", "--kinds", "paper-random,scattered", "--count", "3", "--seeds", "2",
               "--shipped"]


def _safety_once(tree: Path, out: Path) -> tuple[float, float]:
    """Wall and CPU seconds (this process's children) of the small safety study run with
    the package in ``tree``. On a machine other jobs share, the CPU seconds are the
    steadier figure: the wall time depends on how much of the 2 cores the pool gets."""
    import os
    import resource

    env = {**os.environ, "PYTHONPATH": str(tree)}
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "nomad_pymunk.cli.main", *SAFETY_ARGS, "--out",
                    str(out)], check=True, capture_output=True, env=env, cwd=str(tree))
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _runs_minus_wall(path: Path) -> list[dict[str, str]]:
    import csv

    with open(path, newline="", encoding="utf-8") as f:
        # world_file names the study's own folder for generated worlds: not a result
        return [{k: v for k, v in row.items() if k not in ("wall_time_s", "world_file")}
                for row in csv.DictReader(f)]


def section_safety(before: Path | None = None) -> None:
    """The small safety study's wall time (``nomad-sim safety`` + SAFETY_ARGS, 2 workers),
    and, given ``--before TREE`` (a checkout of the code before), the same study with that
    tree in turns with this one, and whether runs.csv (minus wall_time_s) is the same."""
    import tempfile

    print(f"== safety study: nomad-sim {' '.join(SAFETY_ARGS)} (2 workers) ==")
    with tempfile.TemporaryDirectory() as d:
        now = _safety_once(ROOT, Path(d) / "now")
        print(f"  this tree   {now[0]:6.1f} s wall, {now[1]:6.1f} s CPU")
        if before is None:
            print("  (give --before TREE, a checkout of the old code, for the ratio)")
            return
        old = _safety_once(before, Path(d) / "before")
        print(f"  before      {old[0]:6.1f} s wall, {old[1]:6.1f} s CPU  ({before})")
        same = (_runs_minus_wall(Path(d) / "now" / "sweep" / "runs.csv")
                == _runs_minus_wall(Path(d) / "before" / "sweep" / "runs.csv"))
        print(f"  before / now  {old[0] / now[0]:5.2f}x wall, {old[1] / now[1]:5.2f}x CPU "
              f"(target >= 2x); runs.csv minus wall_time_s, world_file identical: {same}")


def section_scaling() -> None:
    print("== tick vs obstacle count (fixed 20x20 m area, 0.1-0.3 m obstacles) ==")
    base = None
    for n in (10, 100, 1000):
        k = tick_costs(clutter(n))
        base = base or k["tick"]
        print(f"  {n:5d} obstacles  tick {k['tick'] * 1e3:6.3f} ms  "
              f"({k['tick'] / base:4.2f}x of 10)   public floor {k['public'] * 1e3:6.3f} ms   "
              f"ratio {k['tick'] / k['public']:4.2f}x")


_MEM_SNIPPET = """
import sys
sys.path.insert(0, {root!r})
from nomad_pymunk import worldfile
from nomad_pymunk.sim import Simulation
spec = worldfile.load({world!r}, {{"sim.time_limit": {limit}, "sim.stuck_time": 1e6,
                                   "robot.goal": [40.0, 0.0]}})
Simulation(spec, 0, "go-to-goal").run({out!r})
# VmHWM, not ru_maxrss: the latter keeps the forking parent's peak across exec.
hwm = [ln for ln in open("/proc/self/status") if ln.startswith("VmHWM")][0]
print(int(hwm.split()[1]) / 1024)
"""


def section_memory() -> None:
    import tempfile

    print("== peak memory of a headless run writing its run directory ==")
    for limit in (60, 600):
        with tempfile.TemporaryDirectory() as d:
            code = _MEM_SNIPPET.format(root=str(ROOT), world=str(ROOT / "worlds" / "box.toml"),
                                       limit=limit, out=d)
            mb = float(subprocess.run([sys.executable, "-c", code], capture_output=True,
                                      text=True, check=True).stdout.strip())
        print(f"  {limit:4d} s simulated: peak RSS {mb:6.1f} MB   (target < 200 MB, flat)")


def section_help() -> None:
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "nomad_pymunk.cli.main", "--help"], check=True,
                       capture_output=True)
        best = min(best, time.perf_counter() - t0)
    print(f"== nomad-sim --help: {best:.3f} s (target < 0.5 s, includes interpreter start) ==")


def section_controller() -> None:
    """The controller's share of a tick and the planner's time per plan (issue 3)."""
    try:
        from bench_controller import bench_controller
    except ImportError:
        print("== controller: tools/bench_controller.py not available ==")
        return
    bench_controller()


def section_render() -> None:
    try:
        from bench_render import bench_render
    except ImportError:
        print("== render: tools/bench_render.py not available ==")
        return
    bench_render()


def section_sweep() -> None:
    from bench_cores import bench_cores
    from bench_sweep import bench_sweep

    bench_cores()
    bench_sweep()


SECTIONS = {"tick": section_tick, "sonar": section_sonar, "mcl": section_mcl,
            "irsim": section_irsim, "safety": section_safety, "scaling": section_scaling,
            "memory": section_memory, "help": section_help, "controller": section_controller,
            "render": section_render, "sweep": section_sweep}


def main(argv: list[str]) -> None:
    import argparse

    p = argparse.ArgumentParser(prog="tools/bench.py", description=__doc__.split("\n")[0])
    p.add_argument("sections", nargs="*", metavar="SECTION",
                   help=f"one or more of: {', '.join(SECTIONS)} (default: all)")
    p.add_argument("--before", type=Path, metavar="TREE",
                   help="safety: also run the study with the package in TREE (e.g. a "
                        "git worktree of the old commit) and print the ratio")
    args = p.parse_args(argv)
    names = args.sections or list(SECTIONS)
    bad = [n for n in names if n not in SECTIONS]
    if bad:
        p.error(f"unknown section {', '.join(bad)} (choose from {', '.join(SECTIONS)})")
    for name in names:
        if name == "safety":
            section_safety(args.before)
        else:
            SECTIONS[name]()


if __name__ == "__main__":
    main(sys.argv[1:])
