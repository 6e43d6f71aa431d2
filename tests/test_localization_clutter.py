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

from functools import cache

import pytest
from helpers import PEAKED_SENSOR, rebuild_mcl

from nomad_pymunk.authoring.generate import generate
from nomad_pymunk.localization import SensorParams
from nomad_pymunk.sim import Simulation


@cache
def _scattered_run(seed: int, peaked: bool = False) -> dict:
    """Closed-loop run of ``scattered`` world 4 with ``seed``; with ``peaked`` the filter is
    rebuilt (same seed stream) with the sensor and motion models as first written
    (``PEAKED_SENSOR``, one systematic draw for all particles). Returns the run summary."""
    spec = generate("scattered", 0, 4)
    sim = Simulation(spec, seed)
    if peaked:
        rebuild_mcl(sim, spec, seed, sensor=SensorParams(**PEAKED_SENSOR),
                    per_particle_systematic=False)
    return sim.run()


@pytest.mark.parametrize("seed", [1, 3, 4])
def test_mcl_keeps_the_pose_among_unmapped_furniture(seed: int) -> None:
    """The issue's bounds hold on each run (measured: p95 0.13-0.17 m) and the robot
    arrives."""
    s = _scattered_run(seed)
    assert s["localization_error_median_m"] <= 0.15
    assert s["localization_error_p95_m"] <= 0.4
    assert s["localization_error_max_m"] <= 0.6
    assert s["arrived"]


def test_the_peaked_model_does_worse_in_the_same_room() -> None:
    """The same runs with the sensor and motion models as first written (so the test above
    can fail, and it is the models that make the difference), seeds 0-7: the first models'
    p95 error is the larger in every run but at most one, and in the worst run beyond the
    issue's 0.4 m, where the default models' worst stays within it. Measured: first models
    0.31-0.80 m and 5.53 m in seed 1 (lost, no arrival), default 0.13-0.16 m. (With issue
    11's last echo rules alone the first models held in all eight, 0.21-0.48 m; with the
    legs mapping near echoes only, issue 13, seed 1 loses the pose again: the paths through
    the room move with the controller, so the claim is over eight runs, not one.)"""
    seeds = range(8)
    first = [_scattered_run(k, peaked=True)["localization_error_p95_m"] for k in seeds]
    default = [_scattered_run(k)["localization_error_p95_m"] for k in seeds]
    assert sum(f > d for f, d in zip(first, default, strict=True)) >= len(first) - 1
    assert max(first) > 0.4 >= max(default), (first, default)
