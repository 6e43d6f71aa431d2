"""The speed-ups of the hot path and of the set-up give the bytes the plain code gives.

Each fast path here has a plain one beside it (pymunk's own ``Space.step``, a cold cache,
cffi's attribute access); the tests run both on the same world and compare exactly. No
timing is asserted: the speed is measured by ``tools/bench.py``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import astuple

import numpy as np
import pytest

from nomad_pymunk import worldfile
from nomad_pymunk.sim import Simulation, localizer, sonar, world

# A concave obstacle (split into convex pieces), a thin plate (the sonar's thin path), a
# pole (round echoes) and a wall the robot drives into (collision callbacks in the step).
WORLD = {
    "name": "perf-equivalence",
    "robot": {"start": [0.0, 0.0], "goal": [6.0, 0.0]},
    "controller": {"kind": "go-to-goal"},
    "obstacle": [
        {"polygon": [[2.0, 0.6], [3.0, 0.6], [3.0, 1.6], [2.6, 1.6], [2.6, 1.0], [2.0, 1.0]]},
        {"polygon": [[1.5, -1.2], [2.5, -1.2], [2.5, -1.16], [1.5, -1.16]]},
        {"circle": {"center": [1.2, 0.9], "radius": 0.05}},
        {"polygon": [[4.0, -0.5], [4.2, -0.5], [4.2, 0.5], [4.0, 0.5]]},
    ],
    "bounds": {"min": [-2.0, -3.0], "max": [8.0, 3.0]},
}


def _spec(**over: object) -> worldfile.WorldSpec:
    """WORLD with ``over`` set, keys dotted like ``--set`` (``obstacle.0.mapped``)."""
    data = copy.deepcopy(WORLD)
    for key, value in over.items():
        *path, last = key.split(".")
        node: object = data
        for k in path:
            node = node[int(k)] if isinstance(node, list) else node.setdefault(k, {})
        node[last] = value  # type: ignore[index]
    return worldfile.from_dict(data)


def _run(sim: Simulation, ticks: int = 150) -> tuple[list[tuple], list[dict], int]:
    records, events = [], []
    for _ in range(ticks):
        if sim.end_reason is not None:
            break
        records.append(astuple(sim.tick()))
        events.extend(sim.events)
        sim.events.clear()
    return records, events, sim.collisions


def _clear_caches() -> None:
    world._convex_pieces_of.cache_clear()
    sonar._thin_indices.cache_clear()
    localizer._FIELDS.clear()


def test_fast_step_is_space_step() -> None:
    """World.step (Chipmunk's step without pymunk's Python bookkeeping) against
    pymunk's Space.step on a run that hits the wall: same records, events, collisions."""
    fast = Simulation(_spec(), 3)
    plain = Simulation(_spec(), 3)
    plain.world._fast_step = False
    a, b = _run(fast), _run(plain)
    assert a[2] > 0  # the run collides: the begin callback ran inside the fast step
    assert a == b


def test_fast_step_does_what_a_callback_queued() -> None:
    """A post-step callback queued during a step runs after it, as in Space.step."""
    sim = Simulation(_spec(), 0)
    sim.world.step(0.01)  # the first step checks the robot body through Space.step
    seen: list[int] = []
    sim.world.space.add_post_step_callback(lambda space, key, *_: seen.append(key), 7, 7)
    sim.world.step(0.01)
    assert seen == [7]
    sim.world.step(0.01)
    assert seen == [7]  # once only


def test_cached_set_up_gives_the_same_run() -> None:
    """The per-process caches (convex pieces, thin pieces, MCL field) hand a second
    Simulation of the same world exactly what a cold build gives."""
    spec = _spec(**{"obstacle.0.mapped": True, "localization.particles": 500})
    _clear_caches()
    cold = Simulation(spec, 1)
    assert cold.localizer.mcl is not None
    warm = Simulation(spec, 1)
    assert world._convex_pieces_of.cache_info().hits >= 1
    assert sonar._thin_indices.cache_info().hits >= 1
    assert warm.localizer.mcl.model.field is cold.localizer.mcl.model.field  # shared
    assert _run(cold, 60) == _run(warm, 60)
    _clear_caches()
    fresh = Simulation(spec, 1)
    assert warm.localizer.mcl.model.field is not fresh.localizer.mcl.model.field
    assert np.array_equal(warm.localizer.mcl.model.field.grid,
                          fresh.localizer.mcl.model.field.grid)


def test_concave_pieces_are_those_of_convex_pieces() -> None:
    poly = [tuple(v) for v in WORLD["obstacle"][0]["polygon"]]
    cached = world._convex_pieces_of(tuple(poly))
    assert [list(p) for p in cached] == [list(map(tuple, p)) for p in world.convex_pieces(poly)]
    assert len(cached) >= 2


def test_concave_pieces_do_not_depend_on_what_else_is_imported() -> None:
    """The pieces are the ear-clipped triangles, tiling the outline exactly, whether or not
    the process has imported ``pymunk.autogeometry`` (whose convex decomposition, once tried
    first here, would give other pieces, and so other bytes, when something imported it)."""
    import shapely

    import nomad_pymunk.geometry as geometry

    poly = [tuple(v) for v in WORLD["obstacle"][0]["polygon"]]
    before = world.convex_pieces(poly)
    import pymunk.autogeometry  # noqa: F401

    assert world.convex_pieces(poly) == before == geometry.ear_clip(geometry.ccw(poly))
    union = shapely.union_all([shapely.Polygon(p) for p in before])
    assert union.symmetric_difference(shapely.Polygon(poly)).area < 1e-9


def test_query_result_views_read_the_c_structs() -> None:
    """The memoryviews the sonar reads hits through sit on cffi's own structs: after a
    query, [1], [2] are the hit point and [3], [4] the normal (m, world frame)."""
    sim = Simulation(_spec(), 0)
    ring = sim.sonar
    from pymunk._chipmunk_cffi import lib

    hit = lib.cpSpaceSegmentQueryFirst(sim.world.space._space, (3.5, 0.0), (5.0, 0.0), 0.0,
                                       ring._filter, ring._info)
    assert hit != sonar.ffi.NULL
    info, d = ring._info, ring._info_d
    assert (d[1], d[2], d[3], d[4]) == (info.point.x, info.point.y, info.normal.x,
                                       info.normal.y)
    assert d[1] == pytest.approx(4.0) and d[3] == pytest.approx(-1.0)  # the wall's face
    r = lib.cpShapePointQuery(ring._thin_shapes[0], (2.0, -2.0), ring._pq_info)
    assert (ring._pq_d[1], ring._pq_d[2]) == (ring._pq_info.point.x, ring._pq_info.point.y)
    assert r == pytest.approx(math.hypot(0.0, 2.0 - 1.2))  # the plate's lower face, y -1.2


@pytest.mark.parametrize("noise", [True, False])
def test_scan_reads_as_cffi_attribute_access(noise: bool) -> None:
    """The sub-ray loop (memoryview reads, list out) against the same loop written with
    cffi attribute access, on random poses: the same ranges to the bit."""
    sim = Simulation(_spec(**{"sonar.noise": noise}), 0)
    ring = sim.sonar
    rng = np.random.default_rng(5)
    from pymunk._chipmunk_cffi import lib

    for _ in range(200):
        x, y, th = rng.uniform(-1.5, 7.5), rng.uniform(-2.5, 2.5), rng.uniform(-3.2, 3.2)
        mount, dirs = ring._aim(x, y, th)
        dl = dirs.ravel().tolist() if noise else None
        got = ring._cast(mount.tolist(), dl, ring._all_beams.tolist())
        want = np.full(ring.spec.count, ring.spec.max_range)
        m = ring.spec.rays_per_beam
        for b in range(ring.spec.count):
            ox, oy = mount[b]
            best = ring.spec.max_range
            for j in range(b * m, b * m + m):
                shape = lib.cpSpaceSegmentQueryFirst(ring.space._space, ring._c_mount[b],
                                                     ring._c_ends[j], ring.spec.ray_radius,
                                                     ring._filter, ring._info)
                if shape == sonar.ffi.NULL:
                    continue
                c = ring._round.get(shape)
                if c is not None:
                    r = math.hypot(c[0] - ox, c[1] - oy) - c[2]
                else:
                    n = ring._info.normal
                    if dl is not None and -(dl[2 * j] * n.x + dl[2 * j + 1] * n.y) < \
                            ring._cos_specular:
                        continue
                    p = ring._info.point
                    r = math.hypot(p.x - ox, p.y - oy)
                best = min(best, r)
            want[b] = best
        assert got.tobytes() == want.tobytes()


def test_pieces_sharing_vertices_group_as_networkx_groups_them() -> None:
    """The sonar's grouping of convex pieces by shared vertices (scipy's csgraph, to spare
    the networkx import) gives networkx's connected components, in first-seen order, on
    random sets of pieces drawn from a few vertices (so that many share)."""
    import random

    import networkx as nx

    def reference(pieces: list) -> list:
        g = nx.Graph()
        g.add_nodes_from(range(len(pieces)))
        first: dict = {}
        for k, piece in enumerate(pieces):
            for v in piece:
                g.add_edge(first.setdefault(v, k), k)
        return sorted((sorted(c) for c in nx.connected_components(g)), key=lambda c: c[0])

    rng = random.Random(1)
    for _ in range(500):
        pieces = [[(float(rng.randint(0, 15)), 0.0) for _ in range(rng.randint(1, 4))]
                  for _ in range(rng.randint(0, 12))]
        assert sonar._groups_sharing_vertices(pieces) == reference(pieces)
