"""The map reader's import-free paths give what PyYAML and Pillow give, or decline:
mapserver._flat_yaml against ``yaml.safe_load``, mapserver._raw_pgm against Pillow."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from nomad_pymunk.worldfile import mapserver

MAPS = Path(__file__).resolve().parents[1] / "nomad_pymunk" / "worlds" / "maps"

READ = [
    "image: warehouse.pgm\nmode: trinary\nresolution: 0.03\norigin: [-15.1, -25, 0]\n"
    "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.1\n",
    "# a comment\nimage: maps/a_b-c.png\nresolution: 5.\norigin: [+1.5, -0.0, 0.000]\n\n"
    "negate: 1   \r\n",
    "image: x.pgm\nresolution: 0\norigin: [0,0,0]\nfree_thresh: -0.25\n",
]
DECLINED = [
    "image: map.pgm\nnegate: yes\n",  # a YAML boolean
    "image: map.pgm\nnegate: On\n",
    "image: null\n",
    "image: map.pgm  # trailing comment\n",
    "image: map.pgm\nresolution: 1e-3\n",  # PyYAML 1.1 reads this as a string
    "image: map.pgm\nresolution: 010\n",  # an octal integer in YAML 1.1
    "image: map.pgm\nresolution: 1_000\n",
    "image: map.pgm\nresolution: .5\n",
    "image: map.pgm\norigin: [a, 1, 2]\n",
    "image: map.pgm\norigin: [1, 2\n",
    "image: 'quoted.pgm'\n",
    "image: map.pgm\nimage: other.pgm\n",  # a key twice
    "  image: map.pgm\n",  # indented
    "---\nimage: map.pgm\n",
    "image:map.pgm\n",
    "image: 2020-01-01\n",
    "",
    "image: map.pgm\norigin:\n  - 1\n  - 2\n",
    "image: map.pgm\nnegate: 1\t\n",  # a tab: PyYAML's error, not a value
    "image: map.pgm\nnegate:\t1\n",
    "image: m\u00e4p.pgm\n",
    "image: map.pgm\nyes: 1\n",  # a key PyYAML reads as True
]


@pytest.mark.parametrize("text", READ + [p.read_text() for p in sorted(MAPS.glob("*.yaml"))])
def test_flat_yaml_reads_as_pyyaml(text: str) -> None:
    got = mapserver._flat_yaml(text)
    want = yaml.safe_load(text)
    assert got == want
    assert [type(v) for v in got.values()] == [type(v) for v in want.values()]
    for k, v in want.items():
        if isinstance(v, list):
            assert [type(x) for x in got[k]] == [type(x) for x in v]


@pytest.mark.parametrize("text", DECLINED)
def test_flat_yaml_declines_the_rest(text: str) -> None:
    assert mapserver._flat_yaml(text) is None


def write(tmp_path: Path, data: bytes) -> Path:
    path = tmp_path / "m.pgm"
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("header", [b"P5\n3 2\n255\n", b"P5 3 2 255 ", b"P5\n# c\n3 2\n255\n",
                                    b"P5\n#\r3\t2 # size\n255\r", b"P5\n3\n2\n255\t"])
def test_raw_pgm_reads_as_pillow(tmp_path: Path, header: bytes) -> None:
    path = write(tmp_path, header + bytes([0, 10, 128, 254, 255, 7]))
    got = mapserver._raw_pgm(path)
    with Image.open(path) as im:
        want = np.asarray(im, dtype=np.uint8)
    assert got is not None and got.dtype == np.uint8 and np.array_equal(got, want)


@pytest.mark.parametrize("data", [b"P5\n3 2\n200\n" + bytes(6),  # maxval: Pillow rescales
                                  b"P5\n3 2\n255\n" + bytes(7),  # trailing bytes
                                  b"P5\n3 2\n255\n" + bytes(5),  # short
                                  b"P2\n3 2\n255\n0 0 0 0 0 0\n",  # plain (ASCII) PGM
                                  b"P5\n3#c\n2\n255\n" + bytes(6),  # comment inside a token
                                  b"P53 2\n255\n" + bytes(6),
                                  b"\x89PNG\r\n\x1a\n"])
def test_raw_pgm_declines_the_rest(tmp_path: Path, data: bytes) -> None:
    assert mapserver._raw_pgm(write(tmp_path, data)) is None


@pytest.mark.parametrize("name", ["warehouse", "tb3_sandbox"])
def test_shipped_maps_read_as_with_pillow_and_pyyaml(name: str,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    got = mapserver.read_map_yaml(MAPS / f"{name}.yaml")
    assert mapserver._raw_pgm(MAPS / f"{name}.pgm") is not None  # the fast path was taken
    monkeypatch.setattr(mapserver, "_raw_pgm", lambda path: None)
    monkeypatch.setattr(mapserver, "_flat_yaml", lambda text: None)
    want = mapserver.read_map_yaml(MAPS / f"{name}.yaml")
    for field in ("occupied", "unknown", "values"):
        assert np.array_equal(getattr(got, field), getattr(want, field)), field
    assert (got.resolution, got.origin, got.mode, got.image) == (
        want.resolution, want.origin, want.mode, want.image)
