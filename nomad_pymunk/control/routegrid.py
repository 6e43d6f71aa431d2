"""The grid under a route map: rasterising obstacles, the signed distance field, the
clearance cost and the 8-connected graph (steps 1-4 of :mod:`.route`'s docstring).

Pure functions of arrays and shapely geometries, world frame, metres. A grid's cell
(row i, col j) covers ``[x0 + j res, x0 + (j+1) res) x [y0 + i res, y0 + (i+1) res)``,
``(x0, y0)`` its lower left ``corner``; row 0 is at the bottom.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from scipy import ndimage
from scipy.sparse import csr_matrix

from ..raster import centres_covered

Point = tuple[float, float]
Bounds = tuple[Point, Point]

#: The 8-neighbourhood, (d_row, d_col) = (d_y, d_x) in cells, in ascending order of the
#: flat index offset ``d_row * cols + d_col`` (the column order of a CSR row).
NEIGHBOURS: tuple[tuple[int, int], ...] = (
    (-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def grid_shape(bounds: Bounds, res: float) -> tuple[int, int]:
    """(rows, cols) of a grid of cell ``res`` (m) over ``bounds`` plus one ring of wall
    cells outside them."""
    (bx0, by0), (bx1, by1) = bounds
    return (math.ceil((by1 - by0) / res - 1e-9) + 2, math.ceil((bx1 - bx0) / res - 1e-9) + 2)


def raster(g: shapely.Geometry, corner: Point, res: float, shape: tuple[int, int],
           thin: bool) -> np.ndarray:
    """Boolean grid of the cells whose centre lies in (or on) ``g``; with ``thin``, a
    geometry narrower than two cells (2 area / perimeter) also takes every cell its
    boundary crosses, so thin walls stay closed."""
    ny, nx = shape
    x0, y0 = corner
    out = np.zeros((ny, nx), dtype=bool)
    if g.is_empty:
        return out
    gx0, gy0, gx1, gy1 = g.bounds
    j0 = max(int(math.floor((gx0 - x0) / res)) - 1, 0)
    j1 = min(int(math.ceil((gx1 - x0) / res)) + 1, nx)
    i0 = max(int(math.floor((gy0 - y0) / res)) - 1, 0)
    i1 = min(int(math.ceil((gy1 - y0) / res)) + 1, ny)
    if j1 <= j0 or i1 <= i0:
        return out
    xs = x0 + (np.arange(j0, j1) + 0.5) * res
    ys = y0 + (np.arange(i0, i1) + 0.5) * res
    out[i0:i1, j0:j1] = centres_covered(g, xs, ys)  # = shapely.intersects_xy, by rows
    perimeter = g.length
    if thin and (perimeter == 0.0 or 2.0 * g.area / perimeter < 2.0 * res):
        line = shapely.segmentize(g.boundary if g.area > 0 else g, 0.5 * res)
        c = shapely.get_coordinates(line)
        if len(c):
            jj = np.floor((c[:, 0] - x0) / res).astype(int)
            ii = np.floor((c[:, 1] - y0) / res).astype(int)
            ok = (ii >= 0) & (ii < ny) & (jj >= 0) & (jj < nx)
            out[ii[ok], jj[ok]] = True
    return out


def signed_distance(occ: np.ndarray, res: float) -> np.ndarray:
    """Signed distance (m) from each cell centre to the nearest occupied surface, negative
    inside: the Euclidean distance transforms of the free and of the occupied cells, each
    less half a cell (the surface lies between a free and an occupied centre; +-res/2)."""
    outside = ndimage.distance_transform_edt(~occ) * res
    inside = ndimage.distance_transform_edt(occ) * res
    return np.where(occ, -(inside - 0.5 * res), outside - 0.5 * res)


def clearance_cost(d: np.ndarray | float, inflation: float, preferred: float,
                   weight: float) -> np.ndarray:
    """Cost per metre at clearance ``d`` (m), step 3: ``1 + w ((C - d) / (C - r_i))^2``
    below ``C`` = ``preferred``, 1 at ``C`` or more (``r_i`` = ``inflation``, m)."""
    d = np.asarray(d, dtype=float)
    span = preferred - inflation
    if span <= 0.0 or weight == 0.0:
        return np.ones_like(d)
    u = np.clip((preferred - d) / span, 0.0, None)
    return 1.0 + weight * u * u


#: Cells per block in :func:`build_graph`: its scratch arrays stay small (a few MB), so a
#: fresh process does not fault in some 80 MB of new pages for them (that, not the
#: arithmetic, was most of a 30 x 50 m floor plan's graph build).
GRAPH_BLOCK = 1 << 15


def build_graph(free: np.ndarray, cell_cost: np.ndarray, res: float) -> csr_matrix:
    """The 8-connected graph of the ``free`` cells (flat index ``i * cols + j``), both
    directions, edge weight = mean cost of its two cells x step length (m).

    Built straight in canonical CSR form (per row, columns ascending, no duplicates): the
    arrays scipy's ``csr_matrix((w, (src, dst)))`` gives after its sort, bit for bit (the
    weight of a pair is the same expression either way round), without the sort. Only the
    free cells are visited (another cell's row is empty), in blocks of ``GRAPH_BLOCK``
    cells written straight into the output arrays."""
    ny, nx = free.shape
    n, m = ny * nx, len(NEIGHBOURS)
    idx_dtype = np.int32 if n * m < 2**31 else np.int64
    flat = free.reshape(-1)
    cost = cell_cost.reshape(-1)
    cells = np.flatnonzero(flat).astype(idx_dtype)  # ascending: the CSR rows in order
    offsets = np.array([di * nx + dj for di, dj in NEIGHBOURS], dtype=idx_dtype)
    steps = np.array([math.hypot(di, dj) * res for di, dj in NEIGHBOURS])
    counts = np.zeros(n, dtype=np.int64)
    blocks = [(b, min(b + GRAPH_BLOCK, len(cells))) for b in range(0, len(cells), GRAPH_BLOCK)]
    oks = []
    for b0, b1 in blocks:
        ok = _free_neighbours(cells[b0:b1], offsets, flat, ny, nx)
        counts[cells[b0:b1]] = _count_per_cell(ok.reshape(-1), m)
        oks.append(np.packbits(ok, axis=None))
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    data = np.empty(int(indptr[-1]))
    indices = np.empty(int(indptr[-1]), dtype=idx_dtype)
    at = 0
    for (b0, b1), packed in zip(blocks, oks, strict=True):
        c = cells[b0:b1]
        ok = np.unpackbits(packed, count=(b1 - b0) * m).view(bool).reshape(b1 - b0, m)
        nb = c[:, None] + offsets[None, :]
        np.clip(nb, 0, n - 1, out=nb)  # off-grid neighbours (never an edge) read a cell
        # 0.5 (c_a + c_b) x step: the sum is the same either way round
        w = cost[c][:, None] + cost[nb]
        w *= 0.5
        w *= steps[None, :]
        k = int(np.count_nonzero(ok))
        data[at:at + k] = w[ok]
        indices[at:at + k] = nb[ok]
        at += k
    return csr_matrix((data, indices, indptr.astype(idx_dtype)), shape=(n, n))


def _free_neighbours(cells: np.ndarray, offsets: np.ndarray, flat: np.ndarray, ny: int,
                     nx: int) -> np.ndarray:
    """For the flat ``cells``: which of their 8 neighbours (``NEIGHBOURS`` order) are on the
    grid and free, bool (k, 8)."""
    n = ny * nx
    nb = cells[:, None] + offsets[None, :]
    i, j = np.divmod(cells, nx)
    ok = np.empty(nb.shape, dtype=bool)
    for k, (di, dj) in enumerate(NEIGHBOURS):
        ok[:, k] = ((i + di >= 0) & (i + di < ny)) & ((j + dj >= 0) & (j + dj < nx))
    np.clip(nb, 0, n - 1, out=nb)
    ok &= flat[nb]
    return ok


def _count_per_cell(ok: np.ndarray, m: int) -> np.ndarray:
    """How many of each cell's ``m`` consecutive booleans in ``ok`` are set."""
    if m == 8 and hasattr(np, "bitwise_count"):  # numpy >= 2: one popcount per 8 bytes
        return np.bitwise_count(ok.view(np.uint64))
    return ok.reshape(-1, m).sum(1)


def without_out_edges(graph: csr_matrix, cells: np.ndarray) -> csr_matrix:
    """A copy of ``graph`` in which the flat ``cells`` lose their out-edges (weight inf):
    a path may enter one but never leave it. The structure is shared, the weights copied."""
    rows = np.flatnonzero(cells.ravel())
    lo, hi = graph.indptr[rows], graph.indptr[rows + 1]
    cnt = hi - lo
    sel = np.repeat(lo - (np.cumsum(cnt) - cnt), cnt) + np.arange(int(cnt.sum()))
    data = graph.data.copy()
    data[sel] = np.inf
    return csr_matrix((data, graph.indices, graph.indptr), shape=graph.shape)
