"""``nomad-sim import-map`` and the shipped building worlds (warehouse, tb3-sandbox, office).

The synthetic map (hand-computed geometry, 0.05 m cells): 100 x 60 px = 5 x 3 m, an outer
wall 2 px thick (624 px = 1.56 m^2), a closed 10 x 10 px box (a 2 px ring around 6 x 6 free
px) at x 2.25..2.75 m, y 1.25..1.75 m: its inside (36 px = 0.09 m^2) is unreachable and
filled by default, so the box counts 100 px = 0.25 m^2.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import shapely
from PIL import Image
from shapely.geometry import Polygon

from nomad_pymunk import worldfile
from nomad_pymunk.authoring import generate
from nomad_pymunk.cli import main as cli
from nomad_pymunk.worldfile import lint

FREE, OCC, UNK = 254, 0, 128
RES = 0.05
START, GOAL = "1,1.5", "4,1.5"
WALL_M2, BOX_M2, INSIDE_M2 = 624 * RES**2, 100 * RES**2, 36 * RES**2
MAPS = Path(__file__).resolve().parents[1] / "nomad_pymunk" / "worlds" / "maps"


def room_image() -> np.ndarray:
    img = np.full((60, 100), FREE, dtype=np.uint8)
    img[:2, :] = img[-2:, :] = OCC
    img[:, :2] = img[:, -2:] = OCC
    img[25:35, 45:55] = OCC  # rows 25..34 -> y 1.25..1.75 m; cols 45..54 -> x 2.25..2.75 m
    img[27:33, 47:53] = FREE
    return img


def write_map(folder: Path, img: np.ndarray, name: str = "m", **keys: object) -> Path:
    Image.fromarray(img, "L").save(folder / f"{name}.pgm")
    doc = {"image": f"{name}.pgm", "resolution": RES, "origin": "[0.0, 0.0, 0.0]",
           "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.25}
    doc.update(keys)
    path = folder / f"{name}.yaml"
    path.write_text("".join(f"{k}: {v}\n" for k, v in doc.items() if v is not None))
    return path


def import_map(capsys, *args: str) -> tuple[int, str, str]:
    code = cli.main(["import-map", *args])
    out, err = capsys.readouterr()
    return code, out, err


def areas(spec: worldfile.WorldSpec) -> float:
    return sum(Polygon(ob.polygon).area for ob in spec.obstacle if ob.polygon)


# --------------------------------------------------------------------------- the command


def test_import_writes_a_valid_world_of_mapped_polygons(tmp_path, capsys):
    yaml_path = write_map(tmp_path, room_image())
    out = tmp_path / "w.toml"
    code, stdout, err = import_map(capsys, str(yaml_path), "--robot-start", START, "--goal",
                                   GOAL, "-o", str(out))
    assert code == 0 and stdout == ""
    spec = worldfile.load(out)
    assert spec.name == "m" and spec.robot.start == (1.0, 1.5) and spec.robot.goal == (4.0, 1.5)
    assert spec.obstacle and all(ob.mapped and ob.polygon for ob in spec.obstacle)
    assert spec.map_obstacle_count == 0  # inline, not named
    assert areas(spec) == pytest.approx(WALL_M2 + BOX_M2, abs=1e-9)
    # the outer wall (a ring) is cut into simple pieces; the box is one filled square
    box = [ob for ob in spec.obstacle if Polygon(ob.polygon).area == pytest.approx(BOX_M2)]
    assert len(box) == 1 and Polygon(box[0].polygon).bounds == pytest.approx((2.25, 1.25,
                                                                               2.75, 1.75))
    assert all(Polygon(ob.polygon).is_valid and Polygon(ob.polygon).exterior.is_simple
               for ob in spec.obstacle)
    # what it did, on stderr: polygons, vertices, Hausdorff, the filled area
    n = len(spec.obstacle)
    verts = sum(len(ob.polygon) for ob in spec.obstacle)
    assert f"{n} polygon(s), {verts} vertices" in err
    assert "Hausdorff" in err and re.search(r"within 0\.0+ m of the pixels", err)
    assert f"filled: {INSIDE_M2:.3f} m^2" in err
    assert cli.main(["validate", str(out)]) == 0


def test_stdout_is_the_same_world_and_the_file_mode_is_ordinary(tmp_path, capsys):
    yaml_path = write_map(tmp_path, room_image())
    out = tmp_path / "w.toml"
    _, _, _ = import_map(capsys, str(yaml_path), "--robot-start", START, "--goal", GOAL,
                         "-o", str(out))
    code, stdout, _ = import_map(capsys, str(yaml_path), "--robot-start", START, "--goal", GOAL)
    assert code == 0 and stdout == out.read_text()
    assert out.stat().st_mode & 0o044  # readable by others, not mkstemp's 0600
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_no_fill_keeps_the_closed_box_hollow(tmp_path, capsys):
    yaml_path = write_map(tmp_path, room_image())
    out = tmp_path / "w.toml"
    code, _, err = import_map(capsys, str(yaml_path), "--robot-start", START, "--goal", GOAL,
                              "--no-fill", "-o", str(out))
    assert code == 0 and "no fill" in err
    spec = worldfile.load(out)
    assert areas(spec) == pytest.approx(WALL_M2 + BOX_M2 - INSIDE_M2, abs=1e-9)
    near = shapely.box(2.2, 1.2, 2.8, 1.8)
    ring = shapely.union_all([Polygon(ob.polygon) for ob in spec.obstacle
                              if Polygon(ob.polygon).within(near)])
    assert ring.area == pytest.approx(BOX_M2 - INSIDE_M2) and len(ring.interiors) == 1


def test_unknown_free_changes_what_is_an_obstacle(tmp_path, capsys):
    img = room_image()
    img[2:10, 80:98] = UNK  # 8 x 18 px unknown against the wall: 0.36 m^2
    yaml_path = write_map(tmp_path, img)
    occ, free = tmp_path / "occ.toml", tmp_path / "free.toml"
    assert import_map(capsys, str(yaml_path), "--robot-start", START, "--goal", GOAL,
                      "-o", str(occ))[0] == 0
    assert import_map(capsys, str(yaml_path), "--robot-start", START, "--goal", GOAL,
                      "--unknown-free", "-o", str(free))[0] == 0
    a_occ, a_free = areas(worldfile.load(occ)), areas(worldfile.load(free))
    assert a_occ - a_free == pytest.approx(8 * 18 * RES**2, abs=1e-9)
    assert "free" in worldfile.load(free).description


def test_a_start_in_unknown_space_is_refused_unless_unknown_is_free(tmp_path, capsys):
    img = room_image()
    img[10:30, 10:30] = UNK  # x 0.5..1.5 m, y 1.5..2.5 m
    yaml_path = write_map(tmp_path, img)
    code, _, err = import_map(capsys, str(yaml_path), "--robot-start", "1,2", "--goal", GOAL)
    assert code == 2 and "--robot-start" in err and "unknown" in err
    code, _, _ = import_map(capsys, str(yaml_path), "--robot-start", "1,2", "--goal", GOAL,
                            "--unknown-free")
    assert code == 0


def test_reference_names_the_map_relative_to_the_output(tmp_path, capsys):
    yaml_path = write_map(tmp_path, room_image())
    inline, sub = tmp_path / "inline.toml", tmp_path / "worlds"
    sub.mkdir()
    ref = sub / "ref.toml"
    assert import_map(capsys, str(yaml_path), "--robot-start", START, "--goal", GOAL,
                      "-o", str(inline))[0] == 0
    code, _, err = import_map(capsys, str(yaml_path), "--robot-start", START, "--goal", GOAL,
                              "--reference", "--tolerance", "0.02", "-o", str(ref))
    assert code == 0 and "naming the map" in err
    text = ref.read_text()
    assert 'file = "../m.yaml"' in text and "tolerance = 0.02" in text
    assert "[[obstacle]]" not in text
    a, b = worldfile.load(inline), worldfile.load(ref)
    assert b.map_obstacle_count == len(b.obstacle) == len(a.obstacle)
    assert areas(a) == pytest.approx(areas(b), abs=1e-9)
    assert cli.main(["validate", str(ref)]) == 0


def test_plain_bitmap_with_size_or_resolution_and_origin(tmp_path, capsys):
    Image.fromarray(room_image(), "L").save(tmp_path / "plan.png")
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    code, _, _ = import_map(capsys, "--image", str(tmp_path / "plan.png"), "--size", "5,3",
                            "--robot-start", START, "--goal", GOAL, "-o", str(a))
    assert code == 0
    code, _, _ = import_map(capsys, "--image", str(tmp_path / "plan.png"), "--resolution",
                            "0.05", "--origin=-1,2", "--robot-start", "0,3.5", "--goal",
                            "3,3.5", "-o", str(b))
    assert code == 0
    sa, sb = worldfile.load(a), worldfile.load(b)
    assert areas(sa) == pytest.approx(WALL_M2 + BOX_M2, abs=1e-9)
    ua = shapely.union_all([Polygon(o.polygon) for o in sa.obstacle])
    ub = shapely.union_all([Polygon(o.polygon) for o in sb.obstacle])
    assert ub.bounds == pytest.approx((-1.0, 2.0, 4.0, 5.0))
    assert shapely.affinity.translate(ua, -1.0, 2.0).symmetric_difference(ub).area < 1e-9


# --------------------------------------------------------------------------- bad input


def _yaml(tmp_path: Path, **keys: object) -> list[str]:
    return [str(write_map(tmp_path, room_image(), **keys))]


def _png(tmp_path: Path) -> str:
    Image.fromarray(room_image(), "L").save(tmp_path / "plan.png")
    return str(tmp_path / "plan.png")


BAD = {
    "no image": (lambda t: _yaml(t, image=None), ["m.yaml", "image", "missing"]),
    "no resolution": (lambda t: _yaml(t, resolution=None), ["m.yaml", "resolution", "missing"]),
    "image missing": (lambda t: _yaml(t, image="gone.pgm"), ["m.yaml", "image",
                                                            "does not exist"]),
    "not an image": (lambda t: ((t / "x.pgm").write_text("hello"), _yaml(t, image="x.pgm"))[1],
                     ["m.yaml", "image", "not an image"]),
    "zero resolution": (lambda t: _yaml(t, resolution=0), ["m.yaml", "resolution", "> 0"]),
    "negative resolution": (lambda t: _yaml(t, resolution=-0.05), ["m.yaml", "resolution"]),
    "occupied_thresh > 1": (lambda t: _yaml(t, occupied_thresh=1.5), ["m.yaml",
                                                                     "occupied_thresh",
                                                                     "[0, 1]"]),
    "free_thresh < 0": (lambda t: _yaml(t, free_thresh=-0.1), ["m.yaml", "free_thresh",
                                                              "[0, 1]"]),
    "start occupied": (lambda t: [*_yaml(t), "--robot-start", "2.27,1.5"],
                       ["m.yaml", "--robot-start", "occupied space", "nearest free"]),
    "start shut in the box": (lambda t: [*_yaml(t), "--robot-start", "2.5,1.5"],
                              ["m.yaml", "--goal", "not connected", "--no-fill"]),
    "start outside": (lambda t: [*_yaml(t), "--robot-start", "9,9"],
                      ["m.yaml", "--robot-start", "outside the map"]),
    "goal in the wall": (lambda t: [*_yaml(t), "--goal", "0.02,1"], ["m.yaml", "--goal",
                                                                     "occupied"]),
    "goal too near a wall": (lambda t: [*_yaml(t), "--goal", "4.8,1.5"],
                             ["robot.goal", "robot radius"]),
    "size not W,H": (lambda t: ["--image", _png(t), "--size", "5"], ["plan.png", "--size",
                                                                     "W,H"]),
    "size not numbers": (lambda t: ["--image", _png(t), "--size", "a,b"], ["plan.png",
                                                                           "--size", "W,H"]),
    "size zero": (lambda t: ["--image", _png(t), "--size", "0,3"], ["plan.png", "--size",
                                                                    "> 0"]),
    "no size": (lambda t: ["--image", _png(t)], ["plan.png", "--size", "--resolution"]),
    "bitmap resolution <= 0": (lambda t: ["--image", _png(t), "--resolution", "-1"],
                               ["plan.png", "resolution", "> 0"]),
    "bitmap --reference": (lambda t: ["--image", _png(t), "--size", "5,3", "--reference"],
                           ["plan.png", "--reference"]),
    "no goal": (lambda t: [*_yaml(t), "--goal", None], ["--goal", "needs both"]),
    "start not X,Y": (lambda t: [*_yaml(t), "--robot-start", "1;1"], ["--robot-start", "X,Y"]),
    "no map": (lambda t: [], ["MAP.yaml", "--image"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_exits_2_naming_file_and_key_and_writes_nothing(case, tmp_path, capsys):
    make, needles = BAD[case]
    args = make(tmp_path)
    opts = {"--robot-start": START, "--goal": GOAL}
    extra: list[str] = []
    i = 0
    while i < len(args):
        if args[i] in opts:
            opts[args[i]] = args[i + 1]
            i += 2
        else:
            extra.append(args[i])
            i += 1
    for k, v in opts.items():
        if v is not None:
            extra.append(f"{k}={v}")
    out = tmp_path / "out" / "w.toml"
    out.parent.mkdir()
    code, stdout, err = import_map(capsys, *extra, "-o", str(out))
    assert code == 2, err
    assert "Traceback" not in err and stdout == ""
    for n in needles:
        assert n in err, (n, err)
    assert list(out.parent.iterdir()) == []  # no world, no temporary file


# --------------------------------------------------------------------------- real maps


def test_the_warehouse_imports_and_validates(tmp_path, capsys):
    out = tmp_path / "wh.toml"
    code, _, err = import_map(capsys, str(MAPS / "warehouse.yaml"), "--robot-start=2,-19.5",
                              "--goal=2,-6", "-o", str(out))
    assert code == 0
    m = re.search(r"(\d+) polygon\(s\), (\d+) vertices; outline within ([\d.]+) m", err)
    assert m and int(m.group(1)) > 50 and float(m.group(3)) <= 0.03
    spec = worldfile.load(out)
    assert all(ob.mapped for ob in spec.obstacle) and len(spec.obstacle) == int(m.group(1))
    assert cli.main(["validate", str(out)]) == 0
    assert not [w for w in lint.lint(spec) if w.path.startswith("robot")]


def test_tb3_start_at_the_map_origin_is_in_a_pillar(tmp_path, capsys):
    code, _, err = import_map(capsys, str(MAPS / "tb3_sandbox.yaml"), "--robot-start", "0,0",
                              "--goal", "1.8,0.55")
    assert code == 2 and "--robot-start" in err and "(counted as occupied) space" in err


# --------------------------------------------------------------------------- shipped worlds


BUILDINGS = ("warehouse", "tb3-sandbox", "office")


@pytest.fixture(scope="module")
def buildings() -> dict[str, worldfile.WorldSpec]:
    return {n: worldfile.load(worldfile.shipped_worlds()[n]) for n in BUILDINGS}


@pytest.mark.parametrize("name", BUILDINGS)
def test_building_worlds_have_mapped_walls_and_unmapped_furniture(buildings, name):
    spec = buildings[name]
    mapped = [ob for ob in spec.obstacle if ob.mapped]
    unmapped = [ob for ob in spec.obstacle if not ob.mapped]
    assert len(mapped) >= 10 and 2 <= len(unmapped)
    assert spec.localization_kind == "mcl"
    warnings = lint.lint(spec)
    # reachable (not through gaps tighter than C_s), furniture overlaps no wall
    assert not [w for w in warnings if w.path.startswith("robot") or "overlaps" in w.message]


@pytest.mark.parametrize("name,yaml_name", [("warehouse", "warehouse.yaml"),
                                            ("tb3-sandbox", "tb3_sandbox.yaml")])
def test_real_map_worlds_name_their_map_and_credit_it(buildings, name, yaml_name):
    path = worldfile.shipped_worlds()[name]
    text = path.read_text()
    assert f'file = "maps/{yaml_name}"' in text
    spec = buildings[name]
    assert spec.map_obstacle_count > 0 and spec.map is not None
    assert all(ob.mapped for ob in spec.obstacle[len(spec.obstacle) - spec.map_obstacle_count:])
    assert all(not ob.mapped for ob in spec.obstacle[:len(spec.obstacle)
                                                     - spec.map_obstacle_count])
    for needle in ("Nav2", "Apache-2.0", "README"):
        assert needle in spec.description
    assert (MAPS / "README.md").is_file()


def test_warehouse_start_and_goal_in_an_aisle_8_to_20_m_apart(buildings):
    spec = buildings["warehouse"]
    d = math.dist(spec.robot.start, spec.robot.goal)
    assert 8.0 <= d <= 20.0
    # the aisle between the racks at x -3.07..-0.82 and 4.94..7.22 m (measured on the map)
    assert all(-0.82 < p[0] < 4.94 and -22.0 < p[1] < -3.9
               for p in (spec.robot.start, spec.robot.goal))


def test_tb3_start_and_goal_across_the_arena(buildings):
    spec = buildings["tb3-sandbox"]
    (sx, _), (gx, _) = spec.robot.start, spec.robot.goal
    assert sx < -1.5 and gx > 1.5  # west of the pillars' columns at -1.1, east of 1.1


def test_shipped_office_is_the_generator_world(buildings):
    spec = buildings["office"]
    gen = generate.generate("office", 1, 1)
    assert spec.obstacle == gen.obstacle and spec.robot == gen.robot
    assert spec.controller == gen.controller and spec.bounds == gen.bounds


def test_safety_study_keeps_to_the_paper_worlds():
    from nomad_pymunk.batch import safety

    names = {p.stem for p in safety.shipped_world_paths()}
    assert not names & set(BUILDINGS)
    assert {"fig5-worst-case", "box", "several"} <= names
    assert all(safety.building_world(worldfile.shipped_worlds()[n]) for n in BUILDINGS)


@pytest.mark.parametrize("res", ["1e300", "nan", "11"])
def test_a_resolution_no_floor_plan_has_is_an_error(tmp_path, capsys, res):
    """m per pixel above 10 (or not a number) exits 2 naming it; 1e300 ended in an
    OverflowError while vectorising. A map YAML saying so is refused the same way."""
    Image.fromarray(room_image(), "L").save(tmp_path / "plan.png")
    out = tmp_path / "w.toml"
    code, _, err = import_map(capsys, "--image", str(tmp_path / "plan.png"), "--resolution",
                              res, "--robot-start", START, "--goal", GOAL, "-o", str(out))
    assert code == 2 and "resolution" in err and "at most 10" in err and not out.exists()
    (tmp_path / "plan.yaml").write_text(f"image: plan.png\nresolution: {res}\n"
                                        "origin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\n"
                                        "free_thresh: 0.196\n")
    code, _, err = import_map(capsys, str(tmp_path / "plan.yaml"), "--robot-start", START,
                              "--goal", GOAL, "-o", str(out))
    assert code == 2 and "resolution" in err and not out.exists()


GOOD_YAML = "image: m.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"
#: A broken map YAML -> (where, what in plain words). PyYAML's own message spans several
#: lines, quotes the text with a caret and calls the file "<unicode string>".
BROKEN_YAML = {
    "indentation": ("image: m.pgm\n  resolution: 0.05\n", "m.yaml:2:13:",
                    "a key indented deeper than the key above it"),
    "tab": ("image: m.pgm\n\tresolution: 0.05\n", "m.yaml:2:1:", "a tab character"),
    "unclosed quote": ('image: "m.pgm\nresolution: 0.05\n', "m.yaml:1:8:",
                       "a quoted value that is never closed"),
    "unclosed list": ("image: m.pgm\nresolution: 0.05\norigin: [0, 0\n", "m.yaml:3:9:",
                      "a '[' list not closed with ']'"),
    "a list": ("- image: m.pgm\n- resolution: 0.05\n", "m.yaml:1:", "holds a list"),
    "empty": ("", "m.yaml:", "holds nothing"),
    "no resolution": ("image: m.pgm\nresoltion: 0.05\n", "m.yaml: resolution:",
                      "missing ('resoltion' is there: a typo?)"),
    "resolution a word": ("image: m.pgm\nresolution: fine\n", "m.yaml:2: resolution:",
                          "'fine' is not a number; give the cell size in m per cell"),
    "origin a string": (GOOD_YAML.replace("[0.0, 0.0, 0.0]", '"0,0,0"'), "m.yaml:3: origin:",
                        "expected [x, y, yaw]"),
    "image a list": ("image: [a.pgm, b.pgm]\nresolution: 0.05\n", "m.yaml:1: image:",
                     "is not a file name"),
}


@pytest.mark.parametrize("case", list(BROKEN_YAML))
def test_a_broken_map_yaml_is_one_paragraph_naming_line_and_keys(case, tmp_path, capsys):
    """import-map and a world's ``[map] file`` both say where (FILE:LINE:COLUMN when the
    parser knows), what is wrong in plain words and, for a file that is no map YAML at all,
    what one holds; never PyYAML's multi-line message."""
    text, where, words = BROKEN_YAML[case]
    write_map(tmp_path, room_image())
    (tmp_path / "m.yaml").write_text(text)
    code, out, err = import_map(capsys, str(tmp_path / "m.yaml"), f"--robot-start={START}",
                                f"--goal={GOAL}")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"nomad-sim import-map: {tmp_path}/{where}")
    assert words in err, err
    for junk in ("<unicode string>", "^", "Traceback", "\n "):
        assert junk not in err
    if ": " not in where or "missing" in words:  # no map YAML at all, or a key missing
        assert "image: map.pgm" in err and "resolution: 0.05 (m per cell)" in err
    world = tmp_path / "w.toml"
    world.write_text(f'name = "w"\n[map]\nfile = "m.yaml"\n[robot]\nstart = [{START}]\n'
                     f"goal = [{GOAL}]\n")
    assert cli.main(["validate", str(world)]) == 2
    err = capsys.readouterr().err
    assert f"{world}:3: map.file: cannot use the map: {tmp_path}/{where}" in err
    assert words in err and "<unicode string>" not in err and err.count("\n") == 2


def test_o_in_missing_folders_makes_them_and_a_failed_import_leaves_none(tmp_path, capsys,
                                                                        monkeypatch):
    """``-o a/b/w.toml`` made its folders nowhere here (``-o: folder a/b does not exist``)
    while ``run --out``, ``plot -o``, ``replay --video`` ... made theirs: now every output
    does (README). The folders are made at the write, after every check, so a refused
    import leaves none; a write that fails takes back the folders it made; a file in the
    way is named before any work."""
    yaml_path = str(write_map(tmp_path, room_image()))
    out = tmp_path / "new" / "sub" / "w.toml"
    code, _, err = import_map(capsys, yaml_path, f"--robot-start={START}", f"--goal={GOAL}",
                              "-o", str(out))
    assert code == 0, err
    assert worldfile.load(out).name == "m" and list(out.parent.iterdir()) == [out]
    ref = tmp_path / "refs" / "w.toml"
    assert import_map(capsys, yaml_path, f"--robot-start={START}", f"--goal={GOAL}",
                      "--reference", "-o", str(ref))[0] == 0
    assert 'file = "../m.yaml"' in ref.read_text() and cli.main(["validate", str(ref)]) == 0
    capsys.readouterr()
    bad = tmp_path / "bad" / "sub" / "w.toml"
    code, _, err = import_map(capsys, yaml_path, "--robot-start=9,9", f"--goal={GOAL}",
                              "-o", str(bad))
    assert code == 2 and "outside the map" in err and not (tmp_path / "bad").exists()

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("os.replace", full)
    code, _, err = import_map(capsys, yaml_path, f"--robot-start={START}", f"--goal={GOAL}",
                              "-o", str(bad))
    assert code == 2 and "No space left" in err and not (tmp_path / "bad").exists()
    monkeypatch.undo()
    (tmp_path / "plain").write_text("x")
    code, _, err = import_map(capsys, yaml_path, f"--robot-start={START}", f"--goal={GOAL}",
                              "-o", str(tmp_path / "plain" / "w.toml"))
    assert code == 2 and "plain is a file, not a folder" in err
