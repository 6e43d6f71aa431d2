"""Dead reckoning: exact without noise, drifting (within its stated bound) with noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import Scripted, box, world

from nomad_pymunk.sim import Simulation
from nomad_pymunk.sim.odometry import Odometry, drift_bound
from nomad_pymunk.worldfile import OdometrySpec


def run_arc(noise: bool, seed: int = 0, seconds: float = 20.0) -> Simulation:
    sim = Simulation(world(noise=noise), seed, Scripted(0.4, 0.25))
    while sim.t < seconds:
        sim.tick()
    return sim


def test_noise_free_odometry_equals_truth_without_slip():
    sim = run_arc(noise=False)
    x, y, th = sim.robot.pose
    ox, oy, oth = sim.odometry.pose
    assert math.hypot(x - ox, y - oy) < 1e-9
    assert abs(th - oth) < 1e-9
    assert sim.collisions == 0


def test_noisy_odometry_drifts_within_its_bound():
    errs = []
    for seed in range(5):
        sim = run_arc(noise=True, seed=seed)
        x, y, _ = sim.robot.pose
        ox, oy, _ = sim.odometry.pose
        errs.append(math.hypot(x - ox, y - oy))
        bound, _ = drift_bound(sim.spec.odometry, sim.odometry.distance, sim.odometry.turned)
        assert errs[-1] <= bound
    assert min(errs) > 0.01  # 7.6 m driven: 1% scale error alone is 7.6 cm
    assert len(set(errs)) == 5  # the random part differs by seed


def test_scale_error_alone_is_linear_in_distance():
    spec = OdometrySpec(noise=True, scale_error=0.01, heading_bias_deg_per_m=0.0,
                        sigma_distance=0.0, sigma_heading_deg=0.0, sigma_heading_per_m_deg=0.0)
    odo = Odometry(spec, (0.0, 0.0, 0.0), np.random.default_rng(0))
    for _ in range(1000):
        odo.update(0.01, 0.0)  # 10 m straight
    assert odo.x == pytest.approx(10.1, abs=1e-9)  # 0.1 m per 10 m (DESIGN.md)
    assert odo.y == 0.0


def test_heading_bias_turns_the_believed_heading():
    spec = OdometrySpec(noise=True, scale_error=0.0, heading_bias_deg_per_m=0.5,
                        sigma_distance=0.0, sigma_heading_deg=0.0, sigma_heading_per_m_deg=0.0)
    odo = Odometry(spec, (0.0, 0.0, 0.0), np.random.default_rng(0))
    for _ in range(400):
        odo.update(0.01, 0.0)  # 4 m
    assert odo.theta == pytest.approx(math.radians(2.0), rel=1e-9)


def test_slip_against_a_wall_is_odometry_error():
    sim = Simulation(world([box(1.5, -2.0, 1.7, 2.0)]), 0, Scripted(0.4))
    while sim.t < 12.0:
        sim.tick()
    assert sim.odometry.x - sim.robot.pose[0] > 2.0


def test_noise_block_leaves_the_garbage_collector_nothing_to_track():
    """The normals are drawn 4096 steps at a time. Kept as one small list per step, they
    were 4096 objects the garbage collector tracks, outliving its young generations: a
    full collection of the whole heap about every third run (0.1 s in a sweep worker)."""
    import gc

    odo = Odometry(OdometrySpec(noise=True), (0.0, 0.0, 0.0), np.random.default_rng(0))
    gc.collect()
    before = len(gc.get_objects())
    odo.update(0.01, 0.001)  # draws the first block
    assert len(gc.get_objects()) - before < 100


def test_noise_block_is_read_row_by_row_as_drawn():
    """Step i of a block uses row i of standard_normal((4096, 3)) as (n1, n2, n3)."""
    spec = OdometrySpec(noise=True, scale_error=0.0, heading_bias_deg_per_m=0.0,
                        sigma_distance=0.01, sigma_heading_deg=0.0, sigma_heading_per_m_deg=0.0)
    odo = Odometry(spec, (0.0, 0.0, 0.0), np.random.default_rng(7))
    rows = np.random.default_rng(7).standard_normal((4096, 3))
    x = 0.0
    for i in range(4096):
        odo.update(0.01, 0.0)
        x += 0.01 + 0.01 * math.sqrt(0.01) * float(rows[i, 0])
    assert odo.x == x


@pytest.mark.parametrize("compiled", [True, False])
def test_update_many_is_update_step_by_step(compiled: bool) -> None:
    """A control period's increments in one call (the compiled integrate_steps, or its
    Python loop) give the pose, distance and turn of the calls one by one, to the bit:
    9000 noisy increments (a seventh of them zero: no draw), across two blocks of normals."""
    from nomad_pymunk.sim import odometry

    if compiled and odometry._compiled() is None:
        pytest.skip("numba (the 'fast' extra) is not installed")
    spec = OdometrySpec(noise=True, scale_error=0.02, heading_bias_deg_per_m=0.7)
    g = np.random.default_rng(5)
    ds, dth = g.uniform(-0.004, 0.005, 9000), g.uniform(-0.01, 0.01, 9000)
    ds[::7] = dth[::7] = 0.0
    one = Odometry(spec, (0.1, 0.2, 0.3), np.random.default_rng(1))
    for a, b in zip(ds.tolist(), dth.tolist(), strict=True):
        one.update(a, b)
    many = Odometry(spec, (0.1, 0.2, 0.3), np.random.default_rng(1))
    if not compiled:
        many.kernel = None
    for j in range(0, 9000, 10):
        many.update_many(ds[j:j + 10], dth[j:j + 10], 10)
    assert (many.x, many.y, many.theta, many.distance, many.turned) == (
        one.x, one.y, one.theta, one.distance, one.turned)
    # one period longer than a block of normals (physics_hz 5000, control_hz 1: 5000
    # steps); the compiled kernel checks no bounds, so its rows must all be there
    once = Odometry(spec, (0.1, 0.2, 0.3), np.random.default_rng(1))
    if not compiled:
        once.kernel = None
    once.update_many(ds, dth, 9000)
    assert (once.x, once.y, once.theta, once.distance, once.turned) == (
        one.x, one.y, one.theta, one.distance, one.turned)
