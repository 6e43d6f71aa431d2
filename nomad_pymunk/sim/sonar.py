"""The Nomad 200's ring of 16 Polaroid 6500 sonars, as ray casts in the pymunk space.

Each transducer sits on the turret rim (radius = robot radius) at 22.5 deg spacing and
turns with the heading. Its beam is a cone (nominal full angle 30 deg) sampled by
``rays_per_beam`` sub-rays. Each sub-ray is a *thick* ray, Chipmunk's segment query with a
sweep radius ``ray_radius``, so that a thin obstacle (a 5 cm pole) lying between two
sub-rays is still found: at range R the sub-rays are ``R * tan(spacing)`` apart and the
swept corridors close that gap up to ``R_cover = 2 * (ray_radius + w/2) / tan(spacing)``
for an obstacle of width w (1.15 m for a 5 cm pole with the defaults, i.e. everywhere
inside the avoidance zone). The reading is the nearest echo over the cone, measured from
the transducer to the surface point hit.

A round obstacle (a pole) echoes from its point nearest the transducer, where the surface
faces the transducer squarely, whichever part of it a sub-ray met; and beyond the range
where the sub-rays' corridors close the gaps for its radius, a pole whose centre lies in
the cone is found by exact geometry (one line-of-sight query), so a cylinder in the cone
is always heard at every range, as on the real robot.

A *thin* polygon obstacle (one whose convex hull is narrower than the widest gap the
sub-rays' corridors leave inside ``max_range``, 0.75 m with the defaults: posts, plates,
thin walls) can fall wholly between two sub-rays at any range. For those the cone is also
solved exactly: the candidate echoes are the points of the outline inside the beam's 2D
wedge (apex the transducer, half-angle fov/2) that a sonar hears, namely

* every vertex inside the wedge (a corner is a corner reflector / diffracting edge: it
  echoes from any direction),
* the foot of the perpendicular from the transducer on each edge, when it lies on the edge
  and inside the wedge (normal incidence: a face always echoes there),
* each edge's crossing with the wedge's two bounding rays, when the face there is seen
  within ``specular_deg`` of its normal (noise on; with noise off every crossing counts).

The nearest of those is the polygon's echo (on an edge the range grows away from the foot
and so does the incidence, so no nearer echoing point of that face can be missed); the
beam reads it if it is nearer than what the sub-rays found and one thin line-of-sight
query from the transducer to just short of it meets nothing. A piece whose nearest point
in the wedge is hidden gives that beam no echo, even if another part of it is in view
(only the noise-on corner fallback tries its farther corners). Wider polygons cannot lie
wholly between the corridors, so a sub-ray always meets them (or something nearer): they
keep the sub-rays' reading, which may be a little farther than their nearest point in
the cone. The thick sub-rays still widen every cone by ``ray_radius`` at its edges.

With ``noise = true`` a reading also has: specular loss on flat faces (a sub-ray meeting
a face more than ``specular_deg`` from its normal returns no echo, so a beam whose every
sub-ray grazes a wall reads max range), Gaussian range error (sigma = ``range_noise`` x
range), random dropouts (read max range) and the Nomad's whole-inch resolution. With
``noise = false`` the reading is the exact nearest hit in the cone and no random number
is drawn.

Ranges below the blanking distance read ``min_range``; no echo reads ``max_range``.

With the controller's compiled kernels on (numba, the ``fast`` extra; ``NOMAD_PYMUNK_JIT=0``
turns them off) a scan's queries run in :mod:`.raycast`, which redoes Chipmunk's arithmetic
and gives the same readings bit for bit; the methods here are then its glue, and what it
leaves to Chipmunk (a ray whose answer could depend on Chipmunk's tree order) is solved
here as without it.

One concept, the ring: about 770 lines because its three geometry paths (thick sub-rays,
exact round poles, exact thin polygons) share the prebuilt C query buffers of the hot loop,
and each has its compiled twin's glue beside it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import ffi, lib

from ..worldfile import SonarSpec
from .world import SENSE_FILTER, shape_key

#: m: the line-of-sight query toward a polygon echo stops this short of the echo point,
#: so that it meets only what lies in front of it (never the echoing surface itself).
_LOS_SHORT = 1e-4


@dataclass(frozen=True, slots=True)
class Range:
    """One transducer's reading in the shape of ROS ``sensor_msgs/Range``.

    bearing: beam axis relative to the heading, rad; field_of_view: full cone, rad;
    min_range, max_range, range: m.
    """

    bearing: float
    field_of_view: float
    min_range: float
    max_range: float
    range: float


class SonarRing:
    """The ring: fixed geometry plus a random stream for the noise model.

    ``scan(x, y, heading)`` fires (all beams, or the next group in sequential mode) from
    the true pose and returns the ranges array (m) and the mask of beams fired.
    """

    def __init__(self, space: pymunk.Space, spec: SonarSpec, turret_radius: float,
                 rng: np.random.Generator,
                 circles: dict[int, tuple[float, float, float]] | None = None):
        self.space = space
        self.circles = circles or {}
        self.spec = spec
        self.rng = rng
        self.turret_radius = turret_radius
        n, m = spec.count, spec.rays_per_beam
        self.bearings = np.arange(n) * (2.0 * math.pi / n)
        self.bearings.setflags(write=False)  # handed to controllers: they must not bend it
        self.fov = math.radians(spec.fov_deg)
        half = self.fov / 2.0
        offsets = np.linspace(-half, half, m) if m > 1 else np.zeros(1)
        rel = (self.bearings[:, None] + offsets[None, :]).ravel()  # (n*m,) sub-ray angles
        self._beam_of_ray = np.repeat(np.arange(n), m)
        self._mount = np.stack([np.cos(self.bearings), np.sin(self.bearings)], 1) * turret_radius
        self._dir = np.stack([np.cos(rel), np.sin(rel)], 1)
        self._cos_specular = math.cos(math.radians(spec.specular_deg))
        self._cos_half = math.cos(self.fov / 2.0)
        self._info = ffi.new("cpSegmentQueryInfo *")
        self._pq_info = ffi.new("cpPointQueryInfo *")
        self.ranges = np.full(n, spec.max_range)
        self.fresh = np.ones(n, dtype=bool)
        self._group = 0
        self._groups = max(1, n // 4) if spec.firing == "sequential" else 1
        self._all_beams = np.arange(n)
        self._all_beams.setflags(write=False)
        self._all_beams_l = self._all_beams.tolist()
        self._c_buffers(n, m)
        # Round obstacles for the exact cone geometry: (K, 3) centre x, y, radius (m).
        self._pole_keys = list(self.circles)
        self._pole_shapes = [ffi.cast("cpShape *", k) for k in self._pole_keys]
        self._poles = np.array([self.circles[k] for k in self._pole_keys]).reshape(-1, 3)
        self._px, self._py, self._pr = (self._poles[:, i].copy() for i in range(3))
        self._pole_xy = [(float(px), float(py)) for px, py, _ in self._poles]
        # Inside this range (m from the robot centre) the thick sub-rays cannot miss a
        # pole of that radius whose centre is in a cone: they pass within r + R of it.
        spacing = self.fov / max(1, m - 1)
        self._pole_covered = (2.0 * (spec.ray_radius + self._poles[:, 2]) / math.tan(spacing)
                              if m > 1 else np.zeros(len(self._poles)))
        self._sin_half = math.sin(self.fov / 2.0)
        self._thin_pieces(corridor_gap(spec.max_range, spacing if m > 1 else math.inf,
                                       spec.ray_radius))
        self._fast_rays()

    def _c_buffers(self, n: int, m: int) -> None:
        """What the Chipmunk queries read, converted to C once instead of once per query.

        The sense filter as a C struct (the same three fields cffi would otherwise convert
        from the tuple on every call); the transducer positions (n) and sub-ray end points
        (n*m) as C ``cpVect`` arrays with numpy views on the same memory (world frame, m),
        filled by numpy each scan with the same doubles the lists used to carry; the round
        obstacles keyed by their C shape pointer, which hashes and compares by address
        exactly as the integer ``world.shape_key`` does.
        """
        assert ffi.sizeof("cpVect") == 2 * np.dtype(np.float64).itemsize  # x, y doubles
        self._filter_ref = ffi.new("cpShapeFilter *", SENSE_FILTER)
        self._filter = self._filter_ref[0]
        self._c_mount = ffi.new("cpVect[]", n)
        self._c_ends = ffi.new("cpVect[]", n * m)
        self._mount_xy = np.frombuffer(ffi.buffer(self._c_mount), np.float64).reshape(n, 2)
        self._ends_xy = np.frombuffer(ffi.buffer(self._c_ends), np.float64).reshape(n, m, 2)
        # Scratch for the scan's pose terms: numpy converts a tuple operand afresh on every
        # call (a 16-row add took 2.8 us with (x, y), 1.2 us with this array) and builds a
        # 2 x 2 array from nested lists slower than it fills one (0.66 against 0.21 us);
        # the same values, so the same arithmetic.
        self._xy = np.empty(2)  # the robot centre, world, m
        self._rot = np.empty((2, 2))  # rotation by the heading, row-vector form
        self._rot_t = np.empty((2, 2))  # its transpose
        self._round = {ffi.cast("cpShape *", k): c for k, c in self.circles.items()}
        # Element views of the C arrays, made once (indexing a cdata array makes a new
        # view object on every call), and the query results as plain doubles: a
        # memoryview reads info->point.x as ``[1]`` in one step where ``info.point.x``
        # builds two cdata objects (tools/bench.py tick: ~15 us of a scan).
        self._c_mount_l = [self._c_mount[b] for b in range(n)]
        # Per beam, its sub-rays as (index of dx in the flat direction list, C end point).
        self._rays_of_beam = [[(2 * j, self._c_ends[j]) for j in range(b * m, b * m + m)]
                              for b in range(n)]
        # cpSegmentQueryInfo: shape pointer, point (x, y), normal (x, y), alpha.
        assert ffi.offsetof("cpSegmentQueryInfo", "point") == 8
        assert ffi.offsetof("cpSegmentQueryInfo", "normal") == 24
        self._info_d = memoryview(ffi.buffer(self._info)).cast("d")
        # cpPointQueryInfo: shape pointer, point (x, y), distance, gradient (x, y).
        assert ffi.offsetof("cpPointQueryInfo", "point") == 8
        self._pq_d = memoryview(ffi.buffer(self._pq_info)).cast("d")

    def _fast_rays(self) -> None:
        """The compiled geometry (:mod:`.raycast`) when the controller's kernels are on
        (:func:`..control.jit.kernels`: numba installed, ``NOMAD_PYMUNK_JIT`` not 0);
        otherwise every query is Chipmunk's."""
        from ..control import jit

        self._table = None
        if jit.kernels() is not None:
            self.use_raycast()

    def use_raycast(self, on: bool = True) -> bool:
        """Solve the sub-rays and the exact cones with :mod:`.raycast` (``on``) or with
        Chipmunk's queries; returns whether the raycast path is in use (not when the space
        holds a shape it does not model). Both give the same doubles (tests/test_raycast.py);
        without numba the raycast functions run as plain Python, slowly (tests only)."""
        from . import raycast

        n, m = self.spec.count, self.spec.rays_per_beam
        table = raycast.shape_table(self.space, SENSE_FILTER) if on else None
        self._table = table
        if table is None:
            return False
        self._sonar_cast = raycast.sonar_cast
        self._poles_kernel = raycast.poles_in_cones
        self._thin_kernel = raycast.thin_solve
        self._noise_kernel = raycast.echo_noise
        self._thin_all = np.arange(len(self._thin_shapes))
        # The table index of each round obstacle's shape -> its (x, y, radius), else None.
        self._round_of = [self.circles.get(shape_key(k)) for k in table.keys]
        self._roundish = np.array([r if r is not None else (math.nan,) * 3
                                   for r in self._round_of], float).reshape(-1, 3)
        self._ends_flat = self._ends_xy.reshape(n * m, 2)  # a view on the C end points
        self._ray_beam = np.repeat(np.arange(n), m)
        self._no_dirs = np.empty((0, 2))
        # Each pole's and thin piece's shape in the table.
        self._pole_k = np.array([table.index[p] for p in self._pole_shapes], np.int64)
        self._thin_k = np.array([table.index[p] for p in self._thin_shapes], np.int64)
        self._near_kernel = raycast.near_pieces
        # raycast.near_pieces' outputs: the pieces within reach, their centres from the robot
        self._rel_rows = np.empty((len(self._thin_r), 2))
        self._near_rows = np.empty(len(self._thin_r), np.int64)
        return True

    def _thin_pieces(self, gap: float) -> None:
        """Collect the convex pieces of the thin polygon obstacles in the space: their C
        shapes, outlines (world frame, m) and bounding circles (centre x, y, radius; m)
        for the cheap per-scan cull.

        Pieces that share a vertex are grouped first (the convex pieces of one concave
        obstacle do): a group is thin when the minimum width of its convex hull is below
        ``gap`` (m); only then can all of it lie between two sub-rays' corridors.
        """
        shapes: list[pymunk.Poly] = []
        pieces: list[list[tuple[float, float]]] = []
        for shape in self.space.shapes:
            if (isinstance(shape, pymunk.Poly) and shape.body.body_type == pymunk.Body.STATIC
                    and shape.filter.categories & SENSE_FILTER.mask):
                shapes.append(shape)
                pieces.append([tuple(shape.body.local_to_world(v)) for v in shape.get_vertices()])
        thin = list(_thin_indices(tuple(map(tuple, pieces)), gap))
        self._thin_shapes = [shapes[k]._shape for k in thin]
        self._thin_outline = [pieces[k] for k in thin]
        cen = [np.mean(pieces[k], axis=0) for k in thin]  # vertex centroids
        self._thin_cx = np.array([c[0] for c in cen], dtype=float)
        self._thin_cy = np.array([c[1] for c in cen], dtype=float)
        self._thin_r = np.array([max(math.dist(v, c) for v in pieces[k])
                                 for k, c in zip(thin, cen, strict=True)], dtype=float)
        self._thin_c = np.stack([self._thin_cx, self._thin_cy], 1).reshape(-1, 2)
        self._thin_neg = -self._thin_r[:, None]
        self._thin_cx_l, self._thin_cy_l = self._thin_cx.tolist(), self._thin_cy.tolist()
        self._thin_r_l = self._thin_r.tolist()
        # Per beam, robot frame (heading 0): the inward unit normals of its wedge's two
        # bounding lines, then its axis, (n, 3, 2).
        h = self.fov / 2.0
        lo, hi = self.bearings - h, self.bearings + h
        dirs = np.stack([
            np.stack([-np.sin(lo), np.cos(lo)], 1), np.stack([np.sin(hi), -np.cos(hi)], 1),
            np.stack([np.cos(self.bearings), np.sin(self.bearings)], 1)], 1)
        planes = dirs.transpose(1, 0, 2)  # (3, n, 2): all first normals, all second, axes
        self._wedge_dirs_t = planes.reshape(-1, 2).T.copy()  # (2, 3n)
        # The transducers' own projections (robot frame; a rotation keeps them), (3n,).
        self._wedge_offsets = np.einsum("bk,jbk->jb", self._mount, planes).ravel()

    def scan(self, x: float, y: float, heading: float) -> tuple[np.ndarray, np.ndarray]:
        """Fire from the true pose (x, y m; heading rad, world frame); return (ranges m,
        fresh mask). The arrays are reused."""
        spec = self.spec
        if self._groups == 1:  # all beams fire: the index lists are made once
            beams, beams_l, sel = self._all_beams, self._all_beams_l, slice(None)
        else:
            beams = self._next_beams()
            beams_l, sel = beams.tolist(), beams
        mount, dirs = self._aim(x, y, heading)
        mount_l = mount.tolist()
        if self._table is None:
            hits = self._cast(mount_l, dirs.ravel().tolist() if spec.noise else None, beams_l)
        else:
            hits = self._cast_compiled(mount_l, dirs if spec.noise else None, beams_l)
        self._touching(hits, mount, x, y, beams)
        if len(self._poles):
            poles = self._poles_in_cones if self._table is None else self._poles_compiled
            poles(hits, mount, x, y, heading, beams_l, sel)
        if len(self._thin_r):
            self._thin_in_cones(hits, mount_l, x, y, heading, beams_l, sel)
        if spec.noise:
            hits = self._noisy(hits)
        # np.clip's result, without its Python-level wrapper (a few us at this size)
        r = np.minimum(np.maximum(hits, spec.min_range, out=hits), spec.max_range, out=hits)
        if self._groups == 1:
            self.ranges[:] = r
            self.fresh[:] = True
        else:
            self.ranges[sel] = r[sel]
            self.fresh[:] = False
            self.fresh[sel] = True
        return self.ranges, self.fresh

    def _next_beams(self) -> np.ndarray:
        """Indices of the beams fired this scan (read-only when all of them fire)."""
        n = self.spec.count
        if self._groups == 1:
            return self._all_beams
        g = self._group
        self._group = (g + 1) % self._groups
        return np.arange(g, n, self._groups)

    def _aim(self, x: float, y: float, heading: float) -> tuple[np.ndarray, np.ndarray]:
        """Transducer positions (n, 2; m) and sub-ray unit directions (n*m, 2), world frame,
        for the pose; the positions and the sub-ray end points (max range away) are written
        into the C buffers the queries read."""
        n, m = self.spec.count, self.spec.rays_per_beam
        c, s = math.cos(heading), math.sin(heading)
        rot, xy = self._rot, self._xy  # rot = [[c, s], [-s, c]]: row vectors times rot
        rot[0, 0], rot[0, 1], rot[1, 0], rot[1, 1] = c, s, -s, c  # = rotate by heading
        xy[0], xy[1] = x, y
        mount = np.add(self._mount @ rot, xy, out=self._mount_xy)
        dirs = self._dir @ rot
        # Sub-ray j = b*m + i starts at transducer b: broadcasting mount over the m sub-rays
        # adds the same two numbers as indexing mount by beam would.
        np.add(mount[:, None, :], (dirs * self.spec.max_range).reshape(n, m, 2),
               out=self._ends_xy)
        return mount, dirs

    def _cast(self, mount: list, dirs: list | None, beams: list[int]) -> np.ndarray:
        """Nearest echo (m) per beam over its sub-rays; max_range where nothing echoes.

        ``mount``: transducer positions [[x, y], ...] (m, world); ``dirs``: flat sub-ray
        directions [dx0, dy0, dx1, ...] for the specular test, or None with noise off. The
        queries read the C buffers :meth:`_aim` filled.
        """
        spec = self.spec
        space = self.space._space
        info = self._info
        radius = spec.ray_radius
        cos_spec = self._cos_specular
        query = lib.cpSpaceSegmentQueryFirst
        filt, starts, rays = self._filter, self._c_mount_l, self._rays_of_beam
        res = self._info_d  # [1], [2]: hit point x, y; [3], [4]: normal x, y
        max_range = spec.max_range
        out = [max_range] * spec.count
        circles = self._round
        hypot = math.hypot
        for b in beams:
            ox, oy = mount[b]
            start = starts[b]
            best = max_range
            for j2, end in rays[b]:  # j2: index of the sub-ray's dx in ``dirs``
                shape = query(space, start, end, radius, filt, info)
                if not shape:  # NULL: no hit
                    continue
                round_ = circles.get(shape) if circles else None
                if round_ is not None:
                    # A cylinder has a normal-incidence point facing the transducer: it
                    # echoes from there, whatever part of it the sub-ray met.
                    r = hypot(round_[0] - ox, round_[1] - oy) - round_[2]
                else:
                    if dirs is not None and -(dirs[j2] * res[3]
                                              + dirs[j2 + 1] * res[4]) < cos_spec:
                        continue  # specular: the echo is reflected away from the transducer
                    r = hypot(res[1] - ox, res[2] - oy)
                if r < best:
                    best = r
            out[b] = best
        return np.array(out)

    def _cast_compiled(self, mount: list, dirs: np.ndarray | None, beams: list[int]
                       ) -> np.ndarray:
        """:meth:`_cast` with the sub-rays intersected by :func:`.raycast.cast_first` and
        read per beam by :func:`.raycast.beam_echoes`: the same hits (shape, point,
        normal), so the same readings. A beam one of whose sub-rays could depend on
        Chipmunk's tree order is read as :meth:`_cast` does, that ray asked of Chipmunk."""
        spec = self.spec
        m = spec.rays_per_beam
        table = self._table
        if self._groups == 1:
            rays = None
            starts, ends = self._mount_xy[self._ray_beam], self._ends_flat
        else:
            rays = (np.array(beams)[:, None] * m + np.arange(m)).ravel()
            starts, ends = self._mount_xy[self._ray_beam[rays]], self._ends_flat[rays]
        d = self._no_dirs if dirs is None else dirs if rays is None else dirs[rays]
        shape, res, out, hand = self._sonar_cast(
            starts, ends, spec.ray_radius, m, table.kind, table.bb, table.geo, table.rad,
            table.vptr, table.verts, table.norms, d, self._cos_specular, self._roundish,
            spec.max_range)
        if self._groups > 1:  # the readings by beam, the others at max range
            full = np.full(spec.count, spec.max_range)
            full[rays[::m] // m] = out
            out = full
        if np.count_nonzero(hand):  # hand.any() without its Python-level wrapper
            for i in np.flatnonzero(hand).tolist():
                b = beams[i]
                out[b] = self._beam_by_hand(b, mount[b], dirs, shape, res, i * m)
        return out

    def _beam_by_hand(self, b: int, o: list[float], dirs: np.ndarray | None, shape: np.ndarray,
                      res: np.ndarray, j: int) -> float:
        """Beam ``b``'s reading (m) from :func:`.raycast.cast_first`'s rows ``j..j+m`` for
        it, as :meth:`_cast` computes it, asking Chipmunk for a ray left to it."""
        m = self.spec.rays_per_beam
        ox, oy = o
        best = self.spec.max_range
        for i in range(m):
            k = int(shape[j + i])
            if k == -1:
                continue
            if k == -2:  # Chipmunk's own answer
                k, hit = self._query_one(b, b * m + i)
                if k == -1:
                    continue
            else:
                hit = res[j + i].tolist()
            round_ = self._round_of[k]
            if round_ is not None:
                r = math.hypot(round_[0] - ox, round_[1] - oy) - round_[2]
            else:
                if dirs is not None:
                    ddx, ddy = dirs[b * m + i].tolist()
                    if -(ddx * hit[3] + ddy * hit[4]) < self._cos_specular:
                        continue
                r = math.hypot(hit[1] - ox, hit[2] - oy)
            if r < best:
                best = r
        return best

    def _query_one(self, b: int, ray: int) -> tuple[int, list[float]]:
        """Chipmunk's thick query for sub-ray ``ray`` of beam ``b``: (table index of the
        shape hit or -1, [alpha, point x, y, normal x, y])."""
        shape = lib.cpSpaceSegmentQueryFirst(self.space._space, self._c_mount[b],
                                             self._c_ends[ray], self.spec.ray_radius,
                                             self._filter, self._info)
        if not shape:
            return -1, []
        res = self._info_d
        return self._table.index[shape], [res[5], res[1], res[2], res[3], res[4]]

    def _touching(self, hits: np.ndarray, mount: np.ndarray, x: float, y: float,
                  beams: np.ndarray) -> None:
        """A thick sub-ray that starts within its sweep radius of a surface finds nothing
        (Chipmunk reports no hit from inside the swept radius), so a transducer that
        touches a wall would read max range. Point queries catch it: such a beam reads the
        distance to the surface (then clamped to ``min_range``). One query per scan when
        nothing is that close to the robot."""
        r = self.spec.ray_radius
        space, pq, filt = self.space._space, self._pq_info, self._filter
        if r <= 0.0 or lib.cpSpacePointQueryNearest(
                space, (x, y), self.turret_radius + r, filt, pq) == ffi.NULL:
            return
        for b in beams.tolist():
            if lib.cpSpacePointQueryNearest(space, (float(mount[b, 0]), float(mount[b, 1])), r,
                                            filt, pq) != ffi.NULL:
                hits[b] = min(hits[b], max(pq.distance, 0.0))

    def _poles_in_cones(self, hits: np.ndarray, mount: np.ndarray, x: float, y: float,
                        heading: float, beams: list[int], sel: slice | np.ndarray) -> None:
        """Exact nearest echo of round obstacles: a pole whose centre lies inside a beam's
        cone echoes from its nearest point (range = centre distance - radius) if nothing
        stands between, however thin it is and wherever it falls between sub-rays. Updates
        ``hits`` (m) in place; one line-of-sight query per pole the sub-rays missed.

        ``mount``: transducer positions (n, 2; m, world); ``beams``: the fired beams and
        ``sel`` the same selection as an index (a slice when all fire).
        """
        reach = self.spec.max_range + self.turret_radius
        d0 = np.hypot(self._px - x, self._py - y) - self._pr
        near = np.flatnonzero((d0 < reach) & (d0 > self._pole_covered))
        if len(near) == 0:
            return
        qx, qy, qr = self._px[near], self._py[near], self._pr[near]
        vx = qx - mount[sel, 0:1]  # (beams, poles) transducer to pole centre, m
        vy = qy - mount[sel, 1:2]
        dist = np.hypot(vx, vy)
        r_echo = dist - qr
        ax = self.bearings[sel] + heading  # beam axes, world frame
        along = vx * np.cos(ax)[:, None] + vy * np.sin(ax)[:, None]
        cand = (along >= dist * self._cos_half) & (r_echo < hits[sel][:, None] - 1e-6)
        ii, jj = np.nonzero(cand)
        if len(ii) == 0:
            return
        # By beam, nearest pole first (ties: lower pole index), the first one seen wins.
        # No range here is NaN (a NaN fails the comparison above), so this sort is total.
        # r_echo[cand] lists the candidates row-major, the order of (ii, jj).
        order = sorted(zip(ii.tolist(), r_echo[cand].tolist(), jj.tolist(), strict=True))
        self._line_of_sight(hits, order, beams, near.tolist())

    def _poles_compiled(self, hits: np.ndarray, mount: np.ndarray, x: float, y: float,
                        heading: float, beams: list[int], sel: slice | np.ndarray) -> None:
        """:meth:`_poles_in_cones` by :func:`.raycast.poles_in_cones`: the same readings.
        A beam one of whose line-of-sight queries is left to Chipmunk runs its candidates
        here, as :meth:`_line_of_sight` does."""
        ax = self.bearings[sel] + heading  # beam axes, world frame
        fired = self._all_beams if self._groups == 1 else np.asarray(beams)
        t = self._table
        ci, cr, cj, hand = self._poles_kernel(
            hits, mount, fired, np.cos(ax), np.sin(ax), x, y, self._px, self._py, self._pr,
            self._pole_covered, self.spec.max_range + self.turret_radius, self._cos_half,
            self._pole_k, t.kind, t.bb, t.geo, t.rad, t.vptr, t.verts, t.norms, t.cells,
            t.cell_ptr, t.cell_items)
        if np.count_nonzero(hand):  # hand.any() without its Python-level wrapper
            keep = hand[ci]
            order = list(zip(ci[keep].tolist(), cr[keep].tolist(), cj[keep].tolist(),
                             strict=True))
            self._line_of_sight(hits, order, beams, list(range(len(self._px))))

    def _line_of_sight(self, hits: np.ndarray, order: list[tuple[int, float, int]],
                       beams: list[int], near: list[int]) -> None:
        """For each (beam slot, echo range m, near-pole slot) in ``order``: the pole's echo
        is the beam's reading if a thin ray from the transducer to the pole centre meets
        that pole first; then the beam's later candidates are skipped."""
        space, info, starts = self.space._space, self._info, self._c_mount
        done = -1
        for i, r, j in order:
            if i == done:
                continue
            b, k = beams[i], near[j]
            shape = lib.cpSpaceSegmentQueryFirst(space, starts[b], self._pole_xy[k], 0.0,
                                                 self._filter, info)
            if shape == self._pole_shapes[k]:  # NULL (no hit) never equals a shape
                hits[b] = r
                done = i

    def _thin_in_cones(self, hits: np.ndarray, mount_l: list[list[float]], x: float,
                       y: float, heading: float, beams: list[int], sel: slice | np.ndarray
                       ) -> None:
        """Exact nearest echo of the thin polygons in each fired beam's wedge (the rule is
        in the module docstring). Updates ``hits`` (m) in place.

        Culls first, vectorised over (thin pieces within reach x beams) with one matrix
        product in the robot frame: a piece is a candidate for a beam if its bounding
        circle comes within its radius of both bounding lines, is not behind the
        transducer and could be nearer than the beam's reading. The candidates are then
        solved by beam, lowest bound first, skipping those whose bound cannot beat the
        beam's reading.

        Each piece is convex, so its nearest point in the wedge is its nearest point
        outright (one Chipmunk point query) when that lies in the wedge, and otherwise the
        first point where one of the wedge's two bounding rays enters it (at most two
        shape segment queries). Both are in C: on the clutter benchmark (tools/bench.py)
        a numpy version of the vertex/edge algebra over the candidate pairs cost about 4x
        as much (0.22 against 0.055 ms per scan).
        """
        xy = self._xy
        xy[0], xy[1] = x, y
        near = None
        if self._table is not None and len(self._thin_r) > 64:  # the cut below, compiled
            n_near = self._near_kernel(self._thin_cx, self._thin_cy, self._thin_r, x, y,
                                       self.spec.max_range + self.turret_radius,
                                       self._rel_rows, self._near_rows)
            if n_near == 0:
                return
            rel, near = self._rel_rows[:n_near], self._near_rows[:n_near]
        else:
            rel = self._thin_c - xy  # piece centres from the robot centre, world, m
        if near is None and len(rel) > 64:  # a cheap range cut pays only with many pieces
            d0 = np.hypot(rel[:, 0], rel[:, 1]) - self._thin_r
            near = np.flatnonzero(d0 < self.spec.max_range + self.turret_radius)
            if len(near) == 0:
                return
            rel = rel[near]
        c, s = math.cos(heading), math.sin(heading)
        # Centres in the robot frame, then their signed distances (m) from each beam's two
        # bounding lines (> 0 inside) and along its axis, from its transducer: three
        # (pieces, n) planes side by side. (Few whole-array operations: each costs ~1 us
        # at this size, a reduction over a short last axis ~10 us.)
        n = self.spec.count
        rot = self._rot_t
        rot[0, 0], rot[0, 1], rot[1, 0], rot[1, 1] = c, -s, s, c  # [[c, -s], [s, c]]
        proj = (rel @ rot) @ self._wedge_dirs_t - self._wedge_offsets
        neg = self._thin_neg if near is None else self._thin_neg[near]  # (pieces, 1), m
        if self._table is not None:
            self._thin_compiled(hits, proj, neg, near, x, y, heading, beams, sel, mount_l)
            return
        ok = proj >= neg
        lower = proj[:, 2 * n:] + neg  # axis projection minus radius: no point is nearer, m
        cand = ok[:, :n] & ok[:, n:2 * n] & ok[:, 2 * n:] & (lower < hits - 1e-6)
        if self._groups > 1:
            cand, lower = cand[:, sel], lower[:, sel]
        jj, ii = np.nonzero(cand)
        if len(ii) == 0:
            return
        # By beam, lowest bound first (ties: piece order); no bound is NaN, the sort is total.
        order = sorted(zip(ii.tolist(), lower[cand].tolist(),
                           (jj if near is None else near[jj]).tolist(), strict=True))
        axes = (self.bearings[sel] + heading).tolist()
        self._thin_loop(hits, order, mount_l, axes, beams)

    def _thin_compiled(self, hits: np.ndarray, proj: np.ndarray, neg: np.ndarray,
                       near: np.ndarray | None, x: float, y: float, heading: float,
                       beams: list[int], sel: slice | np.ndarray, mount_l: list[list[float]]
                       ) -> None:
        """The rest of :meth:`_thin_in_cones` after its matrix products (``proj``, ``neg``)
        by :func:`.raycast.thin_solve`: the same candidates in the same order, solved
        alike. A beam's candidates from one whose query it left to Chipmunk are solved by
        :meth:`_thin_loop` (``hits`` holding that beam's reading before it)."""
        t = self._table
        fired = self._all_beams if self._groups == 1 else np.asarray(beams)
        axes = self.bearings[sel] + heading
        slots, pieces, at = self._thin_kernel(
            proj, neg, self._thin_all if near is None else near, hits, fired, axes,
            self._mount_xy, self._thin_cx, self._thin_cy, self._thin_r, self._thin_k,
            self._cos_half, self._sin_half, self.spec.noise, self._cos_specular,
            self.spec.max_range, _LOS_SHORT, t.kind, t.bb, t.geo, t.rad, t.vptr, t.verts,
            t.norms, t.cells, t.cell_ptr, t.cell_items)
        if len(slots) == 0 or at.max() < 0:
            return
        at_l = at.tolist()
        order = [(i, 0.0, k) for p, (i, k) in enumerate(zip(slots.tolist(), pieces.tolist(),
                                                           strict=True))
                 if 0 <= at_l[i] <= p]
        self._thin_loop(hits, order, mount_l, axes.tolist(), beams)

    def _thin_loop(self, hits: np.ndarray, order: list[tuple[int, float, int]],
                   mount_l: list[list[float]], axes: list[float], beams: list[int]) -> None:
        """The candidate loop of :meth:`_thin_in_cones`: each (beam slot, bound, piece) of
        ``order`` (by beam slot, lowest bound first) solved with Chipmunk's queries."""
        cx, cy, rad, shapes = self._thin_cx_l, self._thin_cy_l, self._thin_r_l, self._thin_shapes
        ch, sh = self._cos_half, self._sin_half
        pq, space, filt, info = self._pq_info, self.space._space, self._filter, self._info
        point_query, los = lib.cpShapePointQuery, lib.cpSpaceSegmentQueryFirst
        starts, near_pt = self._c_mount_l, self._pq_d  # near_pt[1], [2]: nearest point x, y
        hypot = math.hypot
        # The beam slot whose locals below are loaded (its beam b reads ``best``, m).
        slot, b, best = -1, -1, math.inf
        for i, _, k in order:
            if i != slot:  # the order is by beam slot: load that beam once
                if slot >= 0:
                    hits[b] = best
                slot, b = i, beams[i]
                best = float(hits[b])
                ox, oy = mount_l[b]
                start = starts[b]
                ca, sa = math.cos(axes[i]), math.sin(axes[i])  # the beam axis, world
            if hypot(cx[k] - ox, cy[k] - oy) - rad[k] >= best - 1e-6:
                continue
            r = point_query(shapes[k], start, pq)  # the C mount holds (ox, oy)
            if r <= 0.0 or r >= best - 1e-6:
                continue  # inside it (the touching check reads that), or nothing nearer
            px, py = near_pt[1] - ox, near_pt[2] - oy
            if (px * ca + py * sa) * sh >= abs(py * ca - px * sa) * ch:
                # The nearest point outright is in the wedge: a vertex or the foot of the
                # perpendicular on a face (normal incidence), audible either way; heard if
                # a thin ray to just short of it meets nothing (a NULL shape is false).
                f = max(r - _LOS_SHORT, 0.0) / r
                if not los(space, start, (ox + px * f, oy + py * f), 0.0, filt, info):
                    best = r
                continue
            r = self._on_bounding_rays(k, b, ox, oy, ca, sa, best)
            if r < best:
                best = r
        hits[b] = best

    def _on_bounding_rays(self, k: int, b: int, ox: float, oy: float, ca: float, sa: float,
                          best: float) -> float:
        """Range (m) of the nearest audible, visible echo of thin piece ``k`` in the wedge
        of beam ``b`` (transducer at ox, oy m; axis cosine and sine ca, sa; world frame)
        when the piece's nearest point outright is outside the wedge, or ``inf``; ``best``
        (m) is the beam's reading so far (no farther echo is sought)."""
        shape = self._thin_shapes[k]
        info = self._info
        ch, sh = self._cos_half, self._sin_half
        c, s = ca, sa
        # The nearest point in the wedge is where one of its bounding rays enters it.
        found = math.inf
        reach = min(best, self.spec.max_range)
        noise = self.spec.noise
        for side in (-1.0, 1.0):
            dx, dy = c * ch - side * s * sh, s * ch + side * c * sh  # axis turned by -+fov/2
            if lib.cpShapeSegmentQuery(shape, (ox, oy), (ox + dx * reach, oy + dy * reach),
                                       0.0, info):
                r = info.alpha * reach
                # A vertex is heard from anywhere; a face only within the specular angle.
                if r < found and (not noise or -(dx * info.normal.x + dy * info.normal.y)
                                  >= self._cos_specular or self._at_vertex(k, info.point)):
                    found = min(found, self._visible(b, ox, oy, dx * r, dy * r, r))
        if found < math.inf or not noise:
            return found
        # Noise on and both crossings mute: the nearest visible corner in the wedge, if any.
        corners = []
        for vx, vy in self._thin_outline[k]:
            px, py = vx - ox, vy - oy
            if (px * c + py * s) * sh >= abs(py * c - px * s) * ch:
                corners.append((math.hypot(px, py), px, py))
        for r, px, py in sorted(corners):
            if r >= best:
                break
            if self._visible(b, ox, oy, px, py, r) < math.inf:
                return r
        return math.inf

    def _at_vertex(self, k: int, point: object) -> bool:
        """True when ``point`` (a cpVect, world frame) is a vertex of thin piece ``k``."""
        return any(math.hypot(vx - point.x, vy - point.y) < 1e-9
                   for vx, vy in self._thin_outline[k])

    def _visible(self, b: int, ox: float, oy: float, px: float, py: float, r: float) -> float:
        """``r`` (m) if nothing lies between transducer ``b`` (at ox, oy m) and the point
        (px, py) m from it, ``inf`` otherwise: one thin segment query that stops
        _LOS_SHORT before the point (world frame)."""
        if r <= 2.0 * _LOS_SHORT:
            return r
        f = (r - _LOS_SHORT) / r
        hit = lib.cpSpaceSegmentQueryFirst(self.space._space, self._c_mount[b],
                                           (ox + px * f, oy + py * f), 0.0, self._filter,
                                           self._info)
        return r if hit == ffi.NULL else math.inf

    def _noisy(self, r: np.ndarray) -> np.ndarray:
        """Gaussian range error, whole-quantum resolution and dropouts on the echoes (m).
        Draws n normals then n uniforms, every scan, whichever beams fired."""
        spec = self.spec
        n = spec.count
        gauss = self.rng.standard_normal(n)
        uniform = self.rng.random(n)
        if self._table is not None:  # the same arithmetic compiled (a third of the time)
            return self._noise_kernel(r, gauss, uniform, spec.dropout, spec.range_noise,
                                      spec.quantum, spec.max_range)
        drop = uniform < spec.dropout
        echo = r < spec.max_range
        # Error then rounding for every beam, kept only where there was an echo: an echo
        # gets the same arithmetic as masking each step would give it, the rest keeps r.
        noisy = r * (1.0 + spec.range_noise * gauss)
        if spec.quantum > 0:  # np.rint is what np.round(decimals=0) calls
            noisy = np.rint(noisy / spec.quantum) * spec.quantum
        return np.where(drop, spec.max_range, np.where(echo, noisy, r))

    def readings(self) -> list[Range]:
        """The last scan as ROS-style Range messages."""
        s = self.spec
        return [
            Range(float(b), self.fov, s.min_range, s.max_range, float(r))
            for b, r in zip(self.bearings, self.ranges, strict=True)
        ]


def corridor_gap(max_range: float, spacing: float, ray_radius: float) -> float:
    """Widest gap (m) between the swept corridors of two neighbouring sub-rays
    ``spacing`` rad apart, within ``max_range`` m of the transducer: a point at range D
    and angle a from their bisector lies outside both corridors when D sin(spacing/2 - a)
    > ray_radius, so the gap is at most 2 D sin(spacing/2 - asin(ray_radius / D)) wide.
    ``inf`` for a single sub-ray (spacing ``inf``)."""
    if not math.isfinite(spacing):
        return math.inf
    half = spacing / 2.0 - math.asin(min(1.0, ray_radius / max_range))
    return 2.0 * max_range * math.sin(half) if half > 0.0 else 0.0


def min_width(points: list[tuple[float, float]]) -> float:
    """Minimum width (m) of the convex hull of ``points``: the least distance between two
    parallel lines enclosing them, attained with one line on a hull edge."""
    import shapely

    # one multipoint straight from the coordinate array (MultiPoint(list) builds a Point
    # object per vertex first: most of the sonar's set-up on a floor plan); the same hull
    hull = shapely.convex_hull(shapely.multipoints(np.asarray(points, dtype=np.float64)))
    if hull.geom_type != "Polygon":
        return 0.0
    ring = list(hull.exterior.coords)[:-1]
    best = math.inf
    for (ax, ay), (bx, by) in zip(ring, ring[1:] + ring[:1], strict=True):
        ex, ey = bx - ax, by - ay
        length = math.hypot(ex, ey)
        if length > 0.0:
            best = min(best, max(abs((px - ax) * ey - (py - ay) * ex) for px, py in ring) / length)
    return best


@functools.lru_cache(maxsize=64)
def _thin_indices(pieces: tuple[tuple[tuple[float, float], ...], ...], gap: float
                  ) -> tuple[int, ...]:
    """Indices of the ``pieces`` (outlines, world frame, m) whose group of pieces sharing
    vertices has a convex hull narrower than ``gap`` m, in group order. Once per process
    for the same world: a sweep worker builds it for every seed and controller."""
    return tuple(k for group in _groups_sharing_vertices([list(p) for p in pieces])
                 if min_width([v for k in group for v in pieces[k]]) < gap for k in group)


def _groups_sharing_vertices(pieces: list[list[tuple[float, float]]]) -> list[list[int]]:
    """Indices of ``pieces`` grouped into connected sets by exactly shared vertices (the
    convex pieces of one obstacle), in first-seen order. Connected components by scipy's
    csgraph (loaded with the package anyway) rather than networkx, whose import costs
    0.15 s per process (measured with ``-X importtime``); the groups are the same."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(pieces)
    first: dict[tuple[float, float], int] = {}
    rows, cols = [], []
    for k, piece in enumerate(pieces):
        for v in piece:
            rows.append(first.setdefault(v, k))
            cols.append(k)
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    groups: dict[int, list[int]] = {}
    for k, lab in enumerate(labels.tolist()):
        groups.setdefault(lab, []).append(k)
    return sorted(groups.values(), key=lambda c: c[0])
