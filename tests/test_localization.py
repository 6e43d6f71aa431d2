"""Monte Carlo localisation: the likelihood field, the motion model, resampling, the
estimate, and the whole filter closed-loop in the simulator against the true pose."""

from __future__ import annotations

import ast
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import shapely
from helpers import rebuild_mcl

import nomad_pymunk.localization as localization
from nomad_pymunk import worldfile
from nomad_pymunk.control.base import Action, Observation
from nomad_pymunk.localization import (
    LikelihoodField,
    MonteCarloLocalization,
    MotionNoise,
    SensorParams,
    SonarGeometry,
    SonarLikelihood,
    draw_systematic,
    effective_sample_size,
    estimate,
    low_variance_resample,
    odometry_increment,
    sample_motion,
)
from nomad_pymunk.sim import Simulation

Poly = list[tuple[float, float]]


def rect(x0: float, y0: float, x1: float, y1: float) -> Poly:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def room(w: float, h: float, t: float = 0.2) -> list[Poly]:
    """Four wall polygons around the interior [0, w] x [0, h], m."""
    return [rect(-t, -t, w + t, 0.0), rect(-t, h, w + t, h + t), rect(-t, 0.0, 0.0, h),
            rect(w, 0.0, w + t, h)]


# --------------------------------------------------------------------------- purity


def test_localization_imports_no_physics_no_drawing_and_no_sibling_module() -> None:
    """By source: only numpy / scipy / skimage, its own modules, control.base and the
    package's rasteriser and page setting (both level 0); at import time: no pymunk, no
    pygame."""
    allowed = {"__future__", "math", "collections", "dataclasses", "typing", "numpy",
               "scipy", "skimage"}
    files = sorted(pathlib.Path(localization.__file__).parent.glob("*.py"))
    assert len(files) == 4
    for f in files:
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            elif isinstance(node, ast.ImportFrom):  # relative: its own modules or ..control
                assert (node.level, node.module) in (
                    (2, "control.base"), (2, "raster"), (2, "pages")) \
                    or node.level == 1, \
                    f"{f.name} imports {'.' * node.level}{node.module}"
                continue
            else:
                continue
            for n in names:
                assert n.split(".")[0] in allowed or n == "nomad_pymunk.control.base", \
                    f"{f.name} imports {n}"
    code = ("import sys, nomad_pymunk.localization\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('pymunk', 'pygame')]\n"
            "assert not bad, bad\n")
    subprocess.run([sys.executable, "-c", code], check=True,
                   cwd=pathlib.Path(localization.__file__).parents[2])


# --------------------------------------------------------------------------- the field


def test_field_distance_in_a_square_room_matches_hand_geometry() -> None:
    res = 0.05
    f = LikelihoodField(room(4.0, 4.0), None, res)
    pts = np.array([[1.0, 2.5],  # nearest wall x = 0: 1.0 m (others 3.0, 1.5, 2.5)
                    [2.0, 2.0],  # centre: 2.0 m to every wall
                    [3.7, 0.4],  # corner region: min(0.3 to x = 4, 0.4 to y = 0)
                    [-0.1, 2.0],  # inside the left wall: 0
                    [40.0, 2.0]])  # off the raster: the stated value (inf)
    d = f.distance(pts)
    bound = math.sqrt(2.0) * res * 1.1  # the documented worst case, sampling included
    np.testing.assert_allclose(d[:3], [1.0, 2.0, 0.3], atol=bound)
    assert d[3] == 0.0
    assert d[4] == math.inf
    assert LikelihoodField(room(4.0, 4.0), None, res, outside=9.0).distance(pts)[4] == 9.0


def test_field_against_exact_distances_with_a_thin_wall_and_a_triangle() -> None:
    res = 0.05
    polys = room(4.0, 4.0) + [[(1.3, 1.1), (2.2, 1.4), (1.7, 2.3)],
                              rect(3.0, 3.0, 3.02, 3.6)]  # 2 cm wall: thinner than a cell
    f = LikelihoodField(polys, None, res)
    pts = np.random.default_rng(1).uniform(-0.5, 4.5, (20000, 2))
    exact = shapely.distance(shapely.points(pts),
                             shapely.union_all([shapely.Polygon(p) for p in polys]))
    err = np.abs(f.distance(pts) - exact)
    assert err.max() <= math.sqrt(2.0) * res * 1.1
    assert err.mean() <= 0.5 * res
    # The thin wall is in the raster: 0.2 m beside it reads 0.2 m, not the 1 m to x = 4.
    assert f.distance(np.array([3.22, 3.3])) == pytest.approx(0.2, abs=1.5 * res)


# --------------------------------------------------------------------------- sensor model


def four_beams() -> SonarGeometry:
    """Four narrow beams at 0, 90, 180, 270 deg on the Nomad's 0.225 m ring."""
    return SonarGeometry((0.0, math.pi / 2, math.pi, 3 * math.pi / 2), math.radians(2.0),
                         0.225, 0.15, 6.5)


def test_true_pose_beats_a_displaced_one_and_survives_an_unmapped_echo() -> None:
    f = LikelihoodField(room(4.0, 4.0, 0.5), None, 0.05)
    params = SensorParams(cone_rays=1, temper=0.5)  # one scan of 4 beams, made decisive
    model = SonarLikelihood(f, four_beams(), params)
    parts = np.array([[2.0, 2.0, 0.0], [2.3, 2.0, 0.0]])  # the truth and 0.3 m off in x
    ranges = np.full(4, 2.0 - 0.225)  # from the rim, 2 m from the centre to every wall
    sig = params.sigma_hit + params.sigma_rel * ranges[0]
    amp = params.z_hit / (math.sqrt(2.0 * math.pi) * sig)
    floor = params.z_rand / 6.5

    def log_p(d: float) -> float:  # one reading's mixture, table 6.3
        return math.log(amp * math.exp(-0.5 * (d / sig) ** 2) + floor)

    ll = model.log_likelihood(parts, ranges)
    # Displaced: the forward end point (4.3, 2) falls inside the 0.5 m wall (d = 0, the
    # likelihood field's known blind spot); the backward one (0.3, 2) is 0.3 m from x = 0.
    d_back = float(f.distance(np.array([0.3, 2.0])))
    assert d_back == pytest.approx(0.3, abs=math.sqrt(2.0) * 0.05)
    assert ll[0] - ll[1] == pytest.approx(params.temper * (log_p(0.0) - log_p(d_back)),
                                          abs=1e-3)
    assert ll[0] - ll[1] > 1.0
    # A box the map lacks 0.5 m ahead: that beam's end point lands 1.275 m from any wall,
    # so p_hit is ~0 and only the z_rand floor is left: the loss is bounded by hand.
    short = ranges.copy()
    short[0] = 0.5
    ll_short = model.log_likelihood(parts, short)
    assert ll[0] - ll_short[0] == pytest.approx(params.temper * (log_p(0.0) - math.log(floor)),
                                                rel=1e-3)
    assert np.isfinite(ll_short).all()
    assert ll_short[0] > ll_short[1]  # the other three beams still pick the truth


def test_max_range_and_stale_readings_carry_no_evidence() -> None:
    f = LikelihoodField(room(4.0, 4.0), None, 0.05)
    model = SonarLikelihood(f, four_beams(), SensorParams(cone_rays=1))
    parts = np.array([[2.0, 2.0, 0.0], [2.3, 2.1, 0.2], [1.0, 3.0, -1.0]])
    ranges = np.full(4, 1.775)
    with_max = ranges.copy()
    with_max[1] = 6.5  # a glancing wall or a dropout
    fresh = np.array([True, False, True, True])
    np.testing.assert_allclose(model.log_likelihood(parts, with_max),
                               model.log_likelihood(parts, ranges, fresh))
    np.testing.assert_array_equal(model.log_likelihood(parts, np.full(4, 6.5)), 0.0)


def test_the_cone_explains_an_off_axis_echo() -> None:
    """A small post at the cone's edge (15 deg off the axis) echoes at its range; an
    axis-only model puts the end point 0.5 m from it, the cone model on it."""
    geo = SonarGeometry((0.0,), math.radians(30.0), 0.225, 0.15, 6.5)
    a, r = math.radians(15.0), 2.0
    cx, cy = 0.225 + r * math.cos(a), r * math.sin(a)
    f = LikelihoodField([rect(cx - 0.05, cy - 0.05, cx + 0.05, cy + 0.05)],
                        (-1.0, -1.0, 4.0, 2.0), 0.05)
    pose = np.zeros((1, 3))
    z = np.array([r - 0.05])
    cone = SensorParams(cone_rays=5)
    axis = SensorParams(cone_rays=1)
    amp = cone.z_hit / (math.sqrt(2.0 * math.pi) * (cone.sigma_hit + cone.sigma_rel * z[0]))
    floor = cone.z_rand / 6.5
    ll_cone = SonarLikelihood(f, geo, cone).log_likelihood(pose, z)[0]
    ll_axis = SonarLikelihood(f, geo, axis).log_likelihood(pose, z)[0]
    assert ll_cone >= cone.temper * math.log(0.5 * amp)  # within about one sigma: a hit
    assert ll_axis <= axis.temper * math.log(1.01 * floor)  # nothing but the floor


def test_sensor_params_are_validated() -> None:
    with pytest.raises(ValueError, match="z_rand"):
        SensorParams(z_rand=0.0)
    with pytest.raises(ValueError, match="temper"):
        SensorParams(temper=1.5)


# --------------------------------------------------------------------------- motion model


def test_increment_is_expressed_in_the_robot_frame() -> None:
    # Facing +y, the odometry moves to (-0.5, 1): 1 m forward, 0.5 m to the left.
    dx, dy, dth = odometry_increment((0.0, 0.0, math.pi / 2), (-0.5, 1.0, math.pi / 2 + 0.1))
    assert (dx, dy, dth) == pytest.approx((1.0, 0.5, 0.1))


def test_zero_noise_moves_every_particle_by_the_increment_in_its_own_frame() -> None:
    parts = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, math.pi / 2], [3.0, -1.0, math.pi]])
    inc = odometry_increment((0.0, 0.0, math.pi / 2), (-0.5, 1.0, math.pi / 2 + 0.1))
    sample_motion(parts, inc, MotionNoise.zero(), np.random.default_rng(0))
    # Heading 0: (1, 0.5); heading 90 deg: forward is +y, left is -x; heading 180: mirrored.
    np.testing.assert_allclose(parts, [[1.0, 0.5, 0.1], [0.5, 3.0, math.pi / 2 + 0.1],
                                       [2.0, -1.5, -math.pi + 0.1]], atol=1e-12)


def test_motion_noise_spread_matches_the_odometry_error_model() -> None:
    class Spec:  # the fields an OdometrySpec has, world-file units
        scale_error = 0.03
        heading_bias_deg_per_m = 3.0
        sigma_distance = 0.01
        sigma_heading_deg = 1.0
        sigma_heading_per_m_deg = 0.5

    noise = MotionNoise.from_odometry(Spec(), inflate=1.0)
    assert noise.heading_bias == pytest.approx(math.radians(3.0))
    parts = np.zeros((40000, 3))
    ds = 0.5
    sample_motion(parts, (ds, 0.0, 0.0), noise, np.random.default_rng(3))
    sd_t = math.sqrt(0.01**2 * ds + (0.03 * ds) ** 2 + noise.floor_xy**2)
    sd_r = math.sqrt(math.radians(0.5) ** 2 * ds + (math.radians(3.0) * ds) ** 2
                     + noise.floor_theta**2)
    assert parts[:, 0].mean() == pytest.approx(ds, abs=1e-3)
    assert parts[:, 0].std() == pytest.approx(sd_t, rel=0.05)
    assert parts[:, 2].std() == pytest.approx(sd_r, rel=0.05)
    # Half the heading error turns the chord: lateral std = ds sin(sd_r / 2) to first order.
    assert parts[:, 1].std() == pytest.approx(ds * sd_r / 2, rel=0.05)


def test_per_particle_systematic_errors_spread_the_cloud_as_the_odometry_drifts() -> None:
    """10 m straight in 100 increments, only the systematic terms (1 % scale, 0.5 deg/m
    bias): drawn per particle once, the heading spread is |b| L (0.087 rad) and the
    distance spread |e| L (0.1 m), as the odometry's own error grows; drawn afresh every
    increment they average out to a tenth of that (|b| L / sqrt(100))."""
    noise = MotionNoise(0.0, 0.0, 0.0, 0.01, math.radians(0.5), 0.0, 0.0)
    n, L, k = 20000, 10.0, 100
    rng = np.random.default_rng(5)
    sysm = draw_systematic(noise, n, rng)
    assert sysm.shape == (2, n)
    coherent, white = np.zeros((n, 3)), np.zeros((n, 3))
    for _ in range(k):
        sample_motion(coherent, (L / k, 0.0, 0.0), noise, rng, systematic=sysm)
        sample_motion(white, (L / k, 0.0, 0.0), noise, rng)
    b = math.radians(0.5)
    assert coherent[:, 2].std() == pytest.approx(b * L, rel=0.05)
    assert coherent[:, 2].std() > 8.0 * white[:, 2].std()
    assert white[:, 2].std() == pytest.approx(b * L / math.sqrt(k), rel=0.05)
    # The distance: e_i L along a path the bias bends by at most 5 deg.
    along = np.hypot(coherent[:, 0], coherent[:, 1])
    assert along.std() == pytest.approx(0.01 * L, rel=0.05)
    # Each particle's heading is its own bias times the distance (no other noise here).
    np.testing.assert_allclose(coherent[:, 2], sysm[1] * L, atol=1e-9)


def test_resampling_carries_each_particles_systematic_errors() -> None:
    f = LikelihoodField(room(4.0, 4.0), None, 0.05)
    mcl = MonteCarloLocalization(f, SonarGeometry.nomad200(), MotionNoise(), 500,
                                 (2.0, 2.0, 0.0), (0.1, 0.1), np.random.default_rng(2))
    assert mcl.systematic is not None
    kept = mcl.systematic[:, 7].copy()
    mcl.weights = np.full(500, 1e-12)
    mcl.weights[7] = 1.0  # one particle holds the belief: every copy is of it
    est = mcl.update((2.0, 2.0, 0.0), np.full(16, 6.5))  # max range: nothing sensed
    assert est.resampled and not est.sensed
    np.testing.assert_array_equal(mcl.systematic, np.repeat(kept[:, None], 500, axis=1))
    assert (mcl.particles == mcl.particles[0]).all()
    off = MonteCarloLocalization(f, SonarGeometry.nomad200(), MotionNoise(), 500,
                                 (2.0, 2.0, 0.0), (0.1, 0.1), np.random.default_rng(2),
                                 per_particle_systematic=False)
    assert off.systematic is None
    np.testing.assert_array_equal(off.particles, MonteCarloLocalization(
        f, SonarGeometry.nomad200(), MotionNoise(), 500, (2.0, 2.0, 0.0), (0.1, 0.1),
        np.random.default_rng(2)).particles)  # drawn after the start cloud: same cloud


def test_min_explained_stands_the_gate_down_only_when_asked() -> None:
    """Furniture all round: 10 of 16 beams read a box 0.8 m away, the estimate is the
    truth. The default gate leaves those 10 out; asked to stand down when fewer than half
    the readings are explained (the earlier rule), it keeps all of them: in a furnished
    room that rule turned the gate off just when it was needed."""
    f = LikelihoodField(room(4.0, 4.0), None, 0.05)
    model = SonarLikelihood(f, SonarGeometry.nomad200())
    pose = (2.0, 2.0, 0.0)
    ranges = model.expected_ranges(pose, np.arange(16))
    boxed = np.isin(np.arange(16) % 8, (1, 2, 3, 5, 6))  # beams 0, 4, 7, 8, 12, 15 see walls
    ranges[boxed] = 0.8
    assert boxed.sum() == 10
    short = model.unexpected_short(pose, ranges, np.arange(16))
    np.testing.assert_array_equal(short, boxed)
    half = SonarLikelihood(f, SonarGeometry.nomad200(), SensorParams(min_explained=0.5))
    assert not half.unexpected_short(pose, ranges, np.arange(16)).any()
    with pytest.raises(ValueError, match="min_explained"):
        SensorParams(min_explained=1.5)


# --------------------------------------------------------------------------- resampling


def test_low_variance_resampling_of_hand_made_weights() -> None:
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(low_variance_resample(np.array([0, 0, 1.0, 0]), rng),
                                  [2, 2, 2, 2])
    np.testing.assert_array_equal(low_variance_resample(np.full(5, 0.2), rng), np.arange(5))
    # Pointers r/4 + m/4 with r in [0, 1/4): two below 0.5 pick 0, two above pick 1.
    np.testing.assert_array_equal(low_variance_resample(np.array([2.0, 2.0, 0, 0]), rng),
                                  [0, 0, 1, 1])
    with pytest.raises(ValueError):
        low_variance_resample(np.zeros(4), rng)


def test_low_variance_resampling_copies_floor_or_ceil_of_n_w() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        w = rng.random(50) ** 3
        n_w = w / w.sum() * 50
        counts = np.bincount(low_variance_resample(w, rng), minlength=50)
        assert ((counts >= np.floor(n_w) - 1e-9) & (counts <= np.ceil(n_w) + 1e-9)).all()


def test_effective_sample_size_and_estimate() -> None:
    assert effective_sample_size(np.full(8, 3.0)) == pytest.approx(8.0)
    assert effective_sample_size(np.array([0, 0, 1.0, 0])) == pytest.approx(1.0)
    # Headings either side of +-pi average to pi, not 0; two x positions 2 m apart: 1 m.
    parts = np.array([[0.0, 0.0, math.pi - 0.1], [2.0, 0.0, -math.pi + 0.1]])
    (x, y, th), s_xy, s_th = estimate(parts, np.ones(2))
    assert (x, y) == pytest.approx((1.0, 0.0))
    assert abs(abs(th) - math.pi) < 1e-12
    assert s_xy == pytest.approx(1.0)
    assert s_th == pytest.approx(math.sqrt(-2.0 * math.log(math.cos(0.1))))


def test_particle_count_is_validated() -> None:
    f = LikelihoodField(room(4.0, 4.0), None, 0.1)
    for n in (499, 2001, 1000.0):
        with pytest.raises(ValueError, match="n_particles must be an integer from 500 to"):
            MonteCarloLocalization(f, SonarGeometry.nomad200(), MotionNoise(), n,  # type: ignore[arg-type]
                                   (1.0, 1.0, 0.0), (0.1, 0.1), np.random.default_rng(0))


def test_a_reading_counts_once_per_update_min_d_of_motion() -> None:
    f = LikelihoodField(room(4.0, 4.0), None, 0.05)
    mcl = MonteCarloLocalization(f, SonarGeometry.nomad200(), MotionNoise(), 500,
                                 (2.0, 2.0, 0.0), (0.1, 0.1), np.random.default_rng(0),
                                 update_min_d=0.05)
    ranges = np.full(16, 1.5)
    first = mcl.update((2.0, 2.0, 0.0), ranges)
    assert first.sensed
    w = mcl.weights.copy()
    again = mcl.update((2.0, 2.0, 0.0), ranges)  # standing still: the same echoes again
    assert not again.sensed
    np.testing.assert_array_equal(mcl.weights, w)
    assert not mcl.update((2.03, 2.0, 0.0), ranges).sensed  # 3 cm < update_min_d
    assert mcl.update((2.06, 2.0, 0.0), ranges).sensed  # 6 cm since the last count
    # Sequential firing: a group that has not counted since it moved is due at once.
    fresh = np.zeros(16, dtype=bool)
    fresh[::4] = True
    assert not mcl.update((2.08, 2.0, 0.0), ranges, fresh).sensed  # 2 cm since
    mcl2 = MonteCarloLocalization(f, SonarGeometry.nomad200(), MotionNoise(), 500,
                                  (2.0, 2.0, 0.0), (0.1, 0.1), np.random.default_rng(0))
    only0 = np.zeros(16, dtype=bool)
    only0[0] = True
    mcl2.update((2.0, 2.0, 0.0), ranges, only0)  # beam 0 counts; the rest never fired
    assert mcl2.update((2.0, 2.0, 0.0), ranges, ~only0).sensed  # their first reading
    assert not mcl2.update((2.0, 2.0, 0.0), ranges, only0).sensed
    with pytest.raises(ValueError, match="one reading per beam"):
        mcl2.update((2.0, 2.0, 0.0), ranges[:8])


# --------------------------------------------------------------------------- closed loop

W, H = 8.0, 6.0
PILLARS = [rect(2.6, 2.8, 3.0, 3.2), rect(5.0, 2.8, 5.4, 3.2), rect(0.4, 5.2, 0.8, 5.6),
           rect(7.2, 0.4, 7.6, 0.8)]
UNMAPPED = rect(3.6, 2.6, 4.4, 3.4)  # a 0.8 m box in the world but not in the MCL map
MAPPED = room(W, H, 0.1) + PILLARS


class RoundedRectangle:
    """Timed commands (no pose used at all): 3.6 m and 1.6 m straights at 0.3 m/s joined
    by quarter turns of 1 m radius, counter-clockwise round the pillars, one lap 55.7 s."""

    name = "rounded-rectangle"

    def __init__(self, v: float = 0.3, omega: float = 0.3) -> None:
        self.v, self.omega = v, omega
        quarter = (math.pi / 2) / omega
        self.segments = [3.6 / v, quarter, 1.6 / v, quarter]
        self.lap = sum(self.segments)

    def act(self, obs: Observation) -> Action:
        t = obs.t % self.lap
        for i, d in enumerate(self.segments):
            if t < d:
                return Action(self.v, 0.0 if i % 2 == 0 else self.omega)
            t -= d
        return Action(self.v, 0.0)


def mcl_world() -> worldfile.WorldSpec:
    return worldfile.from_dict({
        "name": "mcl-room",
        "robot": {"start": [2.2, 1.2], "heading_deg": 0.0, "goal": [7.5, 5.5]},
        # Inflated drift: 3 % scale error and 3 deg/m of heading bias.
        "odometry": {"noise": True, "scale_error": 0.03, "heading_bias_deg_per_m": 3.0},
        "sonar": {"noise": True},
        "sim": {"time_limit": 200.0, "stuck_time": 200.0},
        "obstacle": [{"polygon": [list(v) for v in p]} for p in MAPPED + [UNMAPPED]],
    })


FIELD = LikelihoodField(MAPPED, None, 0.05)  # built once for the three seeds


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mcl_tracks_the_true_pose_where_odometry_drifts(seed: int) -> None:
    spec = mcl_world()
    ctrl = RoundedRectangle()
    sim = Simulation(spec, seed, ctrl)
    obs = sim.observe()
    mcl = MonteCarloLocalization(FIELD, SonarGeometry.from_observation(obs),
                                 MotionNoise.from_odometry(spec.odometry), 1000, obs.pose,
                                 (0.1, math.radians(5.0)), np.random.default_rng(100 + seed))
    err, odo_err, head_err = [], [], []
    while sim.t < 100.0:
        est = mcl.update(obs.pose, obs.ranges, obs.fresh)
        x, y, th = sim.robot.pose  # truth, for scoring only
        err.append(math.hypot(est.pose[0] - x, est.pose[1] - y))
        head_err.append(abs(math.remainder(est.pose[2] - th, 2 * math.pi)))
        odo_err.append(math.hypot(obs.pose[0] - x, obs.pose[1] - y))
        sim.advance(obs, ctrl.act(obs))
        obs = sim.observe()
    assert sim.collisions == 0
    e = np.array(err)
    assert np.median(e) <= 0.15
    assert np.percentile(e, 95) <= 0.4
    assert np.percentile(head_err, 95) <= math.radians(7.0)
    assert odo_err[-1] >= 1.0  # the odometry alone has drifted metres ...
    assert e[-1] <= odo_err[-1] / 5.0  # ... and the filter is far closer to the truth


# --------------------------------------------------------------------------- unexpected obstacles


def test_expected_range_and_the_unexpected_obstacle_gate_by_hand_geometry() -> None:
    """4 x 4 m room, robot at its centre facing +x: the map predicts the +x wall at
    2 - 0.225 = 1.775 m from the rim on beam 0 (the cone's edges reach it at
    2 / cos 15 deg - 0.225 = 1.85 m, so the nearest is the axis)."""
    f = LikelihoodField(room(4.0, 4.0), None, 0.05)
    model = SonarLikelihood(f, SonarGeometry.nomad200())
    pose = (2.0, 2.0, 0.0)
    exp = model.expected_ranges(pose, np.array([0, 4, 8]))
    np.testing.assert_allclose(exp, [1.775, 1.775, 1.775], atol=0.06)  # one cell
    ranges = model.expected_ranges(pose, np.arange(16))  # the map's own scan
    ranges[0] = 0.8  # a box 1 m in front: ends 0.975 m short of the wall
    ranges[4] = 1.575  # 0.2 m short: within short_margin, a wall the estimate is off from
    short = model.unexpected_short(pose, ranges, np.arange(16))
    assert short.tolist() == [True] + [False] * 15
    # The estimate 1 m off: most readings end in open floor, so nothing is left out.
    assert not model.unexpected_short((1.0, 2.0, 0.0), ranges, np.arange(16)).any()
    off = SonarLikelihood(f, SonarGeometry.nomad200(),
                          SensorParams(short_margin=math.inf, short_clearance=math.inf))
    assert not off.unexpected_short(pose, ranges, np.arange(16)).any()
    with pytest.raises(ValueError, match="short_margin"):
        SensorParams(short_margin=0.0)


def _warehouse_max_error(sensor: SensorParams | None, seed: int = 0) -> tuple[float, bool]:
    """Closed-loop run of the shipped warehouse with the given sensor model:
    (max localisation error m, arrived)."""
    spec = worldfile.load(worldfile.resolve_world("warehouse"))
    sim = Simulation(spec, seed)
    if sensor is not None:  # the same filter and seed stream, another sensor model
        rebuild_mcl(sim, spec, seed, sensor=sensor)
    s = sim.run()
    return s["localization_error_max_m"], s["arrived"]


@pytest.mark.parametrize("seed", [0, 1])
def test_an_unmapped_post_in_a_long_aisle_does_not_drag_the_cloud(seed: int) -> None:
    """The warehouse aisle (mapped racks 5.7 m apart, their ends out of sonar range) with
    an unmapped pallet, post and cart, where a wrong heading can line the post's echo up
    with a rack's face. The default model stays within 0.3 m and arrives, with the gate
    (measured: max 0.17 m, seeds 0 and 1) and even without it (0.22-0.23 m): its floor and
    tempering alone keep one lined-up echo from winning.

    The peaked model (tests/helpers.py PEAKED_SENSOR) was 2.08 m wrong here and did not
    arrive, on the line the robot took down the aisle before issue 11's echo placement
    changes; on the line it takes since, it holds too (0.17-0.27 m, seeds 0-2), so its
    failure is pinned where it still happens, among furniture
    (tests/test_localization_clutter.py)."""
    err, arrived = _warehouse_max_error(None, seed)
    assert err <= 0.3 and arrived
    no_gate = dict(short_margin=math.inf, short_clearance=math.inf)
    err_off, arrived_off = _warehouse_max_error(SensorParams(**no_gate), seed)
    assert err_off <= 0.3 and arrived_off


# --------------------------------------------------------------------------- fast paths
# The hot loops work in reused buffers, in another memory layout and with the clip skipped
# when every point is on the raster. They must give the numbers of the plain formulation
# (kept here as the reference) bit for bit: a sweep's results may not depend on them.


def _reference_log_likelihood(model: SonarLikelihood, particles: np.ndarray,
                              ranges: np.ndarray) -> np.ndarray:
    """The likelihood as first written: (K, N, M) end points, allocated, always clipped."""
    beams = model.used(ranges, None)
    p, f = model.params, model.field
    z = np.asarray(ranges, dtype=float)[beams]
    ex = ((model._mount[beams, 0] + z * model._ux[beams].T) * f._inv).astype(np.float32)
    ey = ((model._mount[beams, 1] + z * model._uy[beams].T) * f._inv).astype(np.float32)
    ex, ey = ex[:, None, :], ey[:, None, :]
    px, py = f.to_cells(particles[:, 0], particles[:, 1])
    c = np.cos(particles[:, 2]).astype(np.float32)[None, :, None]
    s = np.sin(particles[:, 2]).astype(np.float32)[None, :, None]
    gx = c * ex
    gx -= s * ey
    gx += px.astype(np.float32)[None, :, None]
    gy = s * ex
    gy += c * ey
    gy += py.astype(np.float32)[None, :, None]
    d = f.lookup_cells(gx, gy).min(axis=0).astype(np.float64)
    sig = p.sigma_hit + p.sigma_rel * z
    amp = p.z_hit / (math.sqrt(2.0 * math.pi) * sig)
    lik = amp * np.exp(d * d * (-0.5 / (sig * sig))) + model._floor
    return p.temper * np.log(lik).sum(axis=1)


def _reference_expected_ranges(model: SonarLikelihood, pose: tuple[float, float, float],
                               beams: np.ndarray) -> np.ndarray:
    """The sphere-tracing march as first written, through LikelihoodField.lookup."""
    f, zmax, res = model.field, model.sonar.max_range, model.field.resolution
    ox, oy, ux, uy = model._cone_ends(pose, beams)
    t = np.zeros(ux.shape)
    for _ in range(model.params.march_steps):
        d = f.lookup(ox + t * ux, oy + t * uy)
        live = (d >= 0.5 * res) & (t < zmax)
        if not live.any():
            break
        t += np.where(live, np.maximum(d - res, 0.5 * res), 0.0)
    return np.minimum(t, zmax).min(axis=1)


def _clutter_model() -> SonarLikelihood:
    polys = room(8.0, 6.0) + [rect(2.6, 2.8, 3.0, 3.2), rect(5.0, 1.0, 6.5, 1.3),
                              rect(1.0, 4.5, 1.2, 5.5)]
    return SonarLikelihood(LikelihoodField(polys, None, 0.05), SonarGeometry.nomad200())


def test_the_likelihood_is_bit_for_bit_the_reference_one_on_and_off_the_raster() -> None:
    model = _clutter_model()
    rng = np.random.default_rng(4)
    paths: list[bool] = []
    take = model.field.take_cells
    model.field.take_cells = lambda *a, **k: (paths.append(a[3]), take(*a, **k))[1]
    short = rng.uniform(0.2, 1.2, 16)  # every end point on the raster: no clip
    long = rng.uniform(0.2, 6.0, 16)
    long[[3, 9]] = model.sonar.max_range  # no echo: left out
    inside = np.column_stack([rng.uniform(1.0, 7.0, 1000), rng.uniform(1.0, 5.0, 1000),
                              rng.uniform(-math.pi, math.pi, 1000)])
    off = inside.copy()
    off[:50, 0] -= 9.0  # some particles far off the map: end points past the border
    for ranges in (short, long):
        for particles in (inside, off, inside[:500]):
            got = model.log_likelihood(particles, ranges)
            assert np.array_equal(got, _reference_log_likelihood(model, particles, ranges))
            assert np.isfinite(got).all()
    assert paths[0] is True and paths.count(False) >= 3  # both paths were taken


def test_the_march_is_bit_for_bit_the_reference_march() -> None:
    model = _clutter_model()
    rng = np.random.default_rng(5)
    beams = np.arange(16)
    for pose in [(0.3, 0.3, 0.0), (4.0, 3.0, 1.0), (7.9, 5.9, -2.5), (3.3, 2.5, 2.0),
                 (-1.0, 3.0, 0.0)] + [tuple(rng.uniform((0, 0, -3), (8, 6, 3)))
                                      for _ in range(20)]:
        got = model.expected_ranges(pose, beams)
        assert np.array_equal(got, _reference_expected_ranges(model, pose, beams)), pose


def _reference_sample_motion(particles: np.ndarray, increment: tuple[float, float, float],
                             noise: MotionNoise, rng: np.random.Generator) -> None:
    """sample_motion as first written (allocating its temporaries)."""
    dx, dy, dth = increment
    ds = math.hypot(dx, dy)
    th = particles[:, 2]
    if (ds > 0.0 or dth != 0.0) and noise != MotionNoise.zero():
        var_t = noise.sigma_distance**2 * ds + (noise.scale_error * ds) ** 2 + noise.floor_xy**2
        var_r = (noise.sigma_heading**2 * abs(dth) + noise.sigma_heading_per_m**2 * ds
                 + (noise.heading_bias * ds) ** 2 + noise.floor_theta**2)
        g = rng.standard_normal((2, particles.shape[0]))
        t, r = g[0] * math.sqrt(var_t), g[1] * math.sqrt(var_r)
        ux, uy = (dx / ds, dy / ds) if ds > 0.0 else (1.0, 0.0)
        px, py = dx + t * ux, dy + t * uy
        ch, sh = np.cos(0.5 * r), np.sin(0.5 * r)
        px, py = ch * px - sh * py, sh * px + ch * py
        c, s = np.cos(th), np.sin(th)
        particles[:, 0] += c * px - s * py
        particles[:, 1] += s * px + c * py
        particles[:, 2] = localization.wrap(th + dth + r)
    elif ds > 0.0 or dth != 0.0:
        c, s = np.cos(th), np.sin(th)
        particles[:, 0] += c * dx - s * dy
        particles[:, 1] += s * dx + c * dy
        particles[:, 2] = localization.wrap(th + dth)


def test_sample_motion_is_bit_for_bit_the_reference_with_or_without_its_scratch() -> None:
    start = np.random.default_rng(6).normal(0.0, 1.0, (700, 3))
    for noise in (MotionNoise(), MotionNoise.zero()):
        for inc in [(0.03, 0.001, 0.02), (0.0, 0.0, -0.1), (-0.02, 0.0, 0.0),
                    (0.0, 0.0, 0.0)]:
            a, b, c, d = start.copy(), start.copy(), start.copy(), start.copy()
            sample_motion(a, inc, noise, np.random.default_rng(1))
            sample_motion(b, inc, noise, np.random.default_rng(1), np.empty((6, 700)))
            trig = (np.cos(start[:, 2]), np.sin(start[:, 2]))  # as the filter keeps them
            sample_motion(d, inc, noise, np.random.default_rng(1), np.empty((6, 700)), trig)
            _reference_sample_motion(c, inc, noise, np.random.default_rng(1))
            assert all(np.array_equal(x, c) for x in (a, b, d)), (noise, inc)


def test_the_kept_headings_trig_is_not_used_for_particles_changed_in_place() -> None:
    """The filter keeps cos/sin of the headings between updates; particles edited in place
    (a kidnapped robot's test) must not be moved with the stale ones."""
    field = LikelihoodField(room(8.0, 6.0), None, 0.05)
    ranges = np.full(16, 6.5)
    runs = []
    for kidnap in (False, True):
        mcl = MonteCarloLocalization(field, SonarGeometry.nomad200(), MotionNoise(), 500,
                                     (4.0, 3.0, 0.0), (0.05, 0.05), np.random.default_rng(2))
        mcl.update((0.0, 0.0, 0.0), ranges)
        mcl.update((0.05, 0.0, 0.01), ranges)
        if kidnap:
            mcl.particles[:, 2] += 1.0
        mcl.update((0.10, 0.0, 0.02), ranges)
        runs.append(mcl.particles.copy())
    ref = MonteCarloLocalization(field, SonarGeometry.nomad200(), MotionNoise(), 500,
                                 (4.0, 3.0, 0.0), (0.05, 0.05), np.random.default_rng(2))
    ref.update((0.0, 0.0, 0.0), ranges)
    ref.update((0.05, 0.0, 0.01), ranges)
    ref.particles[:, 2] += 1.0
    ref._trig = None  # forget what was kept: compute everything afresh
    ref.update((0.10, 0.0, 0.02), ranges)
    assert np.array_equal(runs[1], ref.particles) and not np.array_equal(runs[0], runs[1])
