"""The geometry of one plan, in its start-goal frame (origin at the start, x axis toward
the goal, m): the frame itself (:func:`to_local`), the obstacles as single-linkage clusters
of echoes (:func:`cluster_labels`) and the via points that pass a cluster above or below
(:func:`via_points`: the taut string over the safety region, from convex hulls).

Everything here serves to place the knots of a candidate spline, hence the name.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from . import jit


def to_local(pts: np.ndarray, origin: tuple[float, float], theta: float) -> np.ndarray:
    """Odometry-frame points (n, 2), m -> the start-goal frame of a plan whose origin is
    ``origin`` (odometry frame, m) and x axis at ``theta`` (rad), m."""
    c, s = math.cos(theta), math.sin(theta)
    d = pts - np.asarray(origin, dtype=float)
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


def upper_hull(pts: np.ndarray) -> np.ndarray:
    """Vertices of the upper convex hull of (n, 2) points, by increasing x (monotone chain;
    of points with equal x only the highest is kept)."""
    if len(pts) == 0:
        return pts.reshape(0, 2)
    order = np.lexsort((-pts[:, 1], pts[:, 0]))
    s = pts[order]
    compiled = jit.kernels()
    if compiled is not None:  # the same chain compiled (numba): the same vertices
        return compiled.upper_chain(np.ascontiguousarray(s[:, 0]), np.ascontiguousarray(s[:, 1]))
    hx: list[float] = []  # the chain's vertices, x and y apart (a faster loop, same floats)
    hy: list[float] = []
    last_x = None
    for px, py in zip(s[:, 0].tolist(), s[:, 1].tolist(), strict=True):
        if px == last_x:
            continue
        last_x = px
        while len(hx) >= 2:
            ax, ay, bx, by = hx[-2], hy[-2], hx[-1], hy[-1]
            if (bx - ax) * (py - ay) - (by - ay) * (px - ax) >= 0.0:  # b not above a->p
                hx.pop()
                hy.pop()
            else:
                break
        hx.append(px)
        hy.append(py)
    return np.column_stack([hx, hy])


def simplify_chain(chain: np.ndarray, tol: float) -> np.ndarray:
    """Drop interior vertices of a polyline (n, 2) that lie within ``tol`` (m) of the chord
    of their neighbours, nearest first, until none does (the end points stay)."""
    pts = [tuple(p) for p in chain.tolist()]
    while len(pts) > 2:
        best, k = tol, -1
        for i in range(1, len(pts) - 1):
            (ax, ay), (bx, by), (cx, cy) = pts[i - 1], pts[i], pts[i + 1]
            den = math.hypot(cx - ax, cy - ay)
            if den <= 0.0:
                continue
            dist = abs((cx - ax) * (by - ay) - (cy - ay) * (bx - ax)) / den
            if dist < best:
                best, k = dist, i
        if k < 0:
            break
        del pts[k]
    return np.array(pts).reshape(-1, 2)


@functools.lru_cache(maxsize=8)
def _ring(n_arc: int, c_s: float) -> np.ndarray:
    """The ``n_arc`` offsets (m) that dilate a hull vertex by a half circle of radius
    ``c_s`` above it, from angle 0 to pi, (n_arc, 2); shared (read-only)."""
    ang = np.linspace(0.0, math.pi, n_arc)
    ring = np.column_stack([np.cos(ang), np.sin(ang)]) * c_s
    ring.setflags(write=False)
    return ring


def via_points(cluster: np.ndarray, length: float, c_s: float, side: str,
               n_arc: int = 9, x_min: float = 0.1, simplify: float = 0.04) -> np.ndarray:
    """Via points (k, 2), m, in the start-goal frame for passing a cluster of echoes (n, 2;
    start-goal frame, m) on ``side`` ("above" or "below"): the interior vertices of the
    upper ("above") or lower ("below") convex hull of the start (0, 0), the goal
    (``length``, 0) and the echoes dilated by ``c_s`` (m; sampled with ``n_arc`` directions
    over a half circle), i.e. the taut string over the safety region of section 3.
    Vertices with x outside (x_min, length - x_min) are dropped, and so are vertices within
    ``simplify`` m of the chord of their neighbours (:func:`simplify_chain`): sampled arc
    points ``pi c_s / (n_arc - 1)`` apart beside the apex change the taut string little
    but, as knots, force the spline through a bend of radius C_s that costs about
    ``length of arc / C_s^2`` whatever the side, so that the cost would measure the arc
    sampling rather than how far the path must deviate.
    """
    sign = 1.0 if side == "above" else -1.0
    compiled = jit.kernels()
    if compiled is not None:  # the same hulls and chain compiled (numba): the same points
        return compiled.via_points(np.ascontiguousarray(cluster, dtype=float), sign,
                                   _ring(n_arc, c_s), length, x_min, simplify)
    c = cluster * np.array([1.0, sign])
    core = upper_hull(c)
    ring = _ring(n_arc, c_s)
    dil = (core[:, None, :] + ring[None, :, :]).reshape(-1, 2)
    dil = dil[(dil[:, 0] > x_min) & (dil[:, 0] < length - x_min)]
    allp = np.vstack([[[0.0, 0.0], [length, 0.0]], dil])
    hull = upper_hull(allp)
    if simplify > 0.0:
        hull = simplify_chain(hull, simplify)
    inner = hull[1:-1]
    return inner * np.array([1.0, sign])



def component_labels(n: int, pairs: np.ndarray) -> np.ndarray:
    """Connected components of the graph on n nodes with edges ``pairs`` (k, 2): labels (n,)
    numbered by each component's lowest node, as scipy's ``connected_components`` numbers
    them. Min-label hooking with pointer jumping, vectorised: hand-written because it is on
    the planner's hot path (every plan) and a cluttered map has thousands of edges, for
    which building scipy's sparse matrix costs more than the rounds here;
    tests/test_planner.py checks the labels against scipy's."""
    lab = np.arange(n)
    if len(pairs) == 0:
        return lab
    compiled = jit.kernels()
    if compiled is not None:  # union-find compiled (numba): the same labels
        return compiled.components(n, np.ascontiguousarray(pairs, dtype=np.int64))
    a, b = pairs[:, 0], pairs[:, 1]
    while True:
        la, lb = lab[a], lab[b]
        lo = np.minimum(la, lb)
        new = lab.copy()
        np.minimum.at(new, la, lo)  # hook each root to the lowest label it touches
        np.minimum.at(new, lb, lo)
        while True:  # jump pointers until every node points at a root
            nxt = new[new]
            if (nxt == new).all():
                break
            new = nxt
        if (new == lab).all():
            break
        lab = new
    # renumber the roots (each component's lowest node, its own label) 0, 1, ... in order:
    # np.unique(lab, return_inverse=True)[1], without its sort
    return (np.cumsum(lab == np.arange(n)) - 1)[lab]


def cluster_labels(pts: np.ndarray, link: float) -> tuple[np.ndarray, Any]:
    """Single-linkage clusters of (n, 2) points with link distance ``link`` (m): labels (n,)
    and the KD tree of the points."""
    from scipy.spatial import cKDTree

    tree = cKDTree(pts)
    pairs = tree.query_pairs(link, output_type="ndarray")
    return component_labels(len(pts), pairs), tree

