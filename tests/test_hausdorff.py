"""``worldfile.hausdorff.boundary_hausdorff`` gives exactly GEOS's discrete Hausdorff
distance (``shapely.hausdorff_distance`` of the boundaries, densified), bit for bit.

Inputs: random pixel blobs (exact outlines, and their topology-preserving simplification
as the map import makes it), random polygons with holes off the lattice, segments of zero
length, pairs far apart (the grid's fallback), several densify fractions, and the shipped
warehouse map's components, the case the map import times.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import MultiPolygon, Polygon

from nomad_pymunk.worldfile import occupancy
from nomad_pymunk.worldfile.hausdorff import boundary_hausdorff, point_segment_distance
from nomad_pymunk.worldfile.mapserver import read_map_yaml

MAPS = Path(__file__).resolve().parents[1] / "nomad_pymunk" / "worlds" / "maps"


def geos(a: list[Polygon], b: list[Polygon], densify: float) -> np.ndarray:
    return shapely.hausdorff_distance(shapely.boundary(np.array(a)),
                                      shapely.boundary(np.array(b)), densify=densify)


def blobs(rng: np.random.Generator, shape: tuple[int, int], p: float) -> list[Polygon]:
    cells = rng.random(shape) < p
    return occupancy._runs_union(cells)


@pytest.mark.parametrize("seed", range(6))
def test_simplified_pixel_outlines_match_geos(seed: int) -> None:
    rng = np.random.default_rng(seed)
    exact = blobs(rng, (60, 80), 0.45 + 0.05 * seed)
    tol = rng.uniform(0.3, 3.0)
    simp = list(shapely.get_parts(shapely.simplify(MultiPolygon(exact), tol,
                                                   preserve_topology=True)))
    for densify in (0.25, 0.5, 1.0, 0.1):
        got, want = boundary_hausdorff(simp, exact, densify), geos(simp, exact, densify)
        assert np.array_equal(got, want), densify
        assert np.array_equal(boundary_hausdorff(exact, simp, densify),
                              geos(exact, simp, densify))


@pytest.mark.parametrize("cell", [0.05, 0.7, 2.0, 50.0])
def test_random_polygons_with_holes_and_any_cell(cell: float) -> None:
    rng = np.random.default_rng(7)
    a, b = [], []
    for _ in range(25):
        c = rng.uniform(-20, 20, 2)
        shell = shapely.buffer(shapely.Point(c), rng.uniform(2, 6), quad_segs=int(
            rng.integers(2, 9)))
        hole = shapely.buffer(shapely.Point(c + rng.uniform(-0.5, 0.5, 2)), 1.0, quad_segs=3)
        a.append(shell.difference(hole))
        jitter = rng.normal(0, rng.choice([0.01, 0.3, 3.0]), 2)  # near, and far apart
        b.append(shapely.affinity.rotate(shapely.affinity.translate(a[-1], *jitter),
                                         rng.uniform(-5, 5)))
    for densify in (0.25, 0.3, 0.4):
        assert np.array_equal(boundary_hausdorff(a, b, densify, cell), geos(a, b, densify))


def test_repeated_vertices_and_empty_input() -> None:
    sq = Polygon([(0, 0), (0, 0), (4, 0), (4, 3), (4, 3), (0, 3)])
    tri = Polygon([(0.5, 0.5), (3, 0.2), (2, 2.9)])
    assert np.array_equal(boundary_hausdorff([sq, tri], [tri, sq], 0.25),
                          geos([sq, tri], [tri, sq], 0.25))
    assert boundary_hausdorff([], [], 0.25).shape == (0,)
    with pytest.raises(ValueError):
        boundary_hausdorff([sq], [sq], 0.0)


def test_point_segment_distance_by_hand() -> None:
    a, b = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    got = point_segment_distance(np.array([[2.0, 3.0], [-3.0, 4.0], [7.0, -4.0],
                                           [4.0, 0.0]]), a, b)
    assert got.tolist() == [3.0, 5.0, 5.0, 0.0]
    assert point_segment_distance(np.array([3.0, 4.0]), a, a) == 5.0  # a zero-length segment


def test_warehouse_components_match_geos() -> None:
    grid = read_map_yaml(MAPS / "warehouse.yaml")
    blocked = grid.occupied | grid.unknown
    filled, _ = occupancy._fill_unreachable(grid, blocked, (2.0, -19.5))
    exact = occupancy._runs_union(blocked | filled)
    simp = list(shapely.get_parts(shapely.simplify(MultiPolygon(exact), 0.75,
                                                   preserve_topology=True)))
    assert np.array_equal(boundary_hausdorff(simp, exact, 0.25), geos(simp, exact, 0.25))
