"""The sonar likelihood's per-update arithmetic in a few compiled passes: the same floats.

:class:`~nomad_pymunk.localization.SonarLikelihood` runs these when the simulator's
localiser hands them in as its ``passes`` (with its kernels, when numba, the optional
``fast`` extra, is installed; the localisation package imports neither), instead of the
dozens of numpy calls on arrays of 16 to 16 000 elements whose per-call cost was most of
an update outside the gather (:func:`end_clearance`: the unexpected-obstacle gate's end
points; :func:`end_cells`: the readings' robot-frame end points in cells;
:func:`particle_cells`: the cloud in raster cells; :func:`square_scale`,
:func:`scale_shift` and :func:`tempered_row_sum`: the mixture around numpy's own ``exp``
and ``log``, which stay numpy's, as numba's are the C library's and may differ in the
last bit). Without numba these functions run as plain Python (how the tests check them
where numba is absent).

The same floats by construction: every ``+ - * /`` of the numpy code in its order
(numba does not contract to fused multiply-adds without ``fastmath``), float32 where the
numpy code rounds to float32, truncation to int32 as ``astype`` truncates, and numpy's
pairwise summation order for the sum over the beams (:func:`..localization.likelihood.row_sum`).
tests/test_mcl_passes.py compares each with the numpy code, bit for bit.

Frames and units as in :mod:`..localization.likelihood`: world frame, m; raster cells of the padded
field (cell ``i`` spans ``[i, i + 1)``).
"""

from __future__ import annotations

import math

import numpy as np

try:  # the optional 'fast' extra; without it these functions run as plain Python
    import numba

    _jit = numba.njit(cache=True, nogil=True)
except ImportError:  # pragma: no cover - CI has no numba
    def _jit(f):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN202
        return f


@_jit
def end_clearance(flat: np.ndarray, pw: int, x0: float, y0: float, inv: float, hi_x: float,
                  hi_y: float, px: float, py: float, c: float, s: float, mx: np.ndarray,
                  my: np.ndarray, z: np.ndarray, ux: np.ndarray, uy: np.ndarray,
                  ox: np.ndarray, oy: np.ndarray, wx: np.ndarray, wy: np.ndarray,
                  clear: np.ndarray) -> None:
    """:meth:`..localization.likelihood.SonarLikelihood._cone_ends` at the pose (``px, py`` m;
    heading cosine and sine ``c, s``) for beams with robot-frame mounts ``mx, my`` (M,) and cone
    directions ``ux, uy`` (M, K), then the least field distance over each beam's K end points at its
    range ``z`` (M,), as ``field.lookup(ox + z u).min(axis=1)`` reads it (``flat``: the padded
    float32 field, row length ``pw``; world origin ``x0, y0`` m, ``inv`` cells per m, cells clipped
    to ``[0, hi]``). Writes the world mounts ``ox, oy`` (M,), directions ``wx, wy`` (M, K) and the
    clearances ``clear`` (M,), m."""
    m, k = ux.shape
    for a in range(m):
        oxa = (px + c * mx[a]) - s * my[a]
        oya = (py + s * mx[a]) + c * my[a]
        ox[a], oy[a] = oxa, oya
        best = np.inf
        for b in range(k):
            dx = c * ux[a, b] - s * uy[a, b]
            dy = s * ux[a, b] + c * uy[a, b]
            wx[a, b], wy[a, b] = dx, dy
            gx = (oxa + z[a] * dx - x0) * inv + 1.0
            gy = (oya + z[a] * dy - y0) * inv + 1.0
            gx = min(max(gx, 0.0), hi_x)
            gy = min(max(gy, 0.0), hi_y)
            d = np.float64(flat[np.int32(gy) * pw + np.int32(gx)])
            if d < best:
                best = d
        clear[a] = best


@_jit
def end_cells(mount: np.ndarray, ux: np.ndarray, uy: np.ndarray, beams: np.ndarray,
              z: np.ndarray, inv: float, ex: np.ndarray, ey: np.ndarray) -> float:
    """The robot-frame end points of the readings ``z`` (M,; m) of ``beams`` in cells,
    ``(mount[b] + z u[b, k]) * inv`` for the ring's mounts ``mount`` (n, 2; m) and cone
    directions ``ux, uy`` (n, K), as :meth:`..localization.likelihood.SonarLikelihood.
    beams_log_likelihood` computes them (K, M), rounded to float32 into ``ex, ey``;
    returns the farthest end point's distance (cells, float64; numpy's ``max``: a nan
    wins)."""
    reach = -np.inf
    for m in range(beams.size):
        b = beams[m]
        for a in range(ux.shape[1]):
            vx = (mount[b, 0] + z[m] * ux[b, a]) * inv
            vy = (mount[b, 1] + z[m] * uy[b, a]) * inv
            ex[a, m], ey[a, m] = np.float32(vx), np.float32(vy)
            r = math.sqrt(vx * vx + vy * vy)
            if r > reach or r != r:
                if reach == reach:
                    reach = r
    return reach


@_jit
def particle_cells(x: np.ndarray, y: np.ndarray, cos_th: np.ndarray, sin_th: np.ndarray,
                   x0: float, y0: float, inv: float, px: np.ndarray, py: np.ndarray,
                   c: np.ndarray, s: np.ndarray) -> tuple[float, float, float, float]:
    """The particles' positions ``x, y`` (N,; m) in padded raster cells, as
    :meth:`..localization.likelihood.LikelihoodField.to_cells` computes them, rounded to float32
    into ``px, py``, and their heading cosines and sines rounded to float32 into ``c, s``; returns
    the float64 cells' least and greatest x, then y (the bounds check of
    :meth:`..localization.likelihood.SonarLikelihood.log_likelihood`)."""
    lo_x = lo_y = np.inf
    hi_x = hi_y = -np.inf
    for q in range(x.size):
        gx = (x[q] - x0) * inv + 1.0
        gy = (y[q] - y0) * inv + 1.0
        lo_x, hi_x = min(lo_x, gx), max(hi_x, gx)
        lo_y, hi_y = min(lo_y, gy), max(hi_y, gy)
        px[q], py[q] = np.float32(gx), np.float32(gy)
        c[q], s[q] = np.float32(cos_th[q]), np.float32(sin_th[q])
    return lo_x, hi_x, lo_y, hi_y


@_jit
def square_scale(dmin: np.ndarray, coef: np.ndarray, out: np.ndarray) -> None:
    """``out = float64(dmin) ** 2 * coef`` per beam row (``dmin`` (M, N) float32 m,
    ``coef`` (M,)): the exponent of the hit term, as ``b[...] = dmin; b *= b; b *= coef``
    computes it."""
    m, n = dmin.shape
    for a in range(m):
        f = coef[a]
        for q in range(n):
            v = np.float64(dmin[a, q])
            out[a, q] = (v * v) * f


@_jit
def scale_shift(b: np.ndarray, amp: np.ndarray, floor: float) -> None:
    """``b = b * amp + floor`` in place per beam row (two roundings, as ``b *= amp;
    b += floor``): the mixture density from the hit term's Gaussian factor."""
    m, n = b.shape
    for a in range(m):
        f = amp[a]
        for q in range(n):
            b[a, q] = b[a, q] * f + floor


@_jit
def tempered_row_sum(rows: np.ndarray, temper: float, out: np.ndarray) -> None:
    """``temper * row_sum(rows)`` (:func:`..localization.likelihood.row_sum`: numpy's pairwise order
    for a contiguous run of M <= 128 doubles, the sum over the rows of ``rows`` (M, N)) into ``out``
    (N,)."""
    m, n = rows.shape
    for q in range(n):
        if m < 8:
            res = rows[0, q] + 0.0
            for i in range(1, m):
                res += rows[i, q]
        else:
            r0, r1, r2, r3 = rows[0, q], rows[1, q], rows[2, q], rows[3, q]
            r4, r5, r6, r7 = rows[4, q], rows[5, q], rows[6, q], rows[7, q]
            i = 8
            while i < m - m % 8:
                r0 += rows[i, q]
                r1 += rows[i + 1, q]
                r2 += rows[i + 2, q]
                r3 += rows[i + 3, q]
                r4 += rows[i + 4, q]
                r5 += rows[i + 5, q]
                r6 += rows[i + 6, q]
                r7 += rows[i + 7, q]
                i += 8
            res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
            for rest in range(i, m):
                res += rows[rest, q]
        out[q] = temper * (0.0 + res)
