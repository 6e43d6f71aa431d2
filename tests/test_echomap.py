"""The echo map's batched insertion (:meth:`EchoMap._add_scan`) against the plain loop
(:meth:`EchoMap._add_each`): the same cells, sums, caches and returned echoes, bit for bit,
on scans whose echoes explain and replace each other and the cells already there."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nomad_pymunk.control.base import Observation
from nomad_pymunk.control.echomap import EchoMap, place_echoes

ARRAYS = ("_w", "_wx", "_wy", "_best", "_sig", "_alive", "_firm", "_cx", "_cy", "_reach",
          "_dr")


def _state(m: EchoMap) -> tuple[object, ...]:
    n = m._n
    return (n, list(m._keys), dict(m._slot), m.replaced,
            *(getattr(m, a)[:n].tobytes() for a in ARRAYS))


def _scans(seed: int, n_scans: int = 120) -> list[tuple[np.ndarray, np.ndarray,
                                                         tuple[float, float], np.ndarray]]:
    """Random scans of a few obstacles from a robot moving through them: echoes near the
    obstacles' surfaces, some sharp (overlap) and some vague (lone beams), so that echoes
    explain and replace each other within a scan and across scans."""
    rng = np.random.default_rng(seed)
    obstacles = rng.uniform(-2.0, 2.0, (4, 2))
    out = []
    for t in range(n_scans):
        robot = (-3.0 + 6.0 * t / n_scans, 0.3 * math.sin(t / 10.0))
        k = int(rng.integers(1, 17))
        ob = obstacles[rng.integers(0, len(obstacles), k)]
        pts = ob + rng.normal(0.0, 0.12, (k, 2))
        r = np.hypot(pts[:, 0] - robot[0], pts[:, 1] - robot[1])
        vague = rng.random(k) < 0.4
        sig = np.where(vague, r * math.tan(math.radians(7.5)),
                       r * math.tan(math.radians(3.75)) * rng.uniform(0.2, 1.0, k))
        out.append((pts, r, robot, sig))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_batched_insertion_is_the_plain_loop(seed: int) -> None:
    a, b = EchoMap(), EchoMap()
    for pts, r, robot, sig in _scans(seed):
        na = a.add(pts, r, robot, sig)
        b._distances(robot)
        nb = b._add_each(pts, r, robot, sig, True)
        assert na.tobytes() == nb.tobytes()
        assert _state(a) == _state(b)
    assert a.replaced > 0  # the scans did exercise replacement
    assert len(a) > 0


def test_a_scan_replaces_its_own_vague_echo() -> None:
    """Order within a scan matters: a vague echo followed by a sharp one in its cone is
    replaced, the other way round the vague one is explained and not mapped."""
    robot = (0.0, 0.0)
    vague = ([2.0, 0.3], 2.0, 0.26)
    sharp = ([2.0, 0.0], 2.0, 0.05)
    for first, second, cells in ((vague, sharp, 1), (sharp, vague, 1)):
        m = EchoMap()
        pts = np.array([first[0], second[0]])
        new = m.add(pts, np.array([first[1], second[1]]), robot,
                    np.array([first[2], second[2]]))
        assert len(m) == cells
        assert np.allclose(m.points(), [sharp[0]])
        assert m.replaced == (1 if first is vague else 0)
        assert len(new) == (2 if first is vague else 1)


def test_batched_insertion_on_a_ring_scan() -> None:
    """Scans placed by :func:`place_echoes` from a moving, turning ring, each carved into the
    map first (cells deleted, then opened again by later echoes)."""
    bearings = np.radians(np.arange(16) * 22.5)
    rng = np.random.default_rng(3)
    a, b = EchoMap(), EchoMap()
    for t in range(200):
        pose = (0.02 * t, 0.0, 0.05 * t)
        ranges = np.minimum(rng.uniform(0.5, 4.5, 16), 4.0)
        obs = Observation(0.1 * t, ranges, bearings, math.radians(22.5), 0.1, 4.0, 0.2,
                          np.ones(16, dtype=bool), pose, (9.0, 0.0), 0.2)
        pts, r, sig = place_echoes(ranges, bearings, pose, 0.2, 4.0, math.radians(22.5),
                                   spread=True)
        if not len(pts):
            continue
        assert a.carve(obs) == b.carve(obs)
        na = a.add(pts, r, pose[:2], sig)
        b._distances(pose[:2])
        nb = b._add_each(pts, r, pose[:2], sig, True)
        assert na.tobytes() == nb.tobytes()
        assert _state(a) == _state(b)


def test_scalar_hypot_is_numpys() -> None:
    """The scalar hypot of the map's hot loop gives numpy's floats (math.hypot does not
    always: it is another algorithm)."""
    rng = np.random.default_rng(7)
    a = rng.normal(0.0, 3.0, 20000)
    b = rng.normal(0.0, 3.0, 20000) * rng.uniform(0.0, 2.0, 20000)
    ours = np.array([EchoMap._hypot(x, y) for x, y in zip(a.tolist(), b.tolist(), strict=True)])
    assert ours.tobytes() == np.hypot(a, b).tobytes()


def test_a_guess_is_replaced_only_from_its_own_place() -> None:
    """A guess (``firm``) 2.06 m away at (2.0, 0.5) with the whole cone's uncertainty
    (0.55 m): a sharp echo at (2.0, 0.0), 0.5 m off, is another point of the surface and
    leaves it (a vague cell's reach, max(0.55, 2.06 tan 15 deg) + 0.2 = 0.75 m, would
    delete it); one 0.15 m off, within the reach's two cells, replaces it."""
    robot = (0.0, 0.0)
    guess = np.array([[2.0, 0.5]])
    r_g = np.hypot(2.0, 0.5)
    for sharp, kept in (([2.0, 0.0], True), ([2.0, 0.35], False)):
        m = EchoMap()
        m.add(guess, np.array([r_g]), robot, np.array([r_g * math.tan(math.radians(15))]),
              np.array([True]))
        m.add(np.array([sharp]), np.array([np.hypot(*sharp)]), robot, np.array([0.05]))
        assert (m.replaced == 0) == kept
        assert len(m) == (2 if kept else 1)
    vague = EchoMap()  # the same echo not flagged a guess: replaced from 0.5 m
    vague.add(guess, np.array([r_g]), robot, np.array([r_g * math.tan(math.radians(15))]))
    vague.add(np.array([[2.0, 0.0]]), np.array([2.0]), robot, np.array([0.05]))
    assert vague.replaced == 1 and len(vague) == 1


@pytest.mark.parametrize("seed", range(3))
def test_batched_insertion_with_guesses_is_the_plain_loop(seed: int) -> None:
    """Scans with guesses among their echoes (inserted firm, later replaced only from
    nearby): the batched insertion and the plain loop still agree bit for bit."""
    a, b = EchoMap(), EchoMap()
    flags = np.random.default_rng(seed + 10)
    for pts, r, robot, sig in _scans(seed):
        firm = flags.random(len(r)) < 0.3
        na = a.add(pts, r, robot, sig, firm)
        b._distances(robot)
        nb = np.vstack([b._add_each(pts[~firm], r[~firm], robot, sig[~firm], True),
                        b._add_firm(pts[firm], r[firm], robot, sig[firm])])
        assert na.tobytes() == nb.tobytes()
        assert _state(a) == _state(b)
    assert a._firm.any() and a.replaced > 0
