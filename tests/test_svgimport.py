"""SVG import: a known drawing gives the expected obstacles; unsafe files are refused."""

from __future__ import annotations

import math

import pytest
import shapely

from nomad_pymunk import geometry, worldfile
from nomad_pymunk.authoring.svgimport import SvgError, import_svg
from nomad_pymunk.cli import main as cli

KNOWN = """<?xml version="1.0" encoding="UTF-8"?>
<svg xmlns="http://www.w3.org/2000/svg" width="200" height="100" viewBox="0 0 200 100">
  <rect id="box" x="10" y="10" width="20" height="10" rx="2"/>
  <g transform="translate(100,0) scale(2)">
    <circle id="pole" cx="5" cy="5" r="2"/>
    <polygon id="tri" points="0,20 10,20 5,30"/>
  </g>
  <path id="L" d="M 50 50 h 20 v 5 h -15 v 15 h -5 z M 150 50 c 1 1 2 2 3 3 z"/>
  <path id="rel" d="m 120 60 l 10 0 0 10 -10 0 Z"/>
  <polyline id="open" points="160,80 170,80 170,90"/>
  <ellipse id="oval" cx="20" cy="80" rx="4" ry="2"/>
  <g transform="matrix(0 1 -1 0 0 0)"><rect id="turned" x="0" y="-190" width="10" height="5"/></g>
  <line x1="0" y1="0" x2="5" y2="5"/>
  <defs><rect id="hidden" x="0" y="0" width="5" height="5"/></defs>
</svg>
"""


def same(poly, expected, tol=1e-9):
    return len(poly) == len(expected) and all(
        math.dist(p, q) <= tol for p, q in zip(poly, expected, strict=True))


def test_known_file_gives_expected_obstacles():
    # --flip-y mirrors about the drawing's height (viewBox height 100 units = 5 m here):
    # y_m = 0.05 * (100 - y)
    imp = import_svg(KNOWN, scale=0.05, flip_y=True)
    assert imp.sources == ["rect#box", "circle#pole", "polygon#tri", "path#L", "path#rel",
                           "polyline#open", "ellipse#oval", "rect#turned"]
    obs = imp.obstacles
    # rx=2 units: rounded corners, flattened (was: imported square); the straight parts stay
    box = shapely.Polygon(obs[0]["polygon"])
    assert box.bounds == pytest.approx((0.5, 4.0, 1.5, 4.5), abs=1e-6)
    # 1 x 0.5 m with 0.1 m corner radius: area 0.5 - (4 - pi) 0.1^2 (the flattened corners
    # lie inside the arcs, by at most the tolerance)
    exact = 0.5 - (4 - math.pi) * 0.01
    assert exact - box.length * 0.01 < box.area <= exact + 1e-9
    # translate(100,0) scale(2): centre (110, 10) -> (5.5, 4.5), radius 4 units -> 0.2 m
    assert obs[1] == {"circle": {"center": [5.5, 4.5], "radius": 0.2}}
    assert same(obs[2]["polygon"], [(5.0, 3.0), (6.0, 3.0), (5.5, 2.0)])
    assert same(obs[3]["polygon"], [(2.5, 2.5), (3.5, 2.5), (3.5, 2.25), (2.75, 2.25),
                                    (2.75, 1.5), (2.5, 1.5)])
    assert same(obs[4]["polygon"], [(6.0, 2.0), (6.5, 2.0), (6.5, 1.5), (6.0, 1.5)])
    assert same(obs[5]["polygon"], [(8.0, 1.0), (8.5, 1.0), (8.5, 0.5)])
    oval = obs[6]["polygon"]
    assert len(oval) == 32 and all(
        abs(((x - 1.0) / 0.2) ** 2 + ((y - 1.0) / 0.1) ** 2 - 1) < 1e-3 for x, y in oval)
    # matrix(0 1 -1 0 0 0) is a 90 deg turn: (x, y) -> (-y, x)
    assert same(obs[7]["polygon"], [(9.5, 5.0), (9.5, 4.5), (9.25, 4.5), (9.25, 5.0)])
    notes = {n.element: n.message for n in imp.notes}
    assert "approximated by a 32-gon" in notes["ellipse#oval"]
    # the second subpath of path#L is a cubic with its control points on the chord
    assert "not an area" in notes["path#L.1"]
    assert "curves flattened" in notes["rect#box"]
    assert "line[1]" in notes


def test_no_flip_and_offset():
    imp = import_svg('<svg xmlns="http://www.w3.org/2000/svg"><rect x="1" y="2" width="3" '
                     'height="4"/></svg>', scale=2.0, offset=(10.0, 0.0))
    assert same(imp.obstacles[0]["polygon"], [(12, 4), (18, 4), (18, 12), (12, 12)])


def test_distorted_circle_becomes_a_polygon():
    imp = import_svg('<svg><circle transform="scale(2,1)" cx="0" cy="0" r="1"/></svg>', 1.0)
    assert "polygon" in imp.obstacles[0] and "distorts" in imp.notes[0].message


@pytest.mark.parametrize("text", [
    '<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY a "aaaa">]><svg>&a;</svg>',
    '<!doctype svg SYSTEM "http://example.com/x.dtd"><svg/>',
    "<svg><rect",
    "<html/>",
])
def test_unsafe_or_bad_files_are_refused(text):
    with pytest.raises(SvgError):
        import_svg(text, 1.0)


def test_path_commands_and_transform_lists():
    # implicit line-tos after M, relative m, H, V, L, a curve (Q) whose control point is on
    # the chord (no area: skipped), a transform list applied right to left
    imp = import_svg('<svg><path d="M0,0 10,0 10,10 z m 5 5 H 8 V 8 L 5 8 Z '
                     'M 1 1 Q 2 2 3 3 Z"/>'
                     '<rect transform="translate(1 2) rotate(90) scale(3)" width="1" '
                     'height="2"/></svg>', 1.0)
    assert same(imp.obstacles[0]["polygon"], [(0, 0), (10, 0), (10, 10)])
    assert same(imp.obstacles[1]["polygon"], [(5, 5), (8, 5), (8, 8), (5, 8)])
    # (x, y) -> (1 - 3y, 2 + 3x)
    assert same(imp.obstacles[2]["polygon"], [(1, 2), (1, 5), (-5, 5), (-5, 2)])
    assert "not an area" in {n.element: n.message for n in imp.notes}["path[1].2"]
    with pytest.raises(ValueError):
        import_svg("<svg/>", 1.0, scale_per="furlong")


def test_command_writes_a_valid_world_and_merges(tmp_path, capsys):
    svg = tmp_path / "drawing.svg"
    svg.write_text(KNOWN)
    argv = ["import-svg", str(svg), "--scale", "0.05", "--flip-y",
            "--robot-start=-1,-1", "--goal=9,-6"]
    assert cli.main(argv) == 0
    out, err = capsys.readouterr()
    spec = worldfile.loads(out)
    assert len(spec.obstacle) == 8 and spec.name == "drawing"
    assert "ellipse#oval: ellipse approximated" in err
    base = tmp_path / "base.toml"
    base.write_text(out)
    assert cli.main(["import-svg", str(svg), "--scale", "0.05", "--flip-y", "--offset=0,-10",
                     "--merge", str(base)]) == 0
    merged = worldfile.loads(capsys.readouterr()[0])
    assert len(merged.obstacle) == 16 and merged.robot.start == (-1.0, -1.0)


def test_command_errors_name_the_svg_element(tmp_path, capsys):
    svg = tmp_path / "x.svg"
    svg.write_text('<svg><polygon id="bow" points="0,0 10,10 10,0 0,10"/></svg>')
    code = cli.main(["import-svg", str(svg), "--scale", "1", "--robot-start=-5,-5",
                     "--goal=20,20"])
    err = capsys.readouterr().err
    assert code == 2 and "obstacle.0.polygon: edges" in err and "[SVG polygon#bow]" in err
    assert cli.main(["import-svg", str(svg), "--scale", "1"]) == 2
    assert "--robot-start" in capsys.readouterr().err
    assert geometry.self_intersection([(0, 0), (10, 10), (10, 0), (0, 10)]) is not None


def _chord_error(poly, exact_pts) -> float:
    """Largest distance from points on the exact curve to the polygon's outline, m."""
    ring = shapely.LinearRing(poly)
    return max(ring.distance(shapely.Point(p)) for p in exact_pts)


@pytest.mark.parametrize("tol", [0.01, 0.001])
def test_arcs_are_flattened_within_the_tolerance(tol):
    # a disc of radius 50 units drawn as two arcs, at 0.01 m per unit: radius 0.5 m
    imp = import_svg('<svg><path d="M 0 0 A 50 50 0 0 1 100 0 A 50 50 0 0 1 0 0 Z"/></svg>',
                     0.01, curve_tolerance=tol)
    (ob,) = imp.obstacles
    poly = ob["polygon"]
    assert all(math.isclose(math.dist(p, (0.5, 0.0)), 0.5, abs_tol=1e-6) for p in poly)
    a = [2 * math.pi * k / 3000 for k in range(3000)]
    err = _chord_error(poly, [(0.5 + 0.5 * math.cos(t), 0.5 * math.sin(t)) for t in a])
    # within the tolerance, and not wastefully finer than a quarter of it
    assert tol / 4 < err <= tol
    # sagitta of n equal chords: r (1 - cos(pi / n)) <= tol
    n = len(poly)
    assert 0.5 * (1 - math.cos(math.pi / n)) <= tol < 0.5 * (1 - math.cos(math.pi / (n / 2)))


def test_cubic_and_quadratic_curves_within_the_tolerance():
    # a cubic bump and a quadratic bump over a 2 m base (scale 1: units are metres)
    imp = import_svg('<svg><path d="M 0 0 C 0 2 2 2 2 0 Z"/>'
                     '<path d="M 3 0 Q 4 2 5 0 Z"/></svg>', 1.0, curve_tolerance=0.005)
    cubic, quad = (ob["polygon"] for ob in imp.obstacles)
    ts = [k / 2000 for k in range(2001)]
    exact_c = [(3 * (1 - t) * t * t * 2 + t ** 3 * 2, 3 * (1 - t) ** 2 * t * 2
                + 3 * (1 - t) * t * t * 2) for t in ts]
    exact_q = [(3 + 2 * t, 2 * (1 - t) * t * 2) for t in ts]
    assert _chord_error(cubic, exact_c) <= 0.005
    assert _chord_error(quad, exact_q) <= 0.005
    assert "curves flattened" in " ".join(n.message for n in imp.notes)


def test_units_viewbox_and_scale_per():
    # 200 mm x 100 mm page, viewBox 0 0 400 200: a user unit is 0.5 mm
    doc = ('<svg xmlns="http://www.w3.org/2000/svg" width="200mm" height="100mm" '
           'viewBox="0 0 400 200">{}</svg>')
    rect = '<rect x="40" y="20" width="80" height="40"/>'
    user = import_svg(doc.format(rect), 0.01).obstacles[0]["polygon"]
    assert same(user, [(0.4, 0.2), (1.2, 0.2), (1.2, 0.6), (0.4, 0.6)], 1e-6)
    # metres per printed mm: x = 40 units = 20 mm -> 0.2 m at 0.01 m/mm
    per_mm = import_svg(doc.format(rect), 0.01, scale_per="mm").obstacles[0]["polygon"]
    assert same(per_mm, [(0.2, 0.1), (0.6, 0.1), (0.6, 0.3), (0.2, 0.3)], 1e-6)
    per_cm = import_svg(doc.format(rect), 0.1, scale_per="cm").obstacles[0]["polygon"]
    assert same(per_cm, per_mm, 1e-6)
    # lengths with units inside the drawing: 1 in = 96 user units (CSS px), 10 mm = 37.795
    inch = import_svg('<svg><rect x="1in" y="0" width="10mm" height="1in"/></svg>', 0.001)
    assert same(inch.obstacles[0]["polygon"], [(0.096, 0), (0.096 + 0.0377953, 0),
                                               (0.096 + 0.0377953, 0.096), (0.096, 0.096)],
                1e-6)
    per_in = import_svg('<svg width="2in" height="1in"><rect width="96" height="48"/></svg>',
                        1.0, scale_per="in").obstacles[0]["polygon"]
    assert same(per_in, [(0, 0), (1, 0), (1, 0.5), (0, 0.5)], 1e-9)


def test_use_nested_transforms_and_circles():
    imp = import_svg(
        '<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink">'
        '<defs><rect id="tile" width="10" height="10"/></defs>'
        '<symbol id="pole"><circle cx="0" cy="0" r="2"/></symbol>'
        '<g transform="translate(100 0)"><use xlink:href="#tile" x="5" y="5"/></g>'
        '<use href="#pole" transform="rotate(45) scale(3)"/>'
        '<circle cx="0" cy="0" r="1" transform="skewX(30)"/>'
        '<ellipse cx="0" cy="0" rx="3" ry="1"/></svg>', 1.0)
    assert imp.sources[:2] == ["rect#tile (via use[1])", "circle[1] (via use[2])"]
    assert same(imp.obstacles[0]["polygon"], [(105, 5), (115, 5), (115, 15), (105, 15)])
    # a similarity keeps a circle a circle
    assert imp.obstacles[1] == {"circle": {"center": [0.0, 0.0], "radius": 6.0}}
    assert "polygon" in imp.obstacles[2] and "polygon" in imp.obstacles[3]
    notes = " ".join(n.message for n in imp.notes)
    assert "distorts the circle" in notes and "ellipse approximated" in notes
    assert len(imp.obstacles) == 4  # the <defs> and <symbol> originals are not drawn


def test_nothing_is_fetched(tmp_path, monkeypatch):
    import urllib.request

    import PIL.Image

    def forbidden(*a, **k):
        raise AssertionError(f"tried to open {a}")

    monkeypatch.setattr(PIL.Image, "open", forbidden)
    monkeypatch.setattr(urllib.request, "urlopen", forbidden)
    other = tmp_path / "other.svg"
    other.write_text('<svg><rect id="r" width="5" height="5"/></svg>')
    png = tmp_path / "p.png"
    PIL.Image.new("RGB", (2, 2)).save(png)
    imp = import_svg(
        '<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink">'
        f'<image xlink:href="{png}" width="10" height="10"/>'
        '<image href="http://example.com/x.png" width="10" height="10"/>'
        f'<use id="ext" xlink:href="{other}#r"/>'
        '<use id="web" href="http://example.com/x.svg#r"/>'
        '<rect width="1" height="1"/></svg>', 1.0)
    assert len(imp.obstacles) == 1  # only the rect: nothing came from other.svg
    notes = {n.element: n.message for n in imp.notes}
    assert "outside this file" in notes["use#ext"] and "nothing is fetched" in notes["use#web"]
    assert "not opened" in notes["image[1]"] and "not opened" in notes["image[2]"]


@pytest.mark.parametrize("text", [
    '<svg><g id="a"><use href="#a"/></g></svg>',
    '<svg><defs><g id="a"><rect width="1" height="1"/><rect width="1" height="1"/></g>'
    + "".join(f'<g id="{chr(98 + i)}"><use href="#{chr(97 + i)}"/><use href="#{chr(97 + i)}"/>'
              '</g>' for i in range(20)) + '</defs><use href="#u"/></svg>',
])
def test_use_cycles_and_bombs_are_refused(text):
    with pytest.raises(SvgError, match="cycle|refused"):
        import_svg(text, 1.0)


def test_flip_is_about_the_drawing_height(tmp_path, capsys):
    # viewBox 0 0 1000 500 at 0.01 m/unit: a 5 m tall drawing; the rect at its top edge
    text = ('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 1000 500">'
            '<rect x="0" y="0" width="1000" height="100"/></svg>')
    (ob,) = import_svg(text, 0.01, flip_y=True).obstacles
    assert same(ob["polygon"], [(0, 5), (10, 5), (10, 4), (0, 4)], 1e-9)
    # the height attribute when there is no viewBox, and viewBox min-y is honoured
    (ob,) = import_svg('<svg height="50"><rect y="0" width="10" height="10"/></svg>', 0.1,
                       flip_y=True).obstacles
    assert same(ob["polygon"], [(0, 5), (1, 5), (1, 4), (0, 4)], 1e-9)
    (ob,) = import_svg('<svg viewBox="0 -100 100 200"><rect y="-100" width="10" height="10"/>'
                       '</svg>', 0.01, flip_y=True).obstacles
    assert same(ob["polygon"], [(0, 1), (0.1, 1), (0.1, 0.9), (0, 0.9)], 1e-9)
    with pytest.raises(ValueError, match="height"):
        import_svg('<svg><rect width="1" height="1"/></svg>', 1.0, flip_y=True)
    # the README's example: obstacles between its start (0.5, 0.5) and goal (9, 4)
    svg = tmp_path / "plan.svg"
    svg.write_text(text.replace('y="0"', 'y="200"').replace('width="1000"', 'width="300"'))
    assert cli.main(["import-svg", str(svg), "--scale", "0.01", "--flip-y",
                     "--robot-start=0.5,0.5", "--goal=9,4"]) == 0
    (ob,) = worldfile.loads(capsys.readouterr().out).obstacle
    assert ob.polygon is not None and {round(y, 9) for _, y in ob.polygon} == {3.0, 2.0}


def test_empty_import_is_an_error_unless_allowed(tmp_path, capsys):
    svg = tmp_path / "lines.svg"
    svg.write_text('<svg><line x1="0" y1="0" x2="1" y2="1"/><text>hi</text>'
                   '<rect width="0" height="5"/></svg>')
    argv = ["import-svg", str(svg), "--scale", "1", "--robot-start=0,0", "--goal=1,0"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "no obstacle imported" in err and "1 <line>" in err and "1 <rect>" in err
    assert "line[1]: <line> ignored" in err and "--allow-empty" in err
    assert cli.main([*argv, "--allow-empty"]) == 0
    assert worldfile.loads(capsys.readouterr().out).obstacle == []
    (tmp_path / "none.svg").write_text("<svg/>")
    assert cli.main(["import-svg", str(tmp_path / "none.svg"), "--scale", "1",
                     "--robot-start=0,0", "--goal=1,0"]) == 2
    assert "no shapes" in capsys.readouterr().err


def test_bad_sizes_and_malformed_paths_are_reported():
    with pytest.raises(SvgError, match="zero"):
        import_svg('<svg viewBox="0 0 0 10"><rect width="1" height="1"/></svg>', 1.0)
    imp = import_svg('<svg><path id="cut" d="M 0 0 L 4 0 L 4 4 L 2"/></svg>', 1.0)
    assert same(imp.obstacles[0]["polygon"], [(0, 0), (4, 0), (4, 4)])
    assert "malformed path data" in {n.element: n.message for n in imp.notes}["path#cut"]


def test_output_file_is_written_whole_or_not_at_all(tmp_path, capsys):
    """``-o FILE`` writes the same world as stdout, atomically; an import that fails (no
    start and goal, a bowtie polygon) leaves no file, where the README's ``> d.toml`` left
    an empty one; missing folders are made, but not for an import that fails."""
    svg = tmp_path / "d.svg"
    svg.write_text('<svg viewBox="0 0 100 50"><rect x="10" y="10" width="20" height="10"/></svg>')
    args = ["import-svg", str(svg), "--scale", "0.1", "--robot-start=0.5,0.5", "--goal=9,4"]
    assert cli.main(args) == 0
    stdout_world = capsys.readouterr().out
    out = tmp_path / "d.toml"
    assert cli.main([*args, "-o", str(out)]) == 0
    assert out.read_text() == stdout_world and f"written to {out}" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    assert cli.main(["import-svg", str(svg), "--scale", "0.1", "-o", str(bad)]) == 2
    bow = tmp_path / "bow.svg"
    bow.write_text('<svg><polygon id="bow" points="0,0 10,10 10,0 0,10"/></svg>')
    assert cli.main(["import-svg", str(bow), "--scale", "1", "--robot-start=-5,-5",
                     "--goal=20,20", "-o", str(bad)]) == 2
    assert not bad.exists() and not list(tmp_path.glob(".*.tmp"))
    assert cli.main(["import-svg", str(bow), "--scale", "1", "--robot-start=-5,-5",
                     "--goal=20,20", "-o", str(tmp_path / "nope" / "x.toml")]) == 2
    assert not (tmp_path / "nope").exists()
    capsys.readouterr()
    assert cli.main([*args, "-o", str(tmp_path / "new" / "x.toml")]) == 0
    assert (tmp_path / "new" / "x.toml").read_text() == stdout_world


@pytest.mark.parametrize("n", ["0", "2", "-5", "100000000"])
def test_ellipse_segments_outside_3_to_10000_is_an_error(tmp_path, capsys, n):
    """0, 2 and -5 sides were accepted without a word, 10^8 dropped the ellipse."""
    svg = tmp_path / "e.svg"
    svg.write_text('<svg><ellipse cx="5" cy="5" rx="3" ry="1"/></svg>')
    out = tmp_path / "e.toml"
    assert cli.main(["import-svg", str(svg), "--scale", "1", "--robot-start=0,0",
                     "--goal=9,9", "--ellipse-segments", n, "-o", str(out)]) == 2
    assert f"--ellipse-segments {n}: give 3 to 10000" in capsys.readouterr().err
    assert not out.exists()
