"""World files: bad input gives `FILE:LINE: key.path: message` and exit 2 (never a
traceback), every error at once; the line locator; load -> to_toml -> load round trips."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nomad_pymunk import worldfile
from nomad_pymunk.cli import main as cli
from nomad_pymunk.worldfile.tomlpos import Locator

GOOD = """\
name = "t"

[robot]
start = [0.0, 0.0]
goal = [6.0, 0.0]

[[obstacle]]
polygon = [[2.5, -0.4], [3.5, -0.4], [3.5, 0.6], [2.5, 0.6]]

[[obstacle]]
circle = { center = [5.0, 1.0], radius = 0.3 }
"""


def validate(tmp_path: Path, text: str, capsys: pytest.CaptureFixture[str]
             ) -> tuple[int, list[str], str]:
    """Run `nomad-sim validate` in-process on the text; (exit code, stderr lines, stdout)."""
    f = tmp_path / "w.toml"
    f.write_text(textwrap.dedent(text), encoding="utf-8")
    code = cli.main(["validate", str(f)])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    prefix = f"{f}:"
    lines = [line[len(prefix):].lstrip() for line in err.splitlines()
             if line.startswith(prefix) and not line.endswith("error(s)")]
    return code, lines, out


def test_good_file_is_ok(tmp_path, capsys):
    code, lines, out = validate(tmp_path, GOOD, capsys)
    assert code == 0 and lines == [] and out.strip().endswith(": OK")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('name = "t"\n[robot\nstart = [0, 0]\n', "2: (top): TOML syntax error"),
        (GOOD.replace("goal =", "gaol ="), "5: robot.gaol: unknown key; did you mean 'goal'?"),
        (GOOD.replace("[robot]", "[robto]"), "3: robto: unknown key; did you mean 'robot'?"),
        (GOOD.replace('name = "t"', ""), "name: required key is missing"),
        ('name = "t"\n', "robot: required key is missing"),
        (GOOD.replace("[robot]\nstart = [0.0, 0.0]\n", "[robot]\n"),
         "3: robot.start: required key is missing"),
        (GOOD.replace("[[2.5, -0.4], [3.5, -0.4], [3.5, 0.6], [2.5, 0.6]]",
                      "[[2.5, -0.4], [3.5, -0.4]]"),
         "8: obstacle.0.polygon: a polygon needs at least 3 vertices, got 2"),
        (GOOD.replace("[[2.5, -0.4], [3.5, -0.4], [3.5, 0.6], [2.5, 0.6]]",
                      "[[2.5, -0.4], [3.5, 0.6], [3.5, -0.4], [2.5, 0.6]]"),
         "8: obstacle.0.polygon: edges 0-1 and 2-3 cross"),
        (GOOD.replace("[[2.5, -0.4], [3.5, -0.4], [3.5, 0.6], [2.5, 0.6]]",
                      "[[2.5, 0.0], [3.0, 0.0], [3.5, 0.0]]"),
         "8: obstacle.0.polygon: polygon has zero area"),
        (GOOD.replace("radius = 0.3", "radius = 0.0"),
         "11: obstacle.1.circle.radius: Input should be greater than 0"),
        (GOOD.replace("radius = 0.3", "radius = -2"),
         "11: obstacle.1.circle.radius: Input should be greater than 0"),
        (GOOD.replace("goal = [6.0, 0.0]", "goal = [nan, 0.0]"),
         "5: robot.goal.0: must be a finite number"),
        (GOOD.replace("center = [5.0, 1.0]", "center = [inf, 1.0]"),
         "11: obstacle.1.circle.center.0: must be a finite number"),
        (GOOD.replace("start = [0.0, 0.0]", "start = [3.0, 0.0]"),
         "4: robot.start: inside obstacle.0"),
        (GOOD.replace("goal = [6.0, 0.0]", "goal = [5.0, 0.6]"),
         "5: robot.goal: 0.100 m from obstacle.1; the robot centre needs at least the robot "
         "radius 0.225 m"),
        (GOOD.replace("goal = [6.0, 0.0]", "goal = [0.0, 0.0]"),
         "5: robot.goal: start and goal coincide"),
        (GOOD.replace("[[obstacle]]\npolygon", "[obstacle]\npolygon", 1).replace(
            "[[obstacle]]\ncircle = { center = [5.0, 1.0], radius = 0.3 }", ""),
         "7: obstacle: must be an array of tables: write [[obstacle]]"),
    ],
    ids=["syntax", "unknown-key", "unknown-section", "no-name", "no-robot", "no-start",
         "two-vertices", "self-intersecting", "zero-area", "radius-0", "radius-neg", "nan",
         "inf", "start-inside", "goal-too-close", "start-is-goal", "obstacle-table"],
)
def test_bad_input_message(tmp_path, capsys, text, expected):
    code, lines, _ = validate(tmp_path, text, capsys)
    assert code == 2
    assert any(line.startswith(expected) for line in lines), lines


def test_every_error_at_once_sorted_by_line(tmp_path, capsys):
    text = """\
        name = "t"
        [robot]
        start = [3.0, 0.0]
        goal = [6.0, 0.0]
        radius = -1
        [controller]
        C_0A = 0.5
        [[obstacle]]
        polygon = [[2.5, -0.4], [3.5, -0.4], [3.5, 0.6], [2.5, 0.6]]
        [[obstacle]]
        polygon = [[0, 5], [1, 6], [0, 6], [1, 5]]
        [[obstacle]]
        circle = { center = [9.0, 1.0], radius = 0 }
        """
    code, lines, _ = validate(tmp_path, text, capsys)
    assert code == 2
    assert [line.split(":")[0] for line in lines] == ["5", "7", "11", "13"]
    assert "did you mean 'C_OA'?" in lines[1]
    # with a valid radius the start-inside-obstacle problem is reported with the others
    code, lines, _ = validate(tmp_path, text.replace("radius = -1", "radius = 0.2"), capsys)
    assert [line.split(":")[0] for line in lines] == ["3", "7", "11", "13"]
    assert "robot.start: inside obstacle.0" in lines[0]


def test_real_command_exit_2_without_traceback(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('name = "x"\n[robot]\nstart = [0, 0]\ngoal = [1, 0]\nspeed = 3\n')
    r = subprocess.run([sys.executable, "-m", "nomad_pymunk.cli.main", "validate", str(f)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert f"{f}:5: robot.speed: unknown key" in r.stderr


def test_warnings_keep_exit_0(tmp_path, capsys):
    text = GOOD + "\n[[obstacle]]\ncircle = { center = [5.1, 1.0], radius = 0.3 }\n"
    code, lines, out = validate(tmp_path, text, capsys)
    assert code == 0
    assert lines == ["13: obstacle.2: warning: overlaps obstacle.1: merge them into one polygon "
                     "or move them apart (the sonar and the truth then disagree on which "
                     "surface is outside)"]
    assert "OK (1 warning(s))" in out


# --------------------------------------------------------------------------- locator


def test_locator_lines():
    text = textwrap.dedent("""\
        # comment [robot]
        name = "x"  # [not a table]
        description = '''
        [robot]
        '''
        [robot]
        "start" = [0,
          0]
        [[obstacle]]
        polygon = [
          [0, 0],  # [comment]
          [1, 0],
          [1, 1],
        ]
        [[obstacle]]
        circle = { center = [5.0, 1.0], radius = 0.3 }
        [[obstacle]]
        [obstacle.circle]
        radius = 2
        """)
    at = Locator(text)
    assert at.line("name") == 2
    assert at.line("robot") == 6
    assert at.line("robot.start.1") == 8
    assert at.line("robot.goal") == 6  # missing key: its section
    assert at.line("obstacle.0.polygon") == 10
    assert at.line("obstacle.0.polygon.2.1") == 13
    assert at.line("obstacle.1.circle.radius") == 16
    assert at.line("obstacle.2") == 17
    assert at.line("obstacle.2.circle.radius") == 19
    assert at.line("sonar.noise") is None


def test_locator_never_raises_on_odd_text():
    for text in ["[", "a = [1,", "a = \"x", "= 3", "[[a]\n", "a.b = {", "\x00"]:
        Locator(text).line("a.b")


# --------------------------------------------------------------------------- round trip


def test_shipped_worlds_round_trip():
    for path in worldfile.shipped_worlds().values():
        spec = worldfile.load(path)
        assert worldfile.loads(worldfile.to_toml(spec), str(path)) == spec  # [map] file: relative


finite = st.floats(-50, 50, allow_nan=False, allow_infinity=False)
point = st.tuples(finite, finite)
text = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=20)


@st.composite
def worlds(draw: st.DrawFn) -> dict:
    data: dict = {
        "name": draw(text.filter(bool)),
        "description": draw(text),
        "robot": {"start": [-100.0, -100.0], "goal": [100.0, 100.0],
                  "heading_deg": draw(finite),
                  "radius": draw(st.floats(0.01, 1.0))},
        "controller": {"kind": draw(st.sampled_from(["fused", "switching"])),
                       "C_OA": draw(st.floats(0, 5))},
        "sonar": {"count": draw(st.integers(1, 64)), "noise": draw(st.booleans())},
        "obstacle": [],
    }
    for _ in range(draw(st.integers(0, 4))):
        if draw(st.booleans()):
            data["obstacle"].append({"circle": {"center": list(draw(point)),
                                                "radius": draw(st.floats(0.01, 5))}})
        else:
            c = draw(point)
            w, h = draw(st.floats(0.01, 5)), draw(st.floats(0.01, 5))
            data["obstacle"].append({"polygon": [[c[0], c[1]], [c[0] + w, c[1]],
                                                 [c[0] + w, c[1] + h]]})
    return data


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(worlds())
def test_round_trip_property(data):
    spec = worldfile.from_dict(data)
    assert worldfile.loads(worldfile.to_toml(spec)) == spec


def test_problem_format():
    p = worldfile.Problem("robot.goal", "bad", 4)
    assert p.format("f.toml") == "f.toml:4: robot.goal: bad"
    w = worldfile.Problem("obstacle.1", "odd", None, "warning")
    assert w.format("f.toml") == "f.toml: obstacle.1: warning: odd"


def test_override_through_a_missing_list_index_is_a_problem():
    text = GOOD
    for key in ("obstacle.7.circle.radius", "obstacle.x.polygon"):
        with pytest.raises(worldfile.WorldFileError) as ei:
            worldfile.loads(text, "w.toml", {key: 1.0})
        (p,) = ei.value.problems
        assert p.path == ".".join(key.split(".")[:2]) and "no element" in p.message


def test_validate_of_an_absurdly_large_world_warns_instead_of_crashing(tmp_path, capsys):
    code, lines, _ = validate(tmp_path, GOOD.replace("goal = [6.0, 0.0]",
                                                     "goal = [5e5, 0.0]"), capsys)
    assert code == 0
    assert lines == ["3: robot: warning: the world spans 5e+05 m, more than 100000 m: "
                     "reachability and sonar-range checks skipped (units are metres)"]


def test_coordinates_beyond_1000_km_are_an_error(tmp_path, capsys):
    code, lines, _ = validate(tmp_path, GOOD.replace("goal = [6.0, 0.0]",
                                                     "goal = [1e308, 1e308]"), capsys)
    assert code == 2
    assert any("robot.goal.0: Input should be less than or equal to 1000000" in ln
               for ln in lines)


POINT = "a point needs two numbers [x, y] in m, got "


@pytest.mark.parametrize(("old", "new", "expected"), [
    ("goal = [6.0, 0.0]", "goal = [6.0]", f"5: robot.goal: {POINT}[6.0]"),
    ("start = [0.0, 0.0]", "start = [0.0, 0.0, 1.0]", f"4: robot.start: {POINT}[0.0, 0.0, 1.0]"),
    ("goal = [6.0, 0.0]", 'goal = "far"', f'5: robot.goal: {POINT}"far"'),
    ("goal = [6.0, 0.0]", "goal = [[6.0, 0.0]]", f"5: robot.goal: {POINT}[[6.0, 0.0]]"),
    ("goal = [6.0, 0.0]", 'goal = ["6", "0"]', f'5: robot.goal: {POINT}["6", "0"]'),
    ("goal = [6.0, 0.0]", "goal = [true, 0]", f"5: robot.goal: {POINT}[true, 0]"),
    ("goal = [6.0, 0.0]", "goal = [6.0, 0.0]\nwaypoints = [[1.0, 1.0], [2.0]]",
     f"6: robot.waypoints.1: {POINT}[2.0]"),
    ("goal = [6.0, 0.0]", "goal = [6.0, 0.0]\nwaypoints = [2.0, 3.0]",
     "6: robot.waypoints: a list of points [[x, y], ...] in m is needed, got [2.0, 3.0]; "
     "write it as [[2.0, 3.0]]"),
    ("[3.5, -0.4], [3.5, 0.6]", "[3.5], [3.5, 0.6]", f"8: obstacle.0.polygon.1: {POINT}[3.5]"),
    ("center = [5.0, 1.0]", "center = { x = 5.0, y = 1.0 }",
     f"11: obstacle.1.circle.center: {POINT}{{ x = 5.0, y = 1.0 }}"),
    ("[[obstacle]]\npolygon", "[bounds]\nmin = [-1.0]\nmax = [9.0, 9.0]\n\n[[obstacle]]\n"
     "polygon", f"8: bounds.min: {POINT}[-1.0]"),
], ids=["one", "three", "string", "nested", "strings", "bool", "waypoint", "flat-waypoints",
        "vertex", "table", "bounds"])
def test_a_malformed_point_says_what_a_point_is(tmp_path, capsys, old, new, expected):
    """Every point-valued key, one message: ``goal = [6.0]`` read ``robot.goal.1: required
    key is missing`` (pydantic's per-item wording), three numbers ``Tuple should have at
    most 2 items``, and ``["6", "0"]`` or ``[true, 0]`` were taken as numbers."""
    assert old in GOOD
    code, lines, _ = validate(tmp_path, GOOD.replace(old, new, 1), capsys)
    assert code == 2
    assert expected in lines, lines
    assert not any("required key is missing" in ln or "Tuple" in ln for ln in lines), lines


@pytest.mark.parametrize("table, line, expected", [
    ("robot", 'radius = "0.3"', 'robot.radius: a number is needed (without quotes), got "0.3"'),
    ("controller", "C_OA = true", "controller.C_OA: a number is needed (without quotes), "
     "got true"),
    ("controller", 'cluster_link = "1"', 'controller.cluster_link: a number is needed '
     '(without quotes), got "1"'),  # a key that may also be left out (float | None)
    ("sonar", 'count = "16"', 'sonar.count: an integer is needed (without quotes), got "16"'),
])
def test_a_number_key_takes_a_number_only(tmp_path, capsys, table, line, expected):
    """Pydantic's lax mode took a quoted number or a boolean as the number (radius "0.3"
    ran as 0.3, C_OA = true as 1.0). Every number-valued key now refuses both; an integer
    is a float (v0 = 1) and the JSON schema is unchanged."""
    text = GOOD + f"\n[{table}]\n{line}\n" if table != "robot" else GOOD.replace(
        "goal = [6.0, 0.0]\n", f"goal = [6.0, 0.0]\n{line}\n")
    code, lines, _ = validate(tmp_path, text, capsys)
    assert code == 2
    assert [ln.split(": ", 1)[1] for ln in lines] == [expected]  # after the line number
    ok = GOOD + "\n[controller]\nv0 = 1\n"
    assert validate(tmp_path, ok, capsys)[0] == 0


# --------------------------------------------------------------------------- geometry (shapely)


def _ob(polygon=None, circle=None):
    return worldfile.ObstacleSpec.model_validate(
        {"polygon": polygon} if polygon is not None else {"circle": circle})


def test_self_intersection_names_the_first_crossing_pair() -> None:
    from nomad_pymunk import geometry

    assert geometry.self_intersection([(0, 0), (2, 0), (2, 2), (0, 2)]) is None
    # bow tie: edges 1 (2,0)-(0,2) and 3 (2,2)-(0,0) cross at (1, 1); 0 and 2 are parallel
    assert geometry.self_intersection([(0, 0), (2, 0), (0, 2), (2, 2)]) == (1, 3)
    assert geometry.self_intersection([(0, 0), (1, 1), (1, 0)]) is None  # a triangle
    # a vertex touching a non-adjacent edge: edge 0 (0,0)-(4,0) meets vertex 3 at (2, 0)
    touch = [(0, 0), (4, 0), (4, 3), (2, 0), (0, 3)]
    assert geometry.self_intersection(touch) == (0, 2)
    # a repeated vertex (a zero-length edge 1): edges 0 and 2 share the point (1, 0)
    assert geometry.self_intersection([(0, 0), (1, 0), (1, 0), (1, 1), (0, 1)]) == (0, 2)
    # edge 3 (1,1)-(1,-1) crosses edge 0 (0,0)-(3,0) at (1, 0)
    assert geometry.self_intersection([(0, 0), (3, 0), (3, 1), (1, 1), (1, -1), (0, -1)]
                                      ) == (0, 3)


def test_signed_distances_and_segments_by_hand() -> None:
    from nomad_pymunk import geometry

    sq = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]
    assert geometry.polygon_signed_distance((1.0, 0.5), sq) == pytest.approx(-0.5)
    assert geometry.polygon_signed_distance((5.0, 6.0), sq) == pytest.approx(5.0)  # 3-4-5
    assert geometry.polygon_signed_distance((2.0, 1.0), sq) == 0.0  # on the outline
    c = _ob(circle={"center": [0.0, 0.0], "radius": 1.0})
    assert geometry.obstacle_signed_distance((3.0, 4.0), c) == pytest.approx(4.0)
    assert worldfile.obstacle_signed_distance((1.0, 0.5), _ob(sq)) == pytest.approx(-0.5)
    assert geometry.segment_obstacle_distance((-1, 3), (3, 3), _ob(sq)) == pytest.approx(1.0)
    assert geometry.segment_obstacle_distance((-1, 1), (3, 1), _ob(sq)) == 0.0  # crosses
    assert geometry.segment_obstacle_distance((0.5, 0.5), (1, 1), _ob(sq)) == 0.0  # inside
    assert geometry.segment_obstacle_distance((0, 3), (2, 3), c) == pytest.approx(2.0)
    px, py = np.array([[1.0, 5.0, 3.0]]), np.array([[0.5, 6.0, 1.0]])
    field = geometry.distance_field([_ob(sq), c], px, py)
    assert field == pytest.approx(np.array([[-0.5, 5.0, 1.0]]))
    capped = geometry.distance_field([_ob(sq), c], px, py, cap=2.0)
    assert capped == pytest.approx(np.array([[-0.5, 2.0, 1.0]]))
    assert np.all(np.isinf(geometry.distance_field([], px, py)))


def test_overlaps_extents_and_buffers() -> None:
    from nomad_pymunk import geometry

    sq = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]
    assert not geometry.polygons_overlap(sq, [(2, 0), (3, 0), (3, 2), (2, 2)])  # an edge
    assert not geometry.polygons_overlap(sq, [(2, 2), (3, 2), (3, 3)])  # a vertex
    assert geometry.polygons_overlap(sq, [(1.9, 0), (3, 0), (3, 2), (1.9, 2)])
    assert geometry.polygons_overlap(sq, [(0.5, 0.5), (1, 0.5), (1, 1)])  # inside
    assert geometry.polygons_overlap(sq, sq[::-1])  # the same, other orientation
    grown = geometry.buffered([_ob(sq)], 0.5)  # 4 + 4 * 2 * 0.5 + pi 0.5^2
    assert grown.area == pytest.approx(4 + 4 + np.pi * 0.25, rel=2e-3)
    spec = worldfile.loads(textwrap.dedent("""\
        name = "e"
        [robot]
        start = [0.0, 0.0]
        goal = [6.0, 1.0]
        [bounds]
        min = [-1.0, -2.0]
        max = [7.0, 3.0]
        [[obstacle]]
        circle = { center = [3.0, -1.0], radius = 0.5 }
        """), "e.toml")
    assert geometry.world_extent(spec, 0.5) == pytest.approx((-1.5, -2.5, 7.5, 3.5))
    assert geometry.world_extent(spec, 0.5, bounds_only=True) == (-1.0, -2.0, 7.0, 3.0)
    free = spec.model_copy(update={"bounds": None})
    assert geometry.world_extent(free, 1.0) == pytest.approx((-1.0, -2.5, 7.0, 2.0))
    assert geometry.world_extent(free, 1.0, bounds_only=True) == geometry.world_extent(free, 1.0)


def test_to_toml_keeps_a_key_the_world_sets_at_its_default():
    """``controller.oa_tangent = 0.0`` is the default, and still a choice: the navigator
    departs from a [controller] key only where the world leaves it out. Written back and
    read again, the world drives as the original (the same poses over 20 s of a mapped
    room), and not as the world without that line, which takes the navigator's 90 deg."""
    from nomad_pymunk.authoring.generate import generate
    from nomad_pymunk.sim import Simulation

    base = worldfile.to_toml(generate("scattered", 0, 0))
    chosen = base.replace("[robot]", "[controller]\noa_tangent = 0.0\n\n[robot]", 1)
    spec = worldfile.loads(chosen)
    again = worldfile.loads(worldfile.to_toml(spec))
    assert again == spec
    assert "oa_tangent" in again.controller.model_fields_set

    def poses(s) -> list:
        sim = Simulation(s, 0)
        out = []
        while sim.t < 20.0 and sim.end_reason is None:
            sim.tick()
            out.append(sim.robot.pose)
        return out

    kept = poses(spec)
    assert poses(again) == kept
    assert poses(worldfile.loads(base)) != kept


def test_an_override_takes_the_numbers_python_writes() -> None:
    """``--set robot.radius=.5`` (no digit before the point: no TOML number) was a string,
    and is refused since number keys take numbers only; it is the number 0.5, as ``5.`` is
    5.0. A word stays a word, for the schema to refuse where a number is needed."""
    from nomad_pymunk.worldfile.loading import parse_override

    assert parse_override("robot.radius=.5") == ("robot.radius", 0.5)
    assert parse_override("sim.time_limit=5.") == ("sim.time_limit", 5.0)
    assert parse_override("controller.kind=fused") == ("controller.kind", "fused")
    spec = worldfile.from_dict(tomllib.loads(GOOD), "t")
    raw = worldfile.apply_overrides(spec.model_dump(mode="json", exclude_unset=True),
                                    dict([parse_override("robot.radius=.3")]))
    assert worldfile.from_dict(raw, "t").robot.radius == 0.3


def test_a_python_caller_may_give_points_as_numpy_arrays() -> None:
    """The Python API took ``start=np.array([1.0, 1.0])`` before the points' shape check;
    it still does, and a polygon as an (n, 2) array too."""
    spec = worldfile.from_dict({"name": "a", "robot": {"start": np.array([1.0, 1.0]),
                                                       "goal": [3.0, 3.0]},
                                "obstacle": [{"polygon": np.array([[5.0, 5.0], [5.5, 5.0],
                                                                   [5.5, 5.5]])}]}, "a")
    assert spec.robot.start == (1.0, 1.0)
    assert spec.obstacle[0].polygon == [(5.0, 5.0), (5.5, 5.0), (5.5, 5.5)]


def test_validate_checks_the_controllers_own_params_with_their_lines(tmp_path, capsys):
    """A baseline's ``[controller.params]`` is checked by its own Params model at load:
    ``validate`` said OK to ``cell_size = "0.1"`` and an unknown key, and only ``run``
    stopped on them."""
    text = GOOD + ('\n[controller]\nkind = "vfh+"\n\n[controller.params]\ncell_size = "0.1"\n'
                   'cell_sise = 0.2\n')
    code, lines, _ = validate(tmp_path, text, capsys)
    assert code == 2
    assert lines[0] == ('17: controller.params.cell_size: a number is needed (without quotes), '
                        'got "0.1"')
    assert lines[1].startswith("18: controller.params.cell_sise: unknown key; did you mean "
                               "'cell_size'? (allowed: cell_size, ")
    good = text.replace('cell_size = "0.1"\ncell_sise = 0.2\n', "cell_size = 0.2\n")
    assert validate(tmp_path, good, capsys)[:2] == (0, [])


def test_a_params_table_the_paper_controller_never_reads_is_a_warning(tmp_path, capsys):
    text = GOOD + '\n[controller]\nkind = "fused"\n\n[controller.params]\nC_OA = 0.5\n'
    code, lines, _ = validate(tmp_path, text, capsys)
    assert code == 0
    assert lines == ["16: controller.params: warning: the fused controller reads no "
                     "[controller.params] (its parameters are keys of [controller] itself, "
                     "e.g. controller.C_OA); the table is used only by a controller given "
                     "with --controller"]


def test_a_custom_params_model_that_raises_is_reported_not_a_traceback(tmp_path, capsys,
                                                                       monkeypatch):
    """A custom controller's Params whose own validator fails with something other than a
    ValueError (a TypeError here) is a problem naming the key, exit 2."""
    (tmp_path / "rawctl.py").write_text(textwrap.dedent('''
        from pydantic import BaseModel, field_validator

        class Ctl:
            name = "raw"

            class Params(BaseModel):
                gain: float = 1.0

                @field_validator("gain")
                @classmethod
                def _broken(cls, v):
                    raise TypeError("no gains today")

            def __init__(self, ctx):
                pass

            def act(self, obs):
                raise AssertionError("never run")
        '''), encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    text = GOOD + '\n[controller]\nkind = "rawctl:Ctl"\n\n[controller.params]\ngain = 2.0\n'
    code, lines, _ = validate(tmp_path, text, capsys)
    assert code == 2
    assert lines == ["16: controller.params: Ctl.Params cannot check the table: TypeError: no "
                     "gains today"]
