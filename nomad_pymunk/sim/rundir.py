"""A run directory: summary.json, trajectory.csv, events.jsonl, written atomically.

While a run is going, rows stream to ``trajectory.csv.partial`` and ``events.jsonl.partial``
(in batches, off the tick's hot path); only when the run ends, complete or interrupted,
are they renamed to their final names and is ``summary.json`` written (temp name, then
rename). A run killed outright therefore leaves ``*.partial`` files and no half-written
final file; :func:`read_run` reports such a directory as incomplete instead of crashing.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..atomicfile import write_text
from .records import TickRecord, csv_header, format_row, parse_row

SUMMARY = "summary.json"
TRAJECTORY = "trajectory.csv"
EVENTS = "events.jsonl"
FLUSH_EVERY = 256  # ticks buffered before a write


class RunDirError(Exception):
    """A run directory that is missing, partial or corrupt; the message says which."""


def json_clean(x: Any) -> Any:
    """Replace non-finite floats (not valid JSON) by None, recursively."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: json_clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_clean(v) for v in x]
    return x


def dumps(obj: Any) -> str:
    """Canonical JSON (sorted keys, no NaN) so equal runs give equal bytes."""
    return json.dumps(json_clean(obj), sort_keys=True, allow_nan=False)


class RunWriter:
    """Streams one run into ``out_dir``; use ``finish(summary)`` at the end, always."""

    def __init__(self, out_dir: str | Path, n_sonar: int):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        for stale in (SUMMARY, TRAJECTORY, EVENTS):  # a rerun replaces, never mixes
            (self.dir / stale).unlink(missing_ok=True)
        self._traj_path = self.dir / (TRAJECTORY + ".partial")
        self._events_path = self.dir / (EVENTS + ".partial")
        self._traj = open(self._traj_path, "w", encoding="utf-8", newline="\n")
        self._events = open(self._events_path, "w", encoding="utf-8", newline="\n")
        self._traj.write(csv_header(n_sonar) + "\n")
        self._rows: list[TickRecord] = []
        self._event_lines: list[str] = []

    def tick(self, rec: TickRecord) -> None:
        self._rows.append(rec)
        if len(self._rows) >= FLUSH_EVERY:
            self._flush()

    def event(self, ev: dict[str, Any]) -> None:
        self._event_lines.append(dumps(ev))

    def _flush(self) -> None:
        if self._rows:
            self._traj.write("\n".join(format_row(r) for r in self._rows) + "\n")
            self._rows.clear()
        if self._event_lines:
            self._events.write("\n".join(self._event_lines) + "\n")
            self._event_lines.clear()

    def finish(self, summary: dict[str, Any]) -> None:
        """Flush, move the streams to their final names, then write summary.json."""
        self._flush()
        for f in (self._traj, self._events):
            f.flush()
            os.fsync(f.fileno())
            f.close()
        os.replace(self._traj_path, self.dir / TRAJECTORY)
        os.replace(self._events_path, self.dir / EVENTS)
        write_text(self.dir / SUMMARY,
                   json.dumps(json_clean(summary), indent=2, sort_keys=True) + "\n")


@dataclass(frozen=True)
class Run:
    """A finished run read back from disk."""

    dir: Path
    summary: dict[str, Any]
    records: list[TickRecord]
    events: list[dict[str, Any]]


def read_run(run_dir: str | Path) -> Run:
    """Read a run directory, or raise :class:`RunDirError` saying what is wrong."""
    d = Path(run_dir)
    if not d.is_dir():
        raise RunDirError(f"{d}: not a directory")
    partial = sorted(p.name for p in d.glob("*.partial"))
    if not (d / SUMMARY).exists():
        why = f" (it holds {', '.join(partial)}: the run was killed)" if partial else ""
        raise RunDirError(f"{d}: no {SUMMARY}; not a finished run directory{why}")
    try:
        summary = json.loads((d / SUMMARY).read_text(encoding="utf-8"))
        if not isinstance(summary, dict):
            raise ValueError("not a JSON object")
        _check_summary(summary)
    except (OSError, ValueError) as e:
        raise RunDirError(f"{d / SUMMARY}: corrupt: {e}") from None
    records = list(iter_records(d / TRAJECTORY))
    expected = _expected_ticks(summary)
    if expected is not None and len(records) != expected:
        raise RunDirError(f"{d / TRAJECTORY}: {len(records)} rows, but summary.json's "
                          f"{summary.get('time_s')} s at {summary['params']['sim']['control_hz']}"
                          f" Hz means {expected}: the file is truncated or from another run")
    return Run(d, summary, records, read_events(d / EVENTS))


def _check_summary(summary: dict[str, Any]) -> None:
    """Raise ValueError if a field that replay and plot read has the wrong JSON type
    (``params``, the world's settings, must be an object, ``world`` a string) or if a
    top-level number is not finite."""
    for key, kind, what in (("params", dict, "a JSON object"), ("world", str, "a string")):
        if key in summary and not isinstance(summary[key], kind):
            raise ValueError(f"'{key}' is {json.dumps(summary[key])[:40]}, not {what}")
    for key, value in summary.items():  # a summary is written with no NaN or inf in it
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"'{key}' is {value}, which no simulator run writes")


def _expected_ticks(summary: dict[str, Any]) -> int | None:
    """Rows a trajectory.csv must have for its summary (one per control tick), if known."""
    try:
        hz = float(summary["params"]["sim"]["control_hz"])
        return round(float(summary["time_s"]) * hz)
    except (KeyError, TypeError, ValueError, OverflowError):
        return None


def iter_records(path: Path) -> Iterator[TickRecord]:
    """Stream the rows of a trajectory.csv."""
    try:
        with open(path, encoding="utf-8", newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None:
                raise RunDirError(f"{path}: empty file")
            for lineno, row in enumerate(reader, start=2):
                try:
                    rec = parse_row(header, row)
                except ValueError as e:
                    raise RunDirError(f"{path}:{lineno}: corrupt row: {e}") from None
                if not finite_state(rec):
                    raise RunDirError(f"{path}:{lineno}: corrupt row: a time, pose, command "
                                      "or sonar range that is not a finite number")
                yield rec
    except UnicodeDecodeError as e:
        raise RunDirError(f"{path}: corrupt: not UTF-8 text ({e.reason} at byte "
                          f"{e.start})") from None
    except (OSError, csv.Error) as e:
        raise RunDirError(f"{path}: cannot read: {e}") from None


def finite_state(rec: TickRecord) -> bool:
    """True if the fields a simulator always writes as numbers are finite (``s_d``, ``d``,
    ``clearance`` and the reference point may be nan or inf by design)."""
    core = (rec.t, rec.x, rec.y, rec.theta, rec.odom_x, rec.odom_y, rec.odom_theta,
            rec.v_cmd, rec.omega_cmd, rec.v, rec.omega)
    return all(math.isfinite(v) for v in core) and all(math.isfinite(r) for r in rec.ranges)


def read_events(path: Path) -> list[dict[str, Any]]:
    """The events of a run, in order."""
    out = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as e:
        raise RunDirError(f"{path}: corrupt: not UTF-8 text ({e.reason} at byte "
                          f"{e.start})") from None
    except OSError as e:
        raise RunDirError(f"{path}: cannot read: {e}") from None
    for lineno, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except ValueError as e:
            raise RunDirError(f"{path}:{lineno}: corrupt event: {e}") from None
    return out
