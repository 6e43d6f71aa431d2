"""``nomad-sim edit WORLD``: an interactive pygame-ce world editor.

The :class:`Editor` holds the world being edited and the view; it knows nothing of the
window: ``handle(event)`` takes one pygame event, ``draw(surface)`` paints onto any
Surface. :func:`run` is the window loop around it, and tests drive the class headless
(``SDL_VIDEODRIVER=dummy``) with synthetic events. Only the display and font modules are
initialised (never ``pygame.init()``, whose mixer fails without a sound device).

Mouse and keys (also shown with H in the window):

- left click on empty ground: add a vertex to the polygon being drawn; Enter closes it
  (3 or more vertices), Backspace removes the last vertex, Esc abandons it;
- left drag: move a polygon vertex, a circle, the start (green) or the goal (red);
  a click inside an obstacle selects it; Delete (or Backspace when not drawing) deletes
  the selected obstacle;
- C: a circle at the mouse; [ and ]: shrink or grow the selected circle;
- G: snap to the grid on or off; right drag: pan; wheel: zoom; F: fit the world;
- Ctrl+Z / Ctrl+Y (or Ctrl+Shift+Z): undo / redo; Ctrl+S: save; Ctrl+Q or closing the
  window: quit (twice if there are unsaved changes).

The view is the renderer's: a :class:`~nomad_pymunk.output.camera.Camera` (world m, y up
-> pixels, y down) over the area above the status bar, fitted with the renderer's
``world_extent`` and ``fit_camera``, with the renderer's grid and scale bar; panning and
zooming only move that camera. A world point is on the same pixel here and in
``render_world`` at the same size (the status bar's height less).

The editor's state, its undo and its events are here; the drawing is
:mod:`.editdraw`'s and the comment-keeping save :mod:`.tomledit`'s. One concept: the
editing session; about 510 lines because this docstring is the user's guide (40 lines).

Saving validates the whole world first and refuses to write an invalid one (the reason is
shown in the status bar). The file is edited in place with tomlkit: only the keys the
editor changed are rewritten (``robot.start``, ``robot.goal``, an obstacle's ``polygon``
or circle ``center``/``radius``), a deleted obstacle's ``[[obstacle]]`` table is removed
and a new one appended, so comments, blank lines and key order survive (a comment inside
or just above a deleted obstacle's table goes with it). The text written is loaded back
before it replaces the file; should it not give the edited world, the canonical form of
:func:`~nomad_pymunk.worldfile.to_toml` is written instead and the status bar says so.
The file is replaced atomically (a temporary file and ``os.replace``), and the first
save of a session copies the original to ``WORLD.toml.bak``.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
from pathlib import Path
from typing import Any

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402
from pydantic import ValidationError  # noqa: E402

from .. import geometry, worldfile  # noqa: E402
from ..atomicfile import write_text  # noqa: E402
from ..output.camera import Camera, fit_camera, pan_camera, resize_camera, zoom_camera  # noqa: E402
from .editdraw import BG, STATUS_H, EditorPainter, bad_obstacles, screen_px  # noqa: E402
from .tomledit import edited_text, obstacle_count  # noqa: E402

Point = tuple[float, float]

FIT_MARGIN = 1.0  # m around the world when fitting (the renderer's default margin)
PICK_PX = 9  # how near (pixels) the mouse must be to grab a vertex, the start or the goal
HELP = ("click: vertex  Enter: close polygon  Esc: abandon  drag: move  Del: delete  "
        "C: circle  [ ]: radius  G: snap  F: fit  wheel/right-drag: view  "
        "Ctrl+Z/Y: undo/redo  Ctrl+S: save  H: help")


class Editor:
    """The state of one editing session of the world file at ``path``."""

    def __init__(self, path: str | Path, size: tuple[int, int] = (1000, 700),
                 grid: float = 0.1):
        self.path = Path(path)
        if self.path.exists():
            spec = worldfile.load(self.path)
            self.original_text: str | None = self.path.read_text(encoding="utf-8")
            self.loaded_text = self.original_text
        else:
            from .templates import commented_world

            self.loaded_text = commented_world(self.path.stem)
            spec = worldfile.loads(self.loaded_text, str(self.path))
            self.original_text = None
        self.base: dict[str, Any] = spec.model_dump(mode="json")
        # obstacles a [map] brings are the map's, not the file's: the loader adds them again
        own = self.base.pop("obstacle")
        n_map = getattr(spec, "map_obstacle_count", 0)
        own = own[: len(own) - n_map]
        # drawn (as mapped, not editable), never written back
        self.map_obstacles = list(spec.obstacle[len(spec.obstacle) - n_map:]) if n_map else []
        self.obstacles: list[dict[str, Any]] = [
            {k: v for k, v in ob.items() if v is not None} for ob in own
        ]
        # which obstacle of the loaded file each obstacle is (None: added in this session)
        n_file = obstacle_count(self.loaded_text)
        self.origin: list[int | None] = [i if i < n_file else None
                                         for i in range(len(self.obstacles))]
        self.start: list[float] = list(self.base["robot"]["start"])
        self.goal: list[float] = list(self.base["robot"]["goal"])
        self.drawing: list[list[float]] = []
        self.grid = grid
        self.snap = True
        self.size = size
        self.selected: int | None = None
        self.drag: tuple[Any, ...] | None = None
        self.pan_from: tuple[int, int] | None = None
        self.mouse: tuple[int, int] = (0, 0)
        self.undo_stack: list[dict[str, Any]] = []
        self.redo_stack: list[dict[str, Any]] = []
        self.dirty = False
        self.running = True
        self.quit_armed = False
        self.show_help = False
        self.backed_up = False
        self.message = f"editing {self.path}  (H: help)"
        self.message_is_error = False
        self.problems: list[worldfile.Problem] = []
        self.camera = Camera(0.0, 0.0, 50.0, size[0], max(1, size[1] - STATUS_H))
        self.painter = EditorPainter()
        self.fit()
        self.revalidate()

    # ------------------------------------------------------------------ the world
    def world_dict(self) -> dict[str, Any]:
        """The world being edited, as a raw world-file dict."""
        data = copy.deepcopy(self.base)
        data["robot"]["start"] = list(self.start)
        data["robot"]["goal"] = list(self.goal)
        data["obstacle"] = copy.deepcopy(self.obstacles)
        return data

    def revalidate(self) -> None:
        """Recompute the problems of the world as it stands."""
        try:
            worldfile.from_dict(self.world_dict(), str(self.path))
            self.problems = []
        except worldfile.WorldFileError as e:
            self.problems = e.problems

    def _snapshot(self) -> dict[str, Any]:
        return copy.deepcopy({"obstacles": self.obstacles, "origin": self.origin,
                              "start": self.start, "goal": self.goal, "drawing": self.drawing})

    def _restore(self, snap: dict[str, Any]) -> None:
        self.obstacles = copy.deepcopy(snap["obstacles"])
        self.origin = list(snap["origin"])
        self.start, self.goal = list(snap["start"]), list(snap["goal"])
        self.drawing = copy.deepcopy(snap["drawing"])
        self.selected = None

    def push_undo(self) -> None:
        """Remember the state before a change."""
        self.undo_stack.append(self._snapshot())
        self.redo_stack.clear()
        self.dirty = True
        self.quit_armed = False

    def changed(self) -> None:
        self.revalidate()
        if self.problems:
            self.say(f"{len(self.problems)} problem(s): {self._first_problem()}", error=True)
        else:
            self.say("valid" + (" (unsaved)" if self.dirty else ""))

    def undo(self) -> None:
        """Back to the state before the last change."""
        self._travel(self.undo_stack, self.redo_stack, "undo")

    def redo(self) -> None:
        """Forward again to the state the last undo left."""
        self._travel(self.redo_stack, self.undo_stack, "redo")

    def _travel(self, source: list[dict[str, Any]], other: list[dict[str, Any]],
                what: str) -> None:
        """Restore the top of ``source``, keeping the present state on ``other``."""
        if not source:
            self.say(f"nothing to {what}")
            return
        other.append(self._snapshot())
        self._restore(source.pop())
        self.dirty = True
        self.changed()

    def save(self) -> bool:
        """Write the world if it is valid; say why not otherwise."""
        try:
            spec = worldfile.from_dict(self.world_dict(), str(self.path))
        except worldfile.WorldFileError as e:
            self.problems = e.problems
            self.say(f"NOT saved, {len(e.problems)} problem(s): {self._first_problem()}",
                     error=True)
            return False
        text, kept = self.document_text(spec)
        note = ""
        if self.original_text is not None and not self.backed_up:
            backup = self.path.with_name(self.path.name + ".bak")
            backup.write_text(self.original_text, encoding="utf-8")
            note = f" (the original is in {backup.name})"
        if not kept:
            note += " (comments could not be kept: written in canonical form)"
        self.backed_up = True
        write_text(self.path, text)
        self.dirty = False
        self.say(f"saved {self.path}{note}")
        return True

    def document_text(self, spec: worldfile.WorldSpec) -> tuple[str, bool]:
        """The file's text with this session's edits applied by tomlkit, and True; or the
        canonical text and False if the edited document would not load back to ``spec``."""
        return edited_text(self.loaded_text, str(self.path), spec, self.start, self.goal,
                           self.obstacles, self.origin)

    def _first_problem(self) -> str:
        p = self.problems[0]
        return f"{p.path}: {p.message}"

    def say(self, text: str, error: bool = False) -> None:
        self.message, self.message_is_error = text, error

    # ------------------------------------------------------------------ view
    def to_screen(self, p: Point | list[float]) -> tuple[int, int]:
        """World point (m) -> pixel of the renderer's camera, rounded (y up in the world,
        down on the screen)."""
        return screen_px(self.camera, p)

    def to_world(self, px: tuple[int, int], snap: bool | None = None) -> list[float]:
        """Pixel -> world point (m), snapped to the grid if snapping is on."""
        x, y = self.camera.to_world(px[0], px[1])
        if self.snap if snap is None else snap:
            g = self.grid
            x, y = round(round(x / g) * g, 9) + 0.0, round(round(y / g) * g, 9) + 0.0
        return [x, y]

    def view_size(self) -> tuple[int, int]:
        """The view's size in px: the window less the status bar."""
        return self.size[0], max(1, self.size[1] - STATUS_H)

    def view_spec(self) -> worldfile.WorldSpec | None:
        """The world as it stands, checked for structure only (it may still be invalid:
        a goal inside an obstacle), for the view; None if even that fails."""
        try:
            return worldfile.WorldSpec.model_validate(self.world_dict())
        except ValidationError:
            return None

    def fit(self) -> None:
        """The renderer's fit: every obstacle, the bounds, start and goal, plus
        :data:`FIT_MARGIN` m, whole in the view at one scale."""
        spec = self.view_spec()
        if spec is None:
            self.say("cannot fit the view: the world is not well formed", error=True)
            return
        w, h = self.view_size()
        self.camera = fit_camera(geometry.world_extent(spec, FIT_MARGIN), w, h)

    # ------------------------------------------------------------------ picking
    def _pick(self, px: tuple[int, int]) -> tuple[Any, ...] | None:
        def near(p: Point | list[float]) -> bool:
            q = self.to_screen(p)
            return math.hypot(q[0] - px[0], q[1] - px[1]) <= PICK_PX

        if near(self.start):
            return ("start",)
        if near(self.goal):
            return ("goal",)
        for i in reversed(range(len(self.obstacles))):
            ob = self.obstacles[i]
            if "polygon" in ob:
                for k, v in enumerate(ob["polygon"]):
                    if near(v):
                        return ("vertex", i, k)
            elif near(ob["circle"]["center"]):
                return ("circle", i)
        return None

    def _inside(self, px: tuple[int, int]) -> int | None:
        p = self.to_world(px, snap=False)
        for i in reversed(range(len(self.obstacles))):
            ob = self.obstacles[i]
            if "polygon" in ob:
                poly = [tuple(v) for v in ob["polygon"]]
                if len(poly) >= 3 and geometry.point_in_polygon((p[0], p[1]), poly):
                    return i
            elif math.dist(p, ob["circle"]["center"]) < ob["circle"]["radius"]:
                return i
        return None

    # ------------------------------------------------------------------ events
    def pump(self) -> bool:
        """Handle every queued pygame event; False once the editor wants to quit."""
        for event in pygame.event.get():
            self.handle(event)
        return self.running

    def handle(self, event: pygame.event.Event) -> None:
        """React to one pygame event."""
        t = event.type
        if t == pygame.QUIT:
            self.request_quit()
        elif t == pygame.MOUSEBUTTONDOWN and event.button == 1:
            self._left_down(event.pos)
        elif t == pygame.MOUSEBUTTONDOWN and event.button == 3:
            self.pan_from = event.pos
        elif t == pygame.MOUSEBUTTONUP and event.button == 1:
            if self.drag is not None:
                self.drag = None
                self.changed()
        elif t == pygame.MOUSEBUTTONUP and event.button == 3:
            self.pan_from = None
        elif t == pygame.MOUSEMOTION:
            self._motion(event.pos)
        elif t == pygame.MOUSEWHEEL:
            self._zoom(1.2 ** getattr(event, "y", 0))
        elif t == pygame.KEYDOWN:
            self._key(event.key, getattr(event, "mod", 0))
        elif t == pygame.VIDEORESIZE:
            self._resize((event.w, event.h))

    def _left_down(self, pos: tuple[int, int]) -> None:
        self.mouse = pos
        target = self._pick(pos) if not self.drawing else None
        if target is not None:
            self.push_undo()
            self.drag = target
            self.selected = target[1] if len(target) > 1 else None
            return
        inside = self._inside(pos) if not self.drawing else None
        if inside is not None:
            self.selected = inside
            self.say(f"selected obstacle.{inside} (Delete removes it)")
            return
        self.push_undo()
        self.drawing.append(self.to_world(pos))
        self.selected = None
        self.say(f"polygon: {len(self.drawing)} vertex(es); Enter closes it, Esc abandons it")

    def _motion(self, pos: tuple[int, int]) -> None:
        if self.pan_from is not None:
            self.camera = pan_camera(self.camera, pos[0] - self.pan_from[0],
                                            pos[1] - self.pan_from[1])
            self.pan_from = pos
        self.mouse = pos
        if self.drag is None:
            return
        p = self.to_world(pos)
        kind = self.drag[0]
        if kind == "start":
            self.start = p
        elif kind == "goal":
            self.goal = p
        elif kind == "vertex":
            self.obstacles[self.drag[1]]["polygon"][self.drag[2]] = p
        elif kind == "circle":
            self.obstacles[self.drag[1]]["circle"]["center"] = p

    def _zoom(self, factor: float) -> None:
        s = self.camera.scale
        self.camera = zoom_camera(self.camera, factor, *self.mouse,
                                         min_scale=min(5.0, s), max_scale=max(2000.0, s))

    def _resize(self, size: tuple[int, int]) -> None:
        if size != self.size:
            self.size = size
            self.camera = resize_camera(self.camera, *self.view_size())

    def _key(self, key: int, mod: int) -> None:
        ctrl = bool(mod & (pygame.KMOD_CTRL | pygame.KMOD_META))
        shift = bool(mod & pygame.KMOD_SHIFT)
        if ctrl and key == pygame.K_z:
            self.redo() if shift else self.undo()
        elif ctrl and key == pygame.K_y:
            self.redo()
        elif ctrl and key == pygame.K_s:
            self.save()
        elif ctrl and key == pygame.K_q:
            self.request_quit()
        elif key in (pygame.K_RETURN, pygame.K_KP_ENTER):
            self.close_polygon()
        elif key == pygame.K_ESCAPE:
            if self.drawing:
                self.push_undo()
                self.drawing = []
                self.say("polygon abandoned")
            self.selected = None
        elif key == pygame.K_BACKSPACE and self.drawing:
            self.push_undo()
            self.drawing.pop()
        elif key in (pygame.K_DELETE, pygame.K_BACKSPACE):
            self.delete_selected()
        elif key == pygame.K_c and not ctrl:
            self.push_undo()
            self.obstacles.append({"circle": {"center": self.to_world(self.mouse),
                                              "radius": 0.3}})
            self.origin.append(None)
            self.selected = len(self.obstacles) - 1
            self.changed()
        elif key in (pygame.K_LEFTBRACKET, pygame.K_RIGHTBRACKET):
            self.resize_selected(1.25 if key == pygame.K_RIGHTBRACKET else 0.8)
        elif key == pygame.K_g:
            self.snap = not self.snap
            self.say(f"snap to {self.grid} m grid {'on' if self.snap else 'off'}")
        elif key == pygame.K_f:
            self.fit()
        elif key == pygame.K_h:
            self.show_help = not self.show_help

    def close_polygon(self) -> None:
        """Turn the polygon being drawn into an obstacle."""
        if len(self.drawing) < 3:
            self.say(f"a polygon needs at least 3 vertices, it has {len(self.drawing)}",
                     error=True)
            return
        self.push_undo()
        self.obstacles.append({"polygon": self.drawing})
        self.origin.append(None)
        self.drawing = []
        self.selected = len(self.obstacles) - 1
        self.changed()

    def delete_selected(self) -> None:
        if self.selected is None or self.selected >= len(self.obstacles):
            self.say("nothing selected: click inside an obstacle first")
            return
        self.push_undo()
        del self.obstacles[self.selected]
        del self.origin[self.selected]
        self.selected = None
        self.changed()

    def resize_selected(self, factor: float) -> None:
        if self.selected is None or "circle" not in self.obstacles[self.selected]:
            self.say("select a circle first")
            return
        self.push_undo()
        c = self.obstacles[self.selected]["circle"]
        c["radius"] = round(max(0.01, c["radius"] * factor), 4)
        self.changed()

    def request_quit(self) -> None:
        if self.dirty and not self.quit_armed:
            self.quit_armed = True
            self.say("unsaved changes: quit again to discard them, Ctrl+S to save", error=True)
            return
        self.running = False

    # ------------------------------------------------------------------ drawing
    def draw(self, surface: pygame.Surface) -> None:
        """Paint the whole editor onto ``surface`` (:class:`~.editdraw.EditorPainter`)."""
        self._resize(surface.get_size())
        cam, paint = self.camera, self.painter
        surface.fill(BG)
        paint.grid(surface, cam, self.grid)
        paint.bounds(surface, cam, self.base.get("bounds"))
        paint.map_obstacles(surface, cam, self.map_obstacles)
        paint.obstacles(surface, cam, self.obstacles, bad_obstacles(self.problems),
                        self.selected)
        if self.map_obstacles or any(ob.get("mapped") for ob in self.obstacles):
            paint.key(surface, cam)
        paint.drawing(surface, cam, self.drawing, self.to_world(self.mouse))
        paint.robot(surface, cam, self.base["robot"], self.start, self.goal)
        p = self.to_world(self.mouse)
        state = (f"{self.path.name}{' *' if self.dirty else ''}   x {p[0]:.2f} y {p[1]:.2f} m   "
                 f"snap {'on' if self.snap else 'off'} ({self.grid} m)   "
                 f"{len(self.obstacles)} obstacle(s)")
        paint.status(surface, self.size, state, self.message, self.message_is_error,
                     HELP if self.show_help else None)


# --------------------------------------------------------------------------- window


def run(path: str | Path, size: tuple[int, int] = (1000, 700), grid: float = 0.1) -> int:
    """Open the editor window on ``path`` and loop until the user quits."""
    from ..errors import UsageError

    # The one output whose missing folder is refused rather than made (README: "missing
    # folders are made"): WORLD is first the file to open, and a missing folder most often
    # means a mistyped path to an existing world; making it would open a blank template
    # instead and, on saving, leave the world in a stray folder tree.
    if not Path(path).resolve().parent.is_dir():
        raise UsageError(f"{path}: folder {Path(path).parent} does not exist; give the path "
                         "of an existing world, or of a new one in an existing folder (mkdir "
                         "it first)")
    editor = Editor(path, size, grid)
    pygame.display.init()
    if pygame.display.get_driver() in ("offscreen", "dummy"):
        pygame.display.quit()
        raise UsageError("no display available: the editor needs a window (set DISPLAY, "
                         "or edit the TOML and check it with `nomad-sim validate`)")
    try:
        screen = pygame.display.set_mode(size, pygame.RESIZABLE)
        pygame.display.set_caption(f"nomad-sim edit {path}")
        clock = pygame.time.Clock()
        while editor.pump():
            editor.draw(screen)
            pygame.display.flip()
            clock.tick(60)
    finally:
        pygame.display.quit()
    return 0


def cmd_edit(args: argparse.Namespace) -> int:
    """``nomad-sim edit WORLD``."""
    from ..errors import UsageError

    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size wants WxH in pixels, got {args.size!r}") from None
    if not args.grid > 0:
        raise UsageError("--grid must be a positive length in m")
    return run(args.world, (w, h), args.grid)
