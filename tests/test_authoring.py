"""Authoring: templates, lint warnings, the passage planner, procedural generation."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from nomad_pymunk import worldfile
from nomad_pymunk.authoring import GENERATOR_KINDS, TEMPLATE_NAMES, generate, templates
from nomad_pymunk.cli import main as cli
from nomad_pymunk.sim.world import World
from nomad_pymunk.worldfile import lint, passage


def spec_of(text: str) -> worldfile.WorldSpec:
    return worldfile.loads(text)


def check_path(spec: worldfile.WorldSpec, path: list[tuple[float, float]]) -> float:
    """Independent check with pymunk's truth: min clearance along the path (dense)."""
    w = World(spec)
    assert path[0] == tuple(spec.robot.start) and path[-1] == tuple(spec.robot.goal)
    worst = math.inf
    for a, b in zip(path, path[1:], strict=False):
        n = max(2, int(math.dist(a, b) / 0.01) + 1)
        for t in np.linspace(0, 1, n):
            worst = min(worst, w.clearance(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])))
    return worst


# --------------------------------------------------------------------------- templates


@pytest.mark.parametrize("name", TEMPLATE_NAMES)
def test_template_validates_without_warnings(name, tmp_path, capsys):
    assert cli.main(["new", f"my {name}", "--template", name]) == 0
    text = capsys.readouterr().out
    spec = spec_of(text)
    assert spec.name == f"my {name}"
    assert lint.lint(spec, text) == []
    # every section appears, every default key is shown with its description
    for section in ("robot", "controller", "sonar", "odometry", "sim", "bounds"):
        assert f"[{section}]" in text
    for key, field in worldfile.SonarSpec.model_fields.items():
        assert f"# {key} = " in text and field.description in text
    # uncommenting every default gives the same world (the comments tell the truth)
    uncommented = "\n".join(line[2:] if re.match(r"# [A-Za-z_]+ = ", line) else line
                            for line in text.splitlines())
    if name in ("empty", "box"):  # their [bounds] is a commented example: leave it out
        uncommented = uncommented.replace("[bounds]\nmin = [-1.0, -3.0]", "[x]\nmin = 1").replace(
            "max = [12.0, 3.0]", "")
        uncommented = uncommented.replace("[x]\nmin = 1", "")
    assert spec_of(uncommented) == spec


def test_template_schema_line_and_help_is_fast():
    text = templates.commented_world("w", "box", schema="./world.schema.json")
    assert text.splitlines()[0] == "#:schema ./world.schema.json"
    code = ("import sys, nomad_pymunk.cli.authoring, nomad_pymunk.cli.main as c; c.build_parser(); "
            "print(sorted(m for m in ('numpy', 'pygame', 'pydantic', 'scipy') "
            "if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == "[]", r.stdout + r.stderr


# --------------------------------------------------------------------------- passage


def test_path_through_a_gap_and_none_through_a_too_narrow_one():
    def world(gap: float) -> str:
        return f"""name = "gap"
[robot]
start = [0.0, 0.0]
goal = [6.0, 0.0]
[bounds]
min = [-1.0, -3.0]
max = [7.0, 3.0]
[[obstacle]]
polygon = [[3.0, -3.0], [3.3, -3.0], [3.3, {-gap / 2}], [3.0, {-gap / 2}]]
[[obstacle]]
polygon = [[3.0, {gap / 2}], [3.3, {gap / 2}], [3.3, 3.0], [3.0, 3.0]]
"""

    wide = spec_of(world(0.7))
    path = passage.find_path(wide)
    assert path is not None
    assert check_path(wide, path) >= wide.robot.radius - 1e-9
    assert min(abs(p[0] - 3.15) for p in path) < 0.05  # it goes through the gap
    narrow = spec_of(world(0.4))  # narrower than the robot's 0.45 m diameter
    assert passage.find_path(narrow) is None
    assert not passage.connected(narrow)
    assert passage.connected(narrow, radius=0.15)


def test_path_around_a_concave_trap_is_collision_free():
    spec = spec_of("""name = "u"
[robot]
start = [0.0, 0.0]
goal = [6.0, 0.0]
[[obstacle]]
polygon = [[2, -1.5], [4, -1.5], [4, 1.5], [2, 1.5], [2, 1.0], [3.5, 1.0], [3.5, -1.0], [2, -1.0]]
""")
    path = passage.find_path(spec)
    assert path is not None
    assert check_path(spec, path) >= spec.robot.radius - 1e-9


# --------------------------------------------------------------------------- lint


def test_lint_unreachable_and_never_seen():
    spec = spec_of("""name = "sealed"
[robot]
start = [1, 1]
goal = [18, 1]
[bounds]
min = [0, 0]
max = [20, 4]
[[obstacle]]
polygon = [[9, 0], [9.5, 0], [9.5, 4], [9, 4]]
[[obstacle]]
circle = { center = [19, 3], radius = 0.3 }
""")
    warnings = {p.path: p for p in lint.lint(spec)}
    assert set(warnings) == {"robot.goal", "obstacle.1"}
    assert warnings["robot.goal"].message.startswith("unreachable")
    assert "can never see it" in warnings["obstacle.1"].message
    assert all(p.severity == "warning" for p in warnings.values())


def test_lint_far_from_the_straight_line_and_overlap_and_lines():
    text = """name = "far"
[robot]
start = [0, 0]
goal = [10, 0]
[[obstacle]]
circle = { center = [5, 9], radius = 0.5 }
[[obstacle]]
polygon = [[3, 1], [4, 1], [4, 2], [3, 2]]
[[obstacle]]
polygon = [[3.5, 1.5], [4.5, 1.5], [4.5, 2.5], [3.5, 2.5]]
[[obstacle]]
polygon = [[4, 1], [5, 1], [5, 2], [4, 2]]
"""
    warnings = lint.lint(spec_of(text), text)
    assert [(p.line, p.path) for p in warnings] == [(5, "obstacle.0"), (9, "obstacle.2"),
                                                    (11, "obstacle.3")]
    assert "straight start-goal line" in warnings[0].message
    assert "overlaps obstacle.1" in warnings[1].message
    assert "overlaps obstacle.2" in warnings[2].message  # touching obstacle.1 is fine


def test_lint_tight_gaps_and_parameters():
    spec = spec_of("""name = "tight"
[robot]
start = [0.0, 0.0]
goal = [6.0, 0.0]
[controller]
safety_distance = 0.2
[bounds]
min = [-1.0, -0.4]
max = [7.0, 0.4]
""")
    assert [p.path for p in lint.lint(spec)] == ["controller.safety_distance"]
    spec = spec.model_copy(update={"controller": worldfile.ControllerSpec()})
    (w,) = lint.lint(spec)
    assert w.path == "robot.goal" and "closer than safety_distance" in w.message


# --------------------------------------------------------------------------- generate


@pytest.mark.parametrize("kind", GENERATOR_KINDS)
def test_generated_worlds_are_checked_files(kind, tmp_path, capsys):
    assert cli.main(["generate", "--kind", kind, "--count", "4", "--seed", "11",
                     "--out", str(tmp_path)]) == 0
    files = sorted(tmp_path.glob("*.toml"))
    assert len(files) == 4 and capsys.readouterr().out.split() == [str(f) for f in files]
    for f in files:
        spec = worldfile.load(f)
        assert worldfile.loads(worldfile.to_toml(spec)) == spec
        assert lint.lint(spec, f.read_text()) == []
        path = passage.find_path(spec)
        assert path is not None, f
        assert check_path(spec, path) >= spec.robot.radius - 1e-9, f
        assert len(spec.obstacle) >= 1
    kinds = {("circle" if ob.circle else "polygon") for f in files
             for ob in worldfile.load(f).obstacle}
    assert "polygon" in kinds
    assert cli.main(["validate", *map(str, files)]) == 0


def test_generation_is_deterministic_per_seed_and_independent_of_count(tmp_path):
    a = generate.write_worlds("scattered", 3, 5, tmp_path / "a")
    b = generate.write_worlds("scattered", 2, 5, tmp_path / "b")
    c = generate.write_worlds("scattered", 2, 6, tmp_path / "c")
    assert [p.read_bytes() for p in a[:2]] == [p.read_bytes() for p in b]
    assert a[0].read_bytes() != c[0].read_bytes()
    assert a[0].read_bytes() != a[1].read_bytes()


def test_generated_shapes_include_concave_polygons_and_circles():
    from nomad_pymunk import geometry

    specs = [generate.generate("scattered", 3, i) for i in range(6)]
    obs = [ob for s in specs for ob in s.obstacle]
    assert any(ob.circle for ob in obs)
    assert any(ob.polygon and geometry.is_convex(ob.polygon) for ob in obs)
    assert any(ob.polygon and not geometry.is_convex(ob.polygon) for ob in obs)


def test_generate_refuses_to_overwrite(tmp_path, capsys):
    args = ["generate", "--kind", "paper-random", "--count", "1", "--out", str(tmp_path)]
    assert cli.main(args) == 0
    assert cli.main(args) == 2
    assert "--force" in capsys.readouterr().err
    assert cli.main([*args, "--force"]) == 0


def test_generate_honours_a_larger_clearance():
    spec = generate.generate("corridor", 2, 0, clearance=0.6)
    assert passage.connected(spec, 0.6)


def test_a_clearance_the_start_cannot_have_is_refused_without_sampling_grids(monkeypatch):
    """--clearance 20 in paper-random: every draw's start is nearer than 20 m to an obstacle.
    The answer comes from the start's clearance, not from a grid per draw (it took 80 s)."""
    def no_grid(*a, **k):
        raise AssertionError("a clearance grid was sampled")

    spec = generate.generate("paper-random", 0, 0)
    monkeypatch.setattr(passage, "clearance_grid", no_grid)
    c = float(passage.clearance_at(spec, np.array([spec.robot.start[0]]),
                                   np.array([spec.robot.start[1]]))[0])
    assert not passage.connected(spec, c + 0.01)
    with pytest.raises(generate.UsageError, match=r"the start is \d+\.\d{3} m from the "
                       r"nearest surface, less than 20 m"):
        generate.generate("paper-random", 0, 0, clearance=20.0)


def test_commands_are_registered():
    assert cli.main(["new", "--help"]) == 0
    parser = cli.build_parser()
    for cmd in ("new", "generate", "edit", "import-svg", "import-map"):
        assert cmd in parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert tomllib.loads(templates.commented_world("x"))["name"] == "x"


# --------------------------------------------------------------------------- office


WALL_T = 0.15  # the office generator's wall thickness, m


def _is_wall(ob: worldfile.ObstacleSpec) -> bool:
    """A 0.15 m thick axis-aligned rectangle (the generator's walls; no furniture is)."""
    if ob.polygon is None or len(ob.polygon) != 4:
        return False
    xs, ys = [p[0] for p in ob.polygon], [p[1] for p in ob.polygon]
    return min(max(xs) - min(xs), max(ys) - min(ys)) == pytest.approx(WALL_T, abs=1e-9)


def _door_gaps(spec: worldfile.WorldSpec) -> list[float]:
    """Gaps between consecutive collinear wall pieces shorter than 1.5 m (a corridor
    opening is at least 1.8 m), measured on the world's geometry, m."""
    lines: dict[tuple[str, float, float], list[tuple[float, float]]] = {}
    for ob in spec.obstacle:
        if not _is_wall(ob):
            continue
        xs, ys = [p[0] for p in ob.polygon], [p[1] for p in ob.polygon]
        if max(xs) - min(xs) > max(ys) - min(ys):
            lines.setdefault(("h", min(ys), max(ys)), []).append((min(xs), max(xs)))
        else:
            lines.setdefault(("v", min(xs), max(xs)), []).append((min(ys), max(ys)))
    gaps = []
    for pieces in lines.values():
        pieces.sort()
        gaps += [b[0] - a[1] for a, b in zip(pieces, pieces[1:], strict=False)
                 if 1e-9 < b[0] - a[1] < 1.5]
    return gaps


def _spaces(spec: worldfile.WorldSpec):
    """Free space with every door shut (walls grown by 0.61 m > half the widest door,
    < half the narrowest corridor 1.8 m): the rooms and the corridor(s), as polygons."""
    import shapely

    walls = shapely.union_all([shapely.Polygon(ob.polygon) for ob in spec.obstacle
                               if _is_wall(ob)])
    (x0, y0), (x1, y1) = spec.bounds.min, spec.bounds.max
    inner = shapely.box(x0, y0, x1, y1).buffer(-0.61)
    return list(shapely.get_parts(inner.difference(walls.buffer(0.61))))


@pytest.mark.parametrize("index", range(4))
def test_office_floor_rooms_doors_and_mapping(index):
    import shapely

    spec = generate.generate("office", 7, index)
    assert lint.lint(spec) == []
    assert spec.bounds is not None and spec.bounds.max == (20.0, 12.0)
    walls = [ob for ob in spec.obstacle if _is_wall(ob)]
    furniture = [ob for ob in spec.obstacle if not _is_wall(ob)]
    assert walls and all(ob.mapped for ob in walls)
    assert furniture and not any(ob.mapped for ob in furniture)
    assert any(ob.circle for ob in furniture) and any(ob.polygon for ob in furniture)
    assert all(ob.circle.radius <= 0.2 for ob in furniture if ob.circle)  # poles
    gaps = _door_gaps(spec)
    assert len(gaps) >= 3
    assert all(0.8 - 1e-9 <= g <= 1.2 + 1e-9 for g in gaps), gaps
    spaces = _spaces(spec)
    rooms = [s for s in spaces if s.area > 2.0]
    assert len(rooms) >= 4  # at least 3 rooms and a corridor
    where = [next(i for i, s in enumerate(spaces) if s.contains(shapely.Point(p)))
             for p in (spec.robot.start, spec.robot.goal)]
    assert where[0] != where[1]  # different rooms (doors shut: no way between them)
    corridor = max(range(len(spaces)), key=lambda i: spaces[i].bounds[2] - spaces[i].bounds[0])
    assert corridor not in where
    # the doors are open in the real world: the robot disc gets through
    assert passage.connected(spec) and passage.connected(spec, spec.controller.safety_distance)


def test_office_generation_is_deterministic_per_seed_and_index(tmp_path):
    a = generate.write_worlds("office", 3, 4, tmp_path / "a")
    b = generate.write_worlds("office", 2, 4, tmp_path / "b")
    assert [p.read_bytes() for p in a[:2]] == [p.read_bytes() for p in b]
    assert a[0].read_bytes() != a[1].read_bytes()
    assert generate.generate("office", 4, 0) == worldfile.load(a[0])


def test_office_runs_with_the_papers_fused_controller(tmp_path):
    from nomad_pymunk.sim import run_world

    spec = worldfile.load(worldfile.shipped_worlds()["office"], {"sim.time_limit": 8.0})
    s = run_world(spec, 0, "fused", tmp_path / "run")
    assert s["time_s"] > 0 and "arrived" in s and (tmp_path / "run" / "summary.json").is_file()


def test_corridor_and_maze_lite_walls_are_mapped_their_inner_obstacles_not():
    maze = generate.generate("maze-lite", 3, 0)
    for ob in maze.obstacle:
        assert ob.mapped == _is_wall(ob)
    assert any(ob.mapped for ob in maze.obstacle)
    corridor = generate.generate("corridor", 3, 0)
    assert all(ob.mapped == (ob.polygon is not None) for ob in corridor.obstacle)
    assert any(ob.mapped for ob in corridor.obstacle)


def test_generate_refuses_a_folder_with_other_worlds(tmp_path, capsys):
    """A Monte Carlo set must not silently mix with another: a folder that holds world
    files is refused (exit 2, nothing written) unless --force."""
    out = tmp_path / "mc"
    assert cli.main(["generate", "--kind", "scattered", "--count", "2", "--seed", "1",
                     "--out", str(out)]) == 0
    before = sorted(p.name for p in out.iterdir())
    capsys.readouterr()
    assert cli.main(["generate", "--kind", "corridor", "--count", "2", "--seed", "5",
                     "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "already holds 2 world file(s)" in err and "--force" in err
    assert sorted(p.name for p in out.iterdir()) == before
    assert cli.main(["generate", "--kind", "corridor", "--count", "2", "--seed", "5",
                     "--out", str(out), "--force"]) == 0
    assert len(list(out.glob("*.toml"))) == 4
