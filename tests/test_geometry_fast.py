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


def test_ear_clip_matches_the_plain_loop_on_a_floor_plan_and_lattice_polygons():
    """The memo of corners that are no ear (kept while their reason holds) changes nothing:
    the warehouse map's concave walls (hundreds of vertices, many collinear on the pixel
    lattice) and random lattice staircases, where vertices lie on triangle edges."""
    from nomad_pymunk import worldfile

    spec = worldfile.load(worldfile.resolve_world("warehouse"))
    walls = [ob.polygon for ob in spec.obstacle if ob.polygon is not None
             and not geometry.is_convex(ob.polygon)]
    walls = sorted(walls, key=len)[-6:]  # the largest few: the plain loop is slow
    rng = np.random.default_rng(5)
    for _ in range(4):  # a monotone staircase closed by a straight edge, on a 0.5 lattice
        steps = rng.integers(1, 4, size=(30, 2)) * 0.5
        xy = np.cumsum(steps, axis=0)
        stair = [(0.0, 0.0)]
        for x, y in xy:
            stair += [(float(x), stair[-1][1]), (float(x), float(y))]
        walls.append(stair + [(0.0, stair[-1][1])])
    for poly in walls:
        ring = geometry.ccw(poly)
        assert geometry.ear_clip(ring) == _plain_ear_clip(ring)


def test_ear_clip_retests_a_corner_once_the_vertex_inside_it_is_clipped():
    """Spiky star polygons, where a vertex inside one corner's triangle is itself clipped
    later (seed 74 of these is such a case: a memo that never re-tested that corner would
    give other triangles there)."""
    for seed in range(100):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(6, 40))
        ang = np.sort(rng.uniform(0.0, 2.0 * math.pi, n))
        rad = rng.uniform(0.1, 2.0, n) ** 2
        poly = [(float(r * math.cos(a)), float(r * math.sin(a)))
                for a, r in zip(ang, rad, strict=True)]
        assert geometry.ear_clip(poly) == _plain_ear_clip(poly), seed
