"""The fast trajectory row (records.format_row) writes the same text as formatting each
field with records._fmt, whatever the values: nan, infinities, signed zeros, tiny and huge
numbers, and ranges that come back from the text cache or overflow it."""

from __future__ import annotations

import math
import random

from nomad_pymunk.sim import records
from nomad_pymunk.sim.records import SCALARS, TickRecord, format_row, parse_row

SPECIAL = [0.0, -0.0, 2.0, 1.5, math.nan, -math.nan, math.inf, -math.inf, 1e-9, -1e-7,
           123456.5, 0.1, 5e15, 1e300, -1.0000004, 5e-7, 1.5e-6, 2.5e-7, 6.5, 0.15, 10]


def _field_by_field(rec: TickRecord) -> str:
    return ",".join([records._fmt(getattr(rec, k)) for k in SCALARS]
                    + [records._fmt(r) for r in rec.ranges])


def _record(rng: random.Random, n_sonar: int = 16) -> TickRecord:
    v = [rng.choice(SPECIAL) if rng.random() < 0.5 else rng.uniform(-1e3, 1e3)
         for _ in range(len(SCALARS) + n_sonar)]
    ranges = tuple(round(x / 0.0254) * 0.0254 if rng.random() < 0.5 and math.isfinite(x) else x
                   for x in v[len(SCALARS):])
    return TickRecord(*v[:16], ranges=ranges, est_x=v[16], est_y=v[17], est_theta=v[18],
                      est_spread=v[19])


def test_format_row_is_field_by_field_fmt() -> None:
    rng = random.Random(3)
    for _ in range(5000):
        rec = _record(rng)
        assert format_row(rec) == _field_by_field(rec)


def test_range_cache_overflow_and_signed_zero() -> None:
    rng = random.Random(4)
    records._RANGE_TEXT.clear()
    for _ in range(records._RANGE_TEXT_MAX // 16 + 50):  # fills the cache past its size
        rec = TickRecord(*[rng.uniform(-5, 5) for _ in range(16)],
                         ranges=tuple(rng.uniform(0.0, 6.5) for _ in range(16)))
        assert format_row(rec) == _field_by_field(rec)
    assert len(records._RANGE_TEXT) <= records._RANGE_TEXT_MAX
    zeros = TickRecord(*([-0.0] * 16), ranges=(0.0, -0.0, 0.0, -0.0))
    assert format_row(zeros) == _field_by_field(zeros)
    assert format_row(zeros).split(",")[-4:] == ["0.0", "-0.0", "0.0", "-0.0"]


def test_format_row_round_trips() -> None:
    rec = TickRecord(0.1, 1.0, 2.0, 0.5, 1.0, 2.0, 0.5, 0.3, 0.0, 0.3, 0.0, math.nan,
                     math.inf, 0.75, math.nan, math.nan, ranges=(6.5, 0.15, 1.0160))
    header = (",".join(SCALARS) + ",sonar_0,sonar_1,sonar_2").split(",")
    back = parse_row(header, format_row(rec).split(","))
    assert back.ranges == (6.5, 0.15, 1.016)
    assert back.x == 1.0 and math.isnan(back.s_d) and back.d == math.inf
