"""The navigator's per-tick passes compiled (:mod:`nomad_pymunk.control.kernels`:
``hidden_beams``, ``echo_arcs``, ``keep_speed``) against its numpy code, bit for bit, on
random scans: readings at max range, held (not fresh) beams, poses anywhere on the map."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import box, world

from nomad_pymunk.control import jit
from nomad_pymunk.control.base import Observation
from nomad_pymunk.control.navigator import Navigator, echo_arcs, keep_speed
from nomad_pymunk.sim import Simulation

pytest.importorskip("numba")

N = 16
BEARINGS = np.arange(N) * 2 * math.pi / N


def _scan(rng: np.random.Generator, t: float = 0.0) -> Observation:
    ranges = rng.uniform(0.15, 6.5, N)
    ranges[rng.random(N) < 0.3] = 6.5  # no echo
    pose = (float(rng.uniform(0.5, 5.5)), float(rng.uniform(0.5, 4.5)),
            float(rng.uniform(-4.0, 4.0)))
    return Observation(t, ranges, BEARINGS, math.radians(30.0), 0.15, 6.5, 0.225,
                       rng.random(N) < 0.8, pose, (5.0, 2.0), 0.1)


def _numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(jit, "kernels", lambda: None)


@pytest.mark.parametrize("seed", range(3))
def test_compiled_arcs_and_cap_are_numpys(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(seed)
    scans = [_scan(rng) for _ in range(300)]
    caps = [(float(rng.uniform(0.2, 0.6)), float(rng.uniform(0.0, 0.2)),
             float(rng.uniform(0.1, 1.0)), float(rng.uniform(0.5, 3.0))) for _ in scans]
    assert jit.kernels() is not None

    def run() -> list[tuple[bytes, float]]:
        out = []
        for o, (target, low, decel, rate) in zip(scans, caps, strict=True):
            pts = echo_arcs(o)
            # points near the robot too: the cap's inside branch
            near = np.asarray(o.pose[:2]) + rng_pts[: len(pts)] * 0.6
            both = np.concatenate([pts, near])
            out.append((pts.tobytes(), keep_speed(both, o.pose, target, target - low,
                                                  decel, rate)))
        return out

    rng_pts = np.random.default_rng(seed + 100).uniform(-1.0, 1.0, (N * 5, 2))
    compiled = run()
    _numpy(monkeypatch)
    assert run() == compiled
    assert any(math.isfinite(c) and c > 0.0 for _, c in compiled)
    assert any(c == 0.0 for _, c in compiled)


def test_compiled_hidden_beams_are_numpys(monkeypatch: pytest.MonkeyPatch) -> None:
    jambs = [dict(box(3.2, 2.52, 3.35, 5.0), mapped=True),
             dict(box(3.2, 0.0, 3.35, 1.2), mapped=True)]
    spec = world(jambs, robot={"start": [2.0, 2.0], "goal": [5.0, 2.0]},
                 bounds={"min": [0.0, 0.0], "max": [6.0, 5.0]})
    sim = Simulation(spec, 0)
    sim.tick()
    nav = sim.controller
    assert isinstance(nav, Navigator)
    rng = np.random.default_rng(7)
    scans = [_scan(rng) for _ in range(400)]

    def run() -> list[bytes]:
        return [nav._hide_mapped(o).fresh.tobytes() for o in scans]

    compiled = run()
    _numpy(monkeypatch)
    assert run() == compiled
    hidden = sum(np.frombuffer(f, bool).sum() < o.fresh.sum()
                 for f, o in zip(compiled, scans, strict=True))
    assert hidden > 50  # the test hid beams


def test_the_observation_copy_is_replaces() -> None:
    """The navigator's written-out copy of an observation (``_observation``) carries every
    field, as ``dataclasses.replace`` does."""
    import dataclasses

    from nomad_pymunk.control.navigator import _observation

    o = _scan(np.random.default_rng(1), t=3.5)
    o = dataclasses.replace(o, range_sigma=0.01, range_quantum=0.0254)
    assert len(dataclasses.fields(Observation)) == 13
    assert _observation(o) == dataclasses.replace(o)
    fresh = ~o.fresh
    for kw in ({"fresh": fresh}, {"goal": (1.0, 2.0)},
               {"goal": (1.0, 2.0), "goal_tolerance": 0.05}):
        a, b = _observation(o, **kw), dataclasses.replace(o, **kw)
        assert all(getattr(a, f.name) is getattr(b, f.name)
                   for f in dataclasses.fields(Observation))


def test_compiled_blind_and_nearest_are_numpys(monkeypatch: pytest.MonkeyPatch) -> None:
    """:func:`blind_ahead` and the nearest echo of ``_c_s_force``, compiled and not: also
    for readings at the blanking range and bearings beyond +-pi."""
    from nomad_pymunk.control.navigator import blind_ahead

    rng = np.random.default_rng(3)
    scans = []
    for i in range(400):
        o = _scan(rng)
        r = o.ranges.copy()
        r[rng.random(N) < 0.1] = 0.15  # blanked
        if i % 3 == 0:
            r[:] = 6.5  # no echo at all
        b = rng.uniform(-8.0, 8.0, N) if i % 2 else BEARINGS
        scans.append(Observation(o.t, r, b, o.fov, 0.15, 6.5, 0.225, o.fresh, o.pose,
                                 o.goal, 0.1))
    sim = Simulation(world(robot={"start": [1.0, 3.0], "goal": [9.0, 3.0]},
                           bounds={"min": [0.0, 0.0], "max": [10.0, 6.0], "mapped": True}), 0)
    sim.tick()
    nav = sim.controller
    from nomad_pymunk.control import navigator

    # the nearest echo (m from the centre) that _c_s_force hands restore_c_s
    monkeypatch.setattr(navigator, "restore_c_s", lambda leg, prev, nearest, rise: nearest)

    def run() -> list[tuple[bool, bool, float]]:
        return [(blind_ahead(o), blind_ahead(o, 0.3), nav._c_s_force(o)) for o in scans]

    compiled = run()
    _numpy(monkeypatch)
    assert run() == compiled
    assert {b for b, _, _ in compiled} == {True, False}
    assert math.inf in {c for _, _, c in compiled}
    assert len({c for _, _, c in compiled}) > 30
