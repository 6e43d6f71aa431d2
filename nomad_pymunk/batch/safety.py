"""Monte Carlo safety study: generated worlds x seeds, full noise, fused vs switching (or
any controllers: the baselines vfh+, potential-field, bug2, an import path, an entry point).

    nomad-sim safety --out study/ [--kinds paper-random,scattered] [--count 10]
        [--seeds 5] [--controllers fused,switching] [--shipped] [--workers 2] [--worst 4]

Steps:

1. ``nomad_pymunk.authoring.generate.write_worlds`` writes ``--count`` checked worlds of each
   ``--kind`` into ``OUT/worlds/`` (``--shipped`` adds the shipped worlds; ``--worlds``
   takes world files instead);
2. the sweep machinery (``nomad_pymunk.batch.sweep.plan_sweep`` + ``run_sweep``, a local
   process pool, resumable) runs every world x ``--seeds`` seeds x controller with the
   sonar and the odometry noise forced on (``--set sonar.noise=true``,
   ``odometry.noise=true``); ``fused`` runs with the C_OA in force in the world file
   (the default 0.9, the paper's tuned value) unless ``--c-oa`` sets one for all, e.g.
   the smallest safe weight that ``nomad-sim tune`` finds. Rows land in ``OUT/sweep/runs.csv``;
3. ``OUT/safety_report.md``: per controller (and per world family and per world) the
   success rate (arrived; Wilson 95% interval), every controller paired with ``fused`` on
   the same world and seed (McNemar's exact test on the runs only one of them finished),
   collisions, the share of runs whose minimum clearance fell below ``C_s`` and below
   ``C_s - 0.05 m``, by how much (mean and worst shortfall), the min-clearance
   distribution; and the worst runs (collisions first, then the smallest clearance
   margin), re-run deterministically from their seed into ``OUT/worst/`` and drawn with
   ``nomad_pymunk.output.plots.run_figure``.

The same arguments give the same runs.csv and report (seeds come from ``--master-seed``
through the sweep's common random numbers: both controllers see the same noise).
"""

from __future__ import annotations

import math
import statistics
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

NOISE_SETS = ("sonar.noise=true", "odometry.noise=true")
TOLERANCE = 0.05  # m: the C_s - 0.05 m line of the acceptance criterion
DEFAULT_KINDS = ("paper-random", "scattered")


@dataclass
class RunRow:
    """One run of the study, parsed from the sweep's runs.csv."""

    index: int
    world: str
    world_file: str
    family: str
    seed: int
    controller: str
    status: str
    error: str
    reached_goal: bool  # stopped at its goal estimate
    end_reason: str
    time_s: float
    min_clearance_m: float
    safety_distance_m: float
    collisions: int
    c_oa: float
    arrived: bool = False  # at the goal AND truly within robot.arrival_tolerance: success
    safety_margin_m: float = math.nan  # min over the run of clearance - the C_s in force

    @property
    def margin(self) -> float:
        """The smallest true clearance minus the C_s in force at that instant, m (negative:
        the safety distance was violated; in a doorway the navigator lowers C_s, and the
        margin is judged against the lowered one). Older rows: min clearance - C_s."""
        if math.isfinite(self.safety_margin_m):
            return self.safety_margin_m
        return self.min_clearance_m - self.safety_distance_m


@dataclass
class Stats:
    """Safety figures of a group of runs."""

    label: str
    runs: int
    errors: int
    reached: int  # runs that arrived (the success count)
    collisions: int
    runs_with_collision: int
    below_cs: int
    below_cs_tol: int
    shortfall_mean: float
    shortfall_max: float
    clearance_min: float
    clearance_p5: float
    clearance_median: float
    c_oa: list[float] = field(default_factory=list)
    believed: int = 0  # runs whose controller stopped at its goal estimate (belief)

    @property
    def ok(self) -> int:
        return self.runs - self.errors

    @property
    def keep_share(self) -> float:
        """Share of (ok) runs whose min clearance stayed >= C_s - 0.05 m."""
        return (self.ok - self.below_cs_tol) / self.ok if self.ok else math.nan


def _f(x: str) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _i(x: str) -> int:
    v = _f(x)
    return int(v) if math.isfinite(v) else 0


def family_of(world: str) -> str:
    """``paper-random-s3-007`` -> ``paper-random`` (any generator kind, ``office`` too); a
    shipped world is ``shipped``."""
    from ..authoring import GENERATOR_KINDS

    for kind in GENERATOR_KINDS:
        if world.startswith(kind + "-s"):
            return kind
    return "shipped"


def parse_rows(rows: Iterable[dict[str, str]]) -> list[RunRow]:
    """runs.csv rows (strings) -> RunRow."""
    import json

    from .results import row_extra

    out = []
    for r in rows:
        try:
            params = json.loads(r.get("params") or "{}")
        except ValueError:
            params = {}
        c_oa = _f(str(params.get("controller", {}).get("C_OA", "nan")))
        extra = row_extra(r)
        reached = r.get("reached_goal") == "true"
        arrived = extra.get("arrived")
        out.append(RunRow(
            index=int(r["index"]), world=r["world"], world_file=r["world_file"],
            family=family_of(r["world"]), seed=int(r["seed"]), controller=r["controller"],
            status=r["status"], error=r.get("error", ""),
            reached_goal=reached, end_reason=r.get("end_reason", ""),
            time_s=_f(r.get("time_s", "")), min_clearance_m=_f(r.get("min_clearance_m", "")),
            safety_distance_m=_f(r.get("safety_distance_m", "")),
            collisions=_i(r.get("collisions", "")), c_oa=c_oa,
            arrived=arrived if isinstance(arrived, bool) else reached,
            safety_margin_m=_f(str(r.get("min_safety_margin_m",
                                         extra.get("min_safety_margin_m", "")))),
        ))
    return out


def _quantile(xs: Sequence[float], q: float) -> float:
    if not xs:
        return math.nan
    s = sorted(xs)
    i = min(len(s) - 1, max(0, int(math.floor(q * (len(s) - 1) + 0.5))))
    return s[i]


def stats(label: str, rows: Sequence[RunRow]) -> Stats:
    """The figures of one group."""
    ok = [r for r in rows if r.status == "ok"]
    short = [-r.margin for r in ok if r.margin < 0]
    cl = [r.min_clearance_m for r in ok]
    return Stats(
        label=label, runs=len(rows), errors=len(rows) - len(ok),
        reached=sum(r.arrived for r in ok), believed=sum(r.reached_goal for r in ok),
        collisions=sum(r.collisions for r in ok),
        runs_with_collision=sum(r.collisions > 0 for r in ok),
        below_cs=len(short), below_cs_tol=sum(s > TOLERANCE for s in short),
        shortfall_mean=statistics.fmean(short) if short else 0.0,
        shortfall_max=max(short, default=0.0),
        clearance_min=min(cl, default=math.nan), clearance_p5=_quantile(cl, 0.05),
        clearance_median=statistics.median(cl) if cl else math.nan,
        c_oa=sorted({r.c_oa for r in ok if math.isfinite(r.c_oa)}),
    )


def worst_runs(rows: Sequence[RunRow], k: int) -> list[RunRow]:
    """Collisions first (most), then the smallest clearance margin."""
    ok = [r for r in rows if r.status == "ok"]
    return sorted(ok, key=lambda r: (-r.collisions, r.margin, r.index))[:k]


# --------------------------------------------------------------------------- running


def make_worlds(out: Path, kinds: Sequence[str], count: int, seed: int) -> list[Path]:
    """Generate ``count`` worlds of each kind into ``out`` (reusing files already there)."""
    from ..authoring import generate

    paths: list[Path] = []
    for kind in kinds:
        existing = sorted(out.glob(f"{kind}-s{seed}-*.toml"))
        if len(existing) >= count:
            paths += existing[:count]
        else:
            paths += generate.write_worlds(kind, count, seed, out, force=True)
    return paths


def building_world(path: Path) -> bool:
    """True for a world with a floor plan (a ``[map]`` or any ``mapped = true`` obstacle:
    the shipped warehouse, tb3-sandbox, office): not one of the paper's scenarios."""
    import tomllib

    data = tomllib.loads(path.read_text(encoding="utf-8"))
    return "map" in data or any(isinstance(o, dict) and o.get("mapped") is True
                                for o in data.get("obstacle", []))


def shipped_world_paths() -> list[Path]:
    """Every shipped world of the paper's kind (the building worlds, see
    :func:`building_world`, are left out: they are for the route planner and MCL, not for
    the paper's safety claim), sorted by name."""
    from ..worldfile import shipped_worlds

    return [p for _, p in sorted(shipped_worlds().items()) if not building_world(p)]


@dataclass
class Recorded:
    """A finished run held in memory (:func:`recording_runner`): what its run directory
    holds, so that a worst run is drawn without running it again."""

    ticks: list[tuple[Any, list[dict[str, Any]]]]  # (TickRecord, that tick's events)
    t: float  # s, the time the run ended
    end_reason: str
    summary: dict[str, Any]
    n_sonar: int

    def write(self, run_dir: Path) -> None:
        """The run directory ``run_world(spec, seed, controller, run_dir)`` writes: the same
        RunWriter calls in the same order as ``Simulation.run``, so trajectory.csv and
        events.jsonl are the same bytes and summary.json differs in wall_time_s only
        (tests/test_safety.py compares them)."""
        from ..sim.rundir import RunWriter

        w = RunWriter(run_dir, self.n_sonar)
        for rec, events in self.ticks:
            w.tick(rec)
            for ev in events:
                w.event(ev)
        w.event({"type": "end", "t": self.t, "reason": self.end_reason})
        w.finish(self.summary)


def recording_runner(spec: Any, seed: int, controller: str | None,
                     run_dir: str | None = None) -> dict[str, Any]:
    """``run_world`` that also hands the run's records back to the planning process (as a
    :class:`Recorded` under the sweep's KEEP key) when it completes: the study keeps the
    few that can be among the worst and draws those without re-running them (the re-runs
    were about a quarter of a small study's wall time; holding the records costs a list
    append a tick, and sending them to the parent about 35 us a tick of pickling, 2 % to
    3 % of a run)."""
    from ..sim import Simulation
    from .sweep.backends import KEEP

    sim = Simulation(spec, seed, controller)
    ticks: list[tuple[Any, list[dict[str, Any]]]] = []
    summary = sim.run(run_dir, on_record=lambda rec, events: ticks.append((rec,
                                                                           list(events))))
    if summary.get("complete", True) and run_dir is None:
        summary[KEEP] = Recorded(ticks, float(sim.t), str(sim.end_reason), dict(summary),
                                 spec.sonar.count)
    return summary


class WorstKeeper:
    """The sweep's ``on_row``: of the :class:`Recorded` runs as they arrive, keeps those that
    can still be among the ``k`` worst of their controller (the order of
    :func:`worst_runs`) and drops the others at once. ``recorded``: run index -> Recorded.
    A worst run it does not hold (one from an earlier, resumed invocation) is re-run."""

    def __init__(self, k: int):
        self.k = int(k)
        self.recorded: dict[int, Recorded] = {}
        self._best: dict[str, list[tuple[tuple[float, float, int], int]]] = {}

    def __call__(self, row: dict[str, Any], kept: Any) -> None:
        if not isinstance(kept, Recorded) or self.k <= 0:
            return
        (r,) = parse_rows([row])
        if r.status != "ok" or math.isnan(r.margin):
            return
        best = self._best.setdefault(r.controller, [])
        best.append(((-r.collisions, r.margin, r.index), r.index))
        best.sort()
        self.recorded[r.index] = kept
        for _, index in best[self.k:]:
            self.recorded.pop(index, None)
        del best[self.k:]


def run_study(worlds: Sequence[Path | str], seeds: int, controllers: Sequence[str],
              out: Path, workers: int = 2, master_seed: int = 0,
              sets: Sequence[str] = NOISE_SETS,
              keeper: WorstKeeper | None = None, progress: bool = False) -> list[RunRow]:
    """Run the worlds x seeds x controllers through the sweep machinery into
    ``out/sweep`` (resuming what is there) and return the parsed rows in index order.
    ``keeper``: hold the worst runs' records in it (see :class:`WorstKeeper`);
    ``progress``: the sweep's bar on stderr."""
    from . import sweep

    plan = sweep.plan_sweep([str(w) for w in worlds], seeds, (), list(controllers),
                            list(sets), master_seed,
                            runner=recording_runner if keeper is not None else None)
    outcome = sweep.run_sweep(plan, out / "sweep", workers=workers, progress=progress,
                              log=lambda m: print(m, file=sys.stderr), on_row=keeper)
    if outcome.interrupted:
        raise KeyboardInterrupt
    return parse_rows(sweep.canonical_rows(out / "sweep"))


def picture(row: RunRow, out: Path, sets: Sequence[str] = NOISE_SETS,
            recorded: Recorded | None = None) -> Path | None:
    """Write one run's directory ``out/worst/INDEX`` (from ``recorded``, else by re-running
    it: same world, seed, controller, the same bytes) and draw it; the PNG path, or None
    if drawing is unavailable."""
    from .. import worldfile
    from ..sim import run_world, rundir

    over = dict(worldfile.parse_override(s) for s in sets)
    spec = worldfile.load(worldfile.resolve_world(row.world_file), over)
    run_dir = out / "worst" / f"{row.index:06d}"
    if recorded is not None:
        recorded.write(run_dir)
        summary = recorded.summary
    else:
        summary = run_world(spec, row.seed, row.controller, run_dir)
    if not math.isclose(summary["min_clearance_m"], row.min_clearance_m, abs_tol=1e-9):
        print(f"warning: re-run of run {row.index} gave min clearance "
              f"{summary['min_clearance_m']} != {row.min_clearance_m}", file=sys.stderr)
    try:
        from ..output import plots
    except ImportError:
        return None
    fig = plots.run_figure(rundir.read_run(run_dir), spec,
                           title=f"{row.world} {row.controller} seed {row.seed}")
    png = out / "worst" / f"{row.index:06d}.png"
    plots.save(fig, png, dpi=80)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return png


def _picture_task(job: tuple[RunRow, Path, tuple[str, ...], Recorded | None]
                  ) -> tuple[int, Path | None]:
    row, out, sets, recorded = job
    return row.index, picture(row, out, sets, recorded)


def draw_worst(rows: Sequence[RunRow], out: Path, sets: Sequence[str] = NOISE_SETS,
               workers: int = 2, recorded: dict[int, Recorded] | None = None
               ) -> dict[int, Path | None]:
    """:func:`picture` of every row, on ``workers`` forked processes (each re-run and
    drawing is independent and deterministic, so the files are those a serial loop
    writes); ``{run index: PNG or None}``. Serial with one worker, one row, or no fork.
    ``recorded``: runs held in memory (:class:`WorstKeeper`), written instead of re-run.

    Measured (tools/bench.py safety): the 6 worst-run pictures were ~1/4 of a small
    study's wall time when drawn one after another; with re-runs, about a third of it
    on 2 workers (the worst runs are the long ones), hence ``recorded``."""
    import multiprocessing

    held = recorded or {}
    jobs = [(r, out, tuple(sets), held.get(r.index)) for r in rows]
    n = min(max(1, workers), len(jobs))
    if n <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return dict(map(_picture_task, jobs))
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("fork")) as pool:
        return dict(pool.map(_picture_task, jobs))


# --------------------------------------------------------------------------- report


def _pct(k: int, n: int) -> str:
    return f"{100 * k / n:.1f}%" if n else "-"


def table(groups: Sequence[Stats]) -> list[str]:
    """Markdown table of groups."""
    from .stats import wilson

    lines = [
        "| group | runs | errors | success: arrived (95% CI) | believed | collisions (runs) | "
        "< C_s | < C_s - 0.05 | shortfall mean / max, m | min clearance min / p5 / median, m |",
        "|---|---:|---:|---|---:|---:|---:|---:|---|---|",
    ]
    for s in groups:
        lo, hi = wilson(s.reached, s.ok)
        lines.append(
            f"| {s.label} | {s.runs} | {s.errors} | {_pct(s.reached, s.ok)} "
            f"({100 * lo:.0f}-{100 * hi:.0f}%) | {_pct(s.believed, s.ok)} | "
            f"{s.collisions} ({s.runs_with_collision}) | "
            f"{_pct(s.below_cs, s.ok)} | {_pct(s.below_cs_tol, s.ok)} | "
            f"{s.shortfall_mean:.3f} / {s.shortfall_max:.3f} | "
            f"{s.clearance_min:.3f} / {s.clearance_p5:.3f} / {s.clearance_median:.3f} |")
    return lines


def paired_table(rows: Sequence[RunRow], controllers: Sequence[str]) -> list[str]:
    """Markdown lines: every controller against the reference (``fused`` if it ran, else the
    first) on the same world and seed (the sweep's common random numbers: the same noise),
    the way ``nomad-sim report`` pairs them (:func:`nomad_pymunk.batch.stats.mcnemar`)."""
    if len(controllers) < 2:
        return []
    from .stats import mcnemar

    ref = "fused" if "fused" in controllers else controllers[0]
    by_case: dict[tuple[str, int], dict[str, RunRow]] = {}
    for r in rows:
        if r.status == "ok":
            by_case.setdefault((r.world_file, r.seed), {})[r.controller] = r
    lines = ["", f"### Paired with {ref} (same world, same seed)", "",
             f"| controller | pairs | both arrived | only {ref} | only this | neither | "
             "McNemar p | min clearance diff median, m | collisions this / ref |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for c in controllers:
        if c == ref:
            continue
        pairs = [(v[ref], v[c]) for v in by_case.values() if ref in v and c in v]
        b = sum(x.arrived and not y.arrived for x, y in pairs)
        k = sum(y.arrived and not x.arrived for x, y in pairs)
        both = sum(x.arrived and y.arrived for x, y in pairs)
        diffs = [y.min_clearance_m - x.min_clearance_m for x, y in pairs
                 if math.isfinite(y.min_clearance_m - x.min_clearance_m)]
        p = mcnemar(b, k)
        lines.append(
            f"| {c} | {len(pairs)} | {both} | {b} | {k} | {len(pairs) - both - b - k} | "
            f"{'-' if math.isnan(p) else f'{p:.3f}'} | "
            f"{statistics.median(diffs) if diffs else math.nan:+.3f} | "
            f"{sum(y.collisions for _, y in pairs)} / {sum(x.collisions for x, _ in pairs)} |")
    return lines


def check_controllers(text: str) -> list[str]:
    """``--controllers`` as a list, each checked by the registry (a built-in name, an
    installed entry point or an import path ``module:Class``); a UsageError naming the bad
    one before anything is generated or run."""
    from ..control import registry
    from ..errors import UsageError

    controllers = [c.strip() for c in text.split(",") if c.strip()]
    if not controllers:
        raise UsageError("--controllers: give at least one controller")
    if len(set(controllers)) != len(controllers):
        raise UsageError("--controllers: a controller is listed twice")
    for c in controllers:
        problem = registry.check_kind(c)
        if problem is not None:
            raise UsageError(f"--controllers {c!r}: {problem}")
    return controllers


def write_report(rows: Sequence[RunRow], out: Path, args_text: str,
                 pictures: dict[int, Path | None], worst: int = 3) -> Path:
    """OUT/safety_report.md."""
    from ..atomicfile import write_text

    controllers = list(dict.fromkeys(r.controller for r in rows))  # in the order given
    lines = ["# Safety study", "", f"Command: `{args_text}`", "",
             f"{len(rows)} runs: {len({r.world for r in rows})} worlds x "
             f"{len({(r.world, r.seed) for r in rows}) // max(1, len({r.world for r in rows}))}"
             f" seeds x {len(controllers)} controllers, sonar and odometry noise on. "
             "Clearance is the true robot centre to the nearest obstacle surface, minimum over "
             "the run (checked at every physics step); C_s is the world's safety distance. "
             "Success: arrived (the true final position within robot.arrival_tolerance).",
             "", "## Per controller", ""]
    lines += table([stats(c, [r for r in rows if r.controller == c]) for c in controllers])
    lines += paired_table(rows, controllers)
    for c in controllers:
        c_oa = stats(c, [r for r in rows if r.controller == c]).c_oa
        lines.append(f"\nC_OA in force for {c}: {', '.join(f'{x:g}' for x in c_oa) or '-'}")
    lines += ["", "## Per controller and world family", ""]
    lines += table([stats(f"{c} / {fam}", [r for r in rows
                                           if r.controller == c and r.family == fam])
                    for c in controllers for fam in sorted({r.family for r in rows})])
    lines += ["", "## Per world", ""]
    lines += table([stats(f"{c} / {w}", [r for r in rows if r.controller == c and r.world == w])
                    for w in sorted({r.world for r in rows}) for c in controllers])
    errors = [r for r in rows if r.status != "ok"]
    if errors:
        lines += ["", "## Failed runs", ""]
        lines += [f"- run {r.index} {r.world} {r.controller} seed {r.seed}: {r.error}"
                  for r in errors]
    lines += ["", "## Worst runs", ""]
    for c in controllers:
        lines += [f"### {c}", ""]
        for r in worst_runs([x for x in rows if x.controller == c], worst):
            lines.append(f"- run {r.index}: `{r.world_file}` seed {r.seed}: min clearance "
                         f"{r.min_clearance_m:.3f} m (margin {r.margin:+.3f} m), collisions "
                         f"{r.collisions}, {r.end_reason}")
            png = pictures.get(r.index)
            if png is not None:
                lines.append(f"\n  ![run {r.index}]({png.relative_to(out).as_posix()})\n")
            elif r.index in pictures:
                lines.append("  (no picture: nomad_pymunk.plots unavailable)")
        lines.append("")
    path = out / "safety_report.md"
    write_text(path, "\n".join(lines) + "\n")
    return path


def cmd_safety(args: Any) -> int:
    """``nomad-sim safety``: generate, run, report (exit 0; 2 on bad input)."""
    from ..errors import UsageError

    controllers = check_controllers(args.controllers)  # before any world is written
    sets = [*NOISE_SETS, *([f"controller.C_OA={args.c_oa!r}"] if args.c_oa is not None
                           else [])]
    kinds = [k for k in args.kinds.split(",") if k]
    from ..authoring import GENERATOR_KINDS

    bad = [k for k in kinds if k not in GENERATOR_KINDS]
    if bad:
        raise UsageError(f"--kinds: unknown kind {bad[0]!r}; choose from "
                         f"{', '.join(GENERATOR_KINDS)}")
    worlds: list[Path | str] = list(args.worlds)
    from ..worldfile import load_world

    for w in worlds:  # every given world checked before any generated one is written
        load_world(w)
    if kinds:
        worlds += make_worlds(args.out / "worlds", kinds, args.count, args.world_seed)
    if args.shipped:
        worlds += shipped_world_paths()
    if not worlds:
        raise UsageError("no worlds: give --kinds, --worlds or --shipped")
    keeper = WorstKeeper(args.worst)
    rows = run_study(worlds, args.seeds, controllers, args.out, args.workers, args.master_seed,
                     sets, keeper, args.progress)
    worst = [r for c in controllers
             for r in worst_runs([x for x in rows if x.controller == c], args.worst)]
    pictures = draw_worst(worst, args.out, sets, args.workers, keeper.recorded)
    report = write_report(rows, args.out, " ".join(["nomad-sim safety",
                                                    *sys.argv[2:]]), pictures,
                          args.worst)
    print(report)
    for c in controllers:
        s = stats(c, [r for r in rows if r.controller == c])
        print(f"{c:15s} runs {s.runs}  arrived {_pct(s.reached, s.ok)}  believed "
              f"{_pct(s.believed, s.ok)}  collisions "
              f"{s.collisions}  < C_s {_pct(s.below_cs, s.ok)}  < C_s-0.05 "
              f"{_pct(s.below_cs_tol, s.ok)}  worst shortfall {s.shortfall_max:.3f} m  "
              f"min clearance {s.clearance_min:.3f} m")
    return 0

