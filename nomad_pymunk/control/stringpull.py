"""Simplification of a grid path into few waypoints (step 5 of :mod:`.route`'s docstring).

Greedy farthest shortcuts that cost no more than the grid path they replace (galloping,
then bisecting), then refinement passes that move each waypoint along the grid path, or
drop it, to lower the total cost of its two legs. The costs and the exact leg check are
the caller's (:class:`~nomad_pymunk.control.route.RouteMap`); this is the search alone.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: Cost (m) of the legs pts[i[k]] -> pts[j[k]], for index arrays i, j of the same length.
LegCosts = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: Whether the straight leg pts[i] -> pts[j] passes the exact clearance check.
LegClear = Callable[[int, int], bool]


def string_pull(pts: np.ndarray, leg_costs: LegCosts, leg_clear: LegClear) -> list[np.ndarray]:
    """The kept points of the grid path ``pts`` (N x 2, m), first and last included.

    ``leg_costs`` gives clearance-weighted leg lengths (inf where a leg leaves the free
    cells); ``leg_clear(i, j)`` the exact check of a leg (adjacent nodes always pass)."""
    n = len(pts)
    if n <= 2:
        return list(pts)

    def costs(i: int | np.ndarray | list[int], j: int | np.ndarray | list[int]) -> np.ndarray:
        ii, jj = np.broadcast_arrays(np.atleast_1d(i), np.atleast_1d(j))
        return leg_costs(ii, jj)

    # Python floats: a path through a cell outside the free ones has an inf leg, and inf -
    # inf is nan (no shortcut across it) without numpy's RuntimeWarning; the same IEEE values
    cum: list[float] = np.r_[0.0, np.cumsum(costs(np.arange(n - 1), np.arange(1, n)))].tolist()

    def shortcut(i: int, j: int) -> bool:
        c = float(costs(i, j)[0])
        return c <= (cum[j] - cum[i]) * (1.0 + 1e-9) + 1e-12 and leg_clear(i, j)

    idx = [0]
    i = 0
    while i < n - 1:
        good, bad, k = i + 1, n, 2
        while i + k < n:  # gallop, then bisect between the last good and the first bad
            if not shortcut(i, i + k):
                bad = i + k
                break
            good, k = i + k, 2 * k
        if bad == n and good < n - 1 and shortcut(i, n - 1):
            good = n - 1
        while bad - good > 1:
            mid = (good + bad) // 2
            if shortcut(i, mid):
                good = mid
            else:
                bad = mid
        idx.append(good)
        i = good
    for _ in range(4):  # refinement passes
        changed = False
        k = 1
        while k < len(idx) - 1:
            a, m, b = idx[k - 1], idx[k], idx[k + 1]
            here = float(costs([a, m], [m, b]).sum())
            if float(costs(a, b)[0]) <= here and leg_clear(a, b):
                del idx[k]
                changed = True
                continue
            # grid nodes between the neighbours: every stride-th, then every one around
            # the best of those; best total first, exact-checked
            stride = max(1, (b - a) // 24)
            c = np.arange(a + 1, b, stride)
            tot = costs(np.full(len(c), a), c) + costs(c, np.full(len(c), b))
            if stride > 1:
                best = int(c[np.argmin(tot)])
                c = np.arange(max(a + 1, best - stride + 1), min(b, best + stride))
                tot = costs(np.full(len(c), a), c) + costs(c, np.full(len(c), b))
            for o in np.argsort(tot, kind="stable")[:8]:
                if not tot[o] < here - 1e-9:
                    break
                if leg_clear(a, int(c[o])) and leg_clear(int(c[o]), b):
                    idx[k] = int(c[o])
                    changed = True
                    break
            k += 1
        if not changed:
            break
    return [pts[k] for k in idx]
