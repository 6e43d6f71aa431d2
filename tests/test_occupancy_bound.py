"""The map import's simplification check (occupancy._simplify): measuring a component's
Hausdorff distance only when its cheap bound (occupancy._outline_bound) exceeds the
tolerance keeps the same components at their exact outline, and reports the same figure,
as measuring every component (the reference below, the code before the bound)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy import ndimage
from shapely.geometry import MultiPolygon, Polygon

from nomad_pymunk.worldfile import occupancy
from nomad_pymunk.worldfile.hausdorff import boundary_hausdorff
from nomad_pymunk.worldfile.mapserver import read_map_yaml

MAPS = Path(__file__).resolve().parents[1] / "nomad_pymunk" / "worlds" / "maps"


def reference_simplify(exact: list[Polygon], tol_px: float) -> tuple[list[Polygon], int, float]:
    """occupancy._simplify as it was: every component measured."""
    simp = list(shapely.get_parts(shapely.simplify(MultiPolygon(exact), tol_px,
                                                   preserve_topology=True)))
    h = boundary_hausdorff(simp, exact, densify=0.25)
    kept = 0
    for i in np.nonzero(h > tol_px + 1e-9)[0]:
        others = shapely.STRtree(simp[:i] + simp[i + 1:])
        hits = others.query(exact[i], predicate="intersects")
        if all(shapely.area(shapely.intersection(exact[i], others.geometries[hits])) <= 1e-12):
            simp[i] = exact[i]
            h[i] = 0.0
            kept += 1
    return simp, kept, float(np.max(h))


def outlines(name: str) -> list[Polygon]:
    grid = read_map_yaml(MAPS / f"{name}.yaml")
    blocked = grid.occupied | grid.unknown
    filled, _ = occupancy._fill_unreachable(grid, blocked, None)
    return occupancy._runs_union(blocked | filled)


def random_outlines(seed: int) -> list[Polygon]:
    """Blobs, specks and one-pixel lines: many components the simplifier cannot shrink."""
    rng = np.random.default_rng(seed)
    h, w = rng.integers(20, 80, 2)
    occ = rng.random((h, w)) < rng.uniform(0.02, 0.25)
    occ = ndimage.binary_dilation(occ, iterations=int(rng.integers(0, 3)))
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occupancy._runs_union(occ)


CASES = [("warehouse", 0.75), ("warehouse", 0.3), ("tb3_sandbox", 0.6)] + [
    (seed, tol) for seed in range(12) for tol in (0.75, 0.5)]


@pytest.mark.parametrize(("source", "tol_px"), CASES)
def test_simplify_equals_measuring_every_component(source: str | int, tol_px: float) -> None:
    exact = outlines(source) if isinstance(source, str) else random_outlines(source)
    want_simp, want_kept, want_h = reference_simplify(exact, tol_px)
    got_simp, got_kept, got_h = occupancy._simplify(exact, tol_px)
    assert got_kept == want_kept
    assert got_h() == want_h
    assert len(got_simp) == len(want_simp)
    for g, w in zip(got_simp, want_simp, strict=True):
        assert shapely.to_wkb(g) == shapely.to_wkb(w)  # the same vertices, bit for bit


@pytest.mark.parametrize("source", ["warehouse", 0, 1, 2, 3])
def test_outline_bound_is_an_upper_bound(source: str | int) -> None:
    exact = outlines(source) if isinstance(source, str) else random_outlines(source)
    simp = list(shapely.get_parts(shapely.simplify(MultiPolygon(exact), 0.75,
                                                   preserve_topology=True)))
    bound = np.array([occupancy._outline_bound(s, e) for s, e in zip(simp, exact, strict=True)])
    h = boundary_hausdorff(simp, exact, densify=0.25)
    assert np.all(h <= bound + 1e-12)
    assert np.isfinite(bound).all()  # the simplifier keeps vertices in order: always bounded
    if source == "warehouse":  # and most of a real map's components need no measurement
        assert (bound <= 0.75).mean() > 0.5


def test_outline_bound_needs_the_exact_vertices_in_order() -> None:
    square = Polygon([(0, 0), (4, 0), (4, 4), (0, 4)])
    exact = Polygon([(0, 0), (2, 0), (4, 0), (4, 4), (0, 4)])
    assert occupancy._outline_bound(square, exact) == 0.0
    rotated = Polygon([(4, 4), (0, 4), (0, 0), (4, 0)])  # another start: still the same ring
    assert occupancy._outline_bound(rotated, exact) == 0.0
    moved = Polygon([(0, 0), (4, 0), (4, 4), (0, 4.5)])  # a vertex not of the exact ring
    assert occupancy._outline_bound(moved, exact) == np.inf
    backwards = Polygon([(0, 0), (0, 4), (4, 4), (4, 0)])  # the other way round
    assert occupancy._outline_bound(backwards, exact) == np.inf
    notch = Polygon([(0, 0), (2, 1), (4, 0), (4, 4), (0, 4)])
    assert occupancy._outline_bound(square, notch) == pytest.approx(1.0)  # (2, 1) to y = 0
