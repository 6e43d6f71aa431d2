"""The world editor, driven headless by synthetic pygame events (SDL dummy driver)."""

from __future__ import annotations

import os
import shutil

import pytest

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
pygame = pytest.importorskip("pygame")

from nomad_pymunk import worldfile  # noqa: E402
from nomad_pymunk.authoring.editor import Editor  # noqa: E402

SIZE = (800, 600)


@pytest.fixture
def screen():
    pygame.display.init()
    surface = pygame.display.set_mode(SIZE)
    yield surface
    pygame.display.quit()


@pytest.fixture
def world(tmp_path):
    path = tmp_path / "box.toml"
    shutil.copy(worldfile.shipped_worlds()["box"], path)
    return path


def click(ed: Editor, p: tuple[float, float], button: int = 1) -> None:
    pos = ed.to_screen(p)
    pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=pos, button=button))
    pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONUP, pos=pos, button=button))


def drag(ed: Editor, a: tuple[float, float], b: tuple[float, float]) -> None:
    pa, pb = ed.to_screen(a), ed.to_screen(b)
    pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=pa, button=1))
    pygame.event.post(pygame.event.Event(pygame.MOUSEMOTION, pos=pb, rel=(0, 0), buttons=(1, 0, 0)))
    pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONUP, pos=pb, button=1))


def key(k: int, mod: int = 0) -> None:
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=k, mod=mod, unicode=""))


CTRL = pygame.KMOD_CTRL


def test_add_polygon_and_save(screen, world):
    ed = Editor(world, SIZE)
    for p in [(5.0, 1.5), (6.0, 1.5), (6.0, 2.5), (5.0, 2.5)]:
        click(ed, p)
    key(pygame.K_RETURN)
    key(pygame.K_s, CTRL)
    assert ed.pump()
    ed.draw(screen)
    spec = worldfile.load(world)
    assert len(spec.obstacle) == 2
    assert spec.obstacle[1].polygon == [(5.0, 1.5), (6.0, 1.5), (6.0, 2.5), (5.0, 2.5)]
    assert spec.obstacle[0] == worldfile.load(worldfile.shipped_worlds()["box"]).obstacle[0]
    assert "saved" in ed.message and not ed.dirty


def test_snap_drag_undo_redo(screen, world):
    ed = Editor(world, SIZE)
    drag(ed, (0.0, 0.0), (0.52, -1.04))  # the start, snapped to the 0.1 m grid
    drag(ed, (3.8, 0.7), (4.21, 1.0))  # a vertex of the box
    ed.pump()
    assert ed.start == [0.5, -1.0]
    assert ed.obstacles[0]["polygon"][2] == [4.2, 1.0]
    key(pygame.K_z, CTRL)
    ed.pump()
    assert ed.obstacles[0]["polygon"][2] == [3.8, 0.7] and ed.start == [0.5, -1.0]
    key(pygame.K_z, CTRL)
    key(pygame.K_y, CTRL)
    ed.pump()
    assert ed.start == [0.5, -1.0] and ed.obstacles[0]["polygon"][2] == [3.8, 0.7]
    key(pygame.K_s, CTRL)
    ed.pump()
    assert worldfile.load(world).robot.start == (0.5, -1.0)


def test_refuses_to_save_an_invalid_world(screen, world):
    before = world.read_bytes()
    ed = Editor(world, SIZE)
    drag(ed, (7.0, 0.0), (3.4, 0.1))  # the goal into the box
    key(pygame.K_s, CTRL)
    ed.pump()
    ed.draw(screen)
    assert world.read_bytes() == before
    assert ed.message.startswith("NOT saved") and "robot.goal: inside obstacle.0" in ed.message
    assert ed.message_is_error


def test_delete_circle_escape_and_backspace(screen, world):
    ed = Editor(world, SIZE)
    click(ed, (3.4, 0.1))  # inside the box: selects it
    key(pygame.K_DELETE)
    ed.pump()
    assert ed.obstacles == []
    pygame.event.post(pygame.event.Event(pygame.MOUSEMOTION, pos=ed.to_screen((5.0, 2.0)),
                                         rel=(0, 0), buttons=(0, 0, 0)))
    key(pygame.K_c)
    key(pygame.K_RIGHTBRACKET)
    click(ed, (1.0, 2.0))
    click(ed, (2.0, 2.0))
    key(pygame.K_BACKSPACE)  # drops the last vertex of the polygon being drawn
    ed.pump()
    assert ed.drawing == [[1.0, 2.0]]
    key(pygame.K_ESCAPE)
    key(pygame.K_RETURN)  # nothing to close
    ed.pump()
    assert ed.drawing == []
    assert ed.obstacles == [{"circle": {"center": [5.0, 2.0], "radius": 0.375}}]
    key(pygame.K_s, CTRL)
    ed.pump()
    (ob,) = worldfile.load(world).obstacle
    assert ob.circle is not None and ob.circle.radius == 0.375


def test_quit_asks_twice_with_unsaved_changes(screen, world):
    ed = Editor(world, SIZE)
    click(ed, (5.0, 2.0))
    pygame.event.post(pygame.event.Event(pygame.QUIT))
    assert ed.pump()
    pygame.event.post(pygame.event.Event(pygame.QUIT))
    assert not ed.pump()


def test_new_file_and_backup_of_a_commented_original(screen, tmp_path):
    path = tmp_path / "fresh.toml"
    ed = Editor(path, SIZE)  # missing: starts from the empty template
    assert ed.save()
    assert worldfile.load(path).name == "fresh"
    path.write_text("# my notes\n" + path.read_text())
    ed = Editor(path, SIZE)
    for p in [(2.0, 1.0), (3.0, 1.0), (2.5, 2.0)]:
        click(ed, p)
    key(pygame.K_KP_ENTER)
    key(pygame.K_s, CTRL)
    ed.pump()
    assert (tmp_path / "fresh.toml.bak").read_text().startswith("# my notes")
    assert len(worldfile.load(path).obstacle) == 1


def test_editor_uses_the_renderers_camera(screen, world):
    from nomad_pymunk.authoring.editdraw import FILL, STATUS_H
    from nomad_pymunk.output import palette, render

    ed = Editor(world, SIZE)
    ed.draw(screen)
    spec = worldfile.load(world)
    opt = render.RenderOptions(width=SIZE[0], height=SIZE[1] - STATUS_H, margin=1.0,
                               hud=False, circles="none")
    assert render.Renderer(spec, opt).camera == ed.camera
    image = render.render_world(spec, opt)  # (H, W, 3)
    for p, inside in [((3.4, 0.1), True), ((3.1, -0.4), True), ((2.8, 0.1), False),
                      ((3.4, 0.9), False)]:
        u, v = ed.to_screen(p)
        assert (tuple(image[v, u]) == palette.OBSTACLE_FILL) == inside, p
        assert (tuple(screen.get_at((u, v)))[:3] == FILL) == inside, p
    # the box's corner (3.0, 0.7): by hand from the fit. Extent x -1..8, y -1.5..1.7 (+1 m
    # margin); scale min(800 / 9, 556 / 3.2) = 88.89 px/m; x0 = 3.5 - 400 / s = -1.0
    s = 800 / 9
    y1 = 0.1 + 278 / s
    assert ed.to_screen((3.0, 0.7)) == (round(4.0 * s), round((y1 - 0.7) * s))


def test_pan_and_zoom_move_the_camera(screen, world):
    ed = Editor(world, SIZE)
    p = (3.8, 0.7)
    u, v = ed.to_screen(p)
    pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=(100, 100), button=3))
    pygame.event.post(pygame.event.Event(pygame.MOUSEMOTION, pos=(130, 80), rel=(0, 0),
                                         buttons=(0, 0, 1)))
    pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONUP, pos=(130, 80), button=3))
    ed.pump()
    assert ed.to_screen(p) == (u + 30, v - 20)  # the world follows the drag
    scale = ed.camera.scale
    pygame.event.post(pygame.event.Event(pygame.MOUSEWHEEL, x=0, y=2))
    ed.pump()
    assert ed.camera.scale == pytest.approx(scale * 1.44)
    assert ed.to_screen(ed.to_world(ed.mouse, snap=False)) == ed.mouse  # zoom about the mouse


def test_fit_shows_every_obstacle(screen, world):
    from nomad_pymunk.authoring.editor import STATUS_H

    ed = Editor(world, SIZE)
    ed.obstacles += [{"polygon": [[-20.0, 10.0], [-19.0, 10.0], [-19.0, 11.0]]},
                     {"circle": {"center": [30.0, -5.0], "radius": 2.0}}]
    ed.origin += [None, None]
    pygame.event.post(pygame.event.Event(pygame.MOUSEWHEEL, x=0, y=5))  # zoomed in first
    key(pygame.K_f)
    ed.pump()
    ed.draw(screen)
    w, h = SIZE[0], SIZE[1] - STATUS_H
    pts = [*ed.obstacles[0]["polygon"], *ed.obstacles[1]["polygon"], [-20.0, 11.0],
           [32.0, -7.0], [28.0, -3.0], ed.start, ed.goal]
    for p in pts:
        u, v = ed.to_screen(p)
        assert 0 <= u < w and 0 <= v < h, p
    # and it is tight: the widest span (x -21..33 m with the margin) fills the width
    assert ed.camera.scale == pytest.approx(w / 54)


COMMENTED = """# my office, measured 2024-03
name = "office"  # short name
description = "two desks"

[robot]
start = [0, 0]  # by the door
goal = [7.0, 0.0]  # the coffee machine
heading_deg = 0  # facing the window

[controller]
safety_distance = 0.5  # C_s, do not lower

# the first desk
[[obstacle]]
polygon = [[3.0, -0.5], [3.8, -0.5], [3.8, 0.7], [3.0, 0.7]]  # desk 1

[[obstacle]]
circle = { center = [5.0, 2.0], radius = 0.3 }  # bin
"""


def test_save_keeps_comments_and_key_order(screen, tmp_path):
    import tomllib

    path = tmp_path / "office.toml"
    path.write_text(COMMENTED)
    ed = Editor(path, SIZE)
    drag(ed, (7.0, 0.0), (6.5, -1.0))  # the goal
    for p in [(5.0, -2.0), (6.0, -2.0), (5.5, -1.5)]:
        click(ed, p)
    key(pygame.K_RETURN)
    key(pygame.K_s, CTRL)
    ed.pump()
    assert "saved" in ed.message, ed.message
    text = path.read_text()
    lines = text.splitlines()
    # every comment survives, and every untouched line is as it was, in its place
    for line in COMMENTED.splitlines():
        if not line.startswith("goal"):
            assert line in lines, line
    assert "goal = [6.5, -1.0]  # the coffee machine" in lines
    assert lines.index("start = [0, 0]  # by the door") < lines.index(
        "goal = [6.5, -1.0]  # the coffee machine") < lines.index(
        "heading_deg = 0  # facing the window")
    assert text.index("# bin") < text.rindex("[[obstacle]]")  # the new one is appended
    assert tomllib.loads(text)["obstacle"][2] == {
        "polygon": [[5.0, -2.0], [6.0, -2.0], [5.5, -1.5]]}
    spec = worldfile.load(path)
    assert spec.robot.goal == (6.5, -1.0) and spec.robot.start == (0.0, 0.0)
    assert len(spec.obstacle) == 3 and spec.controller.safety_distance == 0.5
    assert (tmp_path / "office.toml.bak").read_text() == COMMENTED


def test_save_deletes_a_table_and_edits_a_circle_in_place(screen, tmp_path):
    path = tmp_path / "office.toml"
    path.write_text(COMMENTED)
    ed = Editor(path, SIZE)
    click(ed, (3.4, 0.1))  # inside desk 1
    key(pygame.K_DELETE)
    click(ed, (5.0, 2.0))  # the bin's centre: selects it (a drag without motion)
    key(pygame.K_RIGHTBRACKET)
    key(pygame.K_s, CTRL)
    ed.pump()
    text = path.read_text()
    assert "desk 1" not in text and text.count("[[obstacle]]") == 1
    assert "circle = { center = [5.0, 2.0], radius = 0.375 }  # bin" in text
    assert "# my office, measured 2024-03" in text and "# C_s, do not lower" in text
    (ob,) = worldfile.load(path).obstacle
    assert ob.circle is not None and ob.circle.radius == 0.375
    # undo past the save (radius, the click on the bin, the delete) and save again: the
    # desk comes back from the file as it was
    for _ in range(3):
        key(pygame.K_z, CTRL)
    key(pygame.K_s, CTRL)
    ed.pump()
    assert path.read_text() == COMMENTED


def test_edit_refuses_a_missing_folder_and_makes_none(tmp_path, capsys):
    """The one output whose missing folder is not made (README): WORLD is first the file to
    open, so a missing folder is most likely a mistyped path. The message says what to do."""
    from nomad_pymunk.cli.main import main

    assert main(["edit", str(tmp_path / "wrlds" / "box.toml")]) == 2
    err = capsys.readouterr().err
    assert f"folder {tmp_path / 'wrlds'} does not exist" in err and "mkdir it first" in err
    assert not (tmp_path / "wrlds").exists()
