"""The likelihood's compiled per-update passes (nomad_pymunk/sim/mcl_passes.py)
against the numpy code they stand in for, bit for bit: the unexpected-obstacle gate's end
points and clearances, the cloud in raster cells, and the mixture's arithmetic around
numpy's exp and log with the sum over the beams. Without numba the passes run as plain
Python and are compared all the same; the gate and the whole likelihood with the
simulator's kernels on are compared where numba is installed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_mcl_kernels import _model  # the same random maps

from nomad_pymunk.localization.likelihood import (
    LikelihoodField,
    SensorParams,
    SonarGeometry,
    SonarLikelihood,
)
from nomad_pymunk.sim import mcl_passes


def _with(model: SonarLikelihood, fn, *args, compiled: object = None):  # noqa: ANN001, ANN202
    """``fn(*args)`` with ``model`` on these passes (and the kernels ``compiled``)."""
    model.passes, model.compiled = mcl_passes, compiled
    try:
        return fn(*args)
    finally:
        model.passes = model.compiled = None


def _pose(rng: np.random.Generator) -> tuple[float, float, float]:
    """On the map, near its edge and off it (the clipped lookups)."""
    return (float(rng.uniform(-1.5, 11.5)), float(rng.uniform(-1.5, 11.5)),
            float(rng.uniform(-4.0, 4.0)))


@pytest.mark.parametrize(("seed", "res"), [(0, 0.05), (1, 0.07)])
def test_end_clearance_is_the_numpy_lookup(seed: int, res: float) -> None:
    model = _model(seed, res)
    rng = np.random.default_rng(seed)
    for _ in range(200):
        pose = _pose(rng)
        beams = np.flatnonzero(rng.random(16) < 0.7)
        z = rng.uniform(0.1, 6.6, beams.size)
        ox, oy, ux, uy = model._cone_ends(pose, beams)
        ref = model.field.lookup(ox + z[:, None] * ux, oy + z[:, None] * uy).min(axis=1)
        ours = _with(model, model._clearance_compiled, pose, beams, z)
        for a, b in zip(ours, (ox, oy, ux, uy, ref), strict=True):
            assert a.shape == b.shape and a.tobytes() == b.tobytes()


def test_particle_cells_is_to_cells() -> None:
    model = _model(2, 0.05)
    f = model.field
    rng = np.random.default_rng(2)
    for spread in (0.05, 3.0, 30.0):
        p = np.column_stack([rng.normal(5.0, spread, (1000, 2)), rng.uniform(-4, 4, 1000)])
        cos_th, sin_th = np.cos(p[:, 2]), np.sin(p[:, 2])
        gx, gy = f.to_cells(p[:, 0], p[:, 1])
        out = [np.empty(1000, np.float32) for _ in range(4)]
        ext = mcl_passes.particle_cells(p[:, 0], p[:, 1], cos_th, sin_th, f.bounds[0],
                                      f.bounds[1], f._inv, *out)
        assert ext == (gx.min(), gx.max(), gy.min(), gy.max())
        for a, b in zip(out, (gx, gy, cos_th, sin_th), strict=True):
            assert a.tobytes() == b.astype(np.float32).tobytes()


@pytest.mark.parametrize("m", [1, 5, 7, 8, 9, 13, 16, 17, 24, 40])
def test_score_passes_are_numpys(m: int) -> None:
    """The mixture and the tempered sum over ``m`` beams, from distances on surfaces, near
    them and far off (and inf, off the map): the numpy path's floats."""
    model = _model(3, 0.05)
    rng = np.random.default_rng(m)
    n = 1000
    dmin = rng.choice([0.0, 0.01, 0.3, 2.0, math.inf], (m, n)).astype(np.float32)
    dmin *= rng.uniform(0.5, 1.5, (m, n)).astype(np.float32)
    z = rng.uniform(0.15, 6.5, m)
    ref = model._score(dmin, np.empty((n, m)), z)
    ours = _with(model, model._score, dmin, np.empty((n, m)), z)
    assert ours.tobytes() == ref.tobytes()


@pytest.mark.parametrize(("seed", "res"), [(7, 0.05), (8, 0.07)])
def test_the_likelihood_is_the_same_on_the_passes(seed: int, res: float) -> None:
    """Whole log-likelihoods on the passes alone (numpy's gather) and with the kernels
    too, clouds tight and wide, on and off the map: the numpy code's floats."""
    model = _model(seed, res)
    rng = np.random.default_rng(seed)
    try:
        from nomad_pymunk.control import kernels
    except ImportError:
        kernels = None
    for _ in range(30):
        n = int(rng.choice([500, 1000]))
        centre, spread = rng.uniform(-1.0, 11.0, 2), float(rng.choice([0.05, 0.5, 3.0]))
        particles = np.column_stack([centre + rng.normal(0.0, spread, (n, 2)),
                                     rng.uniform(-4.0, 4.0, n)])
        ranges = rng.uniform(0.1, 6.6, 16)
        fresh = rng.random(16) < 0.8
        ref = model.log_likelihood(particles, ranges, fresh)
        for k in (None, kernels) if kernels is not None else (None,):
            ours = _with(model, model.log_likelihood, particles, ranges, fresh, compiled=k)
            assert ours.tobytes() == ref.tobytes()


def _kernels():  # noqa: ANN202 (the simulator's kernels module)
    pytest.importorskip("numba")
    from nomad_pymunk.control import kernels

    return kernels


@pytest.mark.parametrize(("seed", "res"), [(4, 0.05), (5, 0.07)])
def test_the_gate_is_the_same_with_the_kernels_on(seed: int, res: float) -> None:
    """unexpected_short with the simulator's kernels (march) and these passes against the
    numpy code: the same beams left out, readings short, long and at the surface."""
    k = _kernels()
    model = _model(seed, res)
    rng = np.random.default_rng(seed)
    left_out = 0
    for _ in range(300):
        pose = _pose(rng)
        beams = np.arange(16)
        ranges = model.expected_ranges(pose, beams) * rng.choice([0.3, 1.0, 1.5], 16)
        ranges = np.minimum(ranges + rng.normal(0.0, 0.02, 16), 6.4)
        ref = model.unexpected_short(pose, ranges, beams)
        ours = _with(model, model.unexpected_short, pose, ranges, beams, compiled=k)
        assert ours.tobytes() == ref.tobytes()
        left_out += int(ref.sum())
    assert left_out > 50  # the gate did leave readings out


def test_end_clearance_rounds_as_numpy_at_cell_edges() -> None:
    """Readings that put the end point within an ulp or two of a cell edge (one cone
    direction, so that the least distance is that cell's): the cell the numpy arithmetic
    truncates to, not its neighbour, which the same arithmetic in another order reaches."""
    polys = [[(x, 0.0), (x + 0.05, 0.0), (x + 0.05, 10.0), (x, 10.0)] for x in (2.0, 6.0)]
    field = LikelihoodField(polys, resolution=0.05)
    model = SonarLikelihood(field, SonarGeometry.nomad200(), SensorParams(cone_rays=1))
    rng = np.random.default_rng(6)
    x0, inv = field.bounds[0], field._inv
    edges = 0
    for _ in range(400):
        pose = (float(rng.uniform(0.5, 9.5)), float(rng.uniform(0.5, 9.5)),
                float(rng.uniform(-4.0, 4.0)))
        beams = np.arange(16)
        ox, oy, ux, uy = model._cone_ends(pose, beams)
        z = rng.uniform(0.3, 6.0, 16)
        for a in range(16):  # onto the nearest cell edge in x
            if abs(ux[a, 0]) > 0.2:
                gx = (ox[a, 0] + z[a] * ux[a, 0] - x0) * inv
                z[a] = (x0 + round(gx) / inv - ox[a, 0]) / ux[a, 0]
        ref = field.lookup(ox + z[:, None] * ux, oy + z[:, None] * uy).min(axis=1)
        ours = _with(model, model._clearance_compiled, pose, beams, z)[4]
        assert ours.tobytes() == ref.tobytes()
        gx = (ox[:, 0] + z * ux[:, 0] - x0) * inv
        edges += int((np.abs(gx - np.round(gx)) < 1e-12).sum())
    assert edges > 1000


def test_end_cells_are_numpys() -> None:
    """The readings' end points in cells (float32) and the farthest one's distance: the
    numpy code's floats."""
    model = _model(4, 0.05)
    f = model.field
    rng = np.random.default_rng(4)
    for _ in range(200):
        beams = np.flatnonzero(rng.random(16) < 0.6)
        if not beams.size:
            continue
        z = rng.uniform(0.1, 6.6, beams.size)
        ex = (model._mount[beams, 0] + z * model._ux[beams].T) * f._inv
        ey = (model._mount[beams, 1] + z * model._uy[beams].T) * f._inv
        reach = float(np.sqrt(ex * ex + ey * ey).max())
        out = [np.empty(ex.shape, np.float32) for _ in range(2)]
        got = mcl_passes.end_cells(model._mount, model._ux, model._uy, beams, z, f._inv, *out)
        assert got == reach
        assert out[0].tobytes() == ex.astype(np.float32).tobytes()
        assert out[1].tobytes() == ey.astype(np.float32).tobytes()
