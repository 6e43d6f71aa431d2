"""Monte Carlo localisation's optional compiled kernels
(:func:`nomad_pymunk.control.kernels.march`, :func:`~nomad_pymunk.control.kernels.cone_min`)
against the numpy code they stand in for, bit for bit: the expected ranges of the
unexpected-obstacle gate and the scan log-likelihood, from poses on, near and off the map.
Skipped where numba is not installed (CI runs the numpy code everywhere)."""

from __future__ import annotations

import numpy as np
import pytest

from nomad_pymunk.control import jit
from nomad_pymunk.localization.likelihood import LikelihoodField, SonarGeometry, SonarLikelihood


def _compiled():  # noqa: ANN202 (the kernels module)
    pytest.importorskip("numba")
    from nomad_pymunk.control import kernels

    return kernels


def _model(seed: int, res: float) -> SonarLikelihood:
    rng = np.random.default_rng(seed)
    polys = []
    for _ in range(30):
        (x, y), (w, h) = rng.uniform(0.0, 10.0, 2), rng.uniform(0.05, 1.2, 2)
        polys.append([(x, y), (x + w, y), (x + w, y + h), (x, y + h)])
    return SonarLikelihood(LikelihoodField(polys, resolution=res), SonarGeometry.nomad200())


def _with(k: object, model: SonarLikelihood, fn, *args):  # noqa: ANN001, ANN202
    """``fn(*args)`` with ``model`` on the kernels ``k`` (None: numpy)."""
    model.compiled = k
    try:
        return fn(*args)
    finally:
        model.compiled = None


@pytest.mark.parametrize(("seed", "res"), [(0, 0.05), (1, 0.07)])
def test_compiled_march_is_numpys(seed: int, res: float) -> None:
    k = _compiled()
    model = _model(seed, res)
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(300):
        pose = (float(rng.uniform(-1.5, 11.5)), float(rng.uniform(-1.5, 11.5)),
                float(rng.uniform(-4.0, 4.0)))
        ends = model._cone_ends(pose, np.arange(16))
        ours = _with(k, model, model._march, *ends)
        ref = _with(None, model, model._march, *ends)
        assert ours.tobytes() == ref.tobytes()
        hits += int((ref < model.sonar.max_range).sum())
    assert hits > 1000  # most beams meet a surface, some do not


@pytest.mark.parametrize(("seed", "res"), [(2, 0.05), (3, 0.07)])
def test_compiled_likelihood_is_numpys(seed: int, res: float) -> None:
    """Clouds tight and wide, on the map and running off it (the clipped lookups), with
    some readings not fired or at max range: the same log-likelihoods, bit for bit."""
    k = _compiled()
    model = _model(seed, res)
    rng = np.random.default_rng(seed)
    for _ in range(60):
        n = int(rng.choice([500, 1000, 2000]))
        centre, spread = rng.uniform(-1.0, 11.0, 2), float(rng.choice([0.05, 0.5, 3.0]))
        particles = np.column_stack([centre + rng.normal(0.0, spread, (n, 2)),
                                     rng.uniform(-4.0, 4.0, n)])
        ranges = rng.uniform(0.1, 6.6, 16)
        fresh = rng.random(16) < 0.8
        ours = _with(k, model, model.log_likelihood, particles, ranges, fresh)
        ref = _with(None, model, model.log_likelihood, particles, ranges, fresh)
        assert ours.tobytes() == ref.tobytes()


def test_the_simulator_puts_its_filter_on_the_switch(monkeypatch: pytest.MonkeyPatch) -> None:
    """The simulator's filter runs the kernels, and the per-update passes
    (``sim/mcl_passes.py``) with them, exactly when :func:`jit.kernels` gives them (numba
    there, ``NOMAD_PYMUNK_JIT`` not 0); the localisation package itself imports no
    sibling module to find out."""
    from nomad_pymunk import worldfile
    from nomad_pymunk.sim import Simulation, mcl_passes

    spec = worldfile.load(worldfile.resolve_world("office"))
    monkeypatch.setattr(jit, "kernels", lambda: None)
    model = Simulation(spec, 0, "fused").localizer.mcl.model
    assert model.compiled is None and model.passes is None
    k = _compiled()
    monkeypatch.setattr(jit, "kernels", lambda: k)
    model = Simulation(spec, 0, "fused").localizer.mcl.model
    assert model.compiled is k and model.passes is mcl_passes
