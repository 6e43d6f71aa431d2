"""Action fusion: the smooth step s(d) and the fused law eq. (4); the switching baseline.

d is the distance from the robot centre to the nearest echo, m; d_OA the activation
distance of eq. (2), m; the steering rates are rad/s.
"""

from __future__ import annotations

import math


def smooth_step(d: float, d_oa: float, k: float) -> float:
    """The paper's smooth step, printed under eq. (4):

    ``s(d) = 0.5 * (tanh(k (d/d_OA + 1)) - tanh(k (d/d_OA - 1)))``.

    Near 1 for d well inside d_OA, 0.5 * tanh(2k) at d = d_OA, 0 for d -> inf (no echo).
    """
    if math.isinf(d):
        return 0.0
    r = d / d_oa
    return 0.5 * (math.tanh(k * (r + 1.0)) - math.tanh(k * (r - 1.0)))  # eq. (4)


def fused(s: float, omega_oa: float, u_pf: float) -> float:
    """Eq. (4): ``phi_dot = s(d) * omega_OA + (1 - s(d)) * u_PF``, rad/s."""
    return s * omega_oa + (1.0 - s) * u_pf  # eq. (4)


def switching(d: float, d_oa: float, omega_oa: float, u_pf: float) -> float:
    """The conventional strategy of section 2.1: pure avoidance while an echo is inside
    d_OA, pure path following outside. Returns phi_dot, rad/s."""
    return omega_oa if d < d_oa else u_pf
