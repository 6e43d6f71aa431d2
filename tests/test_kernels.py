"""The controller's optional compiled kernels (:mod:`nomad_pymunk.control.kernels`, numba)
against the numpy / Python code they stand in for: the echo map's cells, sums, caches,
carved cells and returned echoes, the via points' hulls, and a whole run, bit for bit.
Skipped where numba is not installed (CI installs '.[test]' only, so there the numpy path
is what every other test runs); the switch itself is tested everywhere."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from helpers import tick_trace
from test_echomap import _scans, _state

from nomad_pymunk.control import jit, viapoints
from nomad_pymunk.control.base import Observation
from nomad_pymunk.control.echomap import EchoMap, place_echoes


def _pair() -> tuple[EchoMap, EchoMap]:
    """A map on the compiled kernels and one on numpy, else alike."""
    a, b = EchoMap(), EchoMap()
    a._jit, b._jit = _compiled(), None
    return a, b


def _compiled():  # noqa: ANN202 (the kernels module)
    pytest.importorskip("numba")
    from nomad_pymunk.control import kernels

    return kernels


def test_the_switch_turns_the_kernels_off(monkeypatch: pytest.MonkeyPatch) -> None:
    jit.kernels.cache_clear()
    try:
        monkeypatch.setenv("NOMAD_PYMUNK_JIT", "0")
        assert jit.kernels() is None
        assert EchoMap()._jit is None
        jit.kernels.cache_clear()
        monkeypatch.setenv("NOMAD_PYMUNK_JIT", "1")
        try:
            import numba  # noqa: F401
        except ImportError:
            assert jit.kernels() is None  # the numpy path, numba absent
        else:
            assert jit.kernels() is not None
    finally:
        jit.kernels.cache_clear()


@pytest.mark.parametrize("seed", range(6))
def test_compiled_insertion_is_numpys(seed: int) -> None:
    a, b = _pair()
    for pts, r, robot, sig in _scans(seed):
        na = a.add(pts, r, robot, sig)
        nb = b.add(pts, r, robot, sig)
        assert na.tobytes() == nb.tobytes()
        assert _state(a) == _state(b)
    assert a.replaced > 0  # the scans did exercise replacement


@pytest.mark.parametrize("seed", range(6))
def test_compiled_insertion_with_firm_echoes_is_numpys(seed: int) -> None:
    """Scans with some echoes firm (guesses: inserted after the others, never explained,
    replacing nothing), in one kernel call: the same cells, keys, slots, sums and new
    echoes as numpy's two passes; also where a firm echo shares a new cell with an earlier
    echo of the scan, and near the capacity (where the map falls back to the loop)."""
    rng = np.random.default_rng(100 + seed)
    a, b = _pair()
    small_a, small_b = _pair()
    for m in (small_a, small_b):
        m.__init__(capacity=40)
    small_a._jit, small_b._jit = _compiled(), None
    firms = full = 0
    for pts, r, robot, sig in _scans(seed):
        firm = rng.random(len(r)) < 0.3
        if len(r) > 1 and rng.random() < 0.3:
            pts = pts.copy()
            pts[-1] = pts[0] + 0.01  # the same new cell as the first echo, maybe firm
        firms += int(firm.sum())
        full += small_a._n + len(r) > small_a.capacity
        for x, y in ((a, b), (small_a, small_b)):
            nx, ny = x.add(pts, r, robot, sig, firm), y.add(pts, r, robot, sig, firm)
            assert nx.shape == ny.shape and nx.tobytes() == ny.tobytes()
            assert _state(x) == _state(y)
    assert firms > 50 and a.replaced > 0 and full > 5


@pytest.mark.parametrize("seed", range(3))
def test_compiled_carving_is_numpys(seed: int) -> None:
    """Ring scans from a moving, turning robot among random echoes: cells carved (so both
    halves of the carving kernel and numpy's angles), reopened and replaced alike."""
    a, b = _pair()
    bearings = np.radians(np.arange(16) * 22.5)
    rng = np.random.default_rng(seed)
    carved = 0
    for t in range(250):
        pose = (0.02 * t, 0.1 * math.sin(0.05 * t), 0.07 * t)
        ranges = np.minimum(rng.uniform(0.3, 4.5, 16), 4.0)
        fresh = rng.random(16) < 0.9
        obs = Observation(0.1 * t, ranges, bearings, math.radians(22.5), 0.1, 4.0, 0.2,
                          fresh, pose, (9.0, 0.0), 0.2)
        pts, r, sig = place_echoes(ranges, bearings, pose, 0.2, 4.0, math.radians(22.5),
                                   fresh, spread=True)
        ka, kb = a.carve(obs), b.carve(obs)
        assert ka == kb
        carved += ka
        assert _state(a) == _state(b) and a._dr_from == b._dr_from
        if len(pts):
            assert a.add(pts, r, pose[:2], sig).tobytes() == b.add(pts, r, pose[:2],
                                                                   sig).tobytes()
            assert _state(a) == _state(b)
    assert carved > 0


def test_a_run_is_the_same_with_and_without_the_kernels(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """A whole fused run on a shipped world: the same records and events, bit for bit."""
    pytest.importorskip("numba")
    from importlib import resources

    from nomad_pymunk import worldfile
    from nomad_pymunk.sim import Simulation

    spec = worldfile.load(resources.files("nomad_pymunk") / "worlds" / "several.toml")

    def run() -> list[str]:
        return tick_trace(Simulation(spec, 1, "fused"))

    jit.kernels.cache_clear()
    monkeypatch.delenv("NOMAD_PYMUNK_JIT", raising=False)
    assert jit.kernels() is not None
    with_jit = run()
    monkeypatch.setenv("NOMAD_PYMUNK_JIT", "0")
    jit.kernels.cache_clear()
    try:
        assert EchoMap()._jit is None
        assert with_jit == run()
    finally:
        monkeypatch.delenv("NOMAD_PYMUNK_JIT")
        jit.kernels.cache_clear()


def _with(k: object, monkeypatch: pytest.MonkeyPatch, fn, *args):  # noqa: ANN001, ANN202
    """``fn(*args)`` with :func:`jit.kernels` giving ``k`` (the kernels or None)."""
    with monkeypatch.context() as m:
        m.setattr(jit, "kernels", lambda: k)
        return fn(*args)


@pytest.mark.parametrize("seed", range(5))
def test_compiled_hull_is_pythons(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Random clouds, clouds on a coarse grid (equal x, collinear runs) and a collinear
    row with a repeated point: the same vertices, bit for bit."""
    k = _compiled()
    rng = np.random.default_rng(seed)
    clouds = [rng.normal(0.0, 1.0, (n, 2)) for n in (1, 2, 3, 10, 200)]
    clouds += [np.round(rng.uniform(-1.0, 1.0, (n, 2)), 1) for n in (5, 50, 400)]
    clouds.append(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 0.0], [3.0, 0.0]]))
    for c in clouds:
        ours = _with(k, monkeypatch, viapoints.upper_hull, c)
        ref = _with(None, monkeypatch, viapoints.upper_hull, c)
        assert ours.shape == ref.shape and ours.tobytes() == ref.tobytes()


def test_compiled_via_points_are_pythons(monkeypatch: pytest.MonkeyPatch) -> None:
    """The via points of random clusters on both sides (the hulls of echoes dilated by
    arcs): the same points, bit for bit."""
    k = _compiled()
    rng = np.random.default_rng(11)
    for _ in range(40):
        cluster = rng.normal((2.0, 0.2), 0.3, (int(rng.integers(1, 30)), 2))
        for side in ("above", "below"):
            ours = _with(k, monkeypatch, viapoints.via_points, cluster, 4.0, 0.5, side)
            ref = _with(None, monkeypatch, viapoints.via_points, cluster, 4.0, 0.5, side)
            assert ours.shape == ref.shape and ours.tobytes() == ref.tobytes()


def _rings(seed: int, count: int) -> list[tuple]:  # noqa: ANN202 (place_echoes' arguments)
    """Random rings for :func:`place_echoes`: 16 beams mostly (also 1, 2, 5, 8 and 24),
    cones of 15-45 deg, poses anywhere, and readings of four kinds: uniform with max-range
    misses; all about the same (faces, overlaps, hypotheses); the same on a 1 in quantum
    (equal readings); a wall with gaps. Exact and noisy sonar settings, fresh or not."""
    rng = np.random.default_rng(seed)
    out = []
    for t in range(count):
        n = int(rng.choice([16, 16, 16, 8, 24, 1, 2, 5]))
        fov = math.radians(float(rng.choice([22.5, 30.0, 15.0, 45.0])))
        bearings = np.radians(np.arange(n) * 360.0 / n) + float(rng.uniform(-1.0, 1.0))
        base = rng.uniform(0.3, 3.5)
        kind = t % 4
        if kind == 0:
            ranges = np.minimum(rng.uniform(0.2, 4.5, n), 4.0)
        elif kind == 1:
            ranges = base + rng.normal(0.0, 0.03, n)
        elif kind == 2:
            ranges = np.round((base + rng.normal(0.0, 0.05, n)) / 0.0254) * 0.0254
        else:
            ranges = np.where(rng.random(n) < 0.3, 4.0, base + rng.normal(0.0, 0.2, n))
        fresh = None if t % 3 == 0 else rng.random(n) < 0.85
        pose = (float(rng.uniform(-9.0, 9.0)), float(rng.uniform(-9.0, 9.0)),
                float(rng.uniform(-7.0, 7.0)))
        noisy = bool(t % 2)
        out.append((ranges, bearings, pose, 0.2, 4.0, fov, fresh,
                    float(rng.choice([2.5, 3.0, 4.0])), 0.03, 0.02, True,
                    0.01 if noisy else 0.0, 0.0254 if noisy else 0.0, 0.02,
                    float(rng.choice([0.0, 0.05, 0.1])), True,
                    float(rng.choice([0.0, 0.15, 0.5]))))
    return out


@pytest.mark.parametrize("seed", range(3))
def test_compiled_placement_is_pythons(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """:func:`place_echoes` by the kernel and in Python on random rings: the same echoes,
    ranges, uncertainties, guesses and face hypotheses, bit for bit (dtype and shape too),
    and each kind of placement occurs (faces, overlaps, guesses, lone beams, hypotheses)."""
    from nomad_pymunk.control.echomap import _place_python

    k = _compiled()
    seen = {"echoes": 0, "guesses": 0, "hypotheses": 0, "faces": 0, "edge pairs": 0}
    for args in _rings(seed, 1500):
        ours = _with(k, monkeypatch, place_echoes, *args)
        ref = _place_python(*args)
        assert len(ours) == len(ref)
        for a, b in zip(ours, ref, strict=True):
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
        pts, r, sig, gss = ref[:4]
        seen["echoes"] += len(r)
        seen["guesses"] += int(gss.sum())
        seen["hypotheses"] += len(ref[5]) if len(ref) > 4 else 0
        # a beam whose two neighbours read shorter and near its range: two guesses
        seen["edge pairs"] += int(np.count_nonzero((r[1:] == r[:-1]) & gss[1:] & gss[:-1]))
        # an echo on a face keeps the overlap's uncertainty off the overlap's bisector
        seen["faces"] += int(np.count_nonzero(~gss & (sig < r * math.tan(args[5] / 4)
                                                      * 1.01)))
    assert all(v > 20 for v in seen.values()), seen
    # the other return shapes: without spread, guesses or hypotheses
    for args in _rings(seed + 10, 40):
        ranges, bearings, pose, tr, mr, fov, fresh = args[:7]
        for kw in ({}, {"spread": True}, {"hedge_step": 0.05},
                   {"spread": True, "guesses": True, "hedge_step": 0.05}):
            call = functools.partial(place_echoes, **kw)
            ours = _with(k, monkeypatch, call, ranges, bearings, pose, tr, mr, fov, fresh)
            ref = _with(None, monkeypatch, call, ranges, bearings, pose, tr, mr, fov, fresh)
            assert [a.tobytes() for a in ours] == [b.tobytes() for b in ref]
            assert [a.shape for a in ours] == [b.shape for b in ref]


def test_compiled_neighbours_are_pythons() -> None:
    """The ring's overlapping neighbours (Python's float ``%`` and ``copysign``) on random
    rings, evenly spaced or not, cones narrower and wider than the spacing: the same
    neighbours, edges (bit for bit) and sides."""
    from nomad_pymunk.control.echomap import _overlapping_neighbours

    k = _compiled()
    rng = np.random.default_rng(8)
    for t in range(300):
        n = int(rng.integers(3, 30))
        b = (np.radians(np.arange(n) * 360.0 / n) if t % 2
             else np.sort(rng.uniform(-7.0, 7.0, n)))
        fov = float(rng.uniform(0.05, 1.5))
        nb_j = np.zeros((n, 2), dtype=np.int64)
        nb_edge, nb_pos = np.zeros((n, 2)), np.zeros((n, 2), dtype=bool)
        k.neighbours(b, fov, nb_j, nb_edge, nb_pos)
        ref = _overlapping_neighbours(tuple(b.tolist()), fov)
        for i, row in enumerate(ref):
            got = [(int(nb_j[i, q]), float(nb_edge[i, q]), bool(nb_pos[i, q]))
                   for q in range(2) if nb_j[i, q] >= 0]
            assert [(j, np.float64(e).tobytes(), p) for j, e, p in got] == [
                (j, np.float64(e).tobytes(), p) for j, e, p in row]


def test_compiled_face_foot_is_pythons() -> None:
    """The face's foot (the bisection of :func:`echomap._face_foot`) on random pairs of
    readings, margins and cone geometries: the same angle bit for bit, and None as nan."""
    from nomad_pymunk.control.echomap import _face_foot

    k = _compiled()
    rng = np.random.default_rng(5)
    found = 0
    for _ in range(4000):
        near = float(rng.uniform(0.2, 3.5))
        far = near + float(rng.choice([0.0, rng.uniform(0.0, 0.05), rng.uniform(0.0, 0.6)]))
        half = math.radians(float(rng.choice([7.5, 11.25, 15.0])))
        edge = float(rng.uniform(-half, half))
        margin = float(rng.choice([0.0, 0.02, rng.uniform(0.0, 0.1)]))
        ref = _face_foot(near, far, edge, half, 0.2, margin)
        ours = k.face_foot(near, far, edge, half, 0.2, margin)
        if ref is None:
            assert math.isnan(ours)
        else:
            found += 1
            assert np.float64(ours).tobytes() == np.float64(ref).tobytes()
    assert found > 500


def test_compiled_chain_simplification_is_pythons(monkeypatch: pytest.MonkeyPatch) -> None:
    """Random polylines (smooth, jagged, with repeated and collinear vertices) and
    tolerances: the same vertices dropped in the same order, bit for bit."""
    k = _compiled()
    rng = np.random.default_rng(13)
    dropped = 0
    for t in range(400):
        n = int(rng.integers(0, 30))
        x = np.sort(rng.uniform(0.0, 5.0, n))
        y = (np.round(rng.normal(0.0, 0.3, n), 1) if t % 3 == 0
             else 0.5 * np.sin(x) + rng.normal(0.0, 0.02, n))
        chain = np.column_stack([x, y]).reshape(-1, 2)
        if n > 3 and t % 5 == 0:
            chain[2] = chain[1]  # a repeated vertex: a zero-length chord
        tol = float(rng.choice([0.0, 0.01, 0.04, 0.2]))
        ours = k.simplify_chain(np.ascontiguousarray(chain), tol)
        ref = viapoints.simplify_chain(chain, tol)
        assert ours.shape == ref.shape and ours.tobytes() == ref.tobytes()
        dropped += n - len(ref)
    assert dropped > 200


def test_compiled_components_are_numpys(monkeypatch: pytest.MonkeyPatch) -> None:
    """Connected components of random graphs (KD-tree pairs of random clouds, and random
    edge lists with repeats, self-loops and any order): the same labels and dtype."""
    from scipy.spatial import cKDTree

    k = _compiled()
    rng = np.random.default_rng(9)
    for t in range(300):
        n = int(rng.integers(1, 200))
        if t % 2:
            pts = rng.uniform(0.0, rng.uniform(1.0, 12.0), size=(n, 2))
            pairs = cKDTree(pts).query_pairs(1.0, output_type="ndarray")
        else:
            pairs = rng.integers(0, n, size=(int(rng.integers(0, 2 * n)), 2))
        ours = _with(k, monkeypatch, viapoints.component_labels, n, pairs)
        ref = _with(None, monkeypatch, viapoints.component_labels, n, pairs)
        assert ours.dtype == ref.dtype and ours.tolist() == ref.tolist()


def test_compiled_tracking_is_pythons(monkeypatch: pytest.MonkeyPatch) -> None:
    """The reference point and eq. (15) (:meth:`Tracker.step`) on random spline and
    straight paths, from poses near and far (inside the blend, at the path's end), with and
    without the heading floor and braking: the same commands, reference points and s, bit
    for bit, step after step."""
    from nomad_pymunk.control.spline import natural_spline, spline_path
    from nomad_pymunk.control.tracking import Path, Tracker

    k = _compiled()
    rng = np.random.default_rng(12)
    seen_blend = 0
    for trial in range(60):
        length = float(rng.uniform(1.0, 8.0))
        if trial % 3:
            xs = np.concatenate([[0.0], np.sort(rng.uniform(0.2, length - 0.2, 3)), [length]])
            ys = np.concatenate([[0.0], rng.normal(0.0, 0.5, 3), [0.0]])
            path = spline_path(natural_spline(xs, ys), (float(rng.normal()),
                               float(rng.normal())), float(rng.uniform(-3.0, 3.0)), length)
        else:
            path = Path.straight((0.0, 0.0), (length * math.cos(trial), length * math.sin(trial)))
        args = (path, 1.0, 2.0, 0.3, 1.5, 2.0, 0.4, float(rng.choice([0.0, 0.2, 0.5])), 0.0,
                float(rng.choice([1.0, 0.2])), float(rng.choice([0.0, 0.5])))
        a, b = Tracker(*args), Tracker(*args)
        x = path.ox + float(rng.normal(0.0, 0.1))  # near the reference point: the blend
        y = path.oy + float(rng.normal(0.0, 0.1))
        phi = path.theta + float(rng.normal(0.0, 0.5))
        blended = 0
        for step in range(80):
            t = 0.1 * step + (0.7 if step == 40 else 0.0)  # one long gap (dt capped)
            ta = _with(k, monkeypatch, a.step, t, x, y, phi)
            tb = _with(None, monkeypatch, b.step, t, x, y, phi)
            assert repr(ta) == repr(tb) and a.s == b.s and a._sd == b._sd
            blended += ta.rho < a.blend
            x += 0.1 * ta.v * math.cos(phi) + float(rng.normal(0.0, 0.01))
            y += 0.1 * ta.v * math.sin(phi) + float(rng.normal(0.0, 0.01))
            phi += 0.1 * ta.omega
        seen_blend += blended > 0
    assert seen_blend > 10


def _plan_digest(p: object) -> str:
    if p is None:
        return "None"
    return repr((p.chosen, p.obstacles, p.tentative,
                 [(c.side, c.cost, c.clearance, c.feasible, c.knots.tobytes(), c.sides,
                   c.changes, c.path) for c in p.candidates]))


@pytest.mark.parametrize("seed", range(4))
def test_compiled_plans_are_pythons(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Plans around random clusters of echoes (one to five obstacles, some across the
    line, some vague), from a driven path or none: the same candidates, costs,
    clearances, knots and paths, bit for bit (hulls, via points and clearances compiled);
    and above the size limit the KD tree is used, the same floats again."""
    from nomad_pymunk.control.planner import PlanParams, plan

    k = _compiled()
    rng = np.random.default_rng(seed)
    prm = PlanParams()
    for trial in range(30):
        n_obs = int(rng.integers(1, 6))
        centres = np.column_stack([rng.uniform(0.8, 5.0, n_obs), rng.normal(0.0, 0.4, n_obs)])
        per = int(rng.integers(3, 40)) if trial % 10 else 200  # some above the size limit
        pts = np.concatenate([c + rng.normal(0.0, 0.15, (per, 2)) for c in centres])
        sig = rng.uniform(0.0, 0.3, len(pts))
        start = (float(rng.normal(0.0, 0.1)), float(rng.normal(0.0, 0.1)))
        driven = (np.column_stack([np.linspace(0.0, 6.0, 50), 0.6 * np.sin(np.linspace(
            0.0, 3.0, 50))]) if trial % 2 else None)
        args = (pts, start, (6.0, 0.0), prm, sig, "above" if trial % 3 else None, driven)
        ours = _with(k, monkeypatch, plan, *args)
        ref = _with(None, monkeypatch, plan, *args)
        assert _plan_digest(ours) == _plan_digest(ref)


def test_a_map_on_the_kernels_copies_and_pickles() -> None:
    """A map whose kernels are on can be deep-copied and pickled (the module is looked up
    again), and the copies go on as the original, on the same path."""
    import copy
    import pickle

    a, b = _pair()
    scans = _scans(2, 60)
    for pts, r, robot, sig in scans[:30]:
        a.add(pts, r, robot, sig)
        b.add(pts, r, robot, sig)
    twins = [copy.deepcopy(a), pickle.loads(pickle.dumps(a)), copy.deepcopy(b)]
    assert twins[0]._jit is jit.kernels() and twins[1]._jit is jit.kernels()  # looked up
    assert twins[2]._jit is None  # a copy of a map on numpy stays on numpy
    for pts, r, robot, sig in scans[30:]:
        ref = a.add(pts, r, robot, sig).tobytes()
        for m in (*twins, b):
            assert m.add(pts, r, robot, sig).tobytes() == ref
    assert all(_state(m) == _state(a) for m in (*twins, b))


def test_the_key_table_holds_the_maps_keys() -> None:
    """The insertion kernel's open-addressing table of cell keys (kernels.key_find) finds
    every key of the map at its slot and no other, also after evictions and the Python
    insertions beside it have made it stale (rebuilt then), with collisions (a table of
    128 places for the 40 cells of a small map)."""
    k = _compiled()
    m = EchoMap(capacity=40)
    m._jit = k
    rebuilt = 0
    for pts, r, robot, sig in _scans(3):
        rebuilt += m._table is None
        m.add(pts, r, robot, sig)
        if m._table is None:
            continue
        tkx, tky, tslot = m._table
        assert int((tslot >= 0).sum()) == len(m._keys) == m._n
        for i, (kx, ky) in enumerate(m._keys):
            assert k.key_find(tkx, tky, tslot, kx, ky) == i
        assert k.key_find(tkx, tky, tslot, 10**6, -(10**6)) < 0
    assert rebuilt > 2  # evictions did make it stale


@pytest.mark.parametrize("seed", range(4))
def test_compiled_ring_laws_are_pythons(seed: int) -> None:
    """The ring's avoidance sum (eq. (2)-(3)) and forward gap, compiled, against their
    Python loops: the same floats, also for readings at max range and exactly at d_OA and
    for bearings beyond +-pi."""
    from nomad_pymunk.control import avoidance

    k = _compiled()
    rng = np.random.default_rng(seed)
    for t in range(400):
        r = np.minimum(rng.uniform(0.0, 4.5, 16), 4.0)
        r[rng.integers(0, 16)] = 0.8  # d = d_OA below: W_OA's edge
        b = (np.sort(rng.uniform(-8.0, 8.0, 16)) if t % 2
             else np.radians(np.arange(16) * 22.5))
        phi = float(rng.uniform(-10.0, 10.0))
        args = (0.2, 4.0, 1.0, float(rng.uniform(0.01, 0.1)))
        assert k.ring_sum(r, b, phi, *args) == avoidance._ring_sum(r.tolist(), b.tolist(),
                                                                  phi, *args)
        fov, hw = float(rng.uniform(0.1, 1.2)), float(rng.uniform(0.1, 0.6))
        ref = avoidance.forward_gap(r.tolist(), b.tolist(), 0.2, 4.0, fov, hw)
        assert k.forward_gap(r, b, 0.2, 4.0, fov, hw) == ref
