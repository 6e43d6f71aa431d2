"""The on-disk cache of imported floor plans (``worldfile.mapcache``): a hit gives exactly
what the import gives, anything that changes a byte of the map misses, a bad entry or an
unwritable folder is no error, and it can be turned off."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from nomad_pymunk import worldfile
from nomad_pymunk.worldfile import loading, mapcache, occupancy

WORLD = """name = "cached"
[map]
file = "floor.yaml"
[robot]
start = [1.0, 1.0]
goal = [4.0, 1.0]
"""


def _write(folder: Path, pillar_col: int = 35) -> Path:
    """A 6 x 3 m map at 0.1 m/px: a border wall and one 0.4 m pillar; the world beside it."""
    img = np.full((30, 60), 254, np.uint8)
    img[:2, :] = img[-2:, :] = 0
    img[:, :2] = img[:, -2:] = 0
    img[7:11, pillar_col:pillar_col + 4] = 0
    Image.fromarray(img).save(folder / "floor.pgm")
    (folder / "floor.yaml").write_text(
        "image: floor.pgm\nresolution: 0.1\norigin: [-0.5, -0.5, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    (folder / "w.toml").write_text(WORLD)
    return folder / "w.toml"


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("NOMAD_PYMUNK_CACHE_DIR", str(folder))
    monkeypatch.delenv("NOMAD_PYMUNK_CACHE", raising=False)
    loading._map_polygons.cache_clear()  # the in-process cache in front of the disk one
    yield folder
    loading._map_polygons.cache_clear()


def _polygons(world: Path) -> list:
    loading._map_polygons.cache_clear()
    return [ob.polygon for ob in worldfile.load(world).obstacle]


def _fresh(folder: Path) -> list:
    r = occupancy.import_map(folder / "floor.yaml", fill_from=(1.0, 1.0))
    return [[list(map(lambda v: round(v, 4), p)) for p in poly] for poly in r.polygons]


def test_a_hit_is_the_import_and_skips_it(tmp_path: Path, cache: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    world = _write(tmp_path)
    first = _polygons(world)
    assert len(list(cache.glob("*.json"))) == 1
    assert [list(map(list, p)) for p in first] == _fresh(tmp_path)

    def no_import(*a: object, **k: object) -> None:
        raise AssertionError("vectorised again")

    monkeypatch.setattr(occupancy, "vectorise", no_import)
    assert _polygons(world) == first


def test_a_changed_image_misses_even_with_the_same_size_and_time(tmp_path: Path,
                                                                 cache: Path) -> None:
    world = _write(tmp_path)
    before = _polygons(world)
    st = (tmp_path / "floor.pgm").stat()
    _write(tmp_path, pillar_col=20)  # the pillar moves: same size, bytes differ
    os.utime(tmp_path / "floor.pgm", ns=(st.st_atime_ns, st.st_mtime_ns))
    os.utime(tmp_path / "floor.yaml", ns=(st.st_atime_ns, st.st_mtime_ns))
    after = _polygons(world)
    assert after != before
    assert [list(map(list, p)) for p in after] == _fresh(tmp_path)


def test_the_key_follows_the_yaml_bytes_and_the_parameters(tmp_path: Path,
                                                          cache: Path) -> None:
    _write(tmp_path)
    yml = tmp_path / "floor.yaml"
    k = mapcache.key(yml, (0.03, True, True, (1.0, 1.0)))
    assert k != mapcache.key(yml, (0.05, True, True, (1.0, 1.0)))
    yml.write_text(yml.read_text().replace("free_thresh: 0.196", "free_thresh: 0.2"))
    assert k != mapcache.key(yml, (0.03, True, True, (1.0, 1.0)))


@pytest.mark.parametrize("damage", ["garbage", "truncated", "wrong key", "missing image"])
def test_a_bad_entry_is_recomputed(tmp_path: Path, cache: Path, damage: str) -> None:
    world = _write(tmp_path)
    good = _polygons(world)
    (entry,) = cache.glob("*.json")
    text = entry.read_text()
    if damage == "garbage":
        entry.write_text("not json")
    elif damage == "truncated":
        entry.write_text(text[: len(text) // 2])
    elif damage == "wrong key":
        entry.write_text(json.dumps({**json.loads(text), "key": "x"}))
    else:
        entry.write_text(json.dumps({**json.loads(text), "image": str(tmp_path / "none")}))
    assert _polygons(world) == good
    assert json.loads(entry.read_text())["key"] == entry.stem  # and written back whole


def test_off_writes_nothing_and_an_unwritable_folder_is_no_error(
        tmp_path: Path, cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    world = _write(tmp_path)
    monkeypatch.setenv("NOMAD_PYMUNK_CACHE", "0")
    good = _polygons(world)
    assert not cache.exists()
    monkeypatch.delenv("NOMAD_PYMUNK_CACHE")
    blocker = tmp_path / "a file"
    blocker.write_text("")
    monkeypatch.setenv("NOMAD_PYMUNK_CACHE_DIR", str(blocker / "maps"))
    assert _polygons(world) == good
