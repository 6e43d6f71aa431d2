"""Monte Carlo localisation in a furnished room (issue 13, item 5): a 14 x 7 m room whose
walls are mapped and whose furniture is not, full sonar and odometry noise, the default
route-aware controller driving on the estimate.

World 4 of the generated ``scattered`` family (7 pieces of unmapped furniture) with seeds
1, 3 and 4 are three of the runs where the filter as first written lost the pose: about
half its readings came from the furniture, the unexpected-obstacle gate stood down whenever
half were unexplained, and the laser-like likelihood (hit peak 100 times its floor,
half-tempered) let a wrong pose that lined furniture echoes up with the walls win, the
cloud 2-8 cm wide around a pose 4-6 m wrong (measured run p95 5.37, 5.68, 5.31 m; none
arrived). The truth only scores here; the filter never sees it.
"""

from __future__ import annotations

import pytest
from helpers import PEAKED_SENSOR, rebuild_mcl

from nomad_pymunk.authoring.generate import generate
from nomad_pymunk.localization import SensorParams
from nomad_pymunk.sim import Simulation


def _scattered_run(seed: int, sensor: SensorParams | None = None,
                   per_particle_systematic: bool = True) -> dict:
    """Closed-loop run of ``scattered`` world 4 with ``seed``; the filter rebuilt with the
    same seed stream when another model is asked for. Returns the run summary."""
    spec = generate("scattered", 0, 4)
    sim = Simulation(spec, seed)
    if sensor is not None or not per_particle_systematic:
        rebuild_mcl(sim, spec, seed, sensor=sensor,
                    per_particle_systematic=per_particle_systematic)
    return sim.run()


@pytest.mark.parametrize("seed", [1, 3, 4])
def test_mcl_keeps_the_pose_among_unmapped_furniture(seed: int) -> None:
    """The issue's bounds hold on each run (measured: p95 0.20-0.21 m, max 0.21-0.24 m) and the
    robot arrives."""
    s = _scattered_run(seed)
    assert s["localization_error_median_m"] <= 0.15
    assert s["localization_error_p95_m"] <= 0.4
    assert s["localization_error_max_m"] <= 0.6
    assert s["arrived"]


def test_the_peaked_model_loses_the_pose_in_the_same_room() -> None:
    """The same run with the sensor and motion models as first written: metres wrong (so
    the test above can fail, and it is the models that make the difference). Seed 1: since
    the legs map near echoes only (issue 13, ``LEG_MAP_RANGE``) the robot takes other lines
    through the room; the peaked model now holds in seeds 0, 2, 5 and 6 (p95 0.31-0.34 m)
    and loses the pose in seeds 1 (p95 5.56 m, where the default model keeps the bounds of
    the test above and arrives) and 7 (0.80 m). (Before: seed 2, with guesses kept from
    explanation, issue 11.)"""
    s = _scattered_run(1, SensorParams(**PEAKED_SENSOR), per_particle_systematic=False)
    assert s["localization_error_p95_m"] >= 2.0
    assert not s["arrived"]
