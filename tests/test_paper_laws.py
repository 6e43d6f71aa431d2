"""The paper's laws exactly, with every shaping term of this model at its neutral value.

README, "Where this departs from the paper": ``brake_fraction = 0`` (no braking curve on the
heading feedbacks), ``heading_floor = 1`` (v = gamma rho unscaled, eq. (15)),
``speed_guard = 0`` (no cap by the free distance ahead) and a very large
``plan_clear_slack`` (the choice of side by cost alone); the tangential bound is off by
default (``oa_tangent = 0``, eq. (3)). Noise off, seed 0.

On the Nomad 200 body here (30 deg/s^2 steering acceleration) those laws collide, do not
arrive or arrive through the safety circle in fig2b, fig3, fig5 and fig6 (and in `several`
until the echo placement and carving of issue 11's last rules: it now arrives clear); on a
body whose steering follows the
command at once (steering acceleration 1e6 deg/s^2, rate limit 90 deg/s) the same laws reach
the goals of all five without touching anything. Measured (the end verdicts of
sim/progress.py), as of commit e992c1f, then with head-on faces placed at their foot
(issue 11, echo_face_margin), then with the first plan also going round the face
hypotheses (issue 11, echo_hedge_step), then with guesses kept from explanation and the
hypotheses of 0.5 s of scans, both beams' with noise on (issue 11; where a cell is blank it
did not change):

=================  ==========================================  ===========================
world              real body (30 deg/s^2)                       ideal steering
=================  ==========================================  ===========================
fig2b-below        looping at 57.0 s, 1 collision               goal, 31.4 s, clear 0.787 m
fig3-hidden-ext.   looping at 31.0 s, 1 collision;              goal, 57.6 s, clear 0.708 m;
                   then looping at 40.0 s, no collision, 0.35   then goal, 43.8 s, 0.754 m
fig5-worst-case    looping at 30.0 s, 3 collisions              goal, 31.4 s, clear 0.610 m
fig6-noisy         looping at 31.0 s, 2 collisions;             goal, 43.2 s, clear 0.816 m;
                   then looping at 49.0 s, no collision, 0.34;  then looping at 38.0 s (it
                   then looping at 34.0 s, 1 collision          circles the box), 0.713 m;
                                                                then goal, 48.6 s, 0.726 m
several            looping at 39.0 s, no collision, 0.26 m;     goal, 62.9 s, clear 0.679 m;
                   then looping at 38.0 s, 0.35 m;              then goal, 57.5 s, 0.742 m;
                   then goal at 61.7 s, no collision, but       then goal, 58.1 s, 0.746 m;
                   0.228 m from the L block: 3 mm from the      now goal, 56.8 s, 0.754 m
                   body, far inside C_s = 0.5 m; now goal at
                   56.2 s, clear 0.781 m (not in the claim)
=================  ==========================================  ===========================

Before the face hypotheses, fig6's first plan (t = 3.9 s) ran 0.18 m from the foot of the
box's face, which reads like a pole there; with ideal steering the unshaped laws then left
the plan at the box's far corner and circled it until the looping verdict. The shaping
terms' defaults arrive in every one of these worlds (tests/test_paper_claims.py).

(Not part of the claim: fig2a and point-obstacle arrive on both bodies; box loops on the
real body, at 34.0 s and now 30.0 s, without a collision, and with ideal steering loops at
a 90 deg/s rate (35.0 s now), clear 0.705 m.)
"""

from __future__ import annotations

from functools import cache

import pytest

from nomad_pymunk.sim import Simulation
from nomad_pymunk.worldfile import load, resolve_world

#: The shaping terms at the values that turn them off (ControllerSpec, README).
NEUTRAL = {"controller.brake_fraction": 0.0, "controller.heading_floor": 1.0,
           "controller.speed_guard": 0.0, "controller.plan_clear_slack": 1e6}
#: A body whose steering follows the command at once.
IDEAL_STEERING = {"robot.max_steer_accel_deg": 1e6, "robot.max_steer_rate_deg": 90.0}
WORLDS = ["fig2b-below", "fig3-hidden-extent", "fig5-worst-case", "fig6-noisy", "several"]
#: Where the paper's laws fail on the real body (`several` arrives clear since issue 11's
#: carving rule; test_the_paper_laws_now_arrive_in_several_on_the_real_body).
FAILING = [w for w in WORLDS if w != "several"]
C_S = 0.5


@cache
def run(world: str, ideal: bool) -> dict:
    over = {"sonar.noise": False, "odometry.noise": False, **NEUTRAL,
            **(IDEAL_STEERING if ideal else {})}
    spec = load(resolve_world(world), over)
    assert spec.controller.oa_tangent == 0.0  # eq. (3) as printed
    return Simulation(spec, 0, "fused").run()


@pytest.mark.parametrize("world", FAILING)
def test_the_paper_laws_fail_on_the_slow_steering_body(world):
    """Fail: a collision, no arrival, or an arrival inside the safety circle C_s that the
    paper's Fig. 5 claim keeps."""
    s = run(world, ideal=False)
    assert (s["collisions"] >= 1 or not s["reached_goal"]
            or s["min_clearance_m"] < C_S), (s["end_reason"], s["min_clearance_m"])


def test_the_paper_laws_now_arrive_in_several_on_the_real_body():
    """Pinned as it is: with the echo map's last rules (issue 11) the unshaped laws reach
    `several`'s goal on the real body too, clear of C_s (measured 0.781 m)."""
    s = run("several", ideal=False)
    assert s["reached_goal"] and s["collisions"] == 0 and s["min_clearance_m"] >= C_S


@pytest.mark.parametrize("world", WORLDS)
def test_the_paper_laws_arrive_with_ideal_steering(world):
    s = run(world, ideal=True)
    assert s["reached_goal"] and s["end_reason"] == "goal"
    assert s["collisions"] == 0
    assert s["min_clearance_m"] >= C_S  # measured 0.610 m at the least (fig5)


def test_the_neutral_values_switch_the_shaping_off():
    """The overrides above are the neutral values the schema documents."""
    spec = load(resolve_world("fig5-worst-case"), NEUTRAL)
    c = spec.controller
    assert (c.brake_fraction, c.heading_floor, c.speed_guard) == (0.0, 1.0, 0.0)
    assert c.plan_clear_slack > 10.0 * c.safety_distance  # C_s - slack < 0: no side keeps it
