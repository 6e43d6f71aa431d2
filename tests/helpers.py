"""Small builders shared by the tests: worlds from dicts and scripted controllers."""

from __future__ import annotations

from typing import Any

from nomad_pymunk import worldfile
from nomad_pymunk.control.base import Action, Observation

#: How long a test waits for a fresh ``nomad-sim`` process to start streaming, s. Only a
#: failure detector (each wait ends as soon as the rows appear, in 1-2 s with a warm cache):
#: a fresh process's first run compiles the numba kernels (the ``fast`` extra) when their
#: cache is cold, about 20 s of CPU, and CI saw the first rows only after 57 s, past the
#: 30 s this used to be.
FIRST_ROWS_S = 240.0


def world(obstacles: list[dict[str, Any]] | None = None, noise: bool = False,
          **sections: Any) -> worldfile.WorldSpec:
    """A world from start (0,0) to goal (5,0), ideal sensors unless ``noise``."""
    data: dict[str, Any] = {
        "name": "test",
        "robot": {"start": [0.0, 0.0], "goal": [5.0, 0.0]},
        "sonar": {"noise": noise},
        "odometry": {"noise": noise},
        "obstacle": obstacles or [],
    }
    for key, value in sections.items():
        data.setdefault(key, {}).update(value)
    return worldfile.from_dict(data)


def box(x0: float, y0: float, x1: float, y1: float) -> dict[str, Any]:
    return {"polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}


def circle(x: float, y: float, r: float) -> dict[str, Any]:
    return {"circle": {"center": [x, y], "radius": r}}


class Scripted:
    """A controller that plays a fixed command (v m/s, omega rad/s) and records what it saw."""

    name = "scripted"

    def __init__(self, v: float, omega: float = 0.0):
        self.v, self.omega = v, omega
        self.seen: list[Observation] = []

    def act(self, obs: Observation) -> Action:
        self.seen.append(obs)
        return Action(self.v, self.omega)


#: The sensor model as it was before issue 13's scattered-room fix: a laser-like floor
#: (z_rand 0.2), half-tempered scans, a gate switched off whenever half the readings were
#: unexplained (which in a furnished room is most of the time).
PEAKED_SENSOR = dict(z_hit=0.8, z_rand=0.2, temper=0.5, short_clearance=0.5,
                     min_explained=0.5)


def rebuild_mcl(sim: Any, spec: worldfile.WorldSpec, seed: int, **kw: Any) -> None:
    """Replace ``sim``'s Monte Carlo filter by one with other settings (``kw``: ``sensor``,
    ``per_particle_systematic``), on the same field, motion model, start and random stream
    (the run's third child of ``SeedSequence(seed)``, as sim/loop.py spawns them)."""
    import math

    import numpy as np

    from nomad_pymunk.localization import MonteCarloLocalization

    old = sim.localizer.mcl
    assert old is not None
    loc = spec.localization
    sim.localizer.mcl = MonteCarloLocalization(
        old.model.field, old.model.sonar, old.motion, loc.particles, sim.robot.pose,
        (loc.start_sigma_xy, math.radians(loc.start_sigma_theta_deg)),
        np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[2]), **kw)


def tick_trace(sim: Any) -> list[str]:
    """Run ``sim`` to its end and return every tick's record and event as ``repr`` (every
    float to the last bit, nan as nan), then the end reason: two runs are the same run
    exactly when their traces are equal."""
    out = []
    while sim.end_reason is None:
        out.append(repr(sim.tick()))
        out.extend(repr(e) for e in sim.events)
        sim.events.clear()
    return out + [str(sim.end_reason)]
