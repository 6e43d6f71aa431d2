"""Occupancy maps (map_server YAML + PGM, plain bitmaps) -> simple polygons."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import shapely
import shapely.affinity
from PIL import Image
from shapely.geometry import LinearRing, LineString, Point, Polygon

from nomad_pymunk.worldfile.mapserver import MapError, cell_values, read_bitmap, read_map_yaml
from nomad_pymunk.worldfile.occupancy import MapImport, import_map, vectorise

MAPS = Path(__file__).resolve().parents[1] / "nomad_pymunk" / "worlds" / "maps"
FREE, OCC, UNK = 254, 0, 128  # p = 0.004, 1.0, 0.498 (unknown between 0.25 and 0.65)
TOL = 0.03


def write_map(tmp_path: Path, img: np.ndarray, resolution: float = 0.05,
              origin: tuple[float, float, float] = (0.0, 0.0, 0.0), name: str = "m",
              **keys: object) -> Path:
    """Write ``img`` (uint8, row 0 = top) as NAME.pgm and a map_server NAME.yaml beside it."""
    Image.fromarray(img.astype(np.uint8), "L").save(tmp_path / f"{name}.pgm")
    lines = [f"image: {name}.pgm", f"resolution: {resolution}",
             f"origin: [{origin[0]}, {origin[1]}, {origin[2]}]", "negate: 0",
             "occupied_thresh: 0.65", "free_thresh: 0.25"]
    doc = {ln.split(":")[0]: ln for ln in lines}
    for k, v in keys.items():
        doc[k] = f"{k}: {v}"
    path = tmp_path / f"{name}.yaml"
    path.write_text("\n".join(doc.values()) + "\n")
    return path


def union(result: MapImport) -> shapely.Geometry:
    return shapely.union_all([Polygon(r) for r in result.polygons])


def pixel_union(mask: np.ndarray, resolution: float,
                origin: tuple[float, float]) -> shapely.Geometry:
    """Exact world outline of the True cells, one box per pixel (independent of the module)."""
    h = mask.shape[0]
    rows, cols = np.nonzero(mask)
    v = h - 1 - rows  # integer pixel corners, scaled afterwards: exact shared edges
    px = shapely.union_all(shapely.box(cols, v, cols + 1, v + 1))
    return shapely.affinity.affine_transform(px, (resolution, 0, 0, resolution, *origin))


def assert_simple_pieces(result: MapImport) -> None:
    """Every ring: CCW, no closing vertex, valid, simple, area > 0; pieces do not overlap."""
    polys = [Polygon(r) for r in result.polygons]
    for r, p in zip(result.polygons, polys, strict=True):
        assert r[0] != r[-1]
        assert LinearRing(r).is_ccw
        assert p.is_valid and p.exterior.is_simple and p.area > 0 and not p.interiors
    total = sum(p.area for p in polys)
    assert union(result).area == pytest.approx(total, abs=1e-9)  # no overlap
    assert result.report.overlap_m2 < 1e-9


def rooms_image() -> np.ndarray:
    """8 x 4 m at 0.05 m: framed, a wall at x = 4.0..4.1 m with a 0.8 m door (y 1.6..2.4 m),
    and a closed 1.0 x 1.0 m box (0.1 m walls) in the right room, its inside 0.8 x 0.8 m."""
    img = np.full((80, 160), FREE, np.uint8)
    img[:2, :] = img[-2:, :] = img[:, :2] = img[:, -2:] = OCC
    img[:, 80:82] = OCC
    img[32:48, 80:82] = FREE  # the door: rows 32..47 = y 2.4 down to 1.6 m
    img[20:40, 120:140] = OCC
    img[22:38, 122:138] = FREE  # closed: unreachable
    return img


def test_rooms_with_door_keep_the_door_open_and_fill_the_closed_box(tmp_path: Path) -> None:
    res = import_map(write_map(tmp_path, rooms_image()), fill_from=(1.0, 1.0))
    assert_simple_pieces(res)
    # frame + wall: one polygon with one hole (both rooms) -> cut in two; the box is solid
    assert res.report.holes_cut == 1
    assert res.report.polygons == 3
    assert res.report.unreachable_area_m2 == pytest.approx(0.8 * 0.8)
    occ = union(res)
    door = Point(4.05, 2.0)
    assert not occ.intersects(door)
    assert not occ.intersects(door.buffer(0.225))  # the robot disc fits through
    gap = LineString([(4.05, 0.5), (4.05, 3.5)]).difference(occ).length
    assert gap == pytest.approx(0.8, abs=TOL)
    assert occ.contains(Point(6.5, 2.5))  # inside the filled box
    assert res.report.hausdorff_m <= TOL + 1e-9


def test_no_fill_leaves_the_closed_box_hollow(tmp_path: Path) -> None:
    res = import_map(write_map(tmp_path, rooms_image()), fill_unreachable=False)
    assert_simple_pieces(res)
    assert res.report.unreachable_area_m2 == 0.0 and res.report.fill == "off"
    assert res.report.holes_cut == 2  # the rooms, and the box's inside
    assert not union(res).contains(Point(6.5, 2.5))
    auto = import_map(write_map(tmp_path, rooms_image()))  # no start: largest free region
    assert auto.report.fill == "largest"
    assert auto.report.unreachable_area_m2 == pytest.approx(0.64)


def ring_mask(n: int = 100, r_in: float = 20.0, r_out: float = 32.0) -> np.ndarray:
    yy, xx = np.mgrid[:n, :n] + 0.5
    d = np.hypot(xx - n / 2, yy - n / 2)
    return (d >= r_in) & (d <= r_out)


def test_ring_with_hole_becomes_simple_pieces_with_the_same_union(tmp_path: Path) -> None:
    mask = ring_mask()
    img = np.where(mask, OCC, FREE).astype(np.uint8)
    res = import_map(write_map(tmp_path, img, resolution=0.05), fill_unreachable=False)
    assert_simple_pieces(res)
    assert res.report.holes_cut == 1 and res.report.polygons == 2
    exact = pixel_union(mask, 0.05, (0.0, 0.0))
    got = union(res)
    assert got.symmetric_difference(exact).area <= exact.boundary.length * TOL
    assert exact.boundary.hausdorff_distance(got.boundary) <= TOL + 1e-9
    assert not got.intersects(Point(2.5, 2.5).buffer(0.9))  # hole (r 1.0 m) stays free
    assert got.contains(Point(2.5 + 1.3, 2.5))
    assert res.report.pixel_occupied_area_m2 == pytest.approx(mask.sum() * 0.0025)


def test_one_pixel_wall_survives_at_tolerance_equal_to_the_pixel(tmp_path: Path) -> None:
    img = np.full((40, 120), FREE, np.uint8)
    img[20, 10:110] = OCC  # 1 px = 0.03 m thick, 100 px = 3.0 m long
    res = import_map(write_map(tmp_path, img, resolution=0.03))
    assert_simple_pieces(res)
    assert res.report.polygons == 1
    wall = Polygon(res.polygons[0])
    assert wall.area == pytest.approx(0.03 * 3.0, rel=1e-6)
    x0, y0, x1, y1 = wall.bounds
    assert (x1 - x0, y1 - y0) == (pytest.approx(3.0), pytest.approx(0.03))
    assert y0 == pytest.approx((40 - 1 - 20) * 0.03)


def test_speckle_is_kept_as_squares_dropped_below_min_area_and_filled_when_unreachable(
        tmp_path: Path) -> None:
    img = np.full((60, 60), FREE, np.uint8)
    specks = [(10, 10), (10, 40), (45, 12)]
    for r, c in specks:
        img[r, c] = OCC
    img[30:50, 30:50] = OCC  # a closed room
    img[32:48, 32:48] = FREE
    img[35, 35] = img[40, 44] = OCC  # specks inside it
    path = write_map(tmp_path, img, resolution=0.05)
    res = import_map(path, fill_from=(0.5, 0.5))
    assert_simple_pieces(res)
    squares = [Polygon(r) for r in res.polygons if Polygon(r).area < 0.01]
    assert len(squares) == 3 and res.report.polygons == 4  # three specks + the solid room
    assert all(p.area == pytest.approx(0.05 ** 2) for p in squares)
    assert res.report.unreachable_area_m2 == pytest.approx((16 * 16 - 2) * 0.0025)
    dropped = import_map(path, fill_from=(0.5, 0.5), min_area=2 * 0.0025)
    assert dropped.report.polygons == 1 and dropped.report.dropped_polygons == 3
    assert dropped.report.dropped_area_m2 == pytest.approx(3 * 0.0025)


def test_negate_swaps_black_and_white(tmp_path: Path) -> None:
    img = np.array([[0, 254, 255, 205]], np.uint8)
    plain = read_map_yaml(write_map(tmp_path, img, name="a"))
    neg = read_map_yaml(write_map(tmp_path, img, name="b", negate=1))
    assert plain.occupied.tolist() == [[True, False, False, False]]
    assert neg.occupied.tolist() == [[False, True, True, True]]
    # 205: p = 50/255 = 0.196 (free) plain; p = 205/255 = 0.804 (occupied) negated
    assert plain.unknown.tolist() == [[False, False, False, False]]


def test_modes_on_hand_picked_values(tmp_path: Path) -> None:
    v = np.array([[0, 50, 100, 128, 200, 254, 255]], np.uint8)
    # p = (255 - v)/255 = 1.0, 0.804, 0.608, 0.498, 0.216, 0.004, 0; thresholds 0.65 / 0.25
    tri = read_map_yaml(write_map(tmp_path, v, name="t"))
    assert tri.values.tolist() == [[100, 100, -1, -1, 0, 0, 0]]
    sc = read_map_yaml(write_map(tmp_path, v, name="s", mode="scale"))
    # rint((0.608 - 0.25)/0.4 * 100) = 89, rint((0.498 - 0.25)/0.4 * 100) = 62
    assert sc.values.tolist() == [[100, 100, 89, 62, 0, 0, 0]]
    raw = read_map_yaml(write_map(tmp_path, v, name="r", mode="raw"))
    assert raw.values.tolist() == [[0, 50, 100, -1, -1, -1, -1]]
    # classes: 100 occupied, 0 free, anything else unknown
    assert tri.occupied.tolist() == sc.occupied.tolist() == [[1, 1, 0, 0, 0, 0, 0]]
    assert tri.unknown.tolist() == sc.unknown.tolist() == [[0, 0, 1, 1, 0, 0, 0]]
    assert raw.occupied.tolist() == [[0, 0, 1, 0, 0, 0, 0]]
    assert raw.unknown.tolist() == [[0, 1, 0, 1, 1, 1, 1]]


def test_alpha_is_averaged_in_trinary_and_means_unknown_in_scale() -> None:
    shade = np.array([60 / 255, 0.0])
    alpha = np.array([1.0, 0.5])
    # trinary: (3 * 60/255 + 1)/4 = 0.426 -> p = 0.574: unknown (0.765 without alpha: occupied)
    assert cell_values(shade, alpha, "trinary", False, 0.65, 0.25).tolist() == [-1, 100]
    assert cell_values(shade, None, "trinary", False, 0.65, 0.25).tolist() == [100, 100]
    assert cell_values(shade, alpha, "scale", False, 0.65, 0.25).tolist() == [100, -1]


def test_unknown_as_free_option(tmp_path: Path) -> None:
    img = np.full((40, 40), FREE, np.uint8)
    img[10:20, 10:20] = UNK
    path = write_map(tmp_path, img, resolution=0.1)
    blocked = import_map(path)
    assert blocked.report.polygons == 1
    assert Polygon(blocked.polygons[0]).area == pytest.approx(1.0)
    assert blocked.report.unknown_area_m2 == pytest.approx(1.0)
    free = import_map(path, unknown_occupied=False)
    assert free.polygons == () and free.report.occupied_area_m2 == 0.0


def test_origin_is_the_lower_left_corner_and_y_points_up(tmp_path: Path) -> None:
    img = np.full((30, 20), FREE, np.uint8)
    img[4, 7] = OCC  # row 4 from the top = row 25 from the bottom
    path = write_map(tmp_path, img, resolution=0.1, origin=(2.0, -3.0, 0.0))
    grid = read_map_yaml(path)
    assert grid.cell_centre(4, 7) == (pytest.approx(2.75), pytest.approx(-0.45))
    assert grid.cell_of(2.75, -0.45) == (4, 7)
    assert grid.cell_of(1.99, 0.0) is None
    res = vectorise(grid, fill_from=(2.05, -2.95))
    assert res.report.extent == pytest.approx((2.0, -3.0, 4.0, 0.0))
    (ring,) = res.polygons
    want = [(2.7, -0.5), (2.8, -0.5), (2.8, -0.4), (2.7, -0.4)]
    np.testing.assert_allclose(sorted(ring), sorted(want), atol=1e-12)


def test_yaw_rotates_the_map_about_its_origin(tmp_path: Path) -> None:
    img = np.full((30, 20), FREE, np.uint8)
    img[4, 7] = OCC  # (u, v) = (7..8, 25..26) px
    path = write_map(tmp_path, img, resolution=0.1, origin=(2.0, -3.0, math.pi / 2))
    res = import_map(path)
    (ring,) = res.polygons
    # R(90 deg): (u, v) * 0.1 -> (-v, u) * 0.1, plus the origin
    want = [(2.0 - v * 0.1, -3.0 + u * 0.1) for u in (7, 8) for v in (25, 26)]
    np.testing.assert_allclose(sorted(ring), sorted(want), atol=1e-12)
    assert LinearRing(ring).is_ccw
    assert res.report.extent == pytest.approx((-1.0, -3.0, 2.0, -1.0))
    grid = read_map_yaml(path)
    assert grid.cell_of(*grid.cell_centre(4, 7)) == (4, 7)


def test_bitmap_with_size_or_resolution(tmp_path: Path) -> None:
    img = np.full((50, 100), 255, np.uint8)
    img[10:20, 30:40] = 40  # dark
    img[30:40, 60:70] = 180  # light grey: free
    path = tmp_path / "plan.png"
    Image.fromarray(img, "L").save(path)
    by_size = read_bitmap(path, size=(10.0, 5.0), origin=(1.0, 1.0))
    by_res = read_bitmap(path, resolution=0.1, origin=(1.0, 1.0))
    assert by_size.resolution == pytest.approx(0.1)
    assert (by_size.occupied == by_res.occupied).all() and by_size.occupied.sum() == 100
    res = vectorise(by_res)
    (ring,) = res.polygons
    assert Polygon(ring).bounds == pytest.approx((4.0, 4.0, 5.0, 5.0))
    for kwargs in ({}, {"size": (10.0, 5.0), "resolution": 0.1}, {"size": (10.0, 9.0)}):
        with pytest.raises(MapError) as e:
            read_bitmap(path, **kwargs)
        assert e.value.key == "size" and str(e.value).startswith(f"{path}: size: ")


BAD = [
    ("image", "resolution: 0.05\n"),
    ("resolution", "image: m.pgm\n"),
    ("image", "image: nothere.pgm\nresolution: 0.05\n"),
    ("image", "image: notimage.pgm\nresolution: 0.05\n"),
    ("resolution", "image: m.pgm\nresolution: 0\n"),
    ("resolution", "image: m.pgm\nresolution: fine\n"),
    ("occupied_thresh", "image: m.pgm\nresolution: 0.05\noccupied_thresh: 1.5\n"),
    ("free_thresh", "image: m.pgm\nresolution: 0.05\nfree_thresh: -0.1\n"),
    ("free_thresh", "image: m.pgm\nresolution: 0.05\nfree_thresh: 0.7\noccupied_thresh: 0.6\n"),
    ("mode", "image: m.pgm\nresolution: 0.05\nmode: fancy\n"),
    ("origin", "image: m.pgm\nresolution: 0.05\norigin: [1, 2]\n"),
    ("yaml", "image: [m.pgm\nresolution: 0.05\n"),
    ("yaml", "- just a list\n"),
]


@pytest.mark.parametrize(("key", "text"), BAD)
def test_bad_yaml_names_file_and_key(tmp_path: Path, key: str, text: str) -> None:
    Image.fromarray(np.full((4, 4), FREE, np.uint8), "L").save(tmp_path / "m.pgm")
    (tmp_path / "notimage.pgm").write_text("P5 this is not really a picture")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(MapError) as e:
        read_map_yaml(path)
    assert e.value.file == str(path) and e.value.key == key
    assert re.match(rf"{re.escape(str(path))}(:\d+){{0,2}}: {key}: ", str(e.value))  # :LINE:COL
    assert len(e.value.message) > 10 and "\n" not in str(e.value)


def test_missing_yaml_and_bad_starts(tmp_path: Path) -> None:
    with pytest.raises(MapError, match="yaml: cannot read"):
        read_map_yaml(tmp_path / "none.yaml")
    img = np.full((20, 20), FREE, np.uint8)
    img[5:10, 5:10] = OCC
    path = write_map(tmp_path, img, resolution=0.1)
    with pytest.raises(MapError) as e:
        import_map(path, fill_from=(0.7, 1.2))  # inside the block: x 0.5..1.0, y 1.0..1.5
    assert e.value.key == "fill_from" and str(e.value).startswith(f"{path}: fill_from: ")
    assert "occupied" in e.value.message and "nearest free" in e.value.message
    with pytest.raises(MapError, match="outside the map"):
        import_map(path, fill_from=(5.0, 0.5))
    with pytest.raises(MapError, match="tolerance"):
        import_map(path, tolerance=-1.0)


@pytest.fixture(scope="module")
def warehouse() -> MapImport:
    return import_map(MAPS / "warehouse.yaml", fill_from=(0.0, 0.0))


def check_real(res: MapImport, resolution: float) -> None:
    assert_simple_pieces(res)
    rep = res.report
    assert rep.hausdorff_m <= TOL + math.sqrt(2) * resolution
    assert rep.occupied_area_m2 == pytest.approx(rep.pixel_occupied_area_m2, rel=0.01)
    assert rep.vertices == sum(len(r) for r in res.polygons)


def test_warehouse_map(warehouse: MapImport) -> None:
    check_real(warehouse, 0.03)
    rep = warehouse.report
    assert rep.extent == pytest.approx((-15.1, -25.0, -15.1 + 1006 * 0.03, -25 + 1674 * 0.03))
    assert 0 < rep.unreachable_area_m2 < 5.0 and rep.fill_from == (0.0, 0.0)
    occ = union(warehouse)
    assert not occ.intersects(Point(0.0, 0.0).buffer(0.225))
    assert 10 < rep.polygons < 500  # racks, pillars, walls; no hundreds of specks
    grid = read_map_yaml(MAPS / "warehouse.yaml")
    r, c = np.argwhere(grid.occupied)[len(np.argwhere(grid.occupied)) // 2]
    assert occ.distance(Point(grid.cell_centre(int(r), int(c)))) <= TOL


def test_tb3_sandbox_map() -> None:
    res = import_map(MAPS / "tb3_sandbox.yaml", fill_from=(-1.0, -0.5))
    check_real(res, 0.05)
    # the unknown surround with the arena as its hole, cut in two, and nine pillars
    assert res.report.holes_cut == 1 and res.report.polygons == 11
    pillars = [Polygon(r) for r in res.polygons if Polygon(r).area < 1.0]
    assert len(pillars) == 9
    assert any(p.contains(Point(0.0, 0.0)) for p in pillars)  # the middle pillar


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("negate", [0, 1])
def test_a_pgm_is_read_through_its_256_levels_as_the_float_shades_are(
        tmp_path: Path, mode: str, negate: int) -> None:
    """read_map_yaml maps an 8-bit grey image's levels through a 256-entry table: every
    level, at thresholds that fall on and between levels, as cell_values of the shades."""
    img = np.arange(256, dtype=np.uint8).reshape(16, 16)
    for occ, free in ((0.65, 0.196), (100 / 255, 50 / 255), (0.9, 0.1)):
        yml = write_map(tmp_path, img, mode=mode, negate=negate, occupied_thresh=occ,
                        free_thresh=free)
        got = read_map_yaml(yml).values
        want = cell_values(img.astype(np.float64) / 255.0, None, mode, bool(negate), occ, free)
        assert got.dtype == want.dtype and np.array_equal(got, want), (occ, free)
