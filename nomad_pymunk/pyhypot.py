"""Python's ``math.hypot`` bit for bit, as plain floats that numba can compile.

CPython's ``math.hypot`` is not the C library's ``hypot`` (numpy's ``np.hypot``, numba's
``math.hypot``): it is CPython's ``vector_norm``, and the two differ in the last bit now
and then. The compiled sonar (:mod:`.sim.raycast`) and the controller's kernels
(:mod:`.control.kernels`) stand in for code that calls ``math.hypot``, so they call
:func:`py_hypot`. With numba (the ``fast`` extra) it is compiled; without, it is plain
Python. tests/test_raycast.py checks it against ``math.hypot``. This module imports neither
pymunk nor pygame (control/ may use it).
"""

from __future__ import annotations

import math

try:  # the optional 'fast' extra; without it these functions run as plain Python
    import numba

    _jit = numba.njit(cache=True, nogil=True)
    _inl = numba.njit(cache=True, nogil=True, inline="always")
except ImportError:  # pragma: no cover - CI has no numba
    def _jit(f):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN202
        return f

    _inl = _jit

#: C's DBL_MIN, the least normal double.
DBL_MIN = 2.2250738585072014e-308


@_inl
def _two_product_error(x: float, y: float, z: float) -> float:
    """x * y - z exactly, for z = fl(x * y): Dekker's splitting (the same exact error as
    the fused multiply-add CPython takes it with)."""
    t = x * 134217729.0  # 2**27 + 1
    xh = t - (t - x)
    xl = x - xh
    t = y * 134217729.0
    yh = t - (t - y)
    yl = y - yh
    return xl * yl - (((z - xh * yh) - xl * yh) - xh * yl)


@_jit
def py_hypot(x: float, y: float) -> float:
    """Python's ``math.hypot(x, y)`` bit for bit (CPython's ``vector_norm``: scaled squares
    as exact double-length products, a compensated sum, one differential correction),
    which is not the C library's ``hypot`` (numpy's, numba's ``math.hypot``)."""
    ax, ay = abs(x), abs(y)
    mx = 0.0
    if ax > mx:
        mx = ax
    if ay > mx:
        mx = ay
    if math.isinf(mx):
        return mx
    if math.isnan(ax) or math.isnan(ay):
        return math.nan
    if mx == 0.0:
        return mx
    e = math.frexp(mx)[1]
    if e < -1023:  # subnormal: normalise first, as CPython does
        return DBL_MIN * py_hypot(x / DBL_MIN, y / DBL_MIN)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (ax * scale, ay * scale):
        hi = v * v
        total = csum + hi
        frac1 += _two_product_error(v, v, hi)
        frac2 += (csum - total) + hi
        csum = total
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi = -h * h
    total = csum + hi
    frac1 += _two_product_error(-h, h, hi)
    frac2 += (csum - total) + hi
    csum = total
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return h / scale
