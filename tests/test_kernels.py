"""The controller's optional compiled kernels (:mod:`nomad_pymunk.control.kernels`, numba)
against the numpy / Python code they stand in for: the echo map's cells, sums, caches,
carved cells and returned echoes, the via points' hulls, and a whole run, bit for bit.
Skipped where numba is not installed (CI installs '.[test]' only, so there the numpy path
is what every other test runs); the switch itself is tested everywhere."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import tick_trace
from test_echomap import _scans, _state

from nomad_pymunk.control import jit, viapoints
from nomad_pymunk.control.base import Observation
from nomad_pymunk.control.echomap import EchoMap, place_echoes


def _pair() -> tuple[EchoMap, EchoMap]:
    """A map on the compiled kernels and one on numpy, else alike."""
    a, b = EchoMap(), EchoMap()
    a._jit, b._jit = _compiled(), None
    return a, b


def _compiled():  # noqa: ANN202 (the kernels module)
    pytest.importorskip("numba")
    from nomad_pymunk.control import kernels

    return kernels


def test_the_switch_turns_the_kernels_off(monkeypatch: pytest.MonkeyPatch) -> None:
    jit.kernels.cache_clear()
    try:
        monkeypatch.setenv("NOMAD_PYMUNK_JIT", "0")
        assert jit.kernels() is None
        assert EchoMap()._jit is None
        jit.kernels.cache_clear()
        monkeypatch.setenv("NOMAD_PYMUNK_JIT", "1")
        try:
            import numba  # noqa: F401
        except ImportError:
            assert jit.kernels() is None  # the numpy path, numba absent
        else:
            assert jit.kernels() is not None
    finally:
        jit.kernels.cache_clear()


@pytest.mark.parametrize("seed", range(6))
def test_compiled_insertion_is_numpys(seed: int) -> None:
    a, b = _pair()
    for pts, r, robot, sig in _scans(seed):
        na = a.add(pts, r, robot, sig)
        nb = b.add(pts, r, robot, sig)
        assert na.tobytes() == nb.tobytes()
        assert _state(a) == _state(b)
    assert a.replaced > 0  # the scans did exercise replacement


@pytest.mark.parametrize("seed", range(3))
def test_compiled_carving_is_numpys(seed: int) -> None:
    """Ring scans from a moving, turning robot among random echoes: cells carved (so both
    halves of the carving kernel and numpy's angles), reopened and replaced alike."""
    a, b = _pair()
    bearings = np.radians(np.arange(16) * 22.5)
    rng = np.random.default_rng(seed)
    carved = 0
    for t in range(250):
        pose = (0.02 * t, 0.1 * math.sin(0.05 * t), 0.07 * t)
        ranges = np.minimum(rng.uniform(0.3, 4.5, 16), 4.0)
        fresh = rng.random(16) < 0.9
        obs = Observation(0.1 * t, ranges, bearings, math.radians(22.5), 0.1, 4.0, 0.2,
                          fresh, pose, (9.0, 0.0), 0.2)
        pts, r, sig = place_echoes(ranges, bearings, pose, 0.2, 4.0, math.radians(22.5),
                                   fresh, spread=True)
        ka, kb = a.carve(obs), b.carve(obs)
        assert ka == kb
        carved += ka
        assert _state(a) == _state(b) and a._dr_from == b._dr_from
        if len(pts):
            assert a.add(pts, r, pose[:2], sig).tobytes() == b.add(pts, r, pose[:2],
                                                                   sig).tobytes()
            assert _state(a) == _state(b)
    assert carved > 0


def test_a_run_is_the_same_with_and_without_the_kernels(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """A whole fused run on a shipped world: the same records and events, bit for bit."""
    pytest.importorskip("numba")
    from importlib import resources

    from nomad_pymunk import worldfile
    from nomad_pymunk.sim import Simulation

    spec = worldfile.load(resources.files("nomad_pymunk") / "worlds" / "several.toml")

    def run() -> list[str]:
        return tick_trace(Simulation(spec, 1, "fused"))

    jit.kernels.cache_clear()
    monkeypatch.delenv("NOMAD_PYMUNK_JIT", raising=False)
    assert jit.kernels() is not None
    with_jit = run()
    monkeypatch.setenv("NOMAD_PYMUNK_JIT", "0")
    jit.kernels.cache_clear()
    try:
        assert EchoMap()._jit is None
        assert with_jit == run()
    finally:
        monkeypatch.delenv("NOMAD_PYMUNK_JIT")
        jit.kernels.cache_clear()


def _with(k: object, monkeypatch: pytest.MonkeyPatch, fn, *args):  # noqa: ANN001, ANN202
    """``fn(*args)`` with :func:`jit.kernels` giving ``k`` (the kernels or None)."""
    with monkeypatch.context() as m:
        m.setattr(jit, "kernels", lambda: k)
        return fn(*args)


@pytest.mark.parametrize("seed", range(5))
def test_compiled_hull_is_pythons(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Random clouds, clouds on a coarse grid (equal x, collinear runs) and a collinear
    row with a repeated point: the same vertices, bit for bit."""
    k = _compiled()
    rng = np.random.default_rng(seed)
    clouds = [rng.normal(0.0, 1.0, (n, 2)) for n in (1, 2, 3, 10, 200)]
    clouds += [np.round(rng.uniform(-1.0, 1.0, (n, 2)), 1) for n in (5, 50, 400)]
    clouds.append(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 0.0], [3.0, 0.0]]))
    for c in clouds:
        ours = _with(k, monkeypatch, viapoints.upper_hull, c)
        ref = _with(None, monkeypatch, viapoints.upper_hull, c)
        assert ours.shape == ref.shape and ours.tobytes() == ref.tobytes()


def test_compiled_via_points_are_pythons(monkeypatch: pytest.MonkeyPatch) -> None:
    """The via points of random clusters on both sides (the hulls of echoes dilated by
    arcs): the same points, bit for bit."""
    k = _compiled()
    rng = np.random.default_rng(11)
    for _ in range(40):
        cluster = rng.normal((2.0, 0.2), 0.3, (int(rng.integers(1, 30)), 2))
        for side in ("above", "below"):
            ours = _with(k, monkeypatch, viapoints.via_points, cluster, 4.0, 0.5, side)
            ref = _with(None, monkeypatch, viapoints.via_points, cluster, 4.0, 0.5, side)
            assert ours.shape == ref.shape and ours.tobytes() == ref.tobytes()


def _plan_digest(p: object) -> str:
    if p is None:
        return "None"
    return repr((p.chosen, p.obstacles, p.tentative,
                 [(c.side, c.cost, c.clearance, c.feasible, c.knots.tobytes(), c.sides,
                   c.changes, c.path) for c in p.candidates]))


@pytest.mark.parametrize("seed", range(4))
def test_compiled_plans_are_pythons(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Plans around random clusters of echoes (one to five obstacles, some across the
    line, some vague), from a driven path or none: the same candidates, costs,
    clearances, knots and paths, bit for bit (hulls, via points and clearances compiled);
    and above the size limit the KD tree is used, the same floats again."""
    from nomad_pymunk.control.planner import PlanParams, plan

    k = _compiled()
    rng = np.random.default_rng(seed)
    prm = PlanParams()
    for trial in range(30):
        n_obs = int(rng.integers(1, 6))
        centres = np.column_stack([rng.uniform(0.8, 5.0, n_obs), rng.normal(0.0, 0.4, n_obs)])
        per = int(rng.integers(3, 40)) if trial % 10 else 200  # some above the size limit
        pts = np.concatenate([c + rng.normal(0.0, 0.15, (per, 2)) for c in centres])
        sig = rng.uniform(0.0, 0.3, len(pts))
        start = (float(rng.normal(0.0, 0.1)), float(rng.normal(0.0, 0.1)))
        driven = (np.column_stack([np.linspace(0.0, 6.0, 50), 0.6 * np.sin(np.linspace(
            0.0, 3.0, 50))]) if trial % 2 else None)
        args = (pts, start, (6.0, 0.0), prm, sig, "above" if trial % 3 else None, driven)
        ours = _with(k, monkeypatch, plan, *args)
        ref = _with(None, monkeypatch, plan, *args)
        assert _plan_digest(ours) == _plan_digest(ref)


def test_a_map_on_the_kernels_copies_and_pickles() -> None:
    """A map whose kernels are on can be deep-copied and pickled (the module is looked up
    again), and the copies go on as the original, on the same path."""
    import copy
    import pickle

    a, b = _pair()
    scans = _scans(2, 60)
    for pts, r, robot, sig in scans[:30]:
        a.add(pts, r, robot, sig)
        b.add(pts, r, robot, sig)
    twins = [copy.deepcopy(a), pickle.loads(pickle.dumps(a)), copy.deepcopy(b)]
    assert twins[0]._jit is jit.kernels() and twins[1]._jit is jit.kernels()  # looked up
    assert twins[2]._jit is None  # a copy of a map on numpy stays on numpy
    for pts, r, robot, sig in scans[30:]:
        ref = a.add(pts, r, robot, sig).tobytes()
        for m in (*twins, b):
            assert m.add(pts, r, robot, sig).tobytes() == ref
    assert all(_state(m) == _state(a) for m in (*twins, b))
