"""Route planner speed on warehouse-sized floors (nomad_pymunk.control.route).

Three maps, each 30 x 50 m:

* ``synthetic``: outer walls, 13 rows of racks (long thin rectangles with cross-aisles),
  pillars, about 400 polygons, rasterised by :class:`RouteMap` at 0.05 m;
* ``warehouse@0.03``: the real Nav2 warehouse map (the package's
  ``worlds/maps/warehouse.pgm``, ROS map_server format; ``--maps DIR`` for another) read
  here, pixel grid used as is (occupied = not free: a pixel is free when its occupancy
  (255 - v) / 255 is below ``free_thresh``; unknown counts as occupied);
* ``warehouse@0.06``: the same, 2 x 2 pixels per cell (occupied if any pixel is);
* ``warehouse-poly@0.05``: the same map vectorised into polygons (contours), planned with
  exact shapely leg checks, as a map import would hand it over.

Then a sweep: is a 0.8 m door passable at each grid resolution, wherever it falls on the grid.

For each: the map build time (once per map), the time of a route across the whole floor,
and of a re-route with a 1.2 m box across its first long leg. Target: a route < 1 s.
Run: ``PYTHONPATH=$PWD python tools/bench_route.py [--maps DIR]``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import shapely
from PIL import Image

from nomad_pymunk.control.route import NoRoute, RouteMap

#: The maps shipped with the package (the warehouse is read from here by default).
MAPS = Path(__file__).resolve().parent.parent / "nomad_pymunk" / "worlds" / "maps"


def box(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def synthetic_warehouse() -> list[list[tuple[float, float]]]:
    """About 400 polygons on [0, 30] x [0, 50] m: outer walls, 13 rows of back-to-back racks
    (2.4 x 0.5 m each, aisles 2.6 m, cross-aisles 1.2 m), pillars in the aisles every 3.6 m,
    pallets along the end walls."""
    polys = [box(0, 0, 30, 0.2), box(0, 49.8, 30, 50), box(0, 0, 0.2, 50), box(29.8, 0, 30, 50)]
    for r in range(13):
        y = 2.0 + r * 3.6
        x = 2.0
        while x < 27.0:
            polys.append(box(x, y, x + 2.4, y + 0.5))
            polys.append(box(x, y + 0.5, x + 2.4, y + 1.0))
            x += 2.4 + 1.2
    for r in range(12):
        for c in range(8):
            x, y = 3.9 + 3.6 * c, 3.0 + 3.6 * r + 1.8
            polys.append(box(x - 0.15, y - 0.15, x + 0.15, y + 0.15))
    for k in range(120):  # deterministic clutter
        x = 0.6 + (k * 7.31) % 28.5
        y = 0.4 + 0.5 * (k % 3) if k % 2 else 48.3 + 0.5 * (k % 3)
        polys.append(box(x, y, x + 0.3, y + 0.3))
    return polys


def vectorise(occ: np.ndarray, res: float, origin: tuple[float, float]) -> list[shapely.Polygon]:
    """Polygons (m, world) of the occupied regions of a grid (row 0 at the bottom): the
    0.5 contours (skimage.measure.find_contours) through the pixel centres, simplified to
    2 cm. Holes are not made: a polygon is each closed contour."""
    from skimage import measure

    pad = np.pad(occ, 1, constant_values=False).astype(float)
    out = []
    for c in measure.find_contours(pad, 0.5):
        xy = np.column_stack(
            [origin[0] + (c[:, 1] - 0.5) * res, origin[1] + (c[:, 0] - 0.5) * res]
        )
        p = shapely.Polygon(xy)
        out.append((p if p.is_valid else shapely.make_valid(p)).simplify(0.02))
    return out


def door_sweep() -> None:
    """Is a 0.8 m door in a 0.1 m wall passable (radius 0.225 + margin 0.1 m), for ten
    sub-cell placements of the door, at each resolution? And the route's clearance."""
    from nomad_pymunk.control.route import RouteError

    print("0.8 m door, 10 sub-cell placements: passable / route clearance min (m)")
    for res in (0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.1):
        ok, clear = 0, []
        for k in range(10):
            c = k * res / 10
            walls = [box(-5, -0.05, c - 0.4, 0.05), box(c + 0.4, -0.05, 5, 0.05)]
            m = RouteMap(walls, ((-5, -4), (5, 4)), resolution=res)
            try:
                r = m.plan((-1.0, -2.0), (1.5, 2.0))
            except (NoRoute, RouteError):
                continue
            ok += 1
            clear.append(r.clearance)
        cl = f"{min(clear):.3f}" if clear else "-"
        print(f"  res {res:.2f} m: {ok}/10 passable, clearance min {cl}")


def load_pgm_free(path: Path) -> tuple[np.ndarray, float, tuple[float, float]]:
    """(occupied grid with row 0 at the bottom, resolution m, origin (x, y) m) of a ROS map;
    only the keys this benchmark needs are read."""
    meta: dict[str, str] = {}
    for line in path.read_text().splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            meta[k.strip()] = v.strip()
    img = np.asarray(Image.open(path.parent / meta["image"]), dtype=float)
    occ_p = (255.0 - img) / 255.0 if meta.get("negate", "0") == "0" else img / 255.0
    free = occ_p < float(meta["free_thresh"])
    origin = [float(v) for v in meta["origin"].strip("[]").split(",")]
    return ~free[::-1], float(meta["resolution"]), (origin[0], origin[1])


def pool2(occ: np.ndarray) -> np.ndarray:
    ny, nx = (occ.shape[0] // 2) * 2, (occ.shape[1] // 2) * 2
    o = occ[:ny, :nx]
    return o[0::2, 0::2] | o[1::2, 0::2] | o[0::2, 1::2] | o[1::2, 1::2]


def far_free_pair(m: RouteMap) -> tuple[tuple[float, float], tuple[float, float]]:
    """Two free cells far apart (m, world): the free cells nearest to two opposite corners
    of the bounds, among those in the biggest connected free region."""
    from scipy import ndimage

    lab, n = ndimage.label(m.free)
    big = np.argmax(np.bincount(lab.ravel())[1:]) + 1
    ii, jj = np.nonzero(lab == big)
    pts = np.column_stack([m._x0 + (jj + 0.5) * m.resolution, m._y0 + (ii + 0.5) * m.resolution])
    (x0, y0), (x1, y1) = m.bounds
    a = pts[np.argmin(np.hypot(pts[:, 0] - x0, pts[:, 1] - y0))]
    b = pts[np.argmin(np.hypot(pts[:, 0] - x1, pts[:, 1] - y1))]
    return (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))


def run(name: str, build) -> None:
    t0 = time.perf_counter()
    m = build()
    t_build = time.perf_counter() - t0
    start, goal = far_free_pair(m)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        r = m.plan(start, goal)
        times.append(time.perf_counter() - t0)
    # a box across the longest leg, at its middle
    legs = list(zip(r.waypoints[:-1], r.waypoints[1:], strict=True))
    a, b = max(legs, key=lambda ab: math.dist(*ab))
    mid = shapely.Point((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
    t0 = time.perf_counter()
    try:
        r2 = m.plan(start, goal, blocked=[mid.buffer(0.6, cap_style="square")])
        rerouted = f"{len(r2.waypoints)} waypoints, {r2.length:.2f} m"
    except NoRoute as e:
        rerouted = f"NoRoute: {e.reason}"
    t_re = time.perf_counter() - t0
    t0 = time.perf_counter()
    spans = m.narrow_spans(r.waypoints)
    t_sp = time.perf_counter() - t0
    ny, nx = m.free.shape
    print(
        f"{name:16s} grid {nx}x{ny} ({nx * ny / 1e6:.2f} M cells) build {t_build:.2f} s | "
        f"route {start[0]:.1f},{start[1]:.1f} -> {goal[0]:.1f},{goal[1]:.1f}: "
        f"median {1e3 * np.median(times):.0f} ms, {len(r.waypoints)} waypoints, "
        f"{r.length:.1f} m, clearance {r.clearance:.3f} m | re-route {1e3 * t_re:.0f} ms "
        f"({rerouted}) | narrow_spans {1e3 * t_sp:.0f} ms ({len(spans)} spans)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", type=Path, default=MAPS,
                    help="folder holding warehouse.yaml and its image (default: the shipped maps)")
    maps = ap.parse_args().maps
    polys = synthetic_warehouse()
    print(f"synthetic warehouse: {len(polys)} polygons")
    run("synthetic@0.05", lambda: RouteMap(polys, ((0, 0), (30, 50)), resolution=0.05))
    if (maps / "warehouse.yaml").exists():
        occ, res, origin = load_pgm_free(maps / "warehouse.yaml")
        print(f"warehouse.pgm: {occ.shape[1]}x{occ.shape[0]} px at {res} m, "
              f"{occ.mean():.1%} not free")
        run("warehouse@0.03", lambda: RouteMap.from_occupancy(occ, res, origin))
        run("warehouse@0.06", lambda: RouteMap.from_occupancy(pool2(occ), 2 * res, origin))
        t0 = time.perf_counter()
        wpolys = vectorise(occ, res, origin)
        t_vec = time.perf_counter() - t0
        ny, nx = occ.shape
        wb = (origin, (origin[0] + nx * res, origin[1] + ny * res))
        print(f"warehouse.pgm vectorised: {len(wpolys)} polygons, "
              f"{sum(len(shapely.get_coordinates(p)) for p in wpolys)} vertices ({t_vec:.2f} s)")
        run("warehouse-poly@0.05", lambda: RouteMap(wpolys, wb, resolution=0.05))
    else:
        print(f"no {maps / 'warehouse.yaml'}: real-map rows skipped")
    door_sweep()


if __name__ == "__main__":
    main()
