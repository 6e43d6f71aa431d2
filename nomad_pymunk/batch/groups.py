"""The groups of a sweep report and their numbers: per (controller, swept values[, world])
success with its Wilson interval, min clearance (median, 5th percentile, share below C_s),
time to goal and curvature cost with intervals; and every controller paired with a
reference on the runs they share (same world, seed, swept values, label).

Statistics are :mod:`.stats`'; rows are read by :mod:`.results`.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from typing import Any

from .results import Results, cell_bool, cell_number, cell_value, row_arrived, row_margin
from .stats import mcnemar, mean_ci, positive_mean_ci, wilson
from .sweep import RUNS_CSV


@dataclass
class GroupStats:
    """The comparison numbers of one group (NaN where undefined)."""

    controller: str
    values: dict[str, Any]
    world: str | None
    tag: str | None  # the sweep's --label, if it has one
    n: int
    errors: int
    success: float
    success_ci: tuple[float, float]
    clearance_median: float
    clearance_p5: float
    below_cs: float
    below_cs_ci: tuple[float, float]
    n_goal: int
    time_to_goal: float
    time_to_goal_ci: tuple[float, float]
    curvature: float
    curvature_ci: tuple[float, float]

    @property
    def label(self) -> str:
        parts = [self.controller] + [f"{k.split('.')[-1]}={v}" for k, v in self.values.items()]
        if self.tag:
            parts.insert(0, self.tag)
        if self.world is not None:
            parts.insert(0, self.world)
        return " ".join(parts)


def group_stats(res: Results, per_world: bool = False) -> list[GroupStats]:
    """One :class:`GroupStats` per (controller, swept values[, world]), in index order."""
    import numpy as np

    where = str(res.dir / RUNS_CSV)
    groups: dict[tuple[str, ...], list[dict[str, str]]] = {}
    for row in res.rows:
        key = (row.get("label", ""), row["controller"], *(row[k] for k in res.swept))
        if per_world:
            key = (row["world_file"], *key)
        groups.setdefault(key, []).append(row)
    out = []
    for rows in groups.values():
        ok = [r for r in rows if r["status"] == "ok"]
        n = len(ok)
        arrived = [row_arrived(r, where) for r in ok]
        clear = np.array([cell_number(r, "min_clearance_m", where) for r in ok], dtype=float)
        # judged against the C_s in force (a doorway lowers it), as the summary does
        below = int(sum(row_margin(r, where) < 0.0 for r in ok))
        # time to goal and curvature of the runs that truly arrived (not the belief)
        hits = [r for r, a in zip(ok, arrived, strict=True) if a]
        n_arrived = sum(arrived)
        k = sum(cell_bool(r, "reached_goal", where) for r in ok)  # the belief, labelled so
        t_mean, t_ci = mean_ci([cell_number(r, "time_to_goal_s", where) for r in hits])
        c_mean, c_ci = positive_mean_ci([cell_number(r, "curvature_cost", where) for r in hits])
        fin = clear[np.isfinite(clear)]
        first = rows[0]
        out.append(GroupStats(
            controller=first["controller"],
            values={kk: cell_value(first[kk]) for kk in res.swept},
            world=first["world_file"] if per_world else None,
            tag=first.get("label") or None,
            n=n, errors=len(rows) - n,
            success=n_arrived / n if n else math.nan, success_ci=wilson(n_arrived, n),
            clearance_median=float(np.median(fin)) if fin.size else math.nan,
            clearance_p5=float(np.percentile(fin, 5)) if fin.size else math.nan,
            below_cs=below / n if n else math.nan, below_cs_ci=wilson(below, n),
            n_goal=k, time_to_goal=t_mean, time_to_goal_ci=t_ci,
            curvature=c_mean, curvature_ci=c_ci,
        ))
    return out


@dataclass
class Paired:
    """One controller against the reference on the runs both have (same world, seed,
    swept values, label). Clearances in m."""

    controller: str
    reference: str
    pairs: int
    both: int  # both arrived
    only_reference: int
    only_this: int
    neither: int
    mcnemar_p: float  # exact two-sided, on the discordant pairs (nan: none)
    clearance_diff_median: float  # this - reference, m


def paired(res: Results, reference: str | None = None) -> list[Paired]:
    """Every other controller against ``reference`` (default: ``fused`` if it ran, else
    the first controller), in the order the controllers first appear."""
    where = str(res.dir / RUNS_CSV)
    controllers = list(dict.fromkeys(r["controller"] for r in res.rows))
    if len(controllers) < 2:
        return []
    ref = reference or ("fused" if "fused" in controllers else controllers[0])
    runs: dict[tuple[str, ...], dict[str, dict[str, str]]] = {}
    for r in res.rows:
        if r["status"] == "ok":
            case = (r.get("label", ""), r["world_file"], r["world_sha256"], r["seed"],
                    *(r[k] for k in res.swept))
            runs.setdefault(case, {})[r["controller"]] = r
    out = []
    for c in controllers:
        if c == ref:
            continue
        both = [(v[ref], v[c]) for v in runs.values() if ref in v and c in v]
        a = [(row_arrived(x, where), row_arrived(y, where)) for x, y in both]
        only_ref = sum(x and not y for x, y in a)
        only_this = sum(y and not x for x, y in a)
        diffs = [cell_number(y, "min_clearance_m", where) - cell_number(x, "min_clearance_m", where)
                 for x, y in both]
        diffs = [d for d in diffs if math.isfinite(d)]
        out.append(Paired(c, ref, len(both), sum(x and y for x, y in a), only_ref, only_this,
                          sum(not x and not y for x, y in a), mcnemar(only_ref, only_this),
                          statistics.median(diffs) if diffs else math.nan))
    return out
