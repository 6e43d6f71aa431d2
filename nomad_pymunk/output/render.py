"""The drawing of a run frame, one record at a time, onto a plain ``pygame.Surface``.

No window and no display: this module never calls ``pygame.init()`` (whose mixer fails on
headless machines), never ``display.set_mode`` and never ``Surface.convert()``; it only
initialises the font module, for the HUD. It reads records and the world spec, never the
live simulation, so the same code draws a frame during ``nomad-sim run`` and afterwards
from a run directory.

Frames. The world frame is metres with y up; pixels have y down. The odometry frame
coincides with the world frame at t=0 (odometry starts from the known start pose), so
things the robot *believes* (odometry ghost, sonar cones and echoes, planned paths, the
reference point) are drawn with odometry coordinates on the same canvas as the true ones:
drift shows as the gap between the two, as in the paper's Fig. 6.

What is drawn, bottom to top: grid, obstacles (mapped ones, the floor plan the robot
knows, solid dark grey; unmapped ones, found by sonar only, tan with a brown outline),
start and goal,
the C_s and d_OA borders around the true obstacles (dotted; or around the nearest echo,
see :class:`RenderOptions`), the true trail and the odometry trail, the planned candidate
paths (chosen solid, rejected dash-dotted, as in Fig. 2), the sonar cones with their echo
arcs and points, the odometry ghost, the localisation estimate (with MCL, when it is not
the odometry pose), the true robot disc with its heading, the reference point, then a
scale bar, a HUD (time, v, omega, s(d), clearance) and a colour legend (top right).

The layers below it: :mod:`.camera` (the view transform), :mod:`.palette` (colours and
line patterns), :mod:`.canvas` (surfaces, fonts, dashes, the scale bar) and
:mod:`.background` (the drawing of the world alone). This module draws what moves: the
trails, plans, sonar, robot, HUD and legend.

Speed: everything that does not move (grid, obstacles, borders) is drawn once onto a
background canvas (:func:`.background.draw_world`); the trail is added to a copy of it one
segment per tick. A frame is one blit plus a few dozen primitives.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

from ..geometry import world_extent  # noqa: E402
from ..sim.records import TickRecord  # noqa: E402
from ..worldfile import WorldSpec  # noqa: E402
from .background import draw_world  # noqa: E402
from .camera import Camera, Extent, fit_camera, follow_camera  # noqa: E402
from .canvas import (  # noqa: E402
    array_surface,
    circle_points,
    dash_runs,
    font,
    rgb_surface,
    scale_bar,
    surface_to_array,
)
from .palette import (  # noqa: E402
    ACTIVATION,
    COLLISION,
    CONE,
    DASH_DOT,
    DOTTED,
    ECHO,
    ESTIMATE,
    GHOST,
    GOAL,
    HEADING,
    HUD_BG,
    MAPPED_FILL,
    OBSTACLE_EDGE,
    OBSTACLE_FILL,
    ODOM_TRAIL,
    PATH,
    REFERENCE,
    ROBOT,
    SAFETY,
    START,
    TEXT,
    TRAIL,
    Color,
)

# --------------------------------------------------------------------------- echoes


def sonar_bearings(count: int) -> np.ndarray:
    """Beam axes relative to the heading, rad: evenly spaced from 0, as the ring mounts them."""
    return np.arange(count) * (2.0 * math.pi / count)


def echo_points(rec: TickRecord, radius: float, max_range: float) -> np.ndarray:
    """(n, 2) echo positions in the odometry frame, m: each beam's range added to the
    turret rim along its axis, placed from the odometry pose; NaN rows for no echo."""
    rng = np.asarray(rec.ranges, float)
    a = rec.odom_theta + sonar_bearings(len(rng))
    reach = np.where(rng < max_range - 1e-9, radius + rng, np.nan)
    return np.column_stack((rec.odom_x + reach * np.cos(a), rec.odom_y + reach * np.sin(a)))


def nearest_echo(rec: TickRecord, radius: float, max_range: float) -> tuple[float, float] | None:
    """The echo point (odometry frame, m) of the shortest reading, or None if no echo."""
    pts = echo_points(rec, radius, max_range)
    ok = ~np.isnan(pts[:, 0])
    if not ok.any():
        return None
    i = int(np.nanargmin(np.where(ok, np.asarray(rec.ranges, float), np.inf)))
    return float(pts[i, 0]), float(pts[i, 1])


# --------------------------------------------------------------------------- plan state


@dataclass(frozen=True)
class PlanPath:
    """One logged candidate path as drawn (the planner's own record is
    :class:`~nomad_pymunk.control.planner.Candidate`): ``side``, ``cost``, ``points`` (N, 2)
    in the odometry frame, m, and whether it was ``chosen``."""

    side: str
    cost: float
    points: np.ndarray
    chosen: bool


def candidates_of(event: dict[str, Any]) -> list[PlanPath]:
    """The candidate paths of a plan/replan event (rejected first, chosen last)."""
    chosen = event.get("chosen")
    out = []
    for c in event.get("candidates") or ():
        pts = np.asarray(c.get("points") or [], float).reshape(-1, 2)
        cost = c.get("cost")
        out.append(PlanPath(str(c.get("side")), math.nan if cost is None else float(cost),
                             pts, c.get("side") == chosen))
    return sorted(out, key=lambda c: c.chosen)


# --------------------------------------------------------------------------- renderer


@dataclass(frozen=True)
class RenderOptions:
    """How frames look. Sizes in px, lengths in m.

    camera: "fit" shows the whole world (or ``view``); "follow" a window of
        ``follow_span`` m (the shorter image side) centred on the robot.
    view: with the fit camera, the world rectangle (xmin, ymin, xmax, ymax, m) to show
        whole, centred, instead of the world (``replay`` passes the run's frame).
    legend: a colour key in the top right corner, of what this frame can show (left out
        of frames smaller than :data:`LEGEND_MIN_SIZE`).
    circles: where the C_s and d_OA borders are drawn: "obstacle" (dotted offsets of the
        true obstacle outlines: the robot centre should stay outside the inner one),
        "echo" (dotted circles around the nearest echo, in the odometry frame, the way the
        controller sees it), "both" or "none".
    """

    width: int = 800
    height: int = 800
    camera: Literal["fit", "follow"] = "fit"
    follow_span: float = 4.0
    margin: float = 1.0
    view: Extent | None = None
    circles: Literal["obstacle", "echo", "both", "none"] = "obstacle"
    grid: bool = True
    cones: bool = True
    trail: bool = True
    odom_trail: bool = True
    plans: bool = True
    hud: bool = True
    scale_bar: bool = True
    legend: bool = True
    font_size: int = 16


@dataclass
class _State:
    rec: TickRecord | None = None
    candidates: list[PlanPath] = field(default_factory=list)
    last_px: tuple[float, float] | None = None
    last_odom_px: tuple[float, float] | None = None
    status: str = ""


class Renderer:
    """Draws one world's run: ``update(record, events)`` each tick, ``draw()`` or
    ``frame()`` whenever a picture is wanted.

    Feed every tick to :meth:`update` (the trail is drawn incrementally) even when only
    every N-th is drawn. ``draw()`` returns the internal Surface (reused: copy it to keep
    it); ``frame()`` returns an (H, W, 3) uint8 RGB array, Gymnasium's ``rgb_array``;
    ``frame_view()`` the same pixels without the copy, valid until the next draw.
    """

    def __init__(self, spec: WorldSpec, options: RenderOptions | None = None):
        self.spec = spec
        self.opt = options or RenderOptions()
        o = self.opt
        if o.width < 16 or o.height < 16:
            raise ValueError(f"image size {o.width}x{o.height} is too small (16x16 at least)")
        extent = o.view if o.view is not None and o.camera == "fit" else \
            world_extent(spec, o.margin)
        if o.camera == "follow":
            scale = min(o.width, o.height) / o.follow_span
            xmin, ymin, xmax, ymax = extent
            # the canvas covers the world plus half a window, so the view never runs off it
            pad_x, pad_y = o.width / scale / 2, o.height / scale / 2
            w = int(math.ceil((xmax - xmin + 2 * pad_x) * scale))
            h = int(math.ceil((ymax - ymin + 2 * pad_y) * scale))
            if w * h > 64e6:
                raise ValueError(f"follow span {o.follow_span:g} m (--follow) is too small for "
                                 f"this world at {o.width}x{o.height} px: its canvas would be "
                                 f"{w}x{h} px (64 M at most); give a larger span")
            self.canvas_cam = Camera(xmin - pad_x, ymax + pad_y, scale, w, h)
        else:
            self.canvas_cam = fit_camera(extent, o.width, o.height)
        self.camera = self.canvas_cam if o.camera == "fit" else replace(
            self.canvas_cam, width=o.width, height=o.height)
        self.background = self._draw_background()
        # the trail canvas is a Surface over a numpy array, so that a frame starts with a
        # memcpy of its pixels (0.04 ms for 800x800) instead of a 24-bit blit (0.3-0.6 ms)
        self._trail_pixels = surface_to_array(self.background)
        self._trail = array_surface(self._trail_pixels)
        # the frame Surface draws straight into this array (no lock, no copy to read it)
        self._pixels = np.zeros((o.height, o.width, 3), np.uint8)
        self._frame = array_surface(self._pixels)
        self._state = _State()
        self._plan_runs: list[tuple[list[np.ndarray], bool]] = []
        self._overlay = self._draw_scale_bar() if o.scale_bar else None
        big = o.width >= LEGEND_MIN_SIZE[0] and o.height >= LEGEND_MIN_SIZE[1]
        self._legends = {run: legend_surface(legend_entries(spec, o, run), o.font_size - 2)
                         for run in (False, True)} if o.legend and big else None

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget the run so far (trail, plan), keep the cached background."""
        self._trail_pixels[...] = surface_to_array(self.background)
        self._state = _State()
        self._plan_runs = []

    def update(self, rec: TickRecord, events: Iterable[dict[str, Any]] = ()) -> None:
        """Take one tick's record and the events that came with it (plan, replan,
        collision, goal_reached, end); extend the trail."""
        st, cam = self._state, self.canvas_cam
        for ev in events:
            self._event(ev)
        o = self.opt
        p = cam.to_px(rec.x, rec.y)
        q = cam.to_px(rec.odom_x, rec.odom_y)
        if o.odom_trail and st.last_odom_px is not None:
            pygame.draw.line(self._trail, ODOM_TRAIL, st.last_odom_px, q, 1)
        if o.trail and st.last_px is not None:
            pygame.draw.line(self._trail, TRAIL, st.last_px, p, 2)
        st.last_px, st.last_odom_px, st.rec = p, q, rec

    def _event(self, ev: dict[str, Any]) -> None:
        kind = ev.get("type")
        if kind in ("plan", "replan"):
            self._state.candidates = candidates_of(ev)
            self._plan_runs = [
                (dash_runs(self.canvas_cam.to_px_array(c.points), () if c.chosen else DASH_DOT),
                 c.chosen)
                for c in self._state.candidates
            ]
        elif kind == "collision" and "x" in ev and "y" in ev:
            u, v = self.canvas_cam.to_px(float(ev["x"]), float(ev["y"]))
            pygame.draw.line(self._trail, COLLISION, (u - 5, v - 5), (u + 5, v + 5), 2)
            pygame.draw.line(self._trail, COLLISION, (u - 5, v + 5), (u + 5, v - 5), 2)
        elif kind == "goal_reached":
            self._state.status = "goal reached"
        elif kind == "end":
            self._state.status = f"end: {ev.get('reason', '')}"

    # ------------------------------------------------------------------ drawing

    def draw(self) -> pygame.Surface:
        """The current frame (the internal Surface, overwritten by the next call)."""
        o, st, surf = self.opt, self._state, self._frame
        rec = st.rec
        if o.camera == "follow" and rec is not None:
            self.camera = follow_camera(self.canvas_cam, rec.x, rec.y, o.width, o.height)
        cam = self.camera
        ox = round((cam.x0 - self.canvas_cam.x0) * cam.scale)
        oy = round((self.canvas_cam.y1 - cam.y1) * cam.scale)
        ch, cw = self._trail_pixels.shape[:2]
        if 0 <= ox <= cw - o.width and 0 <= oy <= ch - o.height:
            self._pixels[...] = self._trail_pixels[oy:oy + o.height, ox:ox + o.width]
        else:  # off the canvas: a clipped blit, as before (pixels it misses stay as they were)
            surf.blit(self._trail, (0, 0), pygame.Rect(ox, oy, o.width, o.height))
        if rec is not None:
            if o.plans:
                shift = ox != 0 or oy != 0  # a fit camera needs no shift (saves an array a run)
                for runs, chosen in self._plan_runs:
                    for run in runs:
                        pygame.draw.lines(surf, PATH, False, run - (ox, oy) if shift else run,
                                          2 if chosen else 1)
            self._draw_robot_view(surf, rec)
        if self._overlay is not None:
            surf.blit(self._overlay, (o.width - self._overlay.get_width() - 8,
                                      o.height - self._overlay.get_height() - 4))
        if o.hud:
            self._draw_hud(surf, rec)
        if self._legends is not None:
            key = self._legends[rec is not None]
            surf.blit(key, (o.width - key.get_width() - 4, 4))
        return surf

    def frame(self) -> np.ndarray:
        """The current frame as an (H, W, 3) uint8 RGB array (a fresh, writable copy)."""
        self.draw()
        return self._pixels.copy()

    def frame_view(self) -> np.ndarray:
        """The current frame as a read-only (H, W, 3) uint8 RGB view of the Surface's own
        pixels: no copy, but overwritten by the next :meth:`draw`; for consumers that are
        done with it before then (a video encoder converting it at once)."""
        self.draw()
        view = self._pixels.view()
        view.flags.writeable = False
        return view

    def _draw_robot_view(self, surf: pygame.Surface, rec: TickRecord) -> None:
        o, cam, spec = self.opt, self.camera, self.spec
        r_m, sonar = spec.robot.radius, spec.sonar
        s = cam.scale
        # sonar cones and echoes, from the odometry pose
        if o.cones and rec.ranges:
            half = math.radians(sonar.fov_deg) / 2
            for b, rng in zip(sonar_bearings(len(rec.ranges)), rec.ranges, strict=True):
                if not rng < sonar.max_range - 1e-9:
                    continue
                a = rec.odom_theta + b
                mx, my = rec.odom_x + r_m * math.cos(a), rec.odom_y + r_m * math.sin(a)
                arc = [cam.to_px(mx + rng * math.cos(a + k * half / 2),
                                 my + rng * math.sin(a + k * half / 2)) for k in range(-2, 3)]
                apex = cam.to_px(mx, my)
                pygame.draw.lines(surf, CONE, False, [apex, *arc, apex], 1)
                ex, ey = cam.to_px(mx + rng * math.cos(a), my + rng * math.sin(a))
                pygame.draw.circle(surf, ECHO, (ex, ey), 3)
        if o.circles in ("echo", "both"):
            e = nearest_echo(rec, r_m, sonar.max_range)
            if e is not None:
                c = cam.to_px(*e)
                for rad, col in ((spec.controller.safety_distance, SAFETY),
                                 (spec.controller.activation_distance, ACTIVATION)):
                    pts = circle_points(c[0], c[1], rad * s, max(24, int(rad * s / 2)))
                    for run in dash_runs(pts, DOTTED):
                        pygame.draw.lines(surf, col, False, run, 1)
        # odometry ghost
        g = cam.to_px(rec.odom_x, rec.odom_y)
        rpx = max(3.0, r_m * s)
        pygame.draw.circle(surf, GHOST, g, rpx, 2)
        pygame.draw.line(surf, GHOST, g, (g[0] + rpx * math.cos(rec.odom_theta),
                                          g[1] - rpx * math.sin(rec.odom_theta)), 2)
        # the localisation estimate, when it is not the odometry pose (MCL)
        if math.isfinite(rec.est_x) and math.isfinite(rec.est_y) and math.hypot(
                rec.est_x - rec.odom_x, rec.est_y - rec.odom_y) > 1e-3:
            e = cam.to_px(rec.est_x, rec.est_y)
            pygame.draw.circle(surf, ESTIMATE, e, rpx, 2)
            th = rec.est_theta if math.isfinite(rec.est_theta) else rec.odom_theta
            pygame.draw.line(surf, ESTIMATE, e, (e[0] + rpx * math.cos(th),
                                                 e[1] - rpx * math.sin(th)), 2)
        # true robot
        p = cam.to_px(rec.x, rec.y)
        pygame.draw.circle(surf, ROBOT, p, rpx)
        c, sn = math.cos(rec.theta), math.sin(rec.theta)
        pygame.draw.line(surf, HEADING, (p[0] + 0.35 * rpx * c, p[1] - 0.35 * rpx * sn),
                         (p[0] + 0.95 * rpx * c, p[1] - 0.95 * rpx * sn), 2)
        # reference point
        if math.isfinite(rec.ref_x) and math.isfinite(rec.ref_y):
            u, v = cam.to_px(rec.ref_x, rec.ref_y)
            pygame.draw.polygon(surf, REFERENCE, [(u, v - 5), (u + 5, v), (u, v + 5), (u - 5, v)])

    def _draw_hud(self, surf: pygame.Surface, rec: TickRecord | None) -> None:
        f = font(self.opt.font_size)
        lines = [self.spec.name]
        if rec is not None:
            sd = "-" if math.isnan(rec.s_d) else f"{rec.s_d:.2f}"
            lines += [
                f"t {rec.t:6.1f} s",
                f"v {rec.v:5.2f} m/s   omega {rec.omega:+5.2f} rad/s",
                f"s(d) {sd}   clearance {rec.clearance:.2f} m",
            ]
        if self.opt.circles != "none":
            where = {"obstacle": "true obstacle", "echo": "nearest echo",
                     "both": "obstacle + echo"}[self.opt.circles]
            lines.append(f"C_s {self.spec.controller.safety_distance:g} m, d_OA "
                         f"{self.spec.controller.activation_distance:g} m around {where}")
        if self._state.status:
            lines.append(self._state.status)
        imgs = [f.render(line, True, TEXT, HUD_BG) for line in lines]
        w = max(i.get_width() for i in imgs) + 8
        h = sum(i.get_height() for i in imgs) + 6
        surf.fill(HUD_BG, pygame.Rect(4, 4, w, h))
        y = 7
        for img in imgs:
            surf.blit(img, (8, y))
            y += img.get_height()

    def _draw_background(self) -> pygame.Surface:
        """Grid, obstacles, walls, start, goal and the obstacle borders, on the canvas."""
        o = self.opt
        return draw_world(self.spec, self.canvas_cam, grid=o.grid,
                          grid_labels=o.camera == "fit",
                          borders=o.circles in ("obstacle", "both"), font_size=o.font_size - 2)

    def _draw_scale_bar(self) -> pygame.Surface:
        """The scale bar, a small opaque patch blitted at the bottom right."""
        return scale_bar(self.camera.scale, self.opt.width, self.opt.font_size)


# --------------------------------------------------------------------------- legend

#: Frames smaller than this (px) get no legend: it would cover too much of them.
LEGEND_MIN_SIZE = (560, 400)


def legend_entries(spec: WorldSpec, opt: RenderOptions, run: bool = True
                   ) -> list[tuple[str, str, Color]]:
    """What the frame can show, as (swatch, label, colour): swatch one of ``disc``,
    ``ring``, ``line``, ``thin``, ``dashdot``, ``dotted``, ``dot``, ``diamond``, ``box``,
    ``outlined``. ``run``: a frame of a run (robot, trails, sonar, plans), not the world
    alone. Only what this world and these options draw is listed."""
    out: list[tuple[str, str, Color]] = []
    if run:
        out.append(("disc", "robot (true)", ROBOT))
        out.append(("ring", "odometry ghost", GHOST))
        if spec.localization_kind == "mcl":
            out.append(("ring", "estimate (MCL)", ESTIMATE))
        if opt.trail:
            out.append(("line", "true trail", TRAIL))
        if opt.odom_trail:
            out.append(("thin", "odometry trail", ODOM_TRAIL))
        out.append(("dot", "sonar echo (odometry)", ECHO))
        if opt.plans:
            out.append(("line", "plan, chosen", PATH))
            out.append(("dashdot", "plan, rejected", PATH))
        out.append(("diamond", "reference point", REFERENCE))
    if opt.circles != "none":
        out.append(("dotted", f"C_s {spec.controller.safety_distance:g} m", SAFETY))
        out.append(("dotted", f"d_OA {spec.controller.activation_distance:g} m", ACTIVATION))
    if any(ob.mapped for ob in spec.obstacle):
        out.append(("box", "mapped obstacle", MAPPED_FILL))
    if any(not ob.mapped for ob in spec.obstacle):
        out.append(("outlined", "unmapped obstacle", OBSTACLE_FILL))
    out.append(("box", "start", START))
    out.append(("ring", "goal", GOAL))
    return out


def legend_surface(entries: Sequence[tuple[str, str, Color]], font_size: int = 13
                   ) -> pygame.Surface:
    """The legend: one row per entry, a 22 px swatch then the label, on the HUD colour."""
    f = font(font_size)
    labels = [f.render(label, True, TEXT, HUD_BG) for _, label, _ in entries]
    row = max(12, max((i.get_height() for i in labels), default=12))
    w = 34 + max((i.get_width() for i in labels), default=0) + 6
    surf = rgb_surface(w, row * len(entries) + 8)
    surf.fill(HUD_BG)
    for k, ((swatch, _, col), img) in enumerate(zip(entries, labels, strict=True)):
        y = 4 + k * row
        cy, x0, x1 = y + row // 2, 6, 28
        if swatch == "disc":
            pygame.draw.circle(surf, col, (17, cy), 5)
        elif swatch == "ring":
            pygame.draw.circle(surf, col, (17, cy), 5, 2)
        elif swatch in ("line", "thin"):
            pygame.draw.line(surf, col, (x0, cy), (x1, cy), 2 if swatch == "line" else 1)
        elif swatch in ("dashdot", "dotted"):
            line = np.array([[x0, cy], [x1, cy]], float)
            for run in dash_runs(line, (6.0, 3.0, 2.0, 3.0) if swatch == "dashdot" else DOTTED):
                pygame.draw.lines(surf, col, False, run, 1)
        elif swatch == "dot":
            pygame.draw.circle(surf, col, (17, cy), 3)
        elif swatch == "diamond":
            pygame.draw.polygon(surf, col, [(17, cy - 5), (22, cy), (17, cy + 5), (12, cy)])
        elif swatch == "box":
            pygame.draw.rect(surf, col, pygame.Rect(10, cy - 5, 14, 10))
        elif swatch == "outlined":
            pygame.draw.rect(surf, col, pygame.Rect(10, cy - 5, 14, 10))
            pygame.draw.rect(surf, OBSTACLE_EDGE, pygame.Rect(10, cy - 5, 14, 10), 2)
        surf.blit(img, (34, y + (row - img.get_height()) // 2))
    return surf


def render_world(spec: WorldSpec, options: RenderOptions | None = None) -> np.ndarray:
    """The world alone (grid, obstacles, borders, start, goal, scale bar): (H, W, 3) uint8."""
    opt = replace(options or RenderOptions(), camera="fit")
    return Renderer(spec, opt).frame()


