"""``nomad-sim generate``: procedural worlds for Monte Carlo studies.

Kinds (all lengths in m):

- ``scattered``: 6-12 circles, convex and concave polygons in a 14 x 7 m walled room;
- ``corridor``: a 12-16 m corridor, 2.4-3.2 m wide, bumps from both walls, a few poles;
- ``maze-lite``: 3 x 2 rooms of 3 m behind thin walls with doors, a few pillars;
- ``paper-random``: the paper's setting: start at the origin, goal 6-10 m along +x, one to
  three obstacles (box, L-block, pole) across or beside the straight line, no walls;
- ``office``: one 20 x 12 m floor: rooms along one corridor, or along two crossing ones,
  doors 0.8-1.2 m wide, furniture in the rooms, start and goal in different rooms
  (:func:`office`).

Mapped and unmapped (``obstacle.mapped``): a building's walls are part of the robot's
prior map, what stands in the rooms is not. The walls of ``maze-lite`` and ``office`` and
the wall bumps of ``corridor`` are ``mapped = true`` (with anything mapped, the bounds walls
are in the map too); pillars, poles and furniture stay unmapped, found by the sonar only.

Every world is checked, not hoped: it validates, its obstacles do not overlap, start and
goal are in free space, :mod:`nomad_pymunk.passage` finds a collision-free path for the
robot disc (or for ``clearance`` m if given), and :func:`nomad_pymunk.lint.lint` has no
warning. A candidate failing any check is thrown away and drawn again (at most
``MAX_TRIES`` times). Coordinates are rounded to mm before the checks, so what is checked
is what is written, and ``load(to_toml(spec)) == spec``.

World ``i`` of seed ``S`` is drawn from ``numpy.random.SeedSequence(S, spawn_key=(i,))``:
it is the same whatever ``--count`` is, on every machine.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .. import worldfile
from ..errors import UsageError
from ..worldfile import WorldSpec, lint, passage
from . import GENERATOR_KINDS
from .office import office

MAX_TRIES = 200
#: Door width in maze-lite walls, m (the robot with its safety distance needs about 1.1).
DOOR = 1.4
Raw = dict[str, Any]
Rng = np.random.Generator


# --------------------------------------------------------------------------- shapes


def convex_polygon(rng: Rng, c: tuple[float, float], size: float) -> list[list[float]]:
    """A random convex polygon within ``size`` m of c (convex hull of 3-7 points)."""
    while True:
        k = int(rng.integers(3, 8))
        a = np.sort(rng.uniform(0, 2 * math.pi, k))
        r = size * rng.uniform(0.6, 1.0, k)
        hull = _hull([(c[0] + ri * math.cos(ai), c[1] + ri * math.sin(ai))
                      for ai, ri in zip(a, r, strict=True)])
        if len(hull) >= 3 and _area(hull) > 0.2 * size * size:
            return [list(p) for p in hull]


def star_polygon(rng: Rng, c: tuple[float, float], size: float) -> list[list[float]]:
    """A random concave star-shaped polygon (simple: vertices sorted by angle about c)."""
    k = 2 * int(rng.integers(3, 6))
    a = np.linspace(0, 2 * math.pi, k, endpoint=False) + rng.uniform(-0.2, 0.2, k)
    a += rng.uniform(0, 2 * math.pi)
    r = np.where(np.arange(k) % 2 == 0, 1.0, rng.uniform(0.35, 0.6, k)) * size
    return [[c[0] + ri * math.cos(ai), c[1] + ri * math.sin(ai)]
            for ai, ri in zip(a, r, strict=True)]


def ell_polygon(rng: Rng, c: tuple[float, float], size: float) -> list[list[float]]:
    """A random L-shaped (concave) block, rotated, within ``size`` m of c."""
    w, h = rng.uniform(0.8, 1.4, 2) * size
    t = rng.uniform(0.3, 0.5) * min(w, h)
    pts = [(0, 0), (w, 0), (w, t), (t, t), (t, h), (0, h)]
    th = rng.uniform(0, 2 * math.pi)
    ct, st = math.cos(th), math.sin(th)
    return [[c[0] + (x - w / 2) * ct - (y - h / 2) * st, c[1] + (x - w / 2) * st + (y - h / 2) * ct]
            for x, y in pts]


def random_obstacle(rng: Rng, c: tuple[float, float], size: float) -> Raw:
    """One of: circle, convex polygon, star polygon, L-block (each a quarter of the time)."""
    pick = int(rng.integers(4))
    if pick == 0:
        return {"circle": {"center": list(c), "radius": size * rng.uniform(0.5, 1.0)}}
    maker = (convex_polygon, star_polygon, ell_polygon)[pick - 1]
    return {"polygon": maker(rng, c, size)}


def _hull(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Convex hull, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(set(pts))

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return lower[:-1] + upper[:-1]


def _area(poly: list[tuple[float, float]]) -> float:
    return abs(sum(poly[i][0] * poly[i - 1][1] - poly[i - 1][0] * poly[i][1]
                   for i in range(len(poly)))) / 2


def _rect(x0: float, y0: float, x1: float, y1: float) -> Raw:
    return {"polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}


def _mapped(ob: Raw) -> Raw:
    """The obstacle as part of the building (``mapped = true``)."""
    return {**ob, "mapped": True}


def _scatter(rng: Rng, n: int, lo: tuple[float, float], hi: tuple[float, float],
             sizes: tuple[float, float], keep_clear: list[tuple[float, float]],
             clear: float, taken: list[tuple[float, float, float]] | None = None) -> list[Raw]:
    """n obstacles at random centres in lo..hi, bounding discs apart by 0.1 m and ``clear``
    m away from the points to keep clear."""
    taken = [] if taken is None else taken
    out = []
    for _ in range(50 * n):
        if len(out) == n:
            break
        size = float(rng.uniform(*sizes))
        c = (float(rng.uniform(lo[0], hi[0])), float(rng.uniform(lo[1], hi[1])))
        if any(math.dist(c, p) < size + clear for p in keep_clear):
            continue
        if any(math.dist(c, (x, y)) < size + s + 0.1 for x, y, s in taken):
            continue
        taken.append((c[0], c[1], size))
        out.append(random_obstacle(rng, c, size))
    return out


# --------------------------------------------------------------------------- kinds


def scattered(rng: Rng) -> Raw:
    """Mixed obstacles scattered in a 14 x 7 m walled room; the robot knows the room's walls
    (``bounds.mapped``), not the obstacles."""
    start = [1.0, float(rng.uniform(1.0, 6.0))]
    goal = [13.0, float(rng.uniform(1.0, 6.0))]
    obs = _scatter(rng, int(rng.integers(6, 13)), (2.5, 0.5), (11.5, 6.5), (0.25, 0.8),
                   [tuple(start), tuple(goal)], 0.8)
    return {"robot": {"start": start, "goal": goal},
            "bounds": {"min": [0.0, 0.0], "max": [14.0, 7.0], "mapped": True},
            "obstacle": obs}


def corridor(rng: Rng) -> Raw:
    """A corridor with bumps from alternating walls (part of the walls: mapped) and a few
    poles (unmapped)."""
    length = float(rng.uniform(12.0, 16.0))
    half = float(rng.uniform(1.2, 1.6))
    obs: list[Raw] = []
    x, side = 2.5, int(rng.integers(2)) * 2 - 1
    while x < length - 3.0:
        w = float(rng.uniform(0.5, 1.5))
        depth = float(rng.uniform(0.4, 2 * half - 1.2))
        wall = side * half
        tip = wall - side * depth
        if rng.uniform() < 0.5:
            obs.append(_mapped(_rect(x, min(wall, tip), x + w, max(wall, tip))))
        else:  # a triangular bump
            apex = x + w * float(rng.uniform(0.2, 0.8))
            obs.append(_mapped({"polygon": [[x, wall], [x + w, wall], [apex, tip]]}))
        x += w + float(rng.uniform(1.2, 3.0))
        side = -side
    for _ in range(int(rng.integers(0, 3))):
        cx = float(rng.uniform(3.0, length - 3.0))
        if all(cx < min(v[0] for v in o["polygon"]) - 1.0 or cx > max(v[0] for v in o["polygon"])
               + 1.0 for o in obs if "polygon" in o):
            obs.append({"circle": {"center": [cx, float(rng.uniform(-0.3, 0.3) * half)],
                                   "radius": float(rng.uniform(0.05, 0.25))}})
    return {"robot": {"start": [0.8, 0.0], "goal": [length - 0.8, 0.0]},
            "bounds": {"min": [0.0, -half], "max": [length, half]}, "obstacle": obs}


def maze_lite(rng: Rng) -> Raw:
    """3 x 2 rooms of 3 m; interior walls 0.15 m thick (mapped), most with a door; some
    pillars (unmapped)."""
    cell, nx, ny, t = 3.0, 3, 2, 0.15
    obs: list[Raw] = []

    def wall(a: float, b: float, at: float, vertical: bool) -> None:
        """Wall pieces along [a, b] at ``at``, leaving a door or not."""
        pieces = [(a + 0.1, b - 0.1)]
        if rng.uniform() < 0.75:
            d = float(rng.uniform(a + 0.3, b - 1.7))
            pieces = [(a + 0.1, d), (d + DOOR, b - 0.1)]
        for p, q in pieces:
            if q - p > 0.05:
                obs.append(_mapped(_rect(at - t / 2, p, at + t / 2, q) if vertical
                                   else _rect(p, at - t / 2, q, at + t / 2)))

    for i in range(1, nx):
        for j in range(ny):
            if rng.uniform() < 0.8:
                wall(j * cell, (j + 1) * cell, i * cell, vertical=True)
    for j in range(1, ny):
        for i in range(nx):
            if rng.uniform() < 0.8:
                wall(i * cell, (i + 1) * cell, j * cell, vertical=False)
    start, goal = [cell / 2, cell / 2], [(nx - 0.5) * cell, (ny - 0.5) * cell]
    if rng.uniform() < 0.5:
        start, goal = [cell / 2, (ny - 0.5) * cell], [(nx - 0.5) * cell, cell / 2]
    for i in range(nx):
        for j in range(ny):
            if rng.uniform() < 0.4:
                c = ((i + 0.5) * cell + float(rng.uniform(-0.8, 0.8)),
                     (j + 0.5) * cell + float(rng.uniform(-0.8, 0.8)))
                if min(math.dist(c, start), math.dist(c, goal)) > 1.0:
                    obs.append(random_obstacle(rng, c, float(rng.uniform(0.15, 0.4))))
    return {"robot": {"start": start, "goal": goal},
            "bounds": {"min": [0.0, 0.0], "max": [nx * cell, ny * cell]}, "obstacle": obs}


def paper_random(rng: Rng) -> Raw:
    """The paper's setting: one obstacle across the straight line, maybe one or two more."""
    length = float(rng.uniform(6.0, 10.0))
    obs: list[Raw] = []
    x = float(rng.uniform(2.5, length - 2.5))
    w, h = float(rng.uniform(0.3, 1.2)), float(rng.uniform(0.6, 2.5))
    y0 = -float(rng.uniform(0.1, 0.9)) * h
    pick = int(rng.integers(3))
    if pick == 0:
        obs.append(_rect(x, y0, x + w, y0 + h))
    elif pick == 1:
        obs.append({"circle": {"center": [x, float(rng.uniform(-0.3, 0.3))],
                               "radius": float(rng.uniform(0.15, 0.8))}})
    else:
        obs.append({"polygon": ell_polygon(rng, (x, y0 + h / 2), h / 2)})
    taken = [(x + w / 2, y0 + h / 2, math.hypot(w, h) / 2 + 0.3)]
    obs += _scatter(rng, int(rng.integers(0, 3)), (1.5, -2.0), (length - 1.5, 2.0),
                    (0.2, 0.6), [(0.0, 0.0), (length, 0.0)], 0.8, taken)
    return {"robot": {"start": [0.0, 0.0], "heading_deg": 0.0, "goal": [length, 0.0]},
            "obstacle": obs}


KINDS: dict[str, Callable[[Rng], Raw]] = {
    "scattered": scattered, "corridor": corridor, "maze-lite": maze_lite,
    "paper-random": paper_random, "office": office,
}
assert tuple(KINDS) == GENERATOR_KINDS, "authoring.GENERATOR_KINDS is out of date"


# --------------------------------------------------------------------------- checking


def _rounded(x: Any) -> Any:
    if isinstance(x, float):
        return round(x, 3) + 0.0  # mm; + 0.0 turns -0.0 into 0.0
    if isinstance(x, list | tuple):
        return [_rounded(v) for v in x]
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    return x


def accept(spec: WorldSpec, clearance: float | None = None) -> str | None:
    """None if the world passes every check, else why not."""
    end = passage.blocked_end(spec, clearance)
    if end is not None:
        r = spec.robot.radius if clearance is None else clearance
        return f"the {end[0]} is {end[1]:.3f} m from the nearest surface, less than {r:g} m"
    if not passage.search(spec, clearance).connected:
        return "no collision-free passage"
    warnings = lint.lint(spec)
    return warnings[0].format("candidate") if warnings else None


def generate(kind: str, seed: int, index: int = 0, clearance: float | None = None) -> WorldSpec:
    """World ``index`` of ``kind`` for ``seed``; RuntimeError after MAX_TRIES failures."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
    why = ""
    for attempt in range(MAX_TRIES):
        raw = _rounded(KINDS[kind](rng))
        raw["name"] = f"{kind}-s{seed}-{index:03d}"
        raw["description"] = (f"nomad-sim generate --kind {kind} --seed {seed}: world {index} "
                              f"(draw {attempt + 1}); passage for the robot disc checked.")
        try:
            spec = worldfile.from_dict(raw, raw["name"])
        except worldfile.WorldFileError as e:
            why = str(e).splitlines()[0]
            continue
        if clearance is not None and spec.bounds is not None and 2.0 * clearance >= min(
                spec.bounds.max[0] - spec.bounds.min[0], spec.bounds.max[1] - spec.bounds.min[1]):
            why = (f"a clearance of {clearance:g} m needs a free disc {2 * clearance:g} m wide, "
                   "wider than the world itself")
            break  # no draw of this kind can pass: say so at once
        why = accept(spec, clearance) or ""
        if not why:
            return spec
    raise UsageError(f"{kind} seed {seed} world {index}: no acceptable world in {attempt + 1} "
                     f"draw(s) (last: {why}); ask for less (a smaller --clearance?)")


def write_worlds(kind: str, count: int, seed: int, out: Path, clearance: float | None = None,
                 force: bool = False) -> list[Path]:
    """Generate ``count`` worlds into ``out`` and prove each file loads back equal.

    Without ``force`` a folder that already holds world files is refused before anything
    is written (a Monte Carlo set must not silently mix with another one): FileExistsError
    naming what is there."""
    specs = [generate(kind, seed, i, clearance) for i in range(count)]
    paths = [out / f"{spec.name}.toml" for spec in specs]
    if not force and out.is_dir():
        present = sorted(p.name for p in out.glob("*.toml"))
        if present:
            clash = [p.name for p in paths if p.exists()]
            what = (f"{clash[0]} exists" if clash else
                    f"it already holds {len(present)} world file(s) ({present[0]}, ...)")
            raise FileExistsError(f"{out}: {what}; a generated set would mix with them "
                                  "(use another --out, or --force to write into it anyway)")
    out.mkdir(parents=True, exist_ok=True)
    for spec, path in zip(specs, paths, strict=True):
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(worldfile.to_toml(spec), encoding="utf-8")
        if worldfile.load(tmp) != spec:
            tmp.unlink()
            raise RuntimeError(f"{path}: does not load back as the world generated")
        tmp.replace(path)
    return paths


def cmd_generate(args: argparse.Namespace) -> int:
    """``nomad-sim generate``: print each file written."""
    from ..errors import UsageError

    if args.count < 1:
        raise UsageError("--count must be at least 1")
    try:
        paths = write_worlds(args.kind, args.count, args.seed, Path(args.out), args.clearance,
                             args.force)
    except FileExistsError as e:
        raise UsageError(str(e)) from None
    except ValueError as e:  # a clearance the passage check cannot test (passage.py)
        raise UsageError(f"--clearance {args.clearance}: {e}") from None
    for p in paths:
        print(p)
    print(f"{len(paths)} {args.kind} world(s), seed {args.seed}, in {args.out}", file=sys.stderr)
    return 0
