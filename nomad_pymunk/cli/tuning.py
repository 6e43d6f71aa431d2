"""The ``tune`` and ``safety`` subcommands (parsing only; the work is imported lazily)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import argtypes

TUNE_EPILOG = """\
The worst case (section 5): the robot cruises toward a pole its planner first maps at the
minimal detection distance --detect. Every C_OA of the grid is run against every lateral
offset of the pole (and seed); C_OA is safe when every one of them reaches the goal with no
collision and min_clearance >= C_s. Writes OUT/tuning.csv (one row per run), OUT/tuning.json
(the verdicts) and OUT/runs/ (the sweep, resumable: rerun the same command).
"""


def add_commands(subparsers: Any, lazy: Callable[[str, str], Any]) -> None:
    """Register ``tune`` on the ``nomad-sim`` subparsers."""
    t = subparsers.add_parser(
        "tune", help="worst-case tuning of C_OA (section 5): smallest safe weight",
        epilog=TUNE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    t.add_argument("world", nargs="?", default="fig5-worst-case",
                   help="worst-case world whose first obstacle is a circle "
                        "(default fig5-worst-case)")
    t.add_argument("--c-oa", default="0:1.5:0.1", metavar="SPEC",
                   help="C_OA values: start:stop:step or v1,v2,... (default 0:1.5:0.1)")
    t.add_argument("--offsets", default="0:0.4:0.05", metavar="SPEC",
                   help="lateral offsets of the pole from the line, m (default 0:0.4:0.05)")
    t.add_argument("--detect", type=argtypes.positive_float, default=None, metavar="M",
                   help="minimal detection distance from the robot centre, m "
                        "(default: the world's controller.map_range + robot radius)")
    t.add_argument("--seeds", type=argtypes.positive_int, default=1, metavar="N",
                   help="seeds per case")
    t.add_argument("--noise", action="store_true", help="sonar and odometry noise on")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="fix a world-file key, e.g. --set controller.activation_distance=1.2")
    t.add_argument("--out", default="tuning", metavar="DIR", help="output folder (tuning/)")
    t.add_argument("--workers", type=argtypes.positive_int, metavar="N",
                   help="local processes (all cores)")
    t.add_argument("--scheduler", metavar="ADDR", help="Dask scheduler, tcp://HOST:PORT")
    argtypes.add_progress(t)
    t.set_defaults(func=lazy("batch.tuning", "cmd_tune"))

    from ..authoring import GENERATOR_KINDS

    s = subparsers.add_parser(
        "safety", help="Monte Carlo safety study: generated worlds x seeds, full noise",
        description="Generated worlds x seeds x controllers with sonar and odometry noise on; "
                    "writes OUT/safety_report.md (success, collisions, clearance below C_s, "
                    "the worst runs drawn) and OUT/sweep/runs.csv (resumable).")
    s.add_argument("--out", required=True, type=Path, help="study directory")
    s.add_argument("--kinds", default="paper-random,scattered",
                   help=f"generator kinds, comma-separated, of {', '.join(GENERATOR_KINDS)} "
                        "('' for none; default paper-random,scattered)")
    s.add_argument("--count", type=argtypes.positive_int, default=10, help="worlds per kind (10)")
    s.add_argument("--world-seed", type=argtypes.seed, default=1, help="generator seed (1)")
    s.add_argument("--worlds", nargs="*", default=[], help="world files to add")
    s.add_argument("--shipped", action="store_true", help="add the shipped worlds")
    s.add_argument("--seeds", type=argtypes.positive_int, default=5,
                   help="noise seeds per world (5)")
    s.add_argument("--controllers", default="fused,switching")
    s.add_argument("--master-seed", type=argtypes.seed, default=0)
    s.add_argument("--workers", type=argtypes.positive_int, default=2, help="processes (2)")
    s.add_argument("--worst", type=argtypes.count, default=3,
                   help="worst runs drawn per controller (3)")
    s.add_argument("--c-oa", type=argtypes.nonnegative_float, default=None, metavar="C",
                   help="C_OA for every run, e.g. the smallest safe weight `nomad-sim tune` "
                        "found (default: each world's, i.e. the default 0.9)")
    argtypes.add_progress(s, "the sweep's progress bar")
    s.set_defaults(func=lazy("batch.safety", "cmd_safety"))
