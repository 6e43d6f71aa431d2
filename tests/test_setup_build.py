"""The set-up's array builds, made cheaper, give the same bytes: the likelihood field's
outline sampling (one pass instead of a linspace per edge) and the build without numpy's
huge-page request (nomad_pymunk.pages)."""

from __future__ import annotations

import numpy as np
import pytest

from nomad_pymunk import pages
from nomad_pymunk.localization import likelihood
from nomad_pymunk.localization.likelihood import LikelihoodField, _linspaces


def reference_outline_cells(r: np.ndarray, c: np.ndarray, shape: tuple[int, int]
                            ) -> tuple[np.ndarray, np.ndarray]:
    """likelihood._outline_cells as it was: one ``np.linspace`` per edge."""
    r1, c1 = np.roll(r, -1), np.roll(c, -1)
    n = np.maximum(2, np.ceil(np.hypot(r1 - r, c1 - c) / 0.1).astype(int) + 1)
    t = np.concatenate([np.linspace(0.0, 1.0, k) for k in n])
    e = np.repeat(np.arange(r.size), n)
    rr = np.floor(r[e] + t * (r1 - r)[e]).astype(np.intp)
    cc = np.floor(c[e] + t * (c1 - c)[e]).astype(np.intp)
    ok = (rr >= 0) & (rr < shape[0]) & (cc >= 0) & (cc < shape[1])
    return rr[ok], cc[ok]


@pytest.mark.parametrize("seed", range(5))
def test_linspaces_is_linspace_per_count(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = rng.integers(2, 500, rng.integers(1, 80))
    want = np.concatenate([np.linspace(0.0, 1.0, k) for k in n])
    assert _linspaces(n).tobytes() == want.tobytes()


def test_outline_cells_as_before() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        k = int(rng.integers(3, 40))
        r, c = rng.uniform(-5.0, 60.0, k), rng.uniform(-5.0, 60.0, k)
        got = likelihood._outline_cells(r, c, (50, 50))
        want = reference_outline_cells(r, c, (50, 50))
        assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))


def test_field_as_before(monkeypatch: pytest.MonkeyPatch) -> None:
    """The whole field, with the fast sampling and small pages, against the reference
    sampling with numpy's default pages."""
    rng = np.random.default_rng(3)
    polys = []
    for _ in range(12):
        cx, cy = rng.uniform(0.0, 20.0, 2)
        a = np.sort(rng.uniform(0.0, 2 * np.pi, int(rng.integers(3, 12))))
        rad = rng.uniform(0.05, 1.5, a.size)
        polys.append(tuple(zip(cx + rad * np.cos(a), cy + rad * np.sin(a), strict=True)))
    got = LikelihoodField(polys, resolution=0.05).arrays
    monkeypatch.setattr(likelihood, "_outline_cells", reference_outline_cells)
    monkeypatch.setattr(likelihood, "small_pages", lambda: np.errstate())  # a no-op context
    want = LikelihoodField(polys, resolution=0.05).arrays
    for name, a in want.items():
        assert got[name].dtype == a.dtype and got[name].tobytes() == a.tobytes(), name


@pytest.mark.skipif(pages._set_madvise_hugepage is None, reason="numpy without the switch")
def test_small_pages_restores_the_setting() -> None:
    before = pages._set_madvise_hugepage(True)
    try:
        with pages.small_pages():
            assert pages._set_madvise_hugepage(False) is False  # off inside
            with pages.small_pages():
                pass
            assert pages._set_madvise_hugepage(False) is False  # still off after nesting
        assert pages._set_madvise_hugepage(True) is True  # back on after the block
    finally:
        pages._set_madvise_hugepage(before)
