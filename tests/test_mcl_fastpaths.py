"""The MCL update's faster paths against the code they replace, bit for bit: the motion
model's heading wrap (np.remainder skipped where it changes nothing) and its compiled
move (:func:`nomad_pymunk.control.kernels.motion`, where numba is installed), and the
likelihood's sum over the beams (:func:`.likelihood.row_sum`, numpy's pairwise order row
by row). The old code is kept below verbatim as the reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nomad_pymunk.localization import MotionNoise
from nomad_pymunk.localization.likelihood import row_sum
from nomad_pymunk.localization.motion import sample_motion


def old_sample_motion(particles: np.ndarray, increment: tuple[float, float, float],
                  noise: MotionNoise, rng: np.random.Generator,
                  work: np.ndarray | None = None,
                  trig: tuple[np.ndarray, np.ndarray] | None = None,
                  systematic: np.ndarray | None = None) -> None:
    """The tree before: sample_motion verbatim."""
    dx, dy, dth = increment
    ds = math.hypot(dx, dy)
    moving = ds > 0.0 or dth != 0.0
    n = particles.shape[0]
    th = particles[:, 2]
    if not moving:
        return
    if work is None or work.shape != (6, n):
        work = np.empty((6, n))
    px, py, qx, qy, c, s = work
    if noise != _ZERO:
        # the systematic terms as white noise, unless each particle carries its own
        e2, b2 = ((noise.scale_error * ds) ** 2, (noise.heading_bias * ds) ** 2
                  ) if systematic is None else (0.0, 0.0)
        var_t = noise.sigma_distance**2 * ds + e2 + noise.floor_xy**2
        var_r = (noise.sigma_heading**2 * abs(dth) + noise.sigma_heading_per_m**2 * ds
                 + b2 + noise.floor_theta**2)
        g = rng.standard_normal((2, n))
        t, r = g
        t *= math.sqrt(var_t)
        r *= math.sqrt(var_r)
        if systematic is not None:  # t += e_i ds, r += b_i ds (qx, qy: scratch here)
            np.multiply(systematic[0], ds, out=qx)
            t += qx
            np.multiply(systematic[1], ds, out=qy)
            r += qy
        ux, uy = (dx / ds, dy / ds) if ds > 0.0 else (1.0, 0.0)
        np.multiply(t, ux, out=px)  # dx + t ux
        px += dx
        np.multiply(t, uy, out=py)  # dy + t uy
        py += dy
        np.multiply(r, 0.5, out=c)  # the chord turns by r / 2: (ch, sh) in (c, s)
        np.sin(c, out=s)
        np.cos(c, out=c)
        np.multiply(c, px, out=qx)  # ch px - sh py
        np.multiply(s, py, out=t)
        qx -= t
        np.multiply(s, px, out=qy)  # sh px + ch py
        np.multiply(c, py, out=t)
        qy += t
    else:
        qx.fill(dx)
        qy.fill(dy)
        r = None
    if trig is not None:
        c, s = trig
    else:
        np.cos(th, out=c)
        np.sin(th, out=s)
    np.multiply(c, qx, out=px)  # x += c qx - s qy
    np.multiply(s, qy, out=py)
    px -= py
    particles[:, 0] += px
    np.multiply(s, qx, out=px)  # y += s qx + c qy
    np.multiply(c, qy, out=py)
    px += py
    particles[:, 1] += px
    np.add(th, dth, out=px)  # wrap(th + dth + r), as wrap() computes it
    if r is not None:
        px += r
    px += math.pi
    np.remainder(px, 2.0 * math.pi, out=px)
    np.subtract(px, math.pi, out=th)

_ZERO = MotionNoise.zero()


def _case(seed: int, near_pi: bool) -> tuple[np.ndarray, tuple[float, float, float],
                                             np.ndarray]:
    rng = np.random.default_rng(seed)
    n = 1000
    p = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-5, 5, n),
                         rng.uniform(math.pi - 0.02, math.pi - 1e-9, n) * rng.choice([-1, 1], n)
                         if near_pi else rng.uniform(-3.0, 3.0, n)])
    inc = (float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.01, 0.01)),
           float(rng.uniform(-0.1, 0.1)))
    return p, inc, rng.standard_normal((2, n)) * np.array([[0.01], [math.radians(0.5)]])


def _kernels():  # noqa: ANN202 (the kernels module, or None without numba)
    try:
        from nomad_pymunk.control import kernels
    except ImportError:
        return None
    return kernels


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("near_pi", [False, True])
@pytest.mark.parametrize("systematic", [False, True])
@pytest.mark.parametrize("with_trig", [False, True])
@pytest.mark.parametrize("compiled", [False, True])
def test_sample_motion_is_the_old_code(seed: int, near_pi: bool, systematic: bool,
                                       with_trig: bool, compiled: bool) -> None:
    k = _kernels() if compiled else None
    if compiled and k is None:
        pytest.skip("numba not installed")
    p, inc, sys_ = _case(seed, near_pi)
    noise = MotionNoise(0.015, math.radians(1.5), math.radians(0.75), 0.03, math.radians(3.0))
    trig = (np.cos(p[:, 2]), np.sin(p[:, 2])) if with_trig else None
    old, new = p.copy(), p.copy()
    old_sample_motion(old, inc, noise, np.random.default_rng(seed), None, trig,
                      sys_ if systematic else None)
    out = (np.full(len(p), np.nan), np.full(len(p), np.nan))
    wrote = sample_motion(new, inc, noise, np.random.default_rng(seed), None, trig,
                          sys_ if systematic else None, k, out)
    assert new.tobytes() == old.tobytes()
    assert wrote == compiled
    if compiled:  # the moved headings' cos and sin, as numpy's
        assert out[0].tobytes() == np.cos(old[:, 2]).tobytes()
        assert out[1].tobytes() == np.sin(old[:, 2]).tobytes()
    if near_pi:  # the wrap was exercised: headings crossed pi
        assert (np.abs(old[:, 2]) < 3.0).any() or (np.sign(old[:, 2]) != np.sign(p[:, 2])).any()


def test_the_wrap_skips_only_where_it_changes_nothing() -> None:
    """-0.0, 0, just below 2 pi, 2 pi, beyond and nan: the skipped remainder's headings."""
    heads = np.array([-math.pi, -math.pi + 1e-300, 0.0, -0.0, math.pi - 1e-15, math.pi,
                      3.5, -3.5, 10.0, np.nan])
    for th in ([0.0] * 10, heads):
        p = np.zeros((len(heads), 3))
        p[:, 2] = th
        old, new = p.copy(), p.copy()
        with np.errstate(invalid="ignore"):
            old_sample_motion(old, (0.0, 0.0, 0.0 + 1e-12), _ZERO, np.random.default_rng(0))
            sample_motion(new, (0.0, 0.0, 0.0 + 1e-12), _ZERO, np.random.default_rng(0))
        assert new.tobytes() == old.tobytes()


@pytest.mark.parametrize("m", [*range(1, 41), 128, 129, 200])
def test_row_sum_is_numpys_sum(m: int) -> None:
    rng = np.random.default_rng(m)
    for _ in range(5):
        rows = rng.standard_normal((m, 1000)) * 10.0 ** rng.uniform(-6, 6, (m, 1))
        rows[:, :3] = -0.0  # signed zeros: the identity's 0.0 + (-0.0)
        ref = np.ascontiguousarray(rows.T).sum(axis=1)
        assert row_sum(rows).tobytes() == ref.tobytes()
