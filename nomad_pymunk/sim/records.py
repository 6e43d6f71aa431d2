"""The typed record of one control tick, and its CSV form.

A run is a stream of :class:`TickRecord` (one per control tick) plus a stream of events
(plain dicts). The renderer, the plots and the run writer depend on this module and on the
world spec, never on the simulation: they draw records live or read back from disk.

Frames: ``x, y, theta`` are the TRUE pose (world frame); ``odom_*`` is the dead-reckoning
pose (odometry frame); ``est_*`` is the pose the controller was given (the odometry pose,
or with Monte Carlo localisation its estimate, world frame) and ``est_spread`` its
uncertainty; ``ref_*`` is the controller's reference point (the controller's frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from operator import attrgetter

SCALARS = (
    "t", "x", "y", "theta", "odom_x", "odom_y", "odom_theta",
    "v_cmd", "omega_cmd", "v", "omega", "s_d", "d", "clearance", "ref_x", "ref_y",
    "est_x", "est_y", "est_theta", "est_spread",
)
#: Columns a run directory written before localisation existed may lack (read as nan).
OPTIONAL = ("est_x", "est_y", "est_theta", "est_spread")


@dataclass(frozen=True, slots=True)
class TickRecord:
    """One control tick. Units: s, m, rad, m/s, rad/s.

    t: time, s. x, y, theta: true pose. odom_x, odom_y, odom_theta: odometry pose.
    v_cmd, omega_cmd: the controller's command. v, omega: wheel motion the motors achieved.
    s_d: smooth step s(d) in force (nan if the controller has none). d: the controller's
    nearest-echo distance from the robot centre, m (inf if none). clearance: true distance
    from the robot centre to the nearest obstacle surface, m. ref_x, ref_y: reference point
    (nan if none). ranges: the sonar ranges, m, one per transducer. est_x, est_y,
    est_theta: the pose handed to the controller; est_spread: its 1-sigma position spread, m
    (nan without Monte Carlo localisation).
    """

    t: float
    x: float
    y: float
    theta: float
    odom_x: float
    odom_y: float
    odom_theta: float
    v_cmd: float
    omega_cmd: float
    v: float
    omega: float
    s_d: float
    d: float
    clearance: float
    ref_x: float
    ref_y: float
    ranges: tuple[float, ...]
    est_x: float = math.nan
    est_y: float = math.nan
    est_theta: float = math.nan
    est_spread: float = math.nan


def csv_header(n_sonar: int) -> str:
    """The header line of trajectory.csv (no newline)."""
    return ",".join(SCALARS + tuple(f"sonar_{i}" for i in range(n_sonar)))


def _fmt(v: float) -> str:
    if math.isfinite(v):
        s = f"{v:.6f}".rstrip("0")
        return s + "0" if s.endswith(".") else s
    return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")


_SCALARS_FMT = ",".join(["%.6f"] * len(SCALARS))  # "%.6f" % v is f"{v:.6f}"; nan, inf too
_scalars_of = attrgetter(*SCALARS)
#: _fmt of sonar ranges seen before (with noise on they are whole inches: few values).
_RANGE_TEXT: dict[float, str] = {}
_RANGE_TEXT_MAX = 4096


def format_row(rec: TickRecord) -> str:
    """One CSV line (no newline); 6 decimals, so equal runs give equal bytes.

    Each field is :func:`_fmt` of its value: the scalars are formatted by one ``%`` and
    stripped of trailing zeros (a field left ending in "." gets its "0" back at the end),
    the ranges come from a cache of their text. Hot path: the run writer formats every
    tick (tools/bench.py tick; about half the time of a field-by-field _fmt)."""
    head = ",".join([f.rstrip("0") for f in (_SCALARS_FMT % _scalars_of(rec)).split(",")])
    cache = _RANGE_TEXT
    texts = [head]
    for r in rec.ranges:
        t = cache.get(r)
        if t is None or r == 0.0:  # 0.0 and -0.0 are one key: never cached
            t = _fmt(r)
            if r == r and r != 0.0:  # nan is never found again (nan != nan)
                if len(cache) >= _RANGE_TEXT_MAX:  # ranges that never repeat (noise off)
                    cache.clear()
                cache[r] = t
        texts.append(t)
    return (",".join(texts) + ",").replace(".,", ".0,")[:-1]


def parse_row(header: list[str], row: list[str]) -> TickRecord:
    """Inverse of :func:`format_row` for a row split on commas."""
    if len(row) != len(header):
        raise ValueError(f"row has {len(row)} fields, header has {len(header)}")
    vals = dict(zip(header, row, strict=True))
    missing = [k for k in SCALARS if k not in vals and k not in OPTIONAL]
    if missing:
        raise ValueError(f"missing columns: {', '.join(missing)}")
    ranges = tuple(float(vals[h]) for h in header if h.startswith("sonar_"))
    base = [float(vals[k]) for k in SCALARS if k not in OPTIONAL]
    est = {k: float(vals[k]) for k in OPTIONAL if k in vals}
    return TickRecord(*base, ranges=ranges, **est)


FIELD_NAMES = tuple(f.name for f in fields(TickRecord))
