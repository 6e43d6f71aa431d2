"""``routewidth.ray_lengths`` samples the rays a chunk at a time, only those still going:
the same ray lengths, bit for bit, as sampling every ray to its end (the old code, kept
below as the reference), on random rooms, from free points, points inside obstacles and
points off the grid, for several chunk sizes and sample counts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nomad_pymunk.control import routewidth
from nomad_pymunk.control.route import RouteMap


def old_ray_lengths(clearance_at, points, u, r, step):  # noqa: ANN001, ANN201
    """The tree before, verbatim."""
    q = points[:, None, None, :] + r[None, None, :, None] * u[None, :, None, :]
    d = clearance_at(q.reshape(-1, 2)).reshape(len(points), len(u), len(r))
    hit = d <= 0.0
    first = np.where(hit.any(axis=2), hit.argmax(axis=2), -1)
    k = np.clip(first, 1, len(r) - 1)
    d0 = np.take_along_axis(d, (k - 1)[..., None], axis=2)[..., 0]
    d1 = np.take_along_axis(d, k[..., None], axis=2)[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(d0 > d1, d0 / np.where(d0 > d1, d0 - d1, 1.0), 1.0)
    ray = np.where(first > 0, r[k - 1] + frac * step, np.inf)
    return np.where(first == 0, 0.0, ray)


def _map(seed: int) -> RouteMap:
    rng = np.random.default_rng(seed)
    polys = []
    for _ in range(12):
        (x, y), (w, h) = rng.uniform(0.0, 8.0, 2), rng.uniform(0.05, 1.5, 2)
        polys.append([(x, y), (x + w, y), (x + w, y + h), (x, y + h)])
    return RouteMap(polys, ((-0.5, -0.5), (9.5, 9.5)), 0.225, 0.1, 0.05)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("chunk", [1, 3, 8, 100])
@pytest.mark.parametrize("threshold", [0.0, 1.0, 2.0])
def test_chunked_rays_are_the_old_ones(seed: int, chunk: int, threshold: float,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    m = _map(seed)
    rng = np.random.default_rng(seed)
    pts = np.vstack([rng.uniform(-1.0, 10.0, (60, 2)), [[-3.0, 4.0], [4.0, 12.0]]])
    n = 36
    th = np.arange(2 * n) * (math.pi / n)
    u = np.column_stack([np.cos(th), np.sin(th)])
    step = 0.5 * m.resolution
    r = np.arange(0.0, threshold + step, step)
    monkeypatch.setattr(routewidth, "RAY_CHUNK", chunk)
    new = routewidth.ray_lengths(m.clearance_at, pts, u, r, step)
    old = old_ray_lengths(m.clearance_at, pts, u, r, step)
    assert new.tobytes() == old.tobytes()
    if threshold > 0.0:  # every kind of ray was there: inside, met a surface, met none
        assert (old == 0.0).any() and np.isfinite(old[old > 0.0]).any() and np.isinf(old).any()
