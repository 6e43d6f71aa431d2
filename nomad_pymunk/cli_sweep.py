"""The ``sweep`` and ``report`` subcommands (parsing only; the work is imported lazily)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from . import argtypes

SWEEP_EPILOG = """\
order: worlds x seeds x grid points (axes in the order given) x controllers; the `index`
column counts that product from 0. Ranges start:stop:step include stop (within 1e-9 of a
step). Seeds come from SeedSequence(--master-seed), one per (world, seed replicate), shared
by every grid point and controller (--seed-per-run: one per run). Rerunning the same
command resumes; a different command on the same --out is refused (exit 2).
exit: 0 all runs ok, 1 some runs failed (see OUT/errors/), 2 bad input, 130 interrupted.
"""


def add_commands(subparsers: Any, lazy: Callable[[str, str], Any]) -> None:
    """Register ``sweep`` and ``report`` on the ``nomad-sim`` subparsers."""
    s = subparsers.add_parser(
        "sweep", help="many runs: worlds x seeds x grid x controllers, local or on Dask",
        epilog=SWEEP_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("worlds", nargs="+", metavar="WORLD", help="world files or shipped names")
    s.add_argument("--seeds", type=argtypes.positive_int, default=1, metavar="N",
                   help="seed replicates per world (default 1)")
    s.add_argument("--master-seed", type=argtypes.seed, default=0, metavar="S",
                   help="root of every run's seed (default 0)")
    s.add_argument("--grid", action="append", default=[], metavar="KEY=SPEC",
                   help="sweep a key: KEY=start:stop:step or KEY=v1,v2,...; repeatable")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="fix a world-file key for every run, e.g. --set sim.time_limit=30")
    s.add_argument("--controller", metavar="NAMES",
                   help="comma-separated controllers (default: each world's own)")
    s.add_argument("--out", default="results", metavar="DIR",
                   help="results directory (default results/)")
    s.add_argument("--workers", type=argtypes.positive_int, metavar="N",
                   help="local processes (default: all cores)")
    s.add_argument("--scheduler", metavar="ADDR",
                   help="Dask scheduler, e.g. tcp://HOST:8786 (default $DASK_SCHEDULER_ADDRESS; "
                        "'local' forces the local pool)")
    s.add_argument("--keep-runs", action="store_true",
                   help="also write OUT/runs/INDEX/ run directories (on Dask: a shared "
                        "filesystem)")
    s.add_argument("--force-new", action="store_true",
                   help="start over in OUT (old runs.csv and sweep.json kept as *.replaced-TIME)")
    s.add_argument("--retry-errors", action="store_true",
                   help="on resume, run the failed runs again")
    s.add_argument("--seed-per-run", action="store_true",
                   help="a fresh seed for every run instead of one per (world, replicate)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(func=lazy("sweep", "cmd_sweep"))

    r = subparsers.add_parser(
        "report", help="compare controllers and parameter values of a sweep's results")
    r.add_argument("dir", metavar="DIR", help="a sweep's --out directory")
    r.add_argument("--plot", metavar="FILE.png", help="also draw the comparison")
    r.add_argument("--per-world", action="store_true", help="group by world as well")
    r.add_argument("--partial", action="store_true",
                   help="report an unfinished sweep (or one being written) as it is")
    r.add_argument("--json", action="store_true", help="print the groups as JSON")
    r.add_argument("--sorted-csv", metavar="FILE",
                   help="write runs.csv in index order without wall_time_s (for diffs)")
    r.set_defaults(func=lazy("report", "cmd_report"))
