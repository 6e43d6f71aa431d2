"""The route map's optional compiled kernels (:func:`nomad_pymunk.control.kernels.bilinear`,
:func:`~nomad_pymunk.control.kernels.first_surface`) against the code they stand in for:
scipy's ``map_coordinates`` (order 1, mode "constant") and the numpy ray lengths of
:func:`nomad_pymunk.control.routewidth.ray_lengths`, bit for bit; and a mapped-world run
with and without them. Skipped where numba is not installed (CI: the scipy / numpy path is
what every other test runs)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import tick_trace
from scipy import ndimage

from nomad_pymunk.control import jit, routewidth
from nomad_pymunk.control.route import RouteMap


def _compiled():  # noqa: ANN202 (the kernels module)
    pytest.importorskip("numba")
    from nomad_pymunk.control import kernels

    return kernels


def _coords(rng: np.random.Generator, shape: tuple[int, int], n: int) -> tuple[np.ndarray, ...]:
    """Cell coordinates over and around a grid: uniform ones, whole numbers (a corner of
    the stencil exactly, the last row and column: scipy's mirrored neighbour), fractions
    of the first row, and the odd ones (nan, inf, -0.0, a hair inside and outside each edge)."""
    r = rng.uniform(-2.0, shape[0] + 1.0, n)
    c = rng.uniform(-2.0, shape[1] + 1.0, n)
    q = n // 4
    r[:q] = rng.integers(-1, shape[0] + 1, q)
    c[q // 2: q // 2 + q] = rng.integers(-1, shape[1] + 1, q)
    r[q: 2 * q] = rng.random(q) ** 3  # in the first cell, fractions finer than 2^-53
    odd = [np.nan, np.inf, -np.inf, -0.0, 0.0, -1e-300, np.nextafter(0.0, -1.0)]
    for size, a in ((shape[0], r), (shape[1], c)):
        edge = [size - 1.0, np.nextafter(size - 1.0, 0.0), np.nextafter(size - 1.0, size)]
        a[-len(odd) - len(edge):] = odd + edge
    return r, c


@pytest.mark.parametrize("shape", [(40, 70), (1, 9), (9, 1), (2, 2), (1, 1), (120, 90)])
def test_compiled_bilinear_is_scipys(shape: tuple[int, int]) -> None:
    k = _compiled()
    rng = np.random.default_rng(sum(shape))
    grid = rng.normal(0.0, 3.0, shape)
    grid[rng.random(shape) < 0.1] = 0.0  # some exact zeros: -0.0 and 0.0 sums
    r, c = _coords(rng, shape, 200_000)
    ref = ndimage.map_coordinates(grid, [r, c], order=1, mode="constant", cval=-1)
    ours = k.bilinear(grid, r, c, -1.0, np.empty(r.size))
    assert ours.dtype == ref.dtype and ours.tobytes() == ref.tobytes()


def _map(seed: int) -> RouteMap:
    rng = np.random.default_rng(seed)
    polys = []
    for _ in range(30):
        (x, y), (w, h) = rng.uniform(0.0, 10.0, 2), rng.uniform(0.05, 1.2, 2)
        polys.append([(x, y), (x + w, y), (x + w, y + h), (x, y + h)])
    return RouteMap(polys, ((-1.0, -1.0), (11.0, 11.0)), resolution=float(rng.choice(
        [0.05, 0.07, 0.1])))


def _with(k: object, monkeypatch: pytest.MonkeyPatch, fn, *args):  # noqa: ANN001, ANN202
    """``fn(*args)`` with :func:`jit.kernels` giving ``k`` (the kernels or None)."""
    with monkeypatch.context() as m:
        m.setattr(jit, "kernels", lambda: k)
        return fn(*args)


@pytest.mark.parametrize("seed", range(3))
def test_compiled_clearance_is_the_fields(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    k = _compiled()
    m = _map(seed)
    pts = np.random.default_rng(seed).uniform(-2.0, 12.0, (50_000, 2))
    ours = _with(k, monkeypatch, m.clearance_at, pts)
    ref = _with(None, monkeypatch, m.clearance_at, pts)
    assert ours.tobytes() == ref.tobytes()
    assert ref.min() == -1.0 and (ref < 0.0).any() and (ref > 0.5).any()  # all cases met


@pytest.mark.parametrize("seed", range(4))
def test_compiled_narrow_spans_are_numpys(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Routes through a cluttered map (into and out of obstacles and off the map): the same
    ray lengths and the same spans, bit for bit."""
    k = _compiled()
    m = _map(seed)
    rng = np.random.default_rng(100 + seed)
    spans = 0
    for _ in range(15):
        way = [tuple(rng.uniform(-0.5, 10.5, 2)) for _ in range(int(rng.integers(2, 6)))]
        for threshold in (1.0, 0.6):
            ours = _with(k, monkeypatch, m.narrow_spans, way, threshold)
            ref = _with(None, monkeypatch, m.narrow_spans, way, threshold)
            assert repr(ours) == repr(ref)
            spans += len(ref)
    assert spans > 20
    p = rng.uniform(-0.5, 10.5, (300, 2))
    th = np.arange(72) * (np.pi / 36)
    u = np.column_stack([np.cos(th), np.sin(th)])
    r = np.arange(0.0, 1.0 + 0.5 * m.resolution, 0.5 * m.resolution)
    step = 0.5 * m.resolution
    ref = _with(None, monkeypatch, routewidth.ray_lengths, m.clearance_at, p, u, r, step)
    rays = _with(k, monkeypatch, m._rays)
    assert rays is not None
    ours = rays(p, u, r, step)
    assert ours.tobytes() == ref.tobytes()
    assert np.isinf(ref).any() and (ref == 0.0).any() and ((ref > 0) & (ref < 1)).any()


def test_a_mapped_run_is_the_same_with_and_without_the_kernels(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A fused run with the building navigator and MCL on the shipped office, with every
    kernel (the route map's and the filter's, tests/test_mcl_kernels.py) and with none:
    the same records and events, bit for bit."""
    _compiled()
    from nomad_pymunk import worldfile
    from nomad_pymunk.sim import Simulation

    spec = worldfile.load(worldfile.resolve_world("office"),
                          {"sim.time_limit": 20.0, "sonar.noise": True,
                           "odometry.noise": True})

    def run() -> list[str]:
        sim = Simulation(spec, 3, "fused")
        assert sim.controller.map is not None  # the navigator, on a route map
        return tick_trace(sim)

    k = _compiled()
    assert _with(k, monkeypatch, run) == _with(None, monkeypatch, run)
