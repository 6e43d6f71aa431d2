"""``nomad-sim report``: compare the groups of a sweep's results, with confidence intervals.

A group is one controller at one combination of swept values (and one world with
``--per-world``), listed in the sweep's index order. Several result directories are
reported together: their runs are pooled and a group is then also told apart by the sweep's
``--label`` and by every ``--set`` value that differs between the directories, all of which
its label names. Per group, over the runs with ``status=ok``:

- ``success``: share of runs that *arrived* (ended at the goal AND the true final position
  within ``robot.arrival_tolerance``: the summary's ``arrived``; a sweep older than that key
  counts ``reached_goal``); 95% Wilson score interval
  (``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``).
- min clearance (true robot centre to obstacle surface, minimum over the run): median,
  5th percentile (linear interpolation), and the share of runs below the C_s in force at
  some instant (``min_safety_margin_m < 0``: a doorway lowers it; a sweep older than that
  key, ``min_clearance_m < safety_distance_m``) with its 95% Wilson interval.
- time to goal, over the runs that arrived: mean and a 95% Student-t interval on
  the mean (mean +- t_{0.975, n-1} s / sqrt(n); none for n < 2).
- curvature cost (a non-negative quantity, 1/m), over the runs that arrived: mean
  and a 95% bootstrap percentile interval of the mean (``scipy.stats.bootstrap``, 9999
  resamples, seed 0: the same rows give the same interval). It lies within [min, max] of
  the data, so never below 0, where a t interval on a skewed sample goes negative.

Only ``status=ok`` rows count toward ``n``; failed runs are counted in ``errors``. Numbers
below 1e-9 in magnitude (float noise) print as 0.

Paired comparison: with two controllers or more, every controller is compared with a
reference (``fused``, the paper's method, when it ran; else the first controller) on the
runs they share: the same world, seed, swept values and label. A sweep gives every
controller the same seed per (world, replicate) (common random numbers: the same sonar and
odometry noise), so these are paired samples. Per controller: the pairs, how many only the
reference / only this controller arrived, the exact McNemar test on those discordant pairs
(two-sided binomial p with p = 1/2, ``scipy.stats.binomtest``), and the median paired
difference of the min clearance (this minus the reference, m).

The layers under this command: :mod:`.stats` (the intervals and the McNemar test),
:mod:`.results` (reading and merging results directories), :mod:`.groups` (the groups and
the pairs). Here: the table, the JSON, the plot, the sorted CSV and the command.
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from ..errors import UsageError
from .groups import GroupStats, Paired, group_stats, paired
from .results import Results, load_results, merge_results
from .sweep import NONDETERMINISTIC

#: Magnitudes below this print as 0 (float noise, e.g. 2.8e-17).
ZERO = 1e-9


def clean(x: Any) -> Any:
    """Floats below :data:`ZERO` in magnitude as 0.0 (also in lists, tuples, dicts)."""
    if isinstance(x, float):
        return 0.0 if abs(x) < ZERO else x
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return type(x)(clean(v) for v in x)
    return x


def _finite(x: Any) -> Any:
    """:func:`clean`, with NaN and infinities as None (JSON's null), in lists, tuples and
    dicts: the values themselves, not a text replacement that would also rewrite a label
    or a swept value containing "NaN"."""
    if isinstance(x, float):
        return clean(x) if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def _f(x: float, fmt: str = ".3f") -> str:
    return "-" if not math.isfinite(x) else format(clean(float(x)), fmt)


def _ci(ci: tuple[float, float], fmt: str = ".3f") -> str:
    if not all(math.isfinite(c) for c in ci):
        return ""
    return f"[{_f(ci[0], fmt)}, {_f(ci[1], fmt)}]"


def format_table(stats: list[GroupStats], res: Results) -> str:
    """The text table ``nomad-sim report`` prints."""
    head = ["group", "n", "err", "success", "95% CI", "clear med", "p5", "<C_s", "95% CI",
            "goal n", "t_goal s", "95% CI", "curv 1/m", "95% CI"]
    body = [[g.label, str(g.n), str(g.errors), _f(g.success, ".2f"), _ci(g.success_ci, ".2f"),
             _f(g.clearance_median), _f(g.clearance_p5), _f(g.below_cs, ".2f"),
             _ci(g.below_cs_ci, ".2f"), str(g.n_goal), _f(g.time_to_goal, ".1f"),
             _ci(g.time_to_goal_ci, ".1f"), _f(g.curvature), _ci(g.curvature_ci)]
            for g in stats]
    widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                       for i, (c, w) in enumerate(zip(r, widths, strict=True)))
             for r in [head, *body]]
    lines.insert(1, "-" * len(lines[0]))
    done = len(res.rows)
    status = "" if done >= res.planned else f"  (PARTIAL: {done} of {res.planned} runs)"
    foot = (f"{done} runs in {res.name}{status}. success: arrived (the true final position "
            "within robot.arrival_tolerance of the goal; Wilson 95% CI); goal n: runs that "
            "stopped at their goal estimate; "
            "clearance: min over a run, m, median and 5th percentile; <C_s: share that came "
            "below the safety distance in force; t_goal and curvature cost over runs that "
            "arrived, mean "
            "with Student-t 95% CI (t_goal) and bootstrap percentile 95% CI (curvature).")
    text = "\n".join([*lines, "", foot])
    pairs = format_paired(paired(res)) if res.rows else ""
    return f"{text}\n\n{pairs}" if pairs else text


def format_paired(pairs: list[Paired]) -> str:
    """The paired comparison table ``nomad-sim report`` prints below the groups."""
    if not pairs:
        return ""
    head = ["controller", "pairs", "both arrived", f"only {pairs[0].reference}",
            "only this", "neither", "McNemar p", "clear diff med m"]
    body = [[p.controller, str(p.pairs), str(p.both), str(p.only_reference),
             str(p.only_this), str(p.neither), _f(p.mcnemar_p, ".3f"),
             _f(p.clearance_diff_median, "+.3f")] for p in pairs]
    widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                       for i, (c, w) in enumerate(zip(r, widths, strict=True)))
             for r in [head, *body]]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join([f"paired with {pairs[0].reference} on the same world, seed and swept "
                      "values (common random numbers):", *lines])


def plot(stats: list[GroupStats], res: Results, path: str | Path) -> None:
    """Four panels: success, min clearance, time to goal, curvature cost per group.

    With exactly one numeric swept key the x axis is its value (one line per controller,
    and world); otherwise one tick per group.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    numeric = len(res.swept) == 1 and all(
        isinstance(g.values[res.swept[0]], int | float) for g in stats)
    series: dict[str, list[tuple[float, GroupStats]]] = {}
    ticks: list[str] = []
    for i, g in enumerate(stats):
        if numeric:
            name = g.controller if g.world is None else f"{g.world} {g.controller}"
            series.setdefault(name, []).append((float(g.values[res.swept[0]]), g))
        else:
            series.setdefault("", []).append((float(i), g))
            ticks.append(g.label)
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
    panels = [
        (axes[0][0], "success rate (Wilson 95%)", lambda g: g.success, lambda g: g.success_ci),
        (axes[0][1], "min clearance, m (median, bar to 5th pct)", lambda g: g.clearance_median,
         lambda g: (g.clearance_p5, g.clearance_median)),
        (axes[1][0], "time to goal, s (mean, t 95%)", lambda g: g.time_to_goal,
         lambda g: g.time_to_goal_ci),
        (axes[1][1], "curvature cost, 1/m (mean, bootstrap 95%)", lambda g: g.curvature,
         lambda g: g.curvature_ci),
    ]
    for ax, title, val, ci in panels:
        for name, pts in series.items():
            xs = [x for x, _ in pts]
            ys = [val(g) for _, g in pts]
            lo = [max(0.0, y - ci(g)[0]) if math.isfinite(ci(g)[0]) else 0.0
                  for y, (_, g) in zip(ys, pts, strict=True)]
            hi = [max(0.0, ci(g)[1] - y) if math.isfinite(ci(g)[1]) else 0.0
                  for y, (_, g) in zip(ys, pts, strict=True)]
            ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3,
                        linestyle="-" if numeric else "none", label=name or None)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    cs = {float(r["safety_distance_m"]) for r in res.rows if r["safety_distance_m"]}
    if len(cs) == 1:
        axes[0][1].axhline(cs.pop(), color="red", linestyle="--", linewidth=1, label="C_s")
    if numeric:
        for ax in axes[1]:
            ax.set_xlabel(res.swept[0])
        axes[0][0].legend(fontsize=8)
    else:
        for ax in axes[1]:
            ax.set_xticks(range(len(ticks)), ticks, rotation=60, ha="right", fontsize=7)
    title = " + ".join(s.name for s in res.sources) if res.sources else res.dir.name
    fig.suptitle(f"{title}: {len(res.rows)} runs", fontsize=11)
    fig.tight_layout()
    from ..output.plots import save

    try:
        save(fig, path, dpi=110)  # atomic, missing folders made, as `nomad-sim plot -o`
    finally:
        plt.close(fig)


def _not_a_sweep_file(out: Path, dirs: list[str]) -> None:
    """UsageError if ``out`` would overwrite a file of a sweep being read: its runs.csv (the
    sweep could then no longer be read or resumed) or anything else in its folder."""
    target = out.resolve()
    for d in dirs:
        if target.parent == Path(d).resolve() and target.exists():
            raise UsageError(f"--sorted-csv {out}: would overwrite {target.name} of the sweep "
                             f"{d}; write it elsewhere, e.g. {Path(d).name}-sorted.csv")


def write_sorted_csv(res: Results, path: str | Path) -> None:
    """runs.csv in index order without the nondeterministic columns (for diffs), written
    atomically; missing folders are made."""
    import csv
    import io

    from ..atomicfile import write_text

    cols = [c for c in res.manifest["columns"] if c not in NONDETERMINISTIC]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for row in res.rows:
        w.writerow([row.get(c, "") for c in cols])
    write_text(Path(path), buf.getvalue(), make_folders=True)


def _quiet_broken_pipe() -> None:
    """The reader of stdout left (``nomad-sim report OUT | head -1``): send the rest of
    the output to /dev/null, so that neither this write nor the flush at exit complains."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


def cmd_report(args: Any) -> int:
    """``nomad-sim report DIR [DIR ...]``: 0, or 2 for a missing, corrupt or unfinished
    directory. A reader that closes the pipe early (``| head``) ends it quietly, with 0."""
    dirs = getattr(args, "dirs", None) or [args.dir]
    for opt, out, name in (("--sorted-csv", args.sorted_csv, "runs-sorted.csv"),
                           ("--plot", args.plot, "report.png")):
        if out and Path(out).is_dir():
            raise UsageError(f"{opt} {out}: is a folder; give a file name such as "
                             f"{Path(out) / name}")
    if args.sorted_csv:
        _not_a_sweep_file(Path(args.sorted_csv), dirs)
    if args.plot:
        from ..output.plots import figure_format

        figure_format(args.plot)  # before anything is printed or written
    res = merge_results([load_results(d, partial=args.partial) for d in dirs])
    if not res.rows:
        raise UsageError(f"{res.name}: no runs yet")
    stats = group_stats(res, per_world=args.per_world)
    if args.json:
        text = json.dumps([_finite({**asdict(g), "label": g.label}) for g in stats],
                          indent=2, default=str, allow_nan=False)
    else:
        text = format_table(stats, res)
    try:
        print(text)
        sys.stdout.flush()
    except BrokenPipeError:
        _quiet_broken_pipe()
        return 0
    if res.torn or len(res.rows) < res.planned:
        print(f"warning: partial sweep: {len(res.rows)} of {res.planned} runs", file=sys.stderr)
    if args.sorted_csv:
        write_sorted_csv(res, args.sorted_csv)
    if args.plot:
        plot(stats, res, args.plot)
        print(f"plot written to {args.plot}", file=sys.stderr)
    return 0
