"""The planner's compiled kernels (:mod:`nomad_pymunk.control.plankernels`, numba) against
the numpy / scipy code of :func:`nomad_pymunk.control.planner.plan`: the same plans bit for
bit (costs, clearances, knots, paths, choices), on the plans of whole runs and on random
echo sets, and each kernel against the function it stands in for, including the cases it
hands back (a distance at a radius to the last bits, a tie, repeated abscissae). Skipped
where numba is not installed."""

from __future__ import annotations

import math
import pickle
from importlib import resources

import numpy as np
import pytest

from nomad_pymunk.control import planner
from nomad_pymunk.control.planner import PlanParams, plan
from nomad_pymunk.control.spline import bending_cost, natural_spline
from nomad_pymunk.control.viapoints import cluster_labels


@pytest.fixture(scope="module")
def kern():  # noqa: ANN201 (the kernels module)
    pytest.importorskip("numba")
    from nomad_pymunk.control import jit, plankernels

    if jit.kernels() is None:
        pytest.skip("NOMAD_PYMUNK_JIT=0")
    return plankernels


def _fingerprint(p: planner.Plan | None) -> bytes | None:
    """Everything a plan holds, every float to the bit."""
    if p is None:
        return None
    out: list[object] = [p.chosen, p.obstacles, p.tentative]
    for c in p.candidates:
        out += [c.side, float(c.cost).hex(), float(c.clearance).hex(), c.feasible,
                c.knots.tobytes(), c.knots.shape, c.sides, c.changes, repr(c.path),
                c.as_event()]
    return pickle.dumps(out)


def _both(monkeypatch: pytest.MonkeyPatch, *args: object, **kw: object
          ) -> tuple[bytes | None, bytes | None]:
    """The plan of ``args`` on the kernels and on numpy (the plan kernels off)."""
    compiled = _fingerprint(plan(*args, **kw))  # type: ignore[arg-type]
    with monkeypatch.context() as m:
        m.setattr(planner, "_plan_kernels", lambda: None)
        plain = _fingerprint(plan(*args, **kw))  # type: ignore[arg-type]
    return compiled, plain


def _recorded_calls(world: str, seed: int) -> list[tuple[tuple, dict]]:
    """Every plan() call of a fused run of ``world`` (its arguments, copied)."""
    from nomad_pymunk import worldfile
    from nomad_pymunk.sim import Simulation

    calls: list[bytes] = []
    inner = planner.plan

    def rec(*a: object, **k: object) -> object:
        calls.append(pickle.dumps((a, k)))
        return inner(*a, **k)  # type: ignore[arg-type]

    spec = worldfile.load(resources.files("nomad_pymunk") / "worlds" / f"{world}.toml")
    mp = pytest.MonkeyPatch()
    mp.setattr(planner, "plan", rec)
    try:
        sim = Simulation(spec, seed, "fused")
        while sim.end_reason is None:
            sim.tick()
    finally:
        mp.undo()
    return [pickle.loads(b) for b in calls]


@pytest.mark.parametrize(("world", "seed"), [("several", 0), ("several", 1),
                                             ("fig6-noisy", 3), ("fig3-hidden-extent", 5)])
def test_the_plans_of_a_run_are_numpys(kern, monkeypatch: pytest.MonkeyPatch, world: str,
                                       seed: int) -> None:
    """Every plan and re-evaluation of a whole run (first plans with face hypotheses,
    replans with the driven path's sides), planned again on both paths."""
    calls = _recorded_calls(world, seed)
    made = 0
    for a, k in calls:
        compiled, plain = _both(monkeypatch, *a, **k)
        assert compiled == plain
        made += compiled is not None
    assert made >= 5  # the run did plan around its obstacles


def _random_case(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, tuple, tuple,
                                                    np.ndarray | None]:
    """Echoes on the outlines of 1-6 boxes and poles near a start-goal line, their
    uncertainties, the start and goal, and sometimes a driven path (odometry frame, m)."""
    start = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)))
    ang = rng.uniform(-math.pi, math.pi)
    length = rng.uniform(1.0, 9.0)
    goal = (start[0] + length * math.cos(ang), start[1] + length * math.sin(ang))
    pts = []
    for _ in range(rng.integers(1, 7)):
        t, off = rng.uniform(0.1, 1.0), rng.normal(0.0, 0.8)
        cx = start[0] + t * (goal[0] - start[0]) - off * math.sin(ang)
        cy = start[1] + t * (goal[1] - start[1]) + off * math.cos(ang)
        r = rng.uniform(0.05, 0.8)
        a = rng.uniform(0, 2 * math.pi, rng.integers(1, 25))
        pts.append(np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)]))
    p = np.vstack(pts)
    sig = rng.uniform(0.0, 0.3, len(p))
    driven = None
    if rng.random() < 0.6:
        s = np.linspace(0.0, 1.0, int(rng.integers(2, 120)))
        bow = rng.normal(0.0, 1.0) * np.sin(math.pi * s)
        driven = np.column_stack([start[0] + s * (goal[0] - start[0]) - bow * math.sin(ang),
                                  start[1] + s * (goal[1] - start[1]) + bow * math.cos(ang)])
    return p, sig, start, goal, driven


@pytest.mark.parametrize("seed", range(4))
def test_plans_among_random_obstacles_are_numpys(kern, monkeypatch: pytest.MonkeyPatch,
                                                 seed: int) -> None:
    rng = np.random.default_rng(seed)
    made = 0
    for _ in range(60):
        p, sig, start, goal, driven = _random_case(rng)
        prefer = ("above", "below", None)[int(rng.integers(3))]
        for prm in (PlanParams(), PlanParams(max_obstacles=2, c_s=0.4, link=0.8)):
            compiled, plain = _both(monkeypatch, p, start, goal, prm, sig, prefer, driven)
            assert compiled == plain
            made += compiled is not None
    assert made > 60


def test_a_link_at_the_link_distance_is_left_to_the_tree(kern, monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """Echoes exactly ``link`` apart (1.0 m; the tree's squared distance is 1.0): the
    kernel hands the clusters back, and the plan is numpy's."""
    loc = np.array([[1.0, 0.2], [2.0, 0.2], [2.5, 0.1], [4.0, -0.3]])
    sig = np.array([0.1, 0.3, 0.0, 0.5])
    block = np.array([False, True, True, True])
    args = (np.zeros((0, 2)), 0.0, 0.0, 1.0, 0.0)
    assert kern.problem(loc, sig, block, 1.0, *args)[0] == 1
    status, lab, minx, grouped, off, first, unknown, codes = kern.problem(loc, sig, block,
                                                                          0.9, *args)
    assert status == 0 and lab.tolist() == cluster_labels(loc, 0.9)[0].tolist() == [0, 1, 1, 2]
    assert minx.tolist() == [1.0, 2.0, 4.0] and off.tolist() == [0, 1, 3, 4]
    assert grouped.tolist() == loc.tolist() and codes.tolist() == [0, 0, 0]
    assert first == 1 and not unknown  # (2.5, 0.1) is 0.1 from the line, sigma 0
    sig[2] = 0.1
    assert kern.problem(loc, sig, block, 0.9, *args)[6]  # 0.2 <= 0.3, 0.1 <= 0.1
    compiled, plain = _both(monkeypatch, loc, (0.0, 0.0), (6.0, 0.0), PlanParams())
    assert compiled is not None and compiled == plain


def test_the_next_blocker_at_the_reach_or_tied_is_left_to_the_tree(kern) -> None:
    """A straight spline (y = 0) and an echo exactly ``reach`` from a sample: -2; two
    clusters reaching equally near the start: -2; else the nearer one, or -1."""
    sx = np.linspace(0.0, 4.0, 9)
    scored = sx >= 0.3
    kx = np.array([0.0, 4.0])
    c = np.zeros((4, 1))
    h1 = np.array([4.0])
    reach = 0.55
    loc = np.array([[2.0, reach], [3.0, 2.0]])
    labels = np.array([0, 1])
    minx = np.array([2.0, 3.0])
    none = np.zeros(0, np.int64)
    assert kern.score(sx, scored, kx, c, h1, h1**3, loc, labels, minx, none, reach)[2] == -2
    loc2 = np.array([[2.0, 0.3], [1.0, -0.3], [3.0, 2.0]])
    lab2 = np.array([0, 1, 2])
    samp, clear, nxt, cost = kern.score(sx, scored, kx, c, h1, h1**3, loc2, lab2,
                                        np.array([2.0, 1.0, 3.0]), none, reach)
    assert nxt == 1 and clear == 0.3 and samp[:, 1].tolist() == [0.0] * 9 and cost == 0.0
    assert kern.score(sx, scored, kx, c, h1, h1**3, loc2, lab2, np.array([2.0, 1.0, 3.0]),
                      np.array([1]), reach)[2] == 0
    assert kern.score(sx, scored, kx, c, h1, h1**3, loc2, lab2, np.array([1.0, 1.0, 3.0]),
                      none, reach)[2] == -2  # tied
    assert kern.score(sx, scored, kx, c, h1, h1**3, loc2[2:], lab2[:1], np.array([3.0]),
                      none, reach)[2] == -1


def test_passed_sides_with_repeated_abscissae_are_left_to_numpy(kern,
                                                                 monkeypatch: pytest.MonkeyPatch
                                                                 ) -> None:
    loc = np.array([[2.0, 0.3], [2.2, 0.1], [4.0, -0.4]])
    labels = np.array([0, 0, 1])
    prev = np.array([[0.0, 0.0], [1.0, -0.5], [1.0, -0.4], [3.0, -0.5], [6.0, 0.0]])
    assert kern.passed_sides(prev, 0.0, 0.0, 1.0, 0.0, loc, labels, 2).tolist() == [-1]
    strict = np.array([[0.0, 0.0], [1.0, -0.5], [3.0, -0.5], [5.0, 0.2], [6.0, 0.0]])
    assert kern.passed_sides(strict, 0.0, 0.0, 1.0, 0.0, loc, labels, 2).tolist() == [2, 1]
    assert kern.passed_sides(strict[:1], 0.0, 0.0, 1.0, 0.0, loc, labels, 2).tolist() == [0, 0]
    for driven in (prev, strict):
        compiled, plain = _both(monkeypatch, loc, (0.0, 0.0), (6.0, 0.0), PlanParams(),
                                None, "below", driven)
        assert compiled is not None and compiled == plain


@pytest.mark.parametrize("n", [*range(1, 40), 64, 127, 128])
def test_the_sum_is_numpys_pairwise_sum(kern, n: int) -> None:
    """numpy's ``sum`` adds 8 running sums from 8 values on: a plain running sum differs
    in the last bits (checked: it does for these values)."""
    rng = np.random.default_rng(n)
    for _ in range(50):
        t = rng.normal(0.0, 1.0, n) * 10.0 ** rng.integers(-3, 4, n)
        assert kern._np_sum(t) == np.sum(t)
    assert kern._np_sum(np.array([-0.0] * min(n, 3))).hex() == np.sum([-0.0] * min(n, 3)).hex()


def test_fit_and_cost_are_natural_spline_and_bending_cost(kern) -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        length = rng.uniform(0.7, 9.0)
        k = int(rng.integers(0, 12))
        vias = np.column_stack([rng.uniform(-0.5, length + 0.5, k), rng.normal(0.0, 1.0, k)])
        if k > 2 and rng.random() < 0.3:
            vias[1, 0] = vias[0, 0]  # equal abscissae: the stable order counts
        knots, c, h = kern.fit(vias, length)
        prob = planner._PlanProblem(np.zeros((1, 2)), np.zeros(1, np.int64), None, length,
                                    PlanParams())
        prob._vias[(0, "above")] = vias
        spl, ref = prob.fit([(0, "above")])
        assert knots.tobytes() == ref.tobytes()
        assert c.tobytes() == spl.c.tobytes()
        assert h.tobytes() == np.diff(spl.x).tobytes()
        assert kern.bending(c, h, h**3) == bending_cost(spl)
        assert spl.c.tobytes() == natural_spline(ref[:, 0], ref[:, 1]).c.tobytes()


def test_event_points_are_rounded_as_round_does(kern, monkeypatch: pytest.MonkeyPatch
                                                ) -> None:
    """:func:`planner.round4` on the kernel against ``round(v, 4)``: random values over
    twelve decades, exact halves (k / 32: 0.03125 rounds to 0.0312), near halves, huge,
    tiny and non-finite values, -0.0. (``np.round`` differs: checked below.)"""
    rng = np.random.default_rng(3)
    vals = [rng.normal(0.0, 10.0 ** e, 2000) for e in range(-6, 7)]
    vals += [np.arange(-400, 400) / 32.0, (np.arange(-400, 400) + 0.5) / 1e4,
             np.nextafter((np.arange(-400, 400) + 0.5) / 1e4, 1.0),
             np.array([math.nan, math.inf, -math.inf, -0.0, 0.0, 1e300, -1e-300, 2.0**40])]
    v = np.concatenate(vals)
    pts = np.column_stack([v, v[::-1]])
    want = [[round(x, 4), round(y, 4)] for x, y in pts.tolist()]
    got = planner.round4(pts)
    assert repr(got) == repr(want)
    with monkeypatch.context() as m:
        m.setattr(planner, "_plan_kernels", lambda: None)
        assert repr(planner.round4(pts)) == repr(want)
    assert np.round(pts, 4).tolist() != want


def test_path_points_and_linspace_are_numpys(kern, monkeypatch: pytest.MonkeyPatch) -> None:
    """:meth:`Path.points` and :meth:`Path.sample` on the kernels against numpy's, on random
    splines, at parameters before, on and beyond the path (-0.0, the ends, nan); and
    :func:`plankernels.linspace` against ``np.linspace``."""
    from nomad_pymunk.control import jit
    from nomad_pymunk.control.tracking import Path

    rng = np.random.default_rng(11)
    for _ in range(300):
        k, length = int(rng.integers(1, 8)), float(rng.uniform(0.5, 12.0))
        br = np.sort(rng.uniform(0.0, length, k))
        br[0] = 0.0
        path = Path(float(rng.normal()), float(rng.normal()), float(rng.uniform(-3, 3)), length,
                    tuple(br.tolist()), tuple(map(tuple, rng.normal(0, 0.1, (k, 4)).tolist())))
        ss = np.concatenate([np.linspace(0.0, length, int(rng.integers(2, 130))),
                             rng.uniform(-1.0, length + 1.0, 20), [-0.0, 0.0, length, np.nan]])
        s_from = float(rng.uniform(-1.0, length + 0.1))
        got = path.points(ss).tobytes(), path.sample(40, s_from).tobytes()
        with monkeypatch.context() as m:
            m.setattr(jit, "kernels", lambda: None)
            assert got == (path.points(ss).tobytes(), path.sample(40, s_from).tobytes())
        lo, hi, n = float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5)), int(rng.integers(2, 200))
        assert kern.linspace(lo, hi, n).tobytes() == np.linspace(lo, hi, n).tobytes()
