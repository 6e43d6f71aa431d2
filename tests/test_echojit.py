"""The echo map's optional compiled kernels (:mod:`nomad_pymunk.control.echojit`, numba)
against its numpy code: the same cells, sums, caches, carved cells and returned echoes, bit
for bit, and the same run. Skipped where numba is not installed (CI installs '.[test]'
only, so there the numpy path is what every other test runs); the switch itself is tested
everywhere."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_echomap import _scans, _state

from nomad_pymunk.control import echomap
from nomad_pymunk.control.base import Observation
from nomad_pymunk.control.echomap import EchoMap, place_echoes


def _pair() -> tuple[EchoMap, EchoMap]:
    """A map on the compiled kernels and one on numpy, else alike."""
    pytest.importorskip("numba")
    from nomad_pymunk.control import echojit

    a, b = EchoMap(), EchoMap()
    a._jit, b._jit = echojit, None
    return a, b


def test_the_switch_turns_the_kernels_off(monkeypatch: pytest.MonkeyPatch) -> None:
    echomap.accelerator.cache_clear()
    try:
        monkeypatch.setenv("NOMAD_PYMUNK_JIT", "0")
        assert echomap.accelerator() is None
        assert EchoMap()._jit is None
        echomap.accelerator.cache_clear()
        monkeypatch.setenv("NOMAD_PYMUNK_JIT", "1")
        try:
            import numba  # noqa: F401
        except ImportError:
            assert echomap.accelerator() is None  # the numpy path, numba absent
        else:
            assert echomap.accelerator() is not None
    finally:
        echomap.accelerator.cache_clear()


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
        sim = Simulation(spec, 1, "fused")
        out = []
        while sim.end_reason is None:
            out.append(repr(sim.tick()))  # repr: every float to the last bit, nan as nan
            out.extend(repr(e) for e in sim.events)
            sim.events.clear()
        return out + [sim.end_reason]

    echomap.accelerator.cache_clear()
    monkeypatch.delenv("NOMAD_PYMUNK_JIT", raising=False)
    assert echomap.accelerator() is not None
    with_jit = run()
    monkeypatch.setattr(echomap, "accelerator", lambda: None)
    assert EchoMap()._jit is None
    assert with_jit == run()
