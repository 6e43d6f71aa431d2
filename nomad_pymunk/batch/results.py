"""A sweep's results directory read back: the manifest and ``runs.csv`` rows in index
order, checked for corruption and completeness; several directories merged as one; the
typed reading of a row's cells.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .sweep import MANIFEST, RUNS_CSV, SweepError, cell, read_runs_csv

#: A swept or --set key that one of several merged sweeps leaves at the world's value.
UNSET = "(world)"


@dataclass
class Results:
    """A results directory read back: manifest, rows in index order, completeness."""

    dir: Path
    manifest: dict[str, Any]
    rows: list[dict[str, str]]
    planned: int
    torn: bool
    sources: tuple[Path, ...] = field(default_factory=tuple)  # merged directories

    @property
    def swept(self) -> list[str]:
        """The keys a group is told apart by (swept keys; merged: also differing --set)."""
        return [g["key"] for g in self.manifest.get("grid", [])]

    @property
    def name(self) -> str:
        """The directory, or the merged directories joined by ' + '."""
        return " + ".join(str(s) for s in self.sources) if self.sources else str(self.dir)


def load_results(out_dir: str | Path, partial: bool = False) -> Results:
    """Read a results directory, or raise :class:`SweepError` saying what is wrong.

    An unfinished sweep (fewer rows than planned runs, or a torn last line) is an error
    unless ``partial``.
    """
    d = Path(out_dir)
    if not d.is_dir():
        raise SweepError(f"{d}: no such directory")
    man_path, runs_path = d / MANIFEST, d / RUNS_CSV
    if not man_path.exists() or not runs_path.exists():
        missing = " and ".join(p.name for p in (man_path, runs_path) if not p.exists())
        raise SweepError(f"{d}: not a sweep results directory (no {missing})")
    try:
        manifest = json.loads(man_path.read_text(encoding="utf-8"))
        if not isinstance(manifest, dict) or "columns" not in manifest:
            raise ValueError("not a sweep manifest")
    except (OSError, ValueError) as e:
        raise SweepError(f"{man_path}: corrupt: {e}") from None
    r = read_runs_csv(runs_path)
    if r.header != manifest["columns"]:
        raise SweepError(f"{runs_path}: corrupt: its header does not match {MANIFEST}")
    seen: set[str] = set()
    for lineno, row in enumerate(r.rows, start=2):
        if row["key"] in seen:
            raise SweepError(f"{runs_path}:{lineno}: corrupt: run {row['index']} appears twice")
        seen.add(row["key"])
        if row["status"] not in ("ok", "error") or not row["index"].isdigit():
            raise SweepError(f"{runs_path}:{lineno}: corrupt row (status {row['status']!r}, "
                             f"index {row['index']!r})")
    planned = int(manifest.get("runs", len(r.rows)))
    if not partial and (r.torn or len(r.rows) < planned):
        torn = "; its last line is torn (a sweep is writing it, or was killed)" if r.torn else ""
        raise SweepError(f"{d}: sweep incomplete: {len(r.rows)} of {planned} runs have a "
                         f"row{torn}. Rerun the sweep command to finish it, or pass --partial "
                         "to report what is there")
    rows = sorted(r.rows, key=lambda row: int(row["index"]))
    return Results(d, manifest, rows, planned, r.torn)


def merge_results(parts: Sequence[Results]) -> Results:
    """Several results directories as one: rows in the order given (each in index order),
    each row carrying a cell for every key that tells the sweeps apart.

    Those keys are every swept key of any sweep, then every ``--set`` key whose value
    differs between the sweeps (or is set in some only); a sweep that neither sweeps nor
    sets a key gets :data:`UNSET`. The sweeps' ``--label`` is a column of their rows.
    A single directory is returned as it is.
    """
    if len(parts) == 1:
        return parts[0]
    swept: list[str] = []
    for p in parts:
        swept += [k for k in p.swept if k not in swept]
    sets = [p.manifest.get("set") or {} for p in parts]
    for k in dict.fromkeys(k for s in sets for k in s):
        vals = [json.dumps(s[k], sort_keys=True) if k in s else UNSET for s in sets]
        if k not in swept and len(set(vals)) > 1:
            swept.append(k)
    rows: list[dict[str, str]] = []
    for p, s in zip(parts, sets, strict=True):
        label = p.manifest.get("label")
        for row in p.rows:
            extra = {k: cell(s[k]) if k in s else UNSET for k in swept if k not in row}
            rows.append({**row, **extra, **({"label": cell(label)} if label is not None
                                              and "label" not in row else {})})
    cols = list(parts[0].manifest["columns"])
    for p in parts[1:]:
        cols += [c for c in p.manifest["columns"] if c not in cols]
    cols += [k for k in swept if k not in cols]
    manifest = {**parts[0].manifest, "grid": [{"key": k} for k in swept], "columns": cols,
                "runs": sum(p.planned for p in parts)}
    return Results(parts[0].dir, manifest, rows, sum(p.planned for p in parts),
                   any(p.torn for p in parts), tuple(p.dir for p in parts))


def cell_number(row: dict[str, str], col: str, where: str) -> float:
    """Column ``col`` of ``row`` as a float (NaN if empty); SweepError naming ``where``
    and the run if it is not a number."""
    v = row.get(col, "")
    if v == "":
        return math.nan
    try:
        return float(v)
    except ValueError:
        raise SweepError(f"{where}: run {row['index']}: {col} is not a number: {v!r}") from None


def cell_bool(row: dict[str, str], col: str, where: str) -> bool:
    """Column ``col`` of ``row``, ``true`` or ``false``; SweepError otherwise."""
    v = row.get(col, "")
    if v not in ("true", "false"):
        raise SweepError(f"{where}: run {row['index']}: {col} is not true/false: {v!r}")
    return v == "true"


def row_extra(row: dict[str, str]) -> dict[str, Any]:
    """The run's ``extra`` cell (the summary's fields without a column), {} if empty or not
    a JSON object."""
    try:
        extra = json.loads(row.get("extra") or "{}")
    except ValueError:
        return {}
    return extra if isinstance(extra, dict) else {}


def row_arrived(row: dict[str, str], where: str) -> bool:
    """The run's ``arrived`` (kept in the ``extra`` cell), or ``reached_goal`` for a sweep
    written before the summary had it."""
    arrived = row_extra(row).get("arrived")
    return arrived if isinstance(arrived, bool) else cell_bool(row, "reached_goal", where)


def row_margin(row: dict[str, str], where: str) -> float:
    """The run's smallest true clearance less the C_s in force at that instant, m
    (``min_safety_margin_m``, in its column or the ``extra`` cell: a doorway lowers the C_s
    in force); for a sweep written before the summary had it, min clearance - C_s."""
    v = row.get("min_safety_margin_m", "")
    if v == "":
        m = row_extra(row).get("min_safety_margin_m")
        v = "" if m is None else str(m)
    if v != "":
        try:
            return float(v)
        except ValueError:
            raise SweepError(f"{where}: run {row['index']}: min_safety_margin_m is not a "
                             f"number: {v!r}") from None
    return cell_number(row, "min_clearance_m", where) - cell_number(row, "safety_distance_m",
                                                                    where)


def cell_value(text: str) -> Any:
    """A swept cell's value: its JSON, or the text itself."""
    try:
        return json.loads(text)
    except ValueError:
        return text
