"""The sonar's compiled geometry (nomad_pymunk/sim/raycast.py) against Chipmunk itself.

``cast_first`` must return what ``cpSpaceSegmentQueryFirst`` returns, bit for bit (shape,
alpha, point, normal), for every ray it does not leave to Chipmunk; ``py_hypot`` must be
Python's ``math.hypot``; and a sonar ring on the raycast path must read exactly what the
Chipmunk path reads, noise on and off, all beams or sequential groups, on random worlds.
Without numba (CI) the raycast functions run as plain Python: the same code, slowly, so
these tests keep to a few hundred rays there. A whole run with the kernels on and off is
compared where numba is installed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymunk._chipmunk_cffi import ffi, lib

from nomad_pymunk import worldfile
from nomad_pymunk.sim import Simulation, raycast
from nomad_pymunk.sim.sonar import SonarRing
from nomad_pymunk.sim.world import SENSE_FILTER, World

try:
    import numba  # noqa: F401

    COMPILED = True
except ImportError:
    COMPILED = False

#: Rays per random world: plain Python is ~1000x slower than the compiled loop.
N_RAYS = 3000 if COMPILED else 300


def _random_world(seed: int, n: int = 40, size: float = 8.0) -> worldfile.WorldSpec:
    """Circles, boxes, thin rotated plates and concave pieces (an L and a notched box,
    ear-clipped into sharing triangles) in a walled ``size`` m square."""
    rng = np.random.default_rng(seed)
    start, goal = (0.4, 0.4), (size - 0.4, size - 0.4)
    obs: list[dict] = []
    while len(obs) < n:
        x, y = rng.uniform(0.5, size - 0.5, 2)
        h = float(rng.uniform(0.03, 0.4))
        if min(math.dist((x, y), start), math.dist((x, y), goal)) < 1.2:
            continue
        kind = len(obs) % 4
        if kind == 0:
            obs.append({"circle": {"center": [x, y], "radius": h}})
        elif kind == 1:
            obs.append({"polygon": [[x - h, y - h], [x + h, y - h], [x + h, y + h],
                                    [x - h, y + h]]})
        elif kind == 2:
            a = rng.uniform(0, math.pi)
            c, s = math.cos(a), math.sin(a)
            obs.append({"polygon": [[x + c * u - s * v, y + s * u + c * v]
                                    for u, v in ((-h, -0.02), (h, -0.02), (h, 0.02),
                                                 (-h, 0.02))]})
        else:
            obs.append({"polygon": [[x, y], [x + 2 * h, y], [x + 2 * h, y + 2 * h],
                                    [x + h, y + 0.5 * h], [x, y + 2 * h]]})
    return worldfile.from_dict({
        "name": f"raycast-{seed}", "robot": {"start": list(start), "goal": list(goal)},
        "obstacle": obs, "bounds": {"min": [0.0, 0.0], "max": [size, size]}})


def _rays(seed: int, n: int, size: float = 8.0) -> tuple[np.ndarray, np.ndarray]:
    """Random rays over the square, 0.1-6.5 m long (C-contiguous (n, 2) starts, ends)."""
    rng = np.random.default_rng(seed + 1000)
    starts = rng.uniform(-0.3, size + 0.3, (n, 2))
    ang = rng.uniform(0.0, 2 * math.pi, n)
    length = rng.uniform(0.1, 6.5, n)
    ends = starts + np.stack([np.cos(ang), np.sin(ang)], 1) * length[:, None]
    return starts, np.ascontiguousarray(ends)


@pytest.mark.parametrize(("seed", "r2"), [(0, 0.02), (1, 0.0), (2, 0.01), (3, 0.02)])
def test_cast_first_is_chipmunks(seed: int, r2: float) -> None:
    space = World(_random_world(seed)).space
    table = raycast.shape_table(space, SENSE_FILTER)
    assert table is not None
    starts, ends = _rays(seed, N_RAYS)
    shape, res = raycast.cast_first(starts, ends, r2, 5, table.kind, table.bb, table.geo,
                                    table.rad, table.vptr, table.verts, table.norms)
    info = ffi.new("cpSegmentQueryInfo *")
    filt = ffi.new("cpShapeFilter *", SENSE_FILTER)[0]
    left, hits, at_zero = 0, 0, 0
    for j in range(len(starts)):
        got = lib.cpSpaceSegmentQueryFirst(space._space, tuple(starts[j]), tuple(ends[j]), r2,
                                           filt, info)
        if shape[j] == -2:  # left to Chipmunk: fine, as long as it is rare
            left += 1
            continue
        if got == ffi.NULL:
            assert shape[j] == -1, j
            continue
        hits += 1
        at_zero += info.alpha == 0.0
        assert (int(shape[j]), *res[j].tolist()) == (
            table.index[got], info.alpha, info.point.x, info.point.y, info.normal.x,
            info.normal.y), j
    assert hits > len(starts) // 3
    assert left <= 0.05 * len(starts)
    if r2 > 0.0 and COMPILED:
        assert at_zero > 0  # some rays started within the sweep radius (alpha 0)


def test_py_hypot_is_pythons() -> None:
    rng = np.random.default_rng(7)
    n = 200_000 if COMPILED else 5_000
    xs = np.concatenate([rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n),
                         rng.standard_normal(n), [0.0, -0.0, 3.0, 1e-310, 5e-324, math.inf]])
    ys = np.concatenate([rng.standard_normal(n) * rng.uniform(0, 1, n) ** 3,
                         rng.standard_normal(n) * 7.0, [0.0, 2.0, -4.0, 3e-310, 0.0, 1.0]])
    for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
        assert raycast.py_hypot(x, y) == math.hypot(x, y), (x, y)


def _ring_pair(spec: worldfile.WorldSpec, seed: int) -> tuple[SonarRing, SonarRing, World]:
    world = World(spec)
    a = SonarRing(world.space, spec.sonar, spec.robot.radius, np.random.default_rng(seed),
                  world.circles)
    b = SonarRing(world.space, spec.sonar, spec.robot.radius, np.random.default_rng(seed),
                  world.circles)
    assert a.use_raycast() and not b.use_raycast(False)
    return a, b, world


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize(("noise", "firing"), [(True, "simultaneous"), (False, "simultaneous"),
                                               (True, "sequential")])
def test_raycast_ring_reads_what_chipmunk_reads(seed: int, noise: bool, firing: str) -> None:
    spec = _random_world(seed, n=60)
    spec = spec.model_copy(update={"sonar": spec.sonar.model_copy(
        update={"noise": noise, "firing": firing})})
    a, b, world = _ring_pair(spec, seed)
    rng = np.random.default_rng(seed)
    scans = 120 if COMPILED else 12
    poses = 0
    while poses < scans:
        x, y = rng.uniform(0.2, 7.8, 2)
        if world.clearance(x, y) < (0.0 if poses % 3 else spec.robot.radius):
            continue  # a third of the poses touch or nearly touch something
        th = float(rng.uniform(-math.pi, math.pi))
        ra, fa = a.scan(x, y, th)
        rb, fb = b.scan(x, y, th)
        assert ra.tobytes() == rb.tobytes(), (x, y, th)
        assert fa.tobytes() == fb.tobytes()
        poses += 1
    assert (a.ranges < spec.sonar.max_range).any()


def test_a_space_it_does_not_model_keeps_chipmunk() -> None:
    import pymunk

    spec = _random_world(0, n=8)
    world = World(spec)
    body = pymunk.Body(1.0, 1.0)
    body.position = (4.0, 4.0)
    world.space.add(body, pymunk.Circle(body, 0.2))  # a moving obstacle
    assert raycast.shape_table(world.space, SENSE_FILTER) is None
    ring = SonarRing(world.space, spec.sonar, spec.robot.radius, np.random.default_rng(0),
                     world.circles)
    assert not ring.use_raycast()
    assert ring.scan(1.0, 1.0, 0.0)[0].shape == (spec.sonar.count,)


@pytest.mark.skipif(not COMPILED, reason="numba not installed: the kernels are off")
@pytest.mark.parametrize(("world", "controller"), [("several", "go-to-goal"),
                                                   ("fig3-hidden-extent", "fused"),
                                                   ("fig6-noisy", "switching")])
def test_a_run_is_the_same_with_the_kernels_on_and_off(world: str, controller: str,
                                                       monkeypatch: pytest.MonkeyPatch
                                                       ) -> None:
    from pathlib import Path

    from nomad_pymunk.control import jit

    path = Path(__file__).resolve().parent.parent / "worlds" / f"{world}.toml"
    spec = worldfile.load(path)
    runs = []
    for flag in ("1", "0"):
        monkeypatch.setenv("NOMAD_PYMUNK_JIT", flag)
        jit.kernels.cache_clear()
        sim = Simulation(spec, 0, controller)
        assert (sim.sonar._table is not None) == (flag == "1")  # the raycast path in use
        rows = []
        while sim.end_reason is None:
            rows.append(sim.tick())
        runs.append((sim.end_reason, [r.ranges for r in rows], [(r.x, r.y) for r in rows]))
    jit.kernels.cache_clear()
    assert runs[0] == runs[1]


def test_echo_noise_is_the_numpy_noise() -> None:
    """The compiled noise gives the numpy expression's doubles: echoes, max-range readings,
    dropouts, and readings exactly half a quantum off (np.rint rounds halves to even)."""
    spec = _random_world(0, n=5)
    a, b, _ = _ring_pair(spec, 3)  # a: the raycast path (echo_noise), b: numpy
    rng = np.random.default_rng(5)
    mr = spec.sonar.max_range
    for q in (spec.sonar.quantum, 0.5, 0.0):
        for ring in (a, b):
            ring.spec = ring.spec.model_copy(update={"quantum": q, "range_noise": 0.0
                                                     if q == 0.5 else 0.01})
        for _ in range(200 if COMPILED else 20):
            r = rng.uniform(0.0, mr * 1.1, 16)
            r[::4] = mr
            if q == 0.5:  # no range error: r / q lands on halves (1.25 -> 1.0, 1.75 -> 2.0)
                r[1::4] = rng.integers(0, 12, 4) * 0.5 + 0.25
            assert a._noisy(r.copy()).tobytes() == b._noisy(r.copy()).tobytes()
        assert a.rng.random() == b.rng.random()  # the same draws were taken
    half = b.spec.model_copy(update={"quantum": 0.5, "range_noise": 0.0, "dropout": 0.0})
    a.spec = half
    assert a._noisy(np.array([1.25, 1.75, mr])).tolist() == [1.0, 2.0, mr]


@pytest.mark.parametrize("seed", [0, 1])
def test_thin_queries_on_the_grid_are_over_every_shape(seed: int) -> None:
    """The line-of-sight queries read the shapes of the grid cells near the ray
    (:func:`raycast.grid_candidates`): every box the ray enters is among them, in table
    order, once, so :func:`raycast.thin_first` answers as :func:`raycast.first_hit` over
    every shape does (the shape, and its alpha, point and normal), rays along the grid
    lines and of zero length included."""
    table = raycast.shape_table(World(_random_world(seed)).space, SENSE_FILTER)
    assert table is not None
    t = table
    k_all = len(t.kind)
    every = np.arange(k_all)
    seen, cand = np.zeros(k_all, bool), np.empty(k_all, np.int64)
    grid = (t.cells, t.cell_ptr, t.cell_items, seen, cand)
    starts, ends = _rays(seed + 7, N_RAYS // 3)
    x0, y0, cell = t.cells[:3]
    starts[:20, 0] = x0 + cell * np.arange(20)  # on grid lines, some vertical rays
    ends[:20, 0] = starts[:20, 0]
    ends[20:30] = starts[20:30]  # zero length
    scratch = [np.empty(15), np.empty((1, 5)), np.empty(k_all), np.empty(k_all, np.int64)]
    res2 = np.empty((1, 5))
    hits = 0
    for (ax, ay), (bx, by) in zip(starts.tolist(), ends.tolist(), strict=True):
        n = raycast.grid_candidates(ax, ay, bx, by, t.cells, t.cell_ptr, t.cell_items, seen,
                                    cand)
        got = cand[:n]
        assert (np.diff(got) > 0).all() and not seen.any()
        entered = [k for k in range(k_all)
                   if raycast.bb_entry(*t.bb[k], ax, ay, bx, by) < 1.0 + raycast.SLACK]
        assert set(entered) <= set(got.tolist())
        tmp, res, entry, entry_k = scratch
        ours = raycast.thin_first(ax, ay, bx, by, every, grid, t.kind, t.bb, t.geo, t.rad,
                                  t.vptr, t.verts, t.norms, res, tmp, entry, entry_k)
        ref = raycast.first_hit(ax, ay, bx, by, 0.0, every, k_all, every, t.bb, t.kind, t.bb,
                                t.geo, t.rad, t.vptr, t.verts, t.norms, res2, 0, tmp, entry,
                                entry_k)
        assert ours == ref
        if ref >= 0:
            hits += 1
            assert res.tobytes() == res2.tobytes()
    assert hits > 50


def test_near_pieces_is_the_numpy_range_cut() -> None:
    """The thin pieces within reach (:func:`raycast.near_pieces`): the indices and centre
    offsets the numpy cut of ``SonarRing._thin_in_cones`` gives, pieces right at the reach
    included."""
    rng = np.random.default_rng(5)
    cx, cy = rng.uniform(0.0, 30.0, 500), rng.uniform(0.0, 30.0, 500)
    cr = rng.uniform(0.01, 0.5, 500)
    rel, near = np.empty((500, 2)), np.empty(500, np.int64)
    for _ in range(200):
        x, y = rng.uniform(-2.0, 32.0, 2)
        reach = 6.725
        k = int(rng.integers(500))
        cr[k] = math.hypot(cx[k] - x, cy[k] - y) - reach  # this one right at the reach
        d = np.stack([cx, cy], 1) - np.array([x, y])
        ref = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) - cr < reach)
        n = raycast.near_pieces(cx, cy, cr, float(x), float(y), reach, rel, near)
        assert near[:n].tolist() == ref.tolist()
        assert rel[:n].tobytes() == d[ref].tobytes()


def test_a_ring_among_many_thin_pieces_reads_what_chipmunk_reads() -> None:
    """With more than 64 thin pieces the range cut runs compiled: the same readings."""
    spec = _random_world(11, n=400, size=24.0)
    sim = Simulation(spec, 0, "go-to-goal")
    ring = sim.sonar
    if not ring.use_raycast():
        pytest.skip("the world holds a shape the raycast path does not model")
    assert len(ring._thin_r) > 64
    other = Simulation(spec, 0, "go-to-goal").sonar
    other.use_raycast(False)
    rng = np.random.default_rng(11)
    for _ in range(40 if COMPILED else 4):
        x, y, th = float(rng.uniform(1, 23)), float(rng.uniform(1, 23)), float(rng.uniform(-3, 3))
        other.rng.bit_generator.state = ring.rng.bit_generator.state
        assert ring.scan(x, y, th)[0].tobytes() == other.scan(x, y, th)[0].tobytes()


@pytest.mark.skipif(not COMPILED, reason="numba not installed: the kernels are off")
def test_rays_on_shared_corners_read_what_chipmunk_reads() -> None:
    """Blocks of squares sharing edges and corners (a rasterised floor plan, such as the
    warehouse map): rays that meet several pieces at one corner are ties for the tree's
    order, which :func:`raycast.tie_answer` settles when every piece gives the same hit; the
    readings are Chipmunk's, and fewer beams are read by hand."""
    obs = [{"polygon": [[x, y], [x + 0.25, y], [x + 0.25, y + 0.25], [x, y + 0.25]]}
           for x0, y0 in ((2.0, 2.0), (5.0, 4.5), (1.5, 5.5))
           for x in np.arange(x0, x0 + 1.0, 0.25).tolist()
           for y in np.arange(y0, y0 + 1.5, 0.25).tolist()]
    spec = worldfile.from_dict({
        "name": "corners", "robot": {"start": [0.4, 0.4], "goal": [7.6, 7.6]},
        "obstacle": obs, "bounds": {"min": [0.0, 0.0], "max": [8.0, 8.0]}})
    a, b, world = _ring_pair(spec, 0)
    rng = np.random.default_rng(0)
    t, sp = a._table, a.spec
    ties = settled = poses = 0
    while poses < 400:
        x, y = (np.round(rng.uniform(0.3, 7.7, 2) / 0.125) * 0.125).tolist()
        if world.clearance(x, y) < spec.robot.radius:
            continue
        th = math.radians(float(rng.integers(0, 64)) * 5.625)
        a._aim(x, y, th)
        starts, ends = a._mount_xy[a._ray_beam], a._ends_flat
        shape, _ = raycast.cast_first(starts, ends, sp.ray_radius, sp.rays_per_beam, t.kind,
                                      t.bb, t.geo, t.rad, t.vptr, t.verts, t.norms)
        after = a._sonar_cast(starts, ends, sp.ray_radius, sp.rays_per_beam, t.kind, t.bb,
                              t.geo, t.rad, t.vptr, t.verts, t.norms, a._no_dirs,
                              a._cos_specular, a._roundish, sp.max_range)[0]
        ties += int((shape == -2).sum())
        settled += int(((shape == -2) & (after >= 0)).sum())
        ra, _ = a.scan(x, y, th)
        rb, _ = b.scan(x, y, th)
        assert ra.tobytes() == rb.tobytes(), (x, y, th)
        poses += 1
    assert settled > 20 and ties > settled, (ties, settled)  # some left to Chipmunk


@pytest.mark.parametrize(("seed", "r2"), [(0, 0.05), (1, 0.0), (2, 0.02)])
def test_the_face_bound_is_below_every_polygon_hit(seed: int, r2: float) -> None:
    """:func:`raycast.poly_entry_bound` never lies above a polygon's hit (faces or bevelled
    corners, as :func:`raycast.poly_hit` computes it) by more than rounding: first_hit may
    then order and skip the polygons by it (BOUND_SLACK, 1e-6, is its margin). Rays from
    every side, near-grazing ones included (parallel to the axes: the boxes' faces)."""
    t = raycast.shape_table(World(_random_world(seed, n=60)).space, SENSE_FILTER)
    assert t is not None
    starts, ends = _rays(seed, N_RAYS)
    flat = np.repeat(starts, 2, axis=0)  # and an axis-parallel ray from each start
    flat_ends = flat.copy()
    flat_ends[0::2, 0] += 4.0
    flat_ends[1::2, 1] -= 4.0
    starts, ends = np.concatenate([starts, flat]), np.concatenate([ends, flat_ends])
    buf = np.empty(15)
    checked, worst = 0, -math.inf
    # an axis-parallel ray divides by DBL_MIN in poly_hit, as Chipmunk does (inf: no hit);
    # without numba numpy's float64 would say so in a warning
    with np.errstate(over="ignore"):
        for j in range(len(starts)):
            (ax, ay), (bx, by) = starts[j].tolist(), ends[j].tolist()
            for k in np.flatnonzero(t.kind == raycast.POLY).tolist():
                lo, hi = int(t.vptr[k]), int(t.vptr[k + 1])
                buf[10] = 1.0
                if not raycast.poly_hit(t.verts, t.norms, lo, hi, float(t.rad[k]), ax, ay, bx, by,
                                        r2, buf, 10, 0):
                    continue
                lb = raycast.poly_entry_bound(t.verts, t.norms, lo, hi, float(t.rad[k]), ax, ay,
                                              bx, by, r2)
                worst = max(worst, lb - buf[10])
                checked += 1
    assert checked > 100
    assert worst <= 1e-9, worst
