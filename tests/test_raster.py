"""The row-scan rasterisers give exactly the pixels of the point tests they replace.

``raster.fill_like_skimage`` against ``skimage.draw.polygon``, ``raster.centres_covered``
against ``shapely.intersects_xy``, and ``routegrid.build_graph`` against the sorted COO build
it replaced: random polygons, polygons with vertices on the pixel lattice, on half pixels and
a few ulps off them (where a different floating-point expression would decide otherwise),
and the shipped tb3-sandbox map's polygons on the grids the simulator uses.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy.sparse import csr_matrix

from nomad_pymunk import worldfile
from nomad_pymunk.control import routegrid
from nomad_pymunk.raster import centres_covered, fill_like_skimage
from nomad_pymunk.sim.localizer import known_map

draw = pytest.importorskip("skimage.draw")

WORLDS = Path(__file__).resolve().parents[1] / "nomad_pymunk" / "worlds"


def skimage_mask(r: np.ndarray, c: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    out = np.zeros(shape, dtype=bool)
    rr, cc = draw.polygon(r, c, shape=shape)
    out[rr, cc] = True
    return out


def scan_mask(r: np.ndarray, c: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    out = np.zeros(shape, dtype=bool)
    fill_like_skimage(out, r, c)
    return out


def lattice_polygon(rng: np.random.Generator, kind: int, n: int) -> tuple[np.ndarray, ...]:
    """Vertices (rows, cols) of one test polygon: kind 0 random reals, 1 on the lattice,
    2 on half pixels, 3 on the lattice give or take a few ulps."""
    if kind == 0:
        return rng.uniform(-5, 35, n), rng.uniform(-5, 35, n)
    if kind == 1:
        return rng.integers(-3, 32, n).astype(float), rng.integers(-3, 32, n).astype(float)
    if kind == 2:
        return rng.integers(-6, 64, n) / 2.0, rng.integers(-6, 64, n) / 2.0
    r = rng.integers(-3, 32, n) * (1.0 + 2.2e-16 * rng.integers(-3, 4, n))
    c = rng.integers(-3, 32, n) + 1e-13 * rng.integers(-3, 4, n)
    return r, c


def test_fill_is_skimage_pixel_for_pixel() -> None:
    rng = np.random.default_rng(7)
    differ = []
    for trial in range(2000):
        shape = (int(rng.integers(1, 30)), int(rng.integers(1, 30)))
        r, c = lattice_polygon(rng, trial % 4, int(rng.integers(3, 12)))
        if not np.array_equal(scan_mask(r, c, shape), skimage_mask(r, c, shape)):
            differ.append(trial)
    assert differ == []


def test_fill_edge_cases_match() -> None:
    cases = [
        ([1, 2, 8], [1, 7, 4], (10, 10)),                  # skimage's docstring example
        ([1, 100, 100, 1, 1], [-1, -1, 100, 100, 1], (10, 10)),  # exceeds the image
        ([-5, -5, -1, -1], [-5, 3, 3, -5], (10, 10)),      # wholly above row 0
        ([2, 2, 2], [1, 5, 9], (10, 10)),                  # flat: only the outline is drawn
        ([3.0], [4.0], (10, 10)),                          # one vertex
        ([0, 0, 9, 9], [0, 9, 9, 0], (10, 10)),            # on the image border
        ([0.5, 0.5, 7.5, 7.5], [0.5, 7.5, 7.5, 0.5], (4, 4)),  # clipped by the shape
    ]
    for r, c, shape in cases:
        r, c = np.asarray(r, float), np.asarray(c, float)
        assert np.array_equal(scan_mask(r, c, shape), skimage_mask(r, c, shape)), (r, c)


def shapely_mask(g: shapely.Geometry, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    gx, gy = np.meshgrid(xs, ys)
    return shapely.intersects_xy(g, gx, gy)


def test_centres_covered_is_shapely_point_for_point() -> None:
    rng = np.random.default_rng(11)
    xs = (np.arange(-2, 33) + 0.5) * 0.05
    ys = (np.arange(-2, 33) + 0.5) * 0.05
    differ = []
    for trial in range(2000):
        n, kind = int(rng.integers(3, 12)), trial % 4
        if kind == 0:
            pts = rng.uniform(0.0, 1.5, (n, 2))
        elif kind == 1:  # vertices on the cell centres
            pts = rng.integers(0, 30, (n, 2)) * 0.05 + 0.025
        else:  # on centres and on cell corners: horizontal edges along the centre rows
            pts = rng.integers(0, 60, (n, 2)) * 0.025
        g = shapely.Polygon(pts)
        if kind == 3:
            (x0, y0), (x1, y1) = np.sort(pts[:2], axis=0)
            g = shapely.box(x0, y0, x1 + 0.025, y1 + 0.025).difference(
                shapely.box(x0 + 0.05, y0 + 0.05, x1 - 0.05, y1 - 0.05))  # a ring with a hole
        if not g.is_valid:
            g = g.buffer(0)  # may give a MultiPolygon
        if not np.array_equal(centres_covered(g, xs, ys), shapely_mask(g, xs, ys)):
            differ.append(trial)
    assert differ == []


def test_centres_covered_of_anything_else_is_shapely_itself() -> None:
    xs = ys = (np.arange(20) + 0.5) * 0.1
    bowtie = shapely.Polygon([(0.2, 0.2), (1.8, 1.8), (1.8, 0.2), (0.2, 1.8)])  # invalid
    line = shapely.LineString([(0.05, 0.05), (1.95, 1.95)])
    for g in (bowtie, line, shapely.Polygon()):
        assert np.array_equal(centres_covered(g, xs, ys), shapely_mask(g, xs, ys))


@pytest.fixture(scope="module")
def sandbox_map() -> tuple:
    return known_map(worldfile.load(WORLDS / "tb3-sandbox.toml"))


def test_the_shipped_map_rasterises_as_before(sandbox_map: tuple) -> None:
    """The likelihood field's grid (0.05 m, centres on the integers) and the route grid
    (0.05 m from its corner) of every polygon of the tb3-sandbox map."""
    polys = [np.asarray(p, dtype=float) for p in sandbox_map]
    allv = np.concatenate(polys)
    (x0, y0), shape = allv.min(0) - 1.0, (430, 430)
    xs = x0 + (np.arange(shape[1]) + 0.5) * 0.05
    ys = y0 + (np.arange(shape[0]) + 0.5) * 0.05
    for p in polys:
        r, c = (p[:, 1] - y0) / 0.05 - 0.5, (p[:, 0] - x0) / 0.05 - 0.5
        assert np.array_equal(scan_mask(r, c, shape), skimage_mask(r, c, shape))
        g = shapely.Polygon(p)
        assert np.array_equal(centres_covered(g, xs, ys), shapely_mask(g, xs, ys))


def coo_graph(free: np.ndarray, cell_cost: np.ndarray, res: float) -> csr_matrix:
    """The graph as it was built before: one direction of each pair, both ways, COO."""
    ny, nx = free.shape
    idx = np.arange(ny * nx, dtype=np.int64).reshape(ny, nx)
    src, dst, wts = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = (slice(0, ny - di), slice(max(0, -dj), nx - max(0, dj)))
        b = (slice(di, ny), slice(max(0, dj), nx + min(0, dj)))
        ok = free[a] & free[b]
        w = 0.5 * (cell_cost[a][ok] + cell_cost[b][ok]) * (math.hypot(di, dj) * res)
        src += [idx[a][ok], idx[b][ok]]
        dst += [idx[b][ok], idx[a][ok]]
        wts += [w, w]
    n = ny * nx
    return csr_matrix((np.concatenate(wts), (np.concatenate(src), np.concatenate(dst))),
                      shape=(n, n))


@pytest.mark.parametrize("block", [1 << 15, 64, 7, 1])  # one block; many, uneven, single
@pytest.mark.parametrize("edge_free", [False, True])
def test_build_graph_is_the_sorted_coo_build(edge_free: bool, block: int,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(routegrid, "GRAPH_BLOCK", block)
    rng = np.random.default_rng(3)
    free = rng.random((37, 23)) < 0.7
    if edge_free:  # free cells on the border: no neighbour may wrap round a row
        free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = True
    cost = np.where(free, 1.0 + rng.random(free.shape), np.inf)
    got, want = routegrid.build_graph(free, cost, 0.05), coo_graph(free, cost, 0.05)
    for a in ("indptr", "indices", "data"):
        assert getattr(got, a).dtype == getattr(want, a).dtype, a
        assert np.array_equal(getattr(got, a), getattr(want, a)), a
