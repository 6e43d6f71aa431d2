"""Matplotlib figures of a run and of a C_OA tuning sweep (Agg, no pyplot, no display).

* :func:`run_figure`: the paper-style picture (true path solid, planned candidates chosen
  solid and rejected dash-dotted as in Fig. 2, each plan labelled by its own choice and the
  final one by the side finally taken; obstacles, mapped ones dark grey and unmapped ones
  outlined; the C_s and d_OA borders dotted as in Fig. 5, sonar echoes placed from the
  odometry pose as in Fig. 6) beside clearance vs time with the C_s line, and s(d) vs
  time. The map shows the run framed with a margin (or a chosen ``view``), not the whole
  world.
* :func:`tuning_figure`: minimum clearance vs C_OA from a tuning CSV (columns ``C_OA`` and
  ``min_clearance_m``; ``offset`` and ``reached_goal`` used when present), as in section 5.

matplotlib is imported inside the functions, so importing this module is cheap.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..sim.records import TickRecord
from ..worldfile import WorldSpec
from .view import MARGIN, Extent, run_extent, widen

TRUE_PATH = "black"
ODOM_PATH = "#e08a3c"
CHOSEN = "#1f5fbf"
FINAL = "#12a4b4"  # the final plan's chosen path, when there were replans
REJECTED = "#555555"
SAFETY = "#c82828"
ACTIVATION = "#e68c1e"
OBSTACLE = "#b2a08c"  # unmapped obstacles (found by sonar only), with a black outline
MAPPED = "#505050"  # mapped obstacles (the floor plan the robot knows), no outline
ECHO = "#d71e5a"


def _figure(width_in: float, height_in: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def draw_world(ax: Any, spec: WorldSpec, circles: bool = True) -> None:
    """Obstacles, bounds, start, goal and, with ``circles``, the dotted C_s and d_OA borders
    (offsets of the true outlines; circles around a point obstacle) on a matplotlib Axes
    in world metres. Mapped obstacles (the floor plan the robot knows) are dark grey
    without an outline, unmapped ones (found by sonar only) the obstacle colour with a
    black outline; the legend says which is which when the world has mapped ones."""
    from matplotlib.patches import Circle, Polygon

    from .. import geometry

    for ob in spec.obstacle:
        style = dict(fc=MAPPED, ec=MAPPED, lw=0.5, zorder=2) if ob.mapped else \
            dict(fc=OBSTACLE, ec="k", lw=1, zorder=2)
        if ob.circle is not None:
            ax.add_patch(Circle(ob.circle.center, ob.circle.radius, **style))
            if ob.circle.radius < 0.05:  # a point obstacle: mark it, as the paper does
                ax.plot(*ob.circle.center, "k.", ms=5, zorder=3)
        else:
            ax.add_patch(Polygon(ob.polygon, closed=True, **style))
    if any(ob.mapped for ob in spec.obstacle):  # legend entries only (empty patches)
        ax.fill([], [], fc=MAPPED, ec=MAPPED, label="mapped obstacle (floor plan)")
        if not all(ob.mapped for ob in spec.obstacle):
            ax.fill([], [], fc=OBSTACLE, ec="k", label="unmapped obstacle (sonar only)")
    if spec.bounds is not None:
        (x0, y0), (x1, y1) = spec.bounds.min, spec.bounds.max
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="0.3", lw=2)
    if circles and spec.obstacle:
        c = spec.controller
        for level, colour in ((c.safety_distance, SAFETY), (c.activation_distance, ACTIVATION)):
            # the outline of the obstacles grown by the level: where the robot centre is
            # exactly that far from the nearest surface
            grown = geometry.buffered(spec.obstacle, level)
            for ring in _rings(grown):
                ax.plot(*np.asarray(ring.coords).T, ":", color=colour, lw=1.2)
        ax.plot([], [], ":", color=SAFETY, label=f"C_s = {c.safety_distance:g} m")
        ax.plot([], [], ":", color=ACTIVATION, label=f"d_OA = {c.activation_distance:g} m")
    ax.plot(*spec.robot.start, "s", color="0.35", ms=6, label="start")
    ax.plot(*spec.robot.goal, "+", color="green", ms=12, mew=2, label="goal")
    if spec.robot.waypoints:
        wp = np.asarray(spec.robot.waypoints, float)
        ax.plot(wp[:, 0], wp[:, 1], "x", color="green", ms=7, mew=1.5, label="waypoints")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, color="0.92")


def _rings(g: Any) -> list[Any]:
    """Every exterior and interior ring of a (multi)polygon."""
    import shapely

    out = []
    for part in shapely.get_parts(g):
        out.append(part.exterior)
        out += list(part.interiors)
    return out


def plan_events(events: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The plan and replan events of a run, in order."""
    return [e for e in events if e.get("type") in ("plan", "replan")]


def plan_labels(events: Sequence[dict[str, Any]]) -> list[dict[str, str | None]]:
    """Per plan event, the legend label of each side (None: not in the legend).

    Each plan is labelled by its own choice: with one plan, ``planned, chosen (below)``;
    with several, the first is ``first plan, chosen (above; tied)`` when its costs tie,
    the last (the side finally taken, as tools/reproduce_paper.py judges Fig. 2) ``final
    plan, chosen (below)``, and the replans between share one ``replans, chosen`` entry."""
    plans = plan_events(events)
    out: list[dict[str, str | None]] = []
    for k, ev in enumerate(plans):
        cands = ev.get("candidates") or ()
        costs = [c.get("cost") for c in cands]
        tied = len(costs) > 1 and all(isinstance(x, int | float) for x in costs) and \
            max(costs) - min(costs) <= 1e-9 * max(1.0, abs(max(costs)))
        labels: dict[str, str | None] = {}
        for c in cands:
            side = str(c.get("side"))
            what = "chosen" if side == ev.get("chosen") else "rejected"
            if len(plans) == 1:
                labels[side] = f"planned, {what} ({side})"
            elif k == 0:
                labels[side] = f"first plan, {what} ({side}{'; tied' if tied else ''})"
            elif k == len(plans) - 1:
                labels[side] = f"final plan, {what} ({side})"
            elif k == 1:
                labels[side] = f"replans, {what}"
            else:
                labels[side] = None
        out.append(labels)
    return out


def draw_plans(ax: Any, events: Sequence[dict[str, Any]]) -> int:
    """Every planned candidate (odometry frame, m): chosen solid, rejected dash-dotted;
    the first and the final plan opaque, the replans between lighter. Labels from
    :func:`plan_labels`. Returns the number of plans drawn."""
    plans = plan_events(events)
    for k, (ev, labels) in enumerate(zip(plans, plan_labels(events), strict=True)):
        last = k == len(plans) - 1
        alpha = 1.0 if k == 0 or last else max(0.35, 0.8 - 0.1 * k)
        for c in ev.get("candidates") or ():
            pts = np.asarray(c.get("points") or [], float).reshape(-1, 2)
            if len(pts) < 2:
                continue
            chosen = c.get("side") == ev.get("chosen")
            colour = (FINAL if last and k > 0 else CHOSEN) if chosen else REJECTED
            ax.plot(pts[:, 0], pts[:, 1], "-" if chosen else "-.", color=colour,
                    lw=1.4 if chosen else 1.0, alpha=alpha,
                    label=labels.get(str(c.get("side"))), zorder=4)
    return len(plans)


def echo_cloud(records: Sequence[TickRecord], spec: WorldSpec, every: int = 3) -> np.ndarray:
    """(N, 2) sonar echo points placed from the odometry pose (odometry frame, m), one
    scan in ``every``: what the robot believed it saw (Fig. 6)."""
    from .render import echo_points

    pts = [echo_points(r, spec.robot.radius, spec.sonar.max_range) for r in records[::every]]
    if not pts:
        return np.zeros((0, 2))
    allp = np.concatenate(pts)
    return allp[~np.isnan(allp[:, 0])]


def run_figure(run: Any, spec: WorldSpec | None = None, echoes: bool = True,
               title: str | None = None, view: Extent | None = None,
               margin: float = MARGIN) -> Any:
    """The paper-style figure of a run (a ``rundir.Run``); returns a matplotlib Figure.

    The map's axes show ``view`` (xmin, ymin, xmax, ymax, m) exactly when given, else the
    run framed with ``margin`` m (:func:`nomad_pymunk.output.view.run_extent`: paths,
    start, goal, waypoints, plans clipped to the world; then :func:`~nomad_pymunk.output.
    view.widen`ed to a 0.6 aspect at least), not the whole world."""
    from .media import spec_of_run

    spec = spec or spec_of_run(run.summary)
    recs = run.records
    x0, y0, x1, y1 = view or widen(run_extent(spec, recs, run.events, margin))
    fig = _figure(12.0, 5.5)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.7, 1.0))
    ax = fig.add_subplot(grid[:, 0])
    ax_c = fig.add_subplot(grid[0, 1])
    ax_s = fig.add_subplot(grid[1, 1], sharex=ax_c)
    draw_world(ax, spec)
    if echoes and recs:
        cloud = echo_cloud(recs, spec)
        if len(cloud):
            ax.plot(cloud[:, 0], cloud[:, 1], ".", color=ECHO, ms=1.5, alpha=0.5,
                    label="sonar echoes (odometry)", zorder=3)
    draw_plans(ax, run.events)
    if recs:
        t = np.array([r.t for r in recs])
        xy = np.array([(r.x, r.y) for r in recs])
        od = np.array([(r.odom_x, r.odom_y) for r in recs])
        if not np.allclose(xy, od, atol=1e-3):
            ax.plot(od[:, 0], od[:, 1], "--", color=ODOM_PATH, lw=1, label="odometry path",
                    zorder=5)
        ax.plot(xy[:, 0], xy[:, 1], "-", color=TRUE_PATH, lw=2, label="true path", zorder=6)
        for e in run.events:
            if e.get("type") == "collision" and "x" in e:
                ax.plot(e["x"], e["y"], "x", color="red", ms=9, mew=2, zorder=7)
        clear = np.array([r.clearance for r in recs])
        ax_c.plot(t, clear, color=TRUE_PATH, lw=1.5, label="clearance (true)")
        ax_c.axhline(spec.controller.safety_distance, color=SAFETY, ls="--", lw=1,
                     label=f"C_s = {spec.controller.safety_distance:g} m")
        ax_c.axhline(spec.controller.activation_distance, color=ACTIVATION, ls=":", lw=1,
                     label=f"d_OA = {spec.controller.activation_distance:g} m")
        top = max(2.0 * spec.controller.activation_distance, 0.1)
        ax_c.set_ylim(0, min(top, float(np.nanmax(clear)) * 1.05 + 0.05))
        sd = np.array([r.s_d for r in recs])
        ax_s.plot(t, sd, color=CHOSEN, lw=1.5)
        ax_s.set_ylim(-0.05, 1.05)
        for e in plan_events(run.events):
            for a in (ax_c, ax_s):
                a.axvline(float(e.get("t", 0.0)), color="0.7", lw=0.8,
                          ls="-" if e["type"] == "plan" else "--")
    ax_c.set_ylabel("clearance (m)")
    ax_c.legend(loc="upper right", fontsize=8)
    ax_c.grid(True, color="0.92")
    ax_s.set_ylabel("s(d)")
    ax_s.set_xlabel("t (s)")
    ax_s.grid(True, color="0.92")
    s = run.summary
    head = title or f"{s.get('world', spec.name)} ({s.get('controller', '')}, seed " \
        f"{s.get('seed', '')})"
    mc = s.get("min_clearance_m")
    ax.set_title(f"{head}: min clearance {mc:.3f} m" if isinstance(mc, int | float) else head,
                 fontsize=10)
    ax.set_xlim(x0, x1)  # after drawing: nothing drawn stretches the view
    ax.set_ylim(y0, y1)
    # below the whole figure, where the constrained layout makes room for as many rows
    # as the entries need (first/final plan labels, mapped/unmapped: up to 16 entries)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=5,
               fontsize=7)
    return fig


def read_tuning(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a tuning CSV with floats where they parse; ValueError if ``C_OA`` or
    ``min_clearance_m`` is missing, or is not a number in a row."""
    with open(path, encoding="utf-8", newline="") as f:
        reader = csv.DictReader(f)
        cols = reader.fieldnames or []
        missing = [c for c in ("C_OA", "min_clearance_m") if c not in cols]
        if missing:
            raise ValueError(f"{path}: no column {', '.join(missing)} (has: {', '.join(cols)})")
        rows = []
        for row in reader:
            out: dict[str, Any] = {}
            for k, v in row.items():
                try:
                    out[k] = float(v)
                except (TypeError, ValueError):
                    out[k] = {"true": True, "false": False}.get(str(v).strip().lower(), v)
            for c in ("C_OA", "min_clearance_m"):
                if not isinstance(out[c], float):
                    raise ValueError(f"{path}: row {reader.line_num}: {c} = {row[c]!r}; "
                                     "expected a number")
            rows.append(out)
    return rows


def tuning_figure(rows: Sequence[dict[str, Any]], safety_distance: float | None = None,
                  title: str = "worst-case tuning of C_OA") -> Any:
    """Minimum clearance (m) vs C_OA, one line per ``offset`` if the column is there;
    runs that did not reach the goal are marked x. Returns a matplotlib Figure."""
    fig = _figure(6.5, 4.5)
    ax = fig.add_subplot()
    groups: dict[Any, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r.get("offset"), []).append(r)
    for key, rs in sorted(groups.items(), key=lambda kv: (kv[0] is None, kv[0])):
        rs = sorted(rs, key=lambda r: r["C_OA"])
        x = np.array([r["C_OA"] for r in rs], float)
        y = np.array([r["min_clearance_m"] for r in rs], float)
        label = None if key is None else f"offset {key:g} m" if isinstance(key, float) \
            else f"offset {key}"
        (line,) = ax.plot(x, y, "o-", ms=4, label=label)
        failed = np.array([r.get("reached_goal") in (False, 0.0) for r in rs])
        if failed.any():
            ax.plot(x[failed], y[failed], "x", color="red", ms=8, mew=2)
    if any(r.get("reached_goal") in (False, 0.0) for r in rows):
        ax.plot([], [], "x", color="red", label="goal not reached")
    if safety_distance is not None:
        ax.axhline(safety_distance, color=SAFETY, ls="--", label=f"C_s = {safety_distance:g} m")
    ax.set_xlabel("C_OA")
    ax.set_ylabel("min clearance (m)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, color="0.92")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    return fig


def figure_format(path: str | Path) -> str:
    """The format a figure file's suffix picks (``png``); UsageError naming the ones there
    are otherwise. Cheap (no figure needed): a command checks its output name before work."""
    from matplotlib.backend_bases import FigureCanvasBase

    from ..errors import UsageError

    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    supported = FigureCanvasBase.get_supported_filetypes()
    if fmt not in supported:
        raise UsageError(f"{path}: unknown figure format {path.suffix!r}; use one of "
                         f"{', '.join('.' + k for k in sorted(supported))}")
    return fmt


def save(fig: Any, path: str | Path, dpi: int = 150) -> None:
    """Write a figure; the suffix picks the format; missing folders are made. Fixed
    metadata, so equal figures give equal PNG bytes."""
    import os

    path = Path(path)
    fmt = figure_format(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"Software": None} if fmt == "png" else None
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")  # never a half file
    try:
        fig.savefig(tmp, dpi=dpi, metadata=meta, format=fmt)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def finite(x: Any) -> bool:
    """True for a finite number."""
    return isinstance(x, int | float) and math.isfinite(x)
