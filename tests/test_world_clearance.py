"""``World.clearance`` searches a radius hinted by its last answer first: the distances it
gives are the unhinted search's, bit for bit (kept below as the reference), along a
robot's path, across jumps, inside obstacles and after a shape is moved."""

from __future__ import annotations

import math

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import ffi, lib

from nomad_pymunk import worldfile
from nomad_pymunk.sim.world import World


def old_clearance(w: World, x: float, y: float, max_distance: float = 2.0) -> float:
    """The tree before: ``max_distance``, then the whole world."""
    info = ffi.new("cpPointQueryInfo *")
    if lib.cpSpacePointQueryNearest(w.space._space, (x, y), max_distance, w._sense,
                                    info) != ffi.NULL:
        return info.distance
    if lib.cpSpacePointQueryNearest(w.space._space, (x, y), math.inf, w._sense,
                                    info) != ffi.NULL:
        return info.distance
    return math.inf


def _world(seed: int) -> World:
    rng = np.random.default_rng(seed)
    obs = []
    for _ in range(25):
        (x, y), (a, b) = rng.uniform(0.0, 20.0, 2), rng.uniform(0.1, 2.0, 2)
        obs.append({"polygon": [[x, y], [x + a, y], [x + a, y + b], [x, y + b]]})
        obs.append({"circle": {"center": rng.uniform(0.0, 20.0, 2).tolist(),
                               "radius": float(rng.uniform(0.05, 0.5))}})
    obs.append({"polygon": [[30.0, 0.0], [34.0, 0.0], [34.0, 4.0], [32.0, 1.0],
                            [30.0, 4.0]]})  # concave: its triangles
    return World(worldfile.from_dict({"name": "c", "robot": {"start": [0, 0], "goal": [1, 1]},
                                      "obstacle": obs}))


def test_the_hinted_clearance_is_the_old_one() -> None:
    for seed in range(4):
        w = _world(seed)
        rng = np.random.default_rng(seed)
        p = rng.uniform(-5.0, 40.0, 2)
        for k in range(1500):
            if k % 97 == 0:
                p = rng.uniform(-10.0, 45.0, 2)  # a jump: the hint is then far too small
            else:
                p = p + rng.normal(0.0, 0.05 if k % 5 else 0.6, 2)
            x, y = float(p[0]), float(p[1])
            m = 0.0 if k % 11 == 0 else 2.0
            ref = old_clearance(w, x, y, m)
            assert w.clearance(x, y, m) == ref
        assert w.clearance(31.0, 2.0) < 0.0 and old_clearance(w, 31.0, 2.0) < 0.0


def test_a_moved_shape_does_not_fool_the_hint() -> None:
    w = _world(0)
    body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    body.position = (-3.0, -3.0)
    box = pymunk.Poly.create_box(body, (0.4, 0.4))
    box.filter = next(iter(w.space.shapes)).filter
    w.space.add(body, box)
    x, y = -3.0, -2.0
    assert w.clearance(x, y) == old_clearance(w, x, y)
    for pos in [(-3.0, -10.0), (-3.0, -2.5), (50.0, 50.0), (-3.0, -2.0)]:
        body.position = pos
        w.space.reindex_shapes_for_body(body)
        assert w.clearance(x, y) == old_clearance(w, x, y)


def test_an_empty_world_is_inf() -> None:
    w = World(worldfile.from_dict({"name": "e", "robot": {"start": [0, 0], "goal": [1, 1]}}))
    assert w.clearance(0.0, 0.0) == math.inf == w.clearance(0.1, 0.0)


def test_the_run_minima_are_every_steps_yet_most_steps_skip_the_query() -> None:
    """A fused run on `several` (noise on): the run's least clearance and least margin to
    C_s are the least over every physics step's true clearance (World.clearance at the
    body's position after each step, recorded here), though ``_physics`` queries only the
    steps that could lower them (the clearance is 1-Lipschitz: far from everything a step
    cannot)."""
    from pathlib import Path

    from nomad_pymunk.sim import Simulation

    world_file = Path(__file__).parents[1] / "worlds" / "several.toml"
    sim = Simulation(worldfile.load(world_file), 3)
    world, body = sim.world, sim.robot._cp_body
    positions: list[tuple[float, float]] = []
    step, within = world.step, world.clearance_within
    calls = [0]

    def recorded_step(dt: float) -> None:
        step(dt)
        p = lib.cpBodyGetPosition(body)
        positions.append((p.x, p.y))

    def counted(x: float, y: float, r: float) -> float:
        calls[0] += 1
        return within(x, y, r)

    world.step, world.clearance_within = recorded_step, counted
    while sim.end_reason is None and sim.t < 60.0:
        sim.tick()
    assert sim.safety_lowered_s == 0.0  # the world's C_s throughout
    c_s = sim.spec.controller.safety_distance
    truth = min(old_clearance(world, x, y, math.inf) for x, y in positions)
    assert sim.min_clearance == min(truth, old_clearance(world, *sim.spec.robot.start,
                                                          math.inf))
    assert sim.min_margin == truth - c_s
    assert calls[0] < 0.5 * len(positions)
