"""The controller's faster routines against the plain ones they replace: the same floats.

Path.points (vectorised) against Path.point at each parameter; upper_hull (two float lists)
against the tuple-stack loop; forward_gap (cone geometry cached per ring) against the
per-beam loop; ring_avoidance over floats and over numpy scalars."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nomad_pymunk.control.avoidance import forward_gap, ring_avoidance
from nomad_pymunk.control.spline import natural_spline, spline_path
from nomad_pymunk.control.tracking import Path
from nomad_pymunk.control.viapoints import upper_hull
from nomad_pymunk.geometry import wrap_angle


def _reference_hull(pts: np.ndarray) -> np.ndarray:
    order = np.lexsort((-pts[:, 1], pts[:, 0]))
    hull: list[tuple[float, float]] = []
    last_x = None
    for px, py in pts[order].tolist():
        if px == last_x:
            continue
        last_x = px
        while len(hull) >= 2:
            (ax, ay), (bx, by) = hull[-2], hull[-1]
            if (bx - ax) * (py - ay) - (by - ay) * (px - ax) >= 0.0:
                hull.pop()
            else:
                break
        hull.append((px, py))
    return np.array(hull)


def _reference_gap(ranges, bearings, turret_radius, max_range, fov, half_width) -> float:
    half = 0.5 * fov
    best = math.inf
    for r, b in zip(ranges, bearings, strict=True):
        if r >= max_range - 1e-6:
            continue
        bw = wrap_angle(b)
        bs = min(max(0.0, bw - half), bw + half)
        c = math.cos(bs)
        if c <= 0.0:
            continue
        d = r + turret_radius
        if d * abs(math.sin(bs)) < half_width:
            best = min(best, d * c)
    return best


@pytest.mark.parametrize("seed", range(5))
def test_path_points_are_point(seed: int) -> None:
    rng = np.random.default_rng(seed)
    xs = np.concatenate([[0.0], np.sort(rng.uniform(0.2, 5.8, 4)), [6.0]])
    ys = np.concatenate([[0.0], rng.normal(0.0, 0.8, 4), [0.0]])
    path = spline_path(natural_spline(xs, ys), (rng.normal(), rng.normal()),
                       float(rng.uniform(-math.pi, math.pi)), 6.0)
    for p in (path, Path.straight((0.3, -1.0), (4.0, 2.5))):
        ss = np.concatenate([np.linspace(0.0, p.length, 57), rng.uniform(-1.0, p.length + 1, 40),
                             p.breaks])
        ref = np.array([p.point(float(s)) for s in ss])
        assert p.points(ss).tobytes() == ref.tobytes()
        assert p.sample(40, 0.4).tobytes() == np.array(
            [p.point(float(s)) for s in np.linspace(0.4, p.length, 40)]).tobytes()


@pytest.mark.parametrize("seed", range(8))
def test_upper_hull_is_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.normal(0.0, 1.0, (60, 2))
    pts[::7, 0] = pts[1::7, 0][: len(pts[::7])]  # equal abscissae
    pts[::11] = np.round(pts[::11], 1)  # collinear runs
    assert upper_hull(pts).tobytes() == _reference_hull(pts).tobytes()


@pytest.mark.parametrize("seed", range(6))
def test_ring_laws_on_floats_and_arrays(seed: int) -> None:
    rng = np.random.default_rng(seed)
    bearings = np.radians(np.arange(16) * 22.5) + (0.0 if seed % 2 else 0.01)
    fov = math.radians(22.5)
    for _ in range(50):
        ranges = np.minimum(rng.uniform(0.1, 7.0, 16), 6.5)
        ref = _reference_gap(ranges, bearings, 0.2, 6.5, fov, 0.35)
        assert forward_gap(ranges, bearings, 0.2, 6.5, fov, 0.35) == ref
        assert forward_gap(ranges.tolist(), bearings.tolist(), 0.2, 6.5, fov, 0.35) == ref
        phi = float(rng.uniform(-math.pi, math.pi))
        a = ring_avoidance(ranges, bearings, phi, 0.2, 6.5, 1.0, 0.05, 0.9, 0.26)
        b = ring_avoidance(ranges.tolist(), bearings.tolist(), phi, 0.2, 6.5, 1.0, 0.05, 0.9,
                           0.26)
        assert (a.omega, a.w, a.d) == (b.omega, b.w, b.d)
        assert a.phi_tilde == b.phi_tilde or (math.isnan(a.phi_tilde)
                                              and math.isnan(b.phi_tilde))
