"""An on-disk cache of large set-up arrays, keyed by content, read back memory-mapped.

A mapped world's set-up builds two grids from its floor plan before the first tick: the
route map's signed distance field, clearance cost and 8-connected graph
(:class:`.control.route.RouteMap`: 0.2-0.35 s for the warehouse's 1060 x 659 cells, most of
it the graph's 4 million edges) and the likelihood field's distance transform
(:class:`.localization.LikelihoodField`, 0.06-0.15 s). Both are pure functions of the
polygons, the parameters and the code, so a later process reads them back instead.

Safe by construction, never stale:

* the key is the sha256 of everything the arrays depend on: the caller's inputs as bytes
  (the polygons, every parameter by ``repr``), the source bytes of the modules that compute
  them and the versions of numpy, scipy and shapely (with its GEOS);
* an entry is a folder of one ``.npy`` file per array and a ``meta.json`` listing each
  array's dtype, shape and file size; a missing, unreadable or mismatched file is a miss
  (the caller recomputes). It is written in a temporary folder and renamed into place, so
  concurrent runs (a sweep's workers) never read half an entry; a folder that cannot be
  written is no error (nothing is cached);
* the arrays come back memory-mapped read-only (``np.load(mmap_mode="r")``): nothing is
  copied, the page cache serves them, and a write raises instead of reaching the file.

Only grids of at least :data:`MIN_CELLS` cells are kept: the warehouse's route grid (700 000
cells, a 60 MB entry, 0.2-0.35 s to build). tb3-sandbox's (180 000 cells, 0.04 s) is not,
nor any generated world's (rooms and corridors under 90 000 cells, offices up to 170 000):
a sweep's or safety study's many distinct worlds would only fill the folder.

Where: the folder ``arrays`` of :func:`cache_dir` (``$NOMAD_PYMUNK_CACHE_DIR``, else
``$XDG_CACHE_HOME/nomad_pymunk/maps``, else ``~/.cache/nomad_pymunk/maps``), shared with
the imported floor plans of :mod:`.worldfile.mapcache`. ``NOMAD_PYMUNK_CACHE=0`` turns both
off. Delete the folder at any time; it is only ever a copy.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from importlib import metadata
from pathlib import Path

import numpy as np

#: Bumped when the entry's layout changes.
FORMAT = 1
#: Grids smaller than this (cells) are built, never cached.
MIN_CELLS = 1 << 18
_LIBS = ("numpy", "scipy", "shapely")
_PACKAGE = Path(__file__).resolve().parent


def enabled() -> bool:
    """False when ``NOMAD_PYMUNK_CACHE`` is ``0`` (or ``off``, ``false``, ``no``)."""
    return os.environ.get("NOMAD_PYMUNK_CACHE", "1").strip().lower() not in (
        "0", "off", "false", "no")


def cache_dir() -> Path:
    """The cache's root folder (see the module docstring)."""
    if os.environ.get("NOMAD_PYMUNK_CACHE_DIR"):
        return Path(os.environ["NOMAD_PYMUNK_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "nomad_pymunk" / "maps"


def hash_versions(h: hashlib._Hash, libs: Iterable[str]) -> None:
    """Feed the installed versions of ``libs`` (``?`` for one not installed) and shapely's
    GEOS into the hash ``h``: a cache key's library part (here and
    :mod:`.worldfile.mapcache`)."""
    import shapely

    for lib in libs:
        try:
            h.update(f"{lib}={metadata.version(lib)}\0".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{lib}=?\0".encode())
    h.update(f"geos={shapely.geos_version_string}\0".encode())


@functools.cache
def _libs() -> bytes:
    h = hashlib.sha256()
    hash_versions(h, _LIBS)
    return h.digest()


@functools.cache
def _source(relative: str) -> bytes:
    return (_PACKAGE / relative).read_bytes()


def key(kind: str, inputs: Iterable[bytes], sources: Iterable[str]) -> str:
    """The entry's name: ``kind`` (what is cached), the ``inputs`` as bytes (each one
    length-prefixed, so that no two input lists hash alike), the source bytes of the package
    modules ``sources`` (paths relative to the package, e.g. ``"control/route.py"``) and the
    library versions."""
    h = hashlib.sha256(f"nomad_pymunk array cache {FORMAT}\0{kind}\0".encode())
    h.update(_libs())
    for s in sources:
        src = _source(s)
        h.update(f"{s}\0{len(src)}\0".encode() + src)
    for b in inputs:
        h.update(f"{len(b)}\0".encode() + b)
    return h.hexdigest()


def _folder() -> Path:
    return cache_dir() / "arrays"


def load(name: str) -> dict[str, np.ndarray] | None:
    """The arrays of entry ``name``, memory-mapped read-only, or None (no entry, or
    anything wrong with it: a miss)."""
    entry = _folder() / name
    try:
        meta = json.loads((entry / "meta.json").read_text(encoding="utf-8"))
        if meta.get("format") != FORMAT or meta.get("key") != name:
            return None
        out = {}
        for k, (dtype, shape, size) in meta["arrays"].items():
            f = entry / f"{k}.npy"
            if f.stat().st_size != size:
                return None
            a = np.load(f, mmap_mode="r", allow_pickle=False)
            if a.dtype.str != dtype or list(a.shape) != shape:
                return None
            out[k] = a.view(np.ndarray)  # a plain read-only array over the mapping
        return out
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None


def store(name: str, arrays: Mapping[str, np.ndarray]) -> None:
    """Write entry ``name`` (a temporary folder renamed into place); any failure leaves
    nothing behind and is silent. An entry another process wrote first is kept."""
    root = _folder()
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=root, prefix=f".{name}."))
        try:
            meta: dict[str, object] = {"format": FORMAT, "key": name, "arrays": {}}
            for k, a in arrays.items():
                a = np.ascontiguousarray(a)
                f = tmp / f"{k}.npy"
                np.save(f, a, allow_pickle=False)
                meta["arrays"][k] = [a.dtype.str, list(a.shape), f.stat().st_size]  # type: ignore[index]
            (tmp / "meta.json").write_text(json.dumps(meta), encoding="utf-8")
            try:
                os.rename(tmp, root / name)
            except OSError:  # another process was first (kept), or a broken entry there
                if load(name) is None:
                    shutil.rmtree(root / name, ignore_errors=True)
                    os.rename(tmp, root / name)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    except OSError:
        return
