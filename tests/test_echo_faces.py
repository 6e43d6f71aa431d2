"""Echo placement on faces read head-on (control/echomap.py place_echoes, _face_foot): two
overlapping beams that read "the same" range are one point in their overlap, unless the
farther reading is too long for that and fits a flat face, whose foot the nearer beam then
heard. Hand-computed geometry, and the real sonar on boxes and poles (noise off)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nomad_pymunk.control.echomap import _face_foot, place_echoes
from nomad_pymunk.sim import Simulation
from nomad_pymunk.worldfile import from_dict

R = 0.225  # turret radius, m
FOV = math.radians(30.0)
HALF, EDGE = FOV / 2, math.radians(7.5)  # j's cone edge, 7.5 deg off our axis
BEARINGS = np.arange(16) * 2 * math.pi / 16
MAX = 6.5


def _far(r_near: float, psi: float) -> float:
    """By hand: the farther beam's reading (m) of a flat face whose foot is ``psi`` (rad) off
    the nearer beam's axis, toward the farther beam (axes 22.5 deg apart on the rim): the
    distance of the face from the farther transducer, over the cosine of the angle between
    the face's normal and that beam's cone edge."""
    g = math.radians(22.5)
    # transducers at R (1, 0) and R (cos g, sin g); the face's normal (cos psi, sin psi)
    d_far = r_near + R * (1 - math.cos(g)) * math.cos(psi) - R * math.sin(g) * math.sin(psi)
    return d_far / math.cos(EDGE - psi)


@pytest.mark.parametrize("r_near", [1.0, 2.0, 2.9])
@pytest.mark.parametrize("psi_deg", [-12.0, -5.0, 0.0, 4.0])
def test_face_foot_inverts_the_flat_face_reading(r_near, psi_deg):
    psi = math.radians(psi_deg)
    got = _face_foot(r_near, _far(r_near, psi), EDGE, HALF, R)
    assert got is not None and got == pytest.approx(psi, abs=1e-6)


def test_one_point_in_the_overlap_is_no_face():
    # a point on the bisector reads the same from both transducers; one at the overlap's
    # edge 5.7 mm longer (R (cos 7.5 - cos 15) at any range): both are the overlap rule's
    assert _face_foot(2.0, 2.0, EDGE, HALF, R) is None
    at_edge = 2.0 + R * (math.cos(EDGE) - math.cos(math.radians(15.0)))
    assert at_edge - 2.0 == pytest.approx(0.00574, abs=1e-5)
    assert _face_foot(2.0, at_edge - 1e-9, EDGE, HALF, R) is None
    assert _face_foot(2.0, at_edge + 0.01, EDGE, HALF, R) is not None
    # the margin: 0.01 m longer is within 0.02 m of a point, so not a face
    assert _face_foot(2.0, at_edge + 0.01, EDGE, HALF, R, margin=0.02) is None


def _ranges(**kw: float) -> np.ndarray:
    r = np.full(16, MAX)
    for k, v in kw.items():
        r[int(k[1:])] = v
    return r


def test_fig3_head_on_face_is_placed_at_its_foot():
    # fig3's first scan: the box face x = 3 m, from (0, 0) heading 0: beam 0 reads its foot
    # at 2.775 m, beam 1 its cone edge at 2.815 m. The overlap rule put both 11.25 deg up
    # (y = 0.54 m); the face rule puts beam 0's echo at the foot (3, 0) and beam 1's at its
    # edge toward beam 0, 7.5 deg up from the transducer at 22.5 deg (y = 0.086 + 0.367).
    pts, _ = place_echoes(_ranges(b0=2.775, b1=2.815), BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV)
    assert pts[0] == pytest.approx([3.0, 0.0], abs=0.01)
    a1 = math.radians(22.5)
    edge1 = (R * math.cos(a1) + 2.815 * math.cos(EDGE), R * math.sin(a1) + 2.815 * math.sin(EDGE))
    assert pts[1] == pytest.approx(edge1, abs=1e-9)
    old, _ = place_echoes(_ranges(b0=2.775, b1=2.815), BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV,
                          face_margin=1e6)
    assert old[0, 1] == pytest.approx(0.54, abs=0.01)  # the overlap bisector, as before


def test_with_the_default_noise_faces_and_points_are_not_told_apart():
    # 1 % range noise and the 1 in quantum: 3 sigma of two readings' difference (0.119 m at
    # 2.8 m) + 0.0254 exceeds the whole "same" band (0.03 + 2 %), so the overlap rule holds
    r = _ranges(b0=2.775, b1=2.815)
    noisy = place_echoes(r, BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV, range_sigma=0.01,
                         range_quantum=0.0254)
    overlap = place_echoes(r, BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV, face_margin=1e6)
    np.testing.assert_array_equal(noisy[0], overlap[0])


def _first_scan(obstacle: dict, heading: float = 0.0):
    spec = from_dict({"name": "t", "robot": {"start": [0.0, 0.0], "goal": [9.0, 0.0],
                                             "heading_deg": math.degrees(heading)},
                      "sonar": {"noise": False}, "odometry": {"noise": False},
                      "obstacle": [obstacle]})
    obs = Simulation(spec, 0, "go-to-goal").observe()
    pts, _ = place_echoes(obs.ranges, obs.bearings, obs.pose, obs.turret_radius,
                          obs.max_range, obs.fov)
    base, _ = place_echoes(obs.ranges, obs.bearings, obs.pose, obs.turret_radius,
                           obs.max_range, obs.fov, face_margin=1e6)
    return pts, base


@pytest.mark.parametrize("d, heading_deg", [(2.0, 0.0), (2.8, 0.0), (2.8, 2.0)])
def test_the_sonar_on_a_head_on_face_gives_an_echo_at_its_foot(d, heading_deg):
    """fig3's box moved to x = d (its face from y = -0.25 to 0.9 m), read by the real ring
    (noise off): an echo lies within 0.03 m of the face's foot (d, 0); the overlap rule
    alone put none within 0.3 m of it. (Elsewhere the sub-rays, 7.5 deg apart, read a wide
    face a little beyond its foot, the two readings do not fit a face read at the cone's
    edge, and the overlap rule stays: e.g. 1.5 m, or 2 m at 3 deg.)"""
    box = {"polygon": [[d, -0.25], [d + 1.0, -0.25], [d + 1.0, 0.9], [d, 0.9]]}
    pts, base = _first_scan(box, math.radians(heading_deg))
    assert np.hypot(pts[:, 0] - d, pts[:, 1]).min() <= 0.03, pts.tolist()
    assert np.hypot(base[:, 0] - d, base[:, 1]).min() > 0.3, base.tolist()


@pytest.mark.parametrize("seed", range(40))
def test_round_poles_are_never_taken_for_faces(seed):
    """A pole up to 0.2 m across anywhere from 0.8 to 3 m within 20 deg of ahead: the
    placement is the overlap rule's exactly (poles read at most 17 mm more than a point,
    within echo_face_margin = 0.02 m)."""
    rng = np.random.default_rng(seed)
    rad, dist, ang = rng.uniform(0.02, 0.1), rng.uniform(0.8, 3.0), rng.uniform(-0.35, 0.35)
    pts, base = _first_scan({"circle": {"center": [dist * math.cos(ang), dist * math.sin(ang)],
                                        "radius": rad}})
    np.testing.assert_array_equal(pts, base)


# ----------------------------------------------------------------------- face hypotheses


def _hyp(r: np.ndarray, **kw: float) -> tuple[np.ndarray, ...]:
    """place_echoes with face hypotheses every 0.15 m, from (0, 0) heading 0."""
    return place_echoes(r, BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV, spread=True,
                        hedge_step=0.15, **kw)


@pytest.mark.parametrize("psi_deg", [0.0, 2.0, 4.0])
def test_an_ambiguous_pair_gets_the_face_its_readings_give(psi_deg):
    """With the default noise a face with its foot psi off beam 0's axis (toward beam 1)
    reads as one point in the overlap: the echoes go to the bisector as before, and the
    hypotheses run along beam 0's arc from that face's foot (by hand: the angle whose
    reading of the face ``_far`` gives beam 1's range) to the overlap's edge, 0.15 m
    apart or closer, all at beam 0's range from its transducer."""
    psi = math.radians(psi_deg)
    r0 = 2.8
    r = _ranges(b0=r0, b1=_far(r0, psi))
    pts, rng, sig, hyp, hyp_r, hyp_s = _hyp(r, range_sigma=0.01, range_quantum=0.0254)
    assert pts[:, 1] == pytest.approx(2 * [pts[0, 1]], abs=0.12)  # both near the bisector
    own = hyp_r == r0  # beam 0's (beam 1's: the next test)
    hyp, hyp_r, hyp_s = hyp[own], hyp_r[own], hyp_s[own]
    assert len(hyp) >= 2
    ang = np.arctan2(hyp[:, 1] - 0.0, hyp[:, 0] - R)  # off beam 0's axis, from its rim
    assert ang[0] == pytest.approx(psi, abs=1e-6)  # the foot first
    assert np.all(np.diff(ang) > 0) and ang[-1] < EDGE  # toward the edge, the edge left out
    assert np.all(np.diff(ang) * r0 <= 0.15 + 1e-9)
    assert np.hypot(hyp[:, 0] - R, hyp[:, 1]) == pytest.approx(np.full(len(hyp), r0))
    assert hyp_s == pytest.approx(r0 * math.tan(math.radians(3.75)))  # an overlap's


@pytest.mark.parametrize("psi_deg", [0.0, 2.0, 4.0])
def test_with_noise_on_the_farther_beam_gets_the_face_its_own_reading_gives(psi_deg):
    """With noise on, two readings within the noise of each other can come in either order
    (1 %, 1 in: 0.14 m at 2.8 m), so the farther beam (beam 1) also gets the face its
    reading gives with the other's taken as equal (half a quantum longer, as for equal
    readings): by hand, beam 1's foot mirrored, ``_face_foot(r1, r1 + q/2)`` off its axis
    toward beam 0, then toward its overlap's edge, at beam 1's range from its transducer.
    An exact sonar gives the farther beam none."""
    r0, q = 2.8, 0.0254
    r = _ranges(b0=r0, b1=_far(r0, math.radians(psi_deg)))
    r1 = r[1]
    *_, hyp, hyp_r, _ = _hyp(r, range_sigma=0.01, range_quantum=q)
    g = math.radians(22.5)
    tx, ty = R * math.cos(g), R * math.sin(g)  # beam 1's transducer
    mine = hyp[hyp_r == r1]
    assert len(mine) >= 1
    ang = np.arctan2(mine[:, 1] - ty, mine[:, 0] - tx) - g  # off beam 1's axis
    foot = _face_foot(r1, r1 + 0.5 * q, EDGE, HALF, R)
    assert foot is not None
    assert ang[0] == pytest.approx(-foot, abs=1e-9)  # toward beam 0
    assert np.all(np.diff(ang) < 0) and ang[-1] > -EDGE
    assert np.hypot(mine[:, 0] - tx, mine[:, 1] - ty) == pytest.approx(np.full(len(mine), r1))
    exact = _ranges(b0=r0, b1=r0 + 0.015)  # a point for the face rule, a face's foot exists
    *_, hyp, hyp_r, _ = _hyp(exact)
    assert len(hyp) and np.all(hyp_r == r0)  # the nearer beam's only


def test_a_longer_reading_neighbour_bounds_the_hypotheses():
    """A foot beyond the other neighbour's cone edge (beam 15 reads longer, so nothing is in
    its cone) is cut there: the hypotheses start at -7.5 deg."""
    r0 = 2.8
    r = _ranges(b0=r0, b1=_far(r0, math.radians(-11.0)))
    r[1] = min(r[1], r0 + 0.03 + 0.02 * r0)  # still "the same" for the overlap rule
    *_, hyp, _, _ = _hyp(r, range_sigma=0.01, range_quantum=0.0254)
    ang = np.arctan2(hyp[:, 1], hyp[:, 0] - R)
    assert ang.min() >= -EDGE - 1e-9


def test_no_hypotheses_for_a_point_the_farther_beam_or_when_turned_off():
    """Equal readings fit one point only (no face gives them: _face_foot is None), an exact
    sonar's farther beam gets none, and ``hedge_step = 0`` returns the three arrays of
    before."""
    assert len(_hyp(_ranges(b0=2.0, b1=2.0))[3]) == 0
    r = _ranges(b0=2.8, b1=2.815)
    pts, rng, sig, hyp, hyp_r, _ = _hyp(r)
    assert len(hyp) and np.all(hyp_r == 2.8)  # beam 0's only
    plain = place_echoes(r, BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV, spread=True)
    assert len(plain) == 3 and np.array_equal(plain[0], pts)


def test_a_beam_between_two_that_read_the_same_is_on_its_axis_and_not_vague():
    """A face across three cones read head-on: beams 15, 0 and 1 read the same. One point
    cannot be in both of beam 0's overlaps, a surface across its cone can: its echo goes on
    its axis (3 m ahead of its transducer) with an overlap's lateral uncertainty,
    r tan(3.75 deg), not the whole cone's r tan(15 deg) of a guess."""
    r = _ranges(b0=3.0, b1=3.01, b15=3.01)  # 10 mm: a point, for the face rule
    pts, rng, sig = place_echoes(r, BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV, spread=True)
    k = int(np.argmin(rng))
    assert pts[k] == pytest.approx([R + 3.0, 0.0], abs=1e-12)
    assert sig[k] == pytest.approx(3.0 * math.tan(math.radians(3.75)))


def test_equal_readings_get_the_face_half_a_quantum_gives():
    """Two equal readings (the 1 in rounding can hide a difference of up to one quantum):
    with noise on, the hypotheses are the face whose farther reading is half a quantum
    longer (by hand, the foot where ``_far`` gives r + 0.0127 m); without the quantum (an
    exact sonar) equal readings are one point, and get none."""
    r0, q = 2.794, 0.0254
    r = _ranges(b0=r0, b1=r0)
    *_, hyp, _, _ = _hyp(r, range_sigma=0.01, range_quantum=q)
    foot = _face_foot(r0, r0 + 0.5 * q, EDGE, HALF, R)
    assert foot is not None and _far(r0, foot) == pytest.approx(r0 + 0.5 * q, abs=1e-6)
    got = [a for a in np.arctan2(hyp[:, 1], hyp[:, 0] - R) if a < EDGE]  # beam 0's own
    assert got[0] == pytest.approx(foot, abs=1e-9)
    assert len(_hyp(r)[3]) == 0


def test_a_beam_between_two_that_read_the_same_gets_hypotheses_on_both_sides():
    """A wall read head-on by beams 15, 0 and 1 (beam 0 the nearer, its neighbours alike):
    beam 0's hypotheses come from each neighbour, on each side of its axis, each from the
    foot that neighbour's reading gives (by hand, ``_far`` inverted) toward its overlap."""
    r0 = 2.8
    r_side = _far(r0, math.radians(2.0))  # the face a foot 2 deg off would give
    r = _ranges(b0=r0, b1=r_side, b15=r_side)
    *_, hyp, hyp_r, _ = _hyp(r, range_sigma=0.01, range_quantum=0.0254)
    ang = np.arctan2(hyp[:, 1], hyp[:, 0] - R)[hyp_r == r0]  # beam 0's, off its axis
    foot = _face_foot(r0, r_side, EDGE, HALF, R)
    assert foot == pytest.approx(math.radians(2.0), abs=1e-6)
    up, down = ang[ang > 0], ang[ang < 0]
    assert len(up) and len(down)
    assert up.min() == pytest.approx(foot, abs=1e-9)
    assert down.max() == pytest.approx(-foot, abs=1e-9)
    assert up.max() < EDGE and down.min() > -EDGE


def test_a_beam_whose_two_neighbours_read_shorter_gets_a_guess_at_each_edge():
    """Beams 15 and 1 read 2.0 m, beam 0 between them 2.9 m: either neighbour's surface may
    run on into beam 0's cone, whose nearest point is then at its edge toward that
    neighbour, so beam 0's reading gives two guesses, at +-15 deg off its axis, 2.9 m from
    its transducer (by hand), each with the whole cone's uncertainty; not one on its axis,
    where neither surface is."""
    r = _ranges(b0=2.9, b1=2.0, b15=2.0)
    pts, rng, sig, gss = place_echoes(r, BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV, spread=True,
                                      guesses=True)
    mine = rng == 2.9
    assert mine.sum() == 2 and gss[mine].all()
    want = [[R + 2.9 * math.cos(a), 2.9 * math.sin(a)] for a in (-HALF, HALF)]
    assert pts[mine] == pytest.approx(np.array(want), abs=1e-12)
    assert sig[mine] == pytest.approx(2.9 * math.tan(HALF))
    one = _ranges(b0=2.9, b1=2.0)  # one shorter neighbour: one guess, at its edge
    pts, rng = place_echoes(one, BEARINGS, (0.0, 0.0, 0.0), R, MAX, FOV)
    assert pts[rng == 2.9] == pytest.approx(np.array([want[1]]), abs=1e-12)
