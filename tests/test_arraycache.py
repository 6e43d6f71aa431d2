"""The on-disk cache of set-up arrays (``nomad_pymunk.arraycache``): a route map or a
likelihood field read back is the build, bit for bit, and skips it; anything wrong with an
entry is a miss that is rebuilt; small grids and ``NOMAD_PYMUNK_CACHE=0`` write nothing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nomad_pymunk import arraycache
from nomad_pymunk.control import route
from nomad_pymunk.localization import LikelihoodField
from nomad_pymunk.sim import localizer

ROOM = [[(0.0, 0.0), (6.0, 0.0), (6.0, 0.1), (0.0, 0.1)],
        [(0.0, 3.9), (6.0, 3.9), (6.0, 4.0), (0.0, 4.0)],
        [(2.0, 1.0), (2.6, 1.0), (2.6, 2.2), (2.0, 2.2)],
        [(4.0, 2.0), (4.3, 2.4), (3.7, 2.7)]]
POLYS = tuple(tuple(p) for p in ROOM)


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A cache folder of the test's own, every grid large enough to be cached, and the
    in-process caches in front of the disk emptied."""
    monkeypatch.setenv("NOMAD_PYMUNK_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("NOMAD_PYMUNK_CACHE", raising=False)
    monkeypatch.setattr(arraycache, "MIN_CELLS", 0)
    route._BUILT.clear()
    localizer._FIELDS.clear()
    yield tmp_path / "arrays"
    route._BUILT.clear()
    localizer._FIELDS.clear()


def _route_arrays(m: route.RouteMap) -> dict[str, bytes]:
    return {k: (a.dtype.str, a.shape, a.tobytes()) for k, a in m._arrays().items()}


def _fresh_map() -> route.RouteMap:
    route._BUILT.clear()
    return route.RouteMap(ROOM, None, 0.225, 0.1, 0.05, 0.5, 4.0)


def test_a_route_map_read_back_is_the_build_and_skips_it(cache: Path,
                                                         monkeypatch: pytest.MonkeyPatch):
    built = _fresh_map()  # built and stored
    assert len(list(cache.iterdir())) == 1
    monkeypatch.setattr(route, "build_graph", lambda *a: pytest.fail("built again"))
    monkeypatch.setattr(route, "signed_distance", lambda *a: pytest.fail("built again"))
    read = _fresh_map()
    assert _route_arrays(read) == _route_arrays(built)
    assert not read.sdf.flags.writeable and not read._graph.data.flags.writeable
    with pytest.raises(ValueError):
        read.sdf[0, 0] = 1.0
    a, b = built.plan((1.0, 1.0), (5.0, 3.0)), read.plan((1.0, 1.0), (5.0, 3.0))
    assert a == b


def test_a_likelihood_field_read_back_is_the_build(cache: Path,
                                                   monkeypatch: pytest.MonkeyPatch):
    fresh = LikelihoodField(POLYS, resolution=0.05)
    localizer._field_from_disk(POLYS, 0.05)  # built and stored
    monkeypatch.setattr(localizer.LikelihoodField, "__init__", _no_build_init())
    read = localizer._field_from_disk(POLYS, 0.05)
    for k, a in fresh.arrays.items():
        assert read.arrays[k].tobytes() == a.tobytes() and read.arrays[k].shape == a.shape
    assert (read.bounds, read.width, read.height, read._pw) == (
        fresh.bounds, fresh.width, fresh.height, fresh._pw)
    xy = np.random.default_rng(0).uniform(-1.0, 7.0, (500, 2))
    assert read.distance(xy).tobytes() == fresh.distance(xy).tobytes()


def _no_build_init():
    init = LikelihoodField.__init__

    def only_from_arrays(self, *a, arrays=None, **k):
        assert arrays is not None, "built again"
        init(self, *a, arrays=arrays, **k)
    return only_from_arrays


@pytest.mark.parametrize("damage", ["truncate", "meta", "missing", "dtype"])
def test_a_bad_entry_is_rebuilt(cache: Path, damage: str):
    built = _route_arrays(_fresh_map())
    (entry,) = cache.iterdir()
    if damage == "truncate":
        f = entry / "data.npy"
        f.write_bytes(f.read_bytes()[:-8])
    elif damage == "meta":
        (entry / "meta.json").write_text("{not json")
    elif damage == "missing":
        (entry / "sdf.npy").unlink()
    else:
        meta = json.loads((entry / "meta.json").read_text())
        meta["arrays"]["sdf"][0] = "<f4"
        (entry / "meta.json").write_text(json.dumps(meta))
    assert arraycache.load(entry.name) is None
    assert _route_arrays(_fresh_map()) == built  # rebuilt, and the entry written anew
    assert arraycache.load(entry.name) is not None


def test_other_inputs_other_entries(cache: Path):
    _fresh_map()
    route._BUILT.clear()
    route.RouteMap(ROOM, None, 0.225, 0.15, 0.05, 0.5, 4.0)  # another margin
    assert len(list(cache.iterdir())) == 2
    k = arraycache.key("x", [b"ab", b"c"], ["raster.py"])
    assert k != arraycache.key("x", [b"a", b"bc"], ["raster.py"])
    assert k != arraycache.key("y", [b"ab", b"c"], ["raster.py"])


def test_small_grids_and_a_cache_turned_off_write_nothing(cache: Path,
                                                          monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(arraycache, "MIN_CELLS", 1 << 18)
    _fresh_map()
    localizer._field_from_disk(POLYS, 0.05)
    assert not cache.exists()
    monkeypatch.setattr(arraycache, "MIN_CELLS", 0)
    monkeypatch.setenv("NOMAD_PYMUNK_CACHE", "0")
    _fresh_map()
    localizer._field_from_disk(POLYS, 0.05)
    assert not cache.exists()


def test_an_unwritable_folder_is_no_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("NOMAD_PYMUNK_CACHE_DIR", str(blocker))  # a file, not a folder
    monkeypatch.setattr(arraycache, "MIN_CELLS", 0)
    route._BUILT.clear()
    try:
        assert _fresh_map().free.any()
    finally:
        route._BUILT.clear()


def test_a_kept_first_route_is_read_back_the_same(cache: Path, monkeypatch: pytest.MonkeyPatch):
    a, b = (1.0, 1.0), (5.0, 3.0)
    fresh = _fresh_map().plan(a, b)  # keep=False: nothing on disk but the map
    assert len(list(cache.iterdir())) == 1
    kept = _fresh_map().plan(a, b, keep=True)
    assert len(list(cache.iterdir())) == 2 and kept == fresh
    monkeypatch.setattr(route, "dijkstra", lambda *a, **k: pytest.fail("planned again"))
    m = _fresh_map()
    assert m.plan(a, b, keep=True) == fresh  # from disk
    assert m.plan(a, b) == fresh  # from the map's memory
    with pytest.raises(pytest.fail.Exception):
        m.plan((1.0, 3.0), b)  # another start cell: planned
