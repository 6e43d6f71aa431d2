"""Occupancy maps read: a ROS map_server map (YAML + PGM/PNG) or a plain bitmap, as an
:class:`OccupancyGrid` of occupied and unknown cells. Pure functions returning data;
nothing is written. World frame: x right, y up, metres. Turning the cells into polygons is
:mod:`.occupancy`.

Reading (:func:`read_map_yaml`) follows map_server (Nav2 ``nav2_map_server/src/map_io.cpp``,
the ROS ``map_server`` wiki): ``image`` is relative to the YAML's folder; ``resolution`` is
m per cell; ``origin`` = [x, y, yaw] is the pose of the lower-left corner of the lower-left
cell (image row H-1, column 0), yaw counter-clockwise in rad. For every pixel, ``shade`` is
the mean of its R, G, B channels over 255 (in trinary mode the alpha channel, 255 = opaque,
is averaged in too), and ``p = shade`` if ``negate`` else ``p = 1 - shade``
(= (255 - value)/255 for a grey image). The cell value is then

- ``trinary`` (default): 100 if ``p > occupied_thresh``, 0 if ``p < free_thresh``, else -1;
- ``scale``: -1 if the pixel is not opaque, else as trinary, but in-between cells get
  ``rint((p - free_thresh) / (occupied_thresh - free_thresh) * 100)``;
- ``raw``: ``v = round(shade * 255)`` (negate ignored); v in 0..100 is kept, else -1.

Cells are then classed as amcl does with map_server's output: 100 occupied, 0 free, anything
else (-1, and the 1..99 of scale/raw) unknown. :attr:`OccupancyGrid.values` keeps the
map_server values. Keys map_server requires but this reader defaults: ``origin`` [0, 0, 0],
``negate`` 0, ``occupied_thresh`` 0.65, ``free_thresh`` 0.25 (map_saver's defaults); other
keys (e.g. elevation layers) are ignored. A yaw other than 0 is SUPPORTED: the polygons are
rotated by it about the origin.

Pillow reads PGM/PNG; PyYAML reads the YAML (``safe_load``).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import shapely.affinity
import yaml
from PIL import Image, UnidentifiedImageError

Point = tuple[float, float]

MODES = ("trinary", "scale", "raw")
OCCUPIED, FREE, UNKNOWN = 100, 0, -1
DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.25


class MapError(Exception):
    """A map that cannot be read or used: ``str()`` is ``"FILE: key: message"``, or
    ``"FILE:LINE: key: message"`` (``FILE:LINE:COLUMN:`` for a YAML syntax error) where the
    YAML file shows where."""

    def __init__(self, file: str | Path, key: str, message: str, line: int | None = None,
                 column: int | None = None) -> None:
        self.file = str(file)
        self.key = key
        self.message = message
        self.line = line
        self.column = column
        super().__init__(str(self))

    def __str__(self) -> str:
        where = self.file
        if self.line is not None:
            where += f":{self.line}" + (f":{self.column}" if self.column is not None else "")
        return f"{where}: {self.key}: {self.message}"


#: What a map_server YAML holds, ending the messages about one that is not readable as such.
MAP_YAML = ("A ROS map_server YAML holds one 'key: value' per line: image: map.pgm (the PGM or "
            "PNG, relative to the YAML's folder), resolution: 0.05 (m per cell), origin: [x, y, "
            "yaw] (m, m, rad; default [0, 0, 0]), and optionally negate: 0, occupied_thresh: "
            "0.65, free_thresh: 0.25, mode: trinary")


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Cells of a map. Row 0 is the TOP row of the image; column 0 the left.

    ``origin`` = (x m, y m, yaw rad): world pose of the lower-left corner of the lower-left
    cell (row H-1, column 0). ``values`` holds map_server's cell values (-1 unknown, 0..100),
    None for a plain bitmap.
    """

    occupied: np.ndarray  # bool (H, W)
    unknown: np.ndarray  # bool (H, W), disjoint from occupied
    resolution: float  # m per cell
    origin: tuple[float, float, float]
    source: str
    values: np.ndarray | None = None  # int8 (H, W)
    mode: str = "trinary"
    image: str | None = None  # the image file read (a YAML map's ``image:``, resolved)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns)."""
        return self.occupied.shape  # type: ignore[return-value]

    def affine(self) -> tuple[float, float, float, float, float, float]:
        """shapely ``affine_transform`` matrix from pixel coordinates to world (m).

        Pixel coordinates: u = column, v = H - row (y up), so a cell spans one unit square;
        world = origin + R(yaw) * resolution * (u, v).
        """
        x0, y0, yaw = self.origin
        c, s = math.cos(yaw) * self.resolution, math.sin(yaw) * self.resolution
        return (c, -s, s, c, x0, y0)

    def cell_centre(self, row: int, col: int) -> Point:
        """World coordinates (m) of the centre of cell (row, col)."""
        a, b, d, e, xo, yo = self.affine()
        u, v = col + 0.5, self.shape[0] - row - 0.5
        return (a * u + b * v + xo, d * u + e * v + yo)

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """(row, col) of the cell holding world point (x, y) m, or None outside the map."""
        x0, y0, yaw = self.origin
        dx, dy = x - x0, y - y0
        c, s = math.cos(yaw), math.sin(yaw)
        u = (c * dx + s * dy) / self.resolution
        v = (-s * dx + c * dy) / self.resolution
        h, w = self.shape
        if not (0.0 <= u < w and 0.0 <= v < h):
            return None
        return (h - 1 - int(math.floor(v)), int(math.floor(u)))

    def extent(self) -> tuple[float, float, float, float]:
        """World bounding box of the map (min x, min y, max x, max y), m."""
        h, w = self.shape
        box = shapely.affinity.affine_transform(shapely.box(0, 0, w, h), self.affine())
        return tuple(float(b) for b in box.bounds)  # type: ignore[return-value]


def cell_values(shade: np.ndarray, alpha: np.ndarray | None, mode: str, negate: bool,
                occupied_thresh: float, free_thresh: float) -> np.ndarray:
    """map_server cell values (int8: -1, 0..100) from pixel shades (0..1, 1 = white).

    ``shade`` is the mean of R, G, B over 255; ``alpha`` the opacity 0..1 or None.
    Semantics of Nav2 map_io.cpp ``loadMapFromFile`` (module docstring).
    """
    if mode == "raw":
        v = np.rint(shade * 255.0)
        return np.where((v >= 0) & (v <= 100), v, UNKNOWN).astype(np.int8)
    if mode == "trinary" and alpha is not None:
        shade = (shade * 3.0 + alpha) / 4.0  # alpha averaged in with R, G, B
    p = shade if negate else 1.0 - shade
    out = np.full(shade.shape, UNKNOWN, dtype=np.int8)
    if mode == "scale":
        mid = np.rint((p - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
        out[:] = np.clip(mid, 0, 100).astype(np.int8)
    out[p > occupied_thresh] = OCCUPIED
    out[p < free_thresh] = FREE
    if mode == "scale" and alpha is not None:
        out[alpha < 1.0] = UNKNOWN
    return out


def _read_image(path: Path, file: str | Path, key: str, levels: bool = False
                ) -> tuple[np.ndarray, np.ndarray | None]:
    """(shade 0..1, alpha 0..1 or None) of an image file; MapError naming ``key`` if not one.
    With ``levels``, an 8-bit grey image without alpha (a PGM) comes back as its uint8
    levels instead (shade = levels / 255)."""
    if not path.is_file():
        raise MapError(file, key, f"image file {path} does not exist (a PGM or PNG; a relative "
                                  "path is taken from the YAML file's folder)")
    try:
        with Image.open(path) as im:
            im.load()
            mode = im.mode
            if mode in ("I;16", "I;16B", "I;16L", "I"):
                a = np.asarray(im, dtype=np.float64)
                return a / (65535.0 if a.max(initial=0) > 255 or "16" in mode else 255.0), None
            has_alpha = mode in ("RGBA", "LA", "PA") or "transparency" in im.info
            if mode == "L" and not has_alpha:
                if levels:
                    return np.asarray(im, dtype=np.uint8), None
                return np.asarray(im, dtype=np.float64) / 255.0, None
            rgba = np.asarray(im.convert("RGBA"), dtype=np.float64) / 255.0
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError,
            Image.DecompressionBombError) as e:
        raise MapError(file, key, f"{path} is not an image Pillow can read (PGM or PNG "
                                  f"expected): {e}") from None
    shade = rgba[..., :3].mean(axis=2)
    return shade, (rgba[..., 3] if has_alpha else None)


#: The numeric keys: what each one is, with an example line.
_NUMBERS = {"resolution": "the cell size in m per cell, e.g. resolution: 0.05",
            "occupied_thresh": "a probability in [0, 1], e.g. occupied_thresh: 0.65",
            "free_thresh": "a probability in [0, 1], e.g. free_thresh: 0.25"}


def _number(doc: dict[str, Any], key: str, file: Path, default: float | None,
            lines: dict[str, int]) -> float:
    if key not in doc:
        if default is None:
            raise MapError(file, key, f"missing{_typo(doc, key)}; give {_NUMBERS[key]}. "
                           + MAP_YAML)
        return default
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise MapError(file, key, f"{v!r} is not a number; give {_NUMBERS[key]}",
                       lines.get(key))
    return float(v)


def _typo(doc: dict[str, Any], key: str) -> str:
    """`` ('resolutoin' is there: a typo?)`` when a key of the file is close to ``key``."""
    close = difflib.get_close_matches(key, [k for k in doc if isinstance(k, str)], n=1,
                                      cutoff=0.75)
    return f" ({close[0]!r} is there: a typo?)" if close else ""


def _yaml_words(e: yaml.YAMLError, text: str) -> tuple[str, int | None, int | None]:
    """A YAML syntax error in plain words, with its line and column (1-based) when the
    parser gives them: PyYAML's own message spans several lines and quotes the text."""
    if isinstance(e, yaml.reader.ReaderError):
        line = text.count("\n", 0, e.position) + 1
        column = e.position - (text.rfind("\n", 0, e.position) + 1) + 1
        return (f"a control character (code {e.character!r}) YAML does not allow", line,
                column)
    if not isinstance(e, yaml.MarkedYAMLError):
        return " ".join(str(e).split()), None, None
    context, problem = e.context or "", e.problem or ""
    mark = e.problem_mark
    if e.context_mark is not None and ("end of stream" in problem or "<stream end>" in problem
                                       or "could not find expected ':'" in problem):
        mark = e.context_mark  # where the unclosed thing opened, not the end of the file
    if "'\\t'" in problem:  # "found character '\\t' that cannot start any token"
        words = "a tab character; YAML indents with spaces only"
    elif "found character" in problem:
        words = (f"{problem.split('found character ')[1].split(' that')[0]} cannot start a "
                 "value; quote the value")
    elif "mapping values are not allowed" in problem:
        words = ("a ':' where no key can start: a key indented deeper than the key above it, "
                 "or a value holding ': ' (quote such a value)")
    elif "quoted scalar" in context:
        words = "a quoted value that is never closed"
    elif "flow sequence" in context:
        words = "a '[' list not closed with ']' (or its items not separated by ',')"
    elif "flow mapping" in context:
        words = "a '{' mapping not closed with '}' (or its items not separated by ',')"
    elif "simple key" in context:
        words = "a line that is not 'key: value' (no ':' after the key)"
    elif "block mapping" in context:
        found = problem.split("but found ")[-1]
        found = {"'<block sequence start>'": "a '- ' list item", "'-'": "a '- ' list item",
                 "'<block mapping start>'": "an indented key"}.get(found, found)
        words = (f"{found} out of place: the indentation does not line up with the keys "
                 "above (every key starts in the first column; a list is written [a, b, c])")
    elif "undefined alias" in problem:
        words = ("a '*' value, which YAML reads as a reference to an anchor that is not "
                 "defined; quote the value")
    elif "constructor for the tag" in problem:
        words = "a '!!' tag, which a map YAML has no use for (plain values only)"
    elif "single document" in context:
        words = "more than one YAML document ('---'); a map YAML is one"
    else:
        words = " ".join(f"{context} {problem}".split())
    if mark is None:
        return words, None, None
    return words, mark.line + 1, mark.column + 1


def _load_yaml(file: Path) -> tuple[Any, dict[str, int]]:
    """The YAML's document (``yaml.safe_load``) and the line of each top-level key."""
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as e:
        raise MapError(file, "yaml", f"cannot read the file: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise MapError(file, "yaml", f"not UTF-8 text (byte {e.object[e.start]:#04x} at "
                       f"offset {e.start}), so no YAML: is it the map's image rather than its "
                       f"YAML? {MAP_YAML}") from None
    try:
        loader = yaml.SafeLoader(text)  # (a control character is refused here already)
        try:
            node = loader.get_single_node()
            doc = loader.construct_document(node) if node is not None else None
        finally:
            loader.dispose()
    except yaml.YAMLError as e:
        words, line, column = _yaml_words(e, text)
        raise MapError(file, "yaml", f"not valid YAML: {words}. {MAP_YAML}", line,
                       column) from None
    lines = {}
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            if isinstance(k, yaml.ScalarNode):
                lines[k.value] = v.start_mark.line + 1
    if not isinstance(doc, dict):
        what = {list: "a list ('- ' items)", str: "a single string", int: "a single number",
                float: "a single number", type(None): "nothing (it is empty)"
                }.get(type(doc), type(doc).__name__)
        raise MapError(file, "yaml", f"holds {what}, not a mapping of keys. {MAP_YAML}",
                       node.start_mark.line + 1 if node is not None else None)
    return doc, lines


#: Largest map resolution accepted, m per cell: 10 m cells are no floor plan (1e300 overflowed
#: the vectorising).
MAX_RESOLUTION = 10.0


def read_map_yaml(path: str | Path) -> OccupancyGrid:
    """Read a ROS map_server map (YAML + PGM/PNG) with map_server's semantics."""
    file = Path(path)
    doc, lines = _load_yaml(file)
    if "image" not in doc:
        raise MapError(file, "image", f"missing{_typo(doc, 'image')}; give the image file "
                       f"(PGM or PNG), e.g. image: map.pgm. {MAP_YAML}")
    if not isinstance(doc["image"], str) or not doc["image"]:
        raise MapError(file, "image", f"{doc['image']!r} is not a file name; give the image "
                       "file (PGM or PNG), e.g. image: map.pgm", lines.get("image"))
    resolution = _number(doc, "resolution", file, None, lines)
    if not 0 < resolution <= MAX_RESOLUTION:
        raise MapError(file, "resolution", f"{resolution} m per cell; must be > 0 and at most "
                       f"{MAX_RESOLUTION:g} (a floor plan's cells are centimetres)",
                       lines.get("resolution"))
    origin = doc.get("origin", [0.0, 0.0, 0.0])
    if (not isinstance(origin, list) or len(origin) != 3
            or any(isinstance(o, bool) or not isinstance(o, int | float) or not math.isfinite(o)
                   for o in origin)):
        raise MapError(file, "origin", f"{origin!r}; expected [x, y, yaw] (m, m, rad), "
                                       "e.g. [-10.0, -10.0, 0.0]", lines.get("origin"))
    negate = doc.get("negate", 0)
    if negate not in (0, 1) and not isinstance(negate, bool):
        raise MapError(file, "negate", f"{negate!r}; expected 0 or 1", lines.get("negate"))
    occ = _number(doc, "occupied_thresh", file, DEFAULT_OCCUPIED_THRESH, lines)
    free = _number(doc, "free_thresh", file, DEFAULT_FREE_THRESH, lines)
    for key, v in (("occupied_thresh", occ), ("free_thresh", free)):
        if not 0.0 <= v <= 1.0:
            raise MapError(file, key, f"{v}; a probability in [0, 1] is expected",
                           lines.get(key))
    if free >= occ:
        raise MapError(file, "free_thresh", f"{free} is not below occupied_thresh {occ}; "
                                            "expected free_thresh < occupied_thresh",
                       lines.get("free_thresh"))
    mode = doc.get("mode", "trinary")
    if mode not in MODES:
        raise MapError(file, "mode", f"{mode!r}; expected one of {', '.join(MODES)}",
                       lines.get("mode"))
    image = Path(doc["image"])
    if not image.is_absolute():
        image = file.parent / image
    try:
        shade, alpha = _read_image(image, file, "image", levels=True)
    except MapError as e:
        raise MapError(file, "image", e.message, lines.get("image")) from None
    if shade.dtype == np.uint8:  # 256 levels: each one's value once, the same expression
        lut = cell_values(np.arange(256, dtype=np.float64) / 255.0, None, mode, bool(negate),
                          occ, free)
        values = lut[shade]
    else:
        values = cell_values(shade, alpha, mode, bool(negate), occ, free)
    return _grid(values == OCCUPIED, (values != OCCUPIED) & (values != FREE), resolution,
                 (float(origin[0]), float(origin[1]), float(origin[2])), str(file), values, mode,
                 str(image))


def read_bitmap(path: str | Path, size: tuple[float, float] | None = None,
                resolution: float | None = None, origin: Point = (0.0, 0.0)) -> OccupancyGrid:
    """A plain image as a map: dark (shade < 0.5) = occupied, everything else free.

    Give exactly one of ``size`` (width, height of the whole image, m; cells must come out
    square within 1%) or ``resolution`` (m per pixel). ``origin`` = world position (m) of
    the image's lower-left corner; no yaw. A transparent pixel counts as white.
    """
    file = Path(path)
    if (size is None) == (resolution is None):
        raise MapError(file, "size", "give exactly one of size (W, H in m) or resolution "
                                     "(m per pixel)")
    shade, alpha = _read_image(file, file, "image")
    if alpha is not None:
        shade = shade * alpha + (1.0 - alpha)  # composite over white
    h, w = shade.shape
    if size is not None:
        sw, sh = size
        if not (sw > 0 and sh > 0):
            raise MapError(file, "size", f"{size!r}; width and height must be > 0 m")
        resolution = sw / w
        if abs(sh / h - resolution) > 0.01 * resolution:
            raise MapError(file, "size", f"{sw} x {sh} m over {w} x {h} px gives cells "
                                         f"{sw / w:.4g} x {sh / h:.4g} m; cells must be square, "
                                         f"e.g. size ({sw}, {sw * h / w:.4g})")
    assert resolution is not None
    if not (0 < resolution <= MAX_RESOLUTION):
        raise MapError(file, "resolution", f"{resolution} m per pixel; must be > 0 and at most "
                       f"{MAX_RESOLUTION:g} (a floor plan's pixels are centimetres)")
    occupied = shade < 0.5
    return _grid(occupied, np.zeros_like(occupied), float(resolution),
                 (float(origin[0]), float(origin[1]), 0.0), str(file), None, "bitmap", str(file))


def _grid(occupied: np.ndarray, unknown: np.ndarray, resolution: float,
          origin: tuple[float, float, float], source: str, values: np.ndarray | None,
          mode: str, image: str | None = None) -> OccupancyGrid:
    for a in (occupied, unknown, values):
        if a is not None:
            a.setflags(write=False)
    return OccupancyGrid(occupied, unknown, resolution, origin, source, values, mode, image)
