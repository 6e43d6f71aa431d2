"""The vectorised ear test of geometry.ear_clip gives the same triangles as the plain loop
(the pieces are part of every run's bytes)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nomad_pymunk import geometry


def _plain_ear_clip(poly):
    """geometry.ear_clip as first written: every remaining vertex tested in Python."""
    pts = geometry.ccw(poly)
    idx = list(range(len(pts)))
    tris = []
    guard = 0
    while len(idx) > 3 and guard < 10 * len(pts) ** 2:
        guard += 1
        for k in range(len(idx)):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b, c = pts[i0], pts[i1], pts[i2]
            if geometry._orient(a, b, c) <= 0:
                continue
            if any(geometry._inside_triangle(pts[j], a, b, c)
                   for j in idx if j not in (i0, i1, i2)):
                continue
            tris.append([a, b, c])
            idx.pop(k)
            break
        else:
            break
    if len(idx) == 3:
        tris.append([pts[i] for i in idx])
    return tris


@pytest.mark.parametrize("seed", range(12))
def test_ear_clip_matches_the_plain_loop_on_star_polygons(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(8, 120))  # both sides of the vectorised path's threshold
    ang = np.sort(rng.uniform(0.0, 2.0 * math.pi, n))
    rad = rng.uniform(0.3, 2.0, n)
    poly = [(float(r * math.cos(a)), float(r * math.sin(a))) for a, r in zip(ang, rad, strict=True)]
    got = geometry.ear_clip(poly)
    assert got == _plain_ear_clip(poly)
    area = sum(abs(geometry.signed_area(t)) for t in got)
    assert area == pytest.approx(abs(geometry.signed_area(poly)), rel=1e-9)
