"""An on-disk cache of a world file's imported floor plan, keyed by content.

A world with ``[map] file = "x.yaml"`` vectorises its occupancy map at every load
(:func:`.loading.map_polygons`: the warehouse's 1006 x 1674 px take about 0.3 s, more than
a third of a mapped run's set-up). The polygons are a pure function of the bytes read and
the code that reads them, so they are kept in one small JSON file per map and reused.

Safe by construction, never stale:

* the key is the sha256 of everything the result depends on: the YAML file's bytes and
  its absolute path (a relative ``image:`` resolves against its folder), the import
  parameters, the source bytes of the modules that vectorise (``mapserver``,
  ``occupancy``, ``hausdorff`` and ``loading``, whose rounding is applied) and the versions
  of numpy, scipy, shapely (with its GEOS), Pillow and PyYAML;
* the entry also records the image file it was read from and that file's sha256, checked
  on every use (the image's bytes are read and hashed each time: about 3 ms);
* an entry that is missing, unreadable, corrupt or does not match is ignored and
  recomputed; writing goes through a temporary file and an atomic rename, so concurrent
  runs (a sweep's workers) never read a half-written entry; a directory that cannot be
  written is no error (nothing is cached).

Where: ``$NOMAD_PYMUNK_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/nomad_pymunk/maps``, else
``~/.cache/nomad_pymunk/maps``. ``NOMAD_PYMUNK_CACHE=0`` turns it off. Delete the folder at
any time; it is only ever a copy.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import tempfile
from pathlib import Path

from ..arraycache import cache_dir, enabled, hash_versions  # noqa: F401 (re-exported: one switch, one folder)

Polygons = tuple[tuple[tuple[float, float], ...], ...]

#: Bumped when the entry's layout changes.
FORMAT = 1
#: The modules whose code decides the polygons (their source bytes are in the key).
_SOURCES = ("mapserver.py", "occupancy.py", "hausdorff.py", "loading.py")
_LIBS = ("numpy", "scipy", "shapely", "pillow", "pyyaml")


@functools.cache
def _code_and_libs() -> bytes:

    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in _SOURCES:
        h.update(name.encode() + b"\0" + (here / name).read_bytes() + b"\0")
    hash_versions(h, _LIBS)
    return h.digest()


def key(yaml_path: Path, params: tuple[object, ...]) -> str:
    """The entry's name for this YAML file (its bytes and path), import parameters, code
    and library versions. Raises OSError if the file cannot be read."""
    h = hashlib.sha256(f"nomad_pymunk map cache {FORMAT}\0".encode())
    h.update(_code_and_libs())
    h.update(repr(params).encode() + b"\0")
    h.update(str(yaml_path.resolve()).encode() + b"\0")
    h.update(yaml_path.read_bytes())
    return h.hexdigest()


def _sha_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load(name: str) -> Polygons | None:
    """The polygons of entry ``name`` if it exists and its image file still has the bytes
    it was made from; None otherwise (anything wrong with it counts as a miss)."""
    try:
        entry = json.loads((cache_dir() / f"{name}.json").read_text(encoding="utf-8"))
        if entry.get("format") != FORMAT or entry.get("key") != name:
            return None
        if _sha_of(Path(entry["image"])) != entry["image_sha256"]:
            return None
        return tuple(tuple((float(x), float(y)) for x, y in poly)
                     for poly in entry["polygons"])
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None


def store(name: str, image: Path, polygons: Polygons) -> None:
    """Write entry ``name`` atomically; any failure leaves nothing behind and is silent."""
    folder = cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        entry = {"format": FORMAT, "key": name, "image": str(image.resolve()),
                 "image_sha256": _sha_of(image),
                 "polygons": [[[x, y] for x, y in poly] for poly in polygons]}
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump(entry, f, separators=(",", ":"))
            os.replace(tmp, folder / f"{name}.json")
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError:
        return
