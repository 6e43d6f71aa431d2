"""The harness's no-progress verdicts (sim/progress.py): stuck, looping, neither."""

import math

import pytest

from nomad_pymunk.sim.progress import ProgressWatch


def _watch() -> ProgressWatch:
    return ProgressWatch(control_hz=10.0, stuck_time=15.0, stuck_distance=0.05,
                         loop_time=30.0, loop_radius=0.5, loop_travel=1.0)


def _feed(watch, points):
    """Feed (x, y) samples at 10 Hz with the path length driven; return the first verdict."""
    driven, last = 0.0, points[0]
    for p in points:
        driven += math.dist(p, last)
        last = p
        verdict = watch.add(p[0], p[1], driven)
        if verdict is not None:
            return verdict
    return None


def test_progress_watch_tells_stuck_from_looping_from_turning_back():
    """Hand-made tracks: standing still is stuck; circling a 0.4 m circle at 0.3 m/s is
    looping (with the distance it drove); driving 15 s out and 15 s back along a corridor
    (a re-route) is neither; slow steady progress is neither."""
    still = [(1.0, 2.0)] * 200
    v = _feed(_watch(), still)
    assert v is not None and v.kind == "stuck" and v.window_s == pytest.approx(14.9)
    assert v.displacement_m == 0.0 and v.driven_m == 0.0

    w = 0.3 / 0.4  # rad/s on a 0.4 m radius at 0.3 m/s
    circle = [(0.4 * math.cos(w * k / 10), 0.4 * math.sin(w * k / 10)) for k in range(400)]
    v = _feed(_watch(), circle)
    assert v is not None and v.kind == "looping"
    # first check at sample 299 (angle 22.425 rad); the oldest sample of the window's first
    # half within 0.5 m of it (chord 2 r sin(d/2) < 0.5: |d - 6 pi| < 1.35 rad) is k = 30,
    # 269 steps earlier, each a chord of 2 r sin(w dt / 2) m
    assert v.driven_m == pytest.approx(269 * 0.8 * math.sin(w / 20))
    assert v.window_s == pytest.approx(26.9)

    out_back = [(0.03 * k, 0.0) for k in range(150)] + [(0.03 * (150 - k), 0.0)
                                                        for k in range(250)]
    assert _feed(_watch(), out_back) is None

    slow = [(0.01 * k, 0.0) for k in range(600)]  # 0.1 m/s: 1.5 m per stuck window
    assert _feed(_watch(), slow) is None


class _Circling:
    """Drives a 0.5 m circle (0.3 m/s, 0.6 rad/s); says it is recovering until ``until`` s."""

    name = "circling"

    def __init__(self, until: float):
        self.until = until

    def act(self, obs):
        from nomad_pymunk.control.base import Action

        return Action(0.3, 0.6, recovering=obs.t < self.until)


def test_a_run_ends_looping_only_after_the_controller_stops_recovering():
    """Issue 13, recovery: the harness's looping verdict waits while the controller says it
    is recovering (recoveries left), then ends the run at once; without that it ends the
    circling run as soon as the loop test fires (30 s here)."""
    from helpers import world

    from nomad_pymunk.sim import Simulation

    plain = Simulation(world(), 0, _Circling(until=0.0)).run()
    assert plain["end_reason"] == "looping" and plain["time_s"] <= 31.0
    waited = Simulation(world(), 0, _Circling(until=50.0)).run()
    assert waited["end_reason"] == "looping" and 50.0 <= waited["time_s"] <= 51.0
