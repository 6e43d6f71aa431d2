"""The ``render``, ``replay`` and ``plot`` subcommands of ``nomad-sim``.

Only argument parsing lives here (nothing heavy is imported): the work is in
:mod:`nomad_pymunk.media` and :mod:`nomad_pymunk.plots`, reached through ``lazy``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from . import argtypes

Lazy = Callable[[str, str], Callable[[argparse.Namespace], int]]

CIRCLES = ("obstacle", "echo", "both", "none")


def _look(p: argparse.ArgumentParser, follow: bool = True) -> None:
    p.add_argument("--size", default="800x800", metavar="WxH", help="image size, px (800x800)")
    p.add_argument("--circles", choices=CIRCLES, default="obstacle",
                   help="draw C_s and d_OA around the true obstacles (default), the nearest "
                        "echo, both, or none")
    p.add_argument("--no-hud", action="store_true", help="leave out the text box")
    if follow:
        p.add_argument("--follow", type=argtypes.positive_float, metavar="M",
                       help="camera follows the robot, showing M metres (default: fit world)")


def add_commands(subparsers: Any, lazy: Lazy) -> None:
    """Register ``render``, ``replay`` and ``plot``."""
    r = subparsers.add_parser(
        "render", help="draw a world file alone (start, goal, obstacles, grid) to a PNG",
        description="Draw a world (obstacles, start, goal, grid, C_s/d_OA borders) to PNG.")
    r.add_argument("world", help="world file, or the name of a shipped world")
    r.add_argument("-o", "--output", required=True, metavar="FILE.png")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a world-file key first")
    _look(r, follow=False)
    r.set_defaults(func=lazy("media", "cmd_render"))

    p = subparsers.add_parser(
        "replay", help="render a finished run directory to MP4/GIF and/or PNG frames",
        description="Render RUN_DIR (from `nomad-sim run --out`) to a video or frames.")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--video", metavar="FILE", help="write FILE.mp4 (H.264) or FILE.gif")
    p.add_argument("--frames", metavar="DIR", help="write DIR/frame_000000.png, ...")
    p.add_argument("--every", type=argtypes.positive_int, default=1, metavar="N",
                   help="one frame per N ticks")
    p.add_argument("--fps", type=argtypes.positive_float,
                   help="frames per second (default: real time)")
    p.add_argument("--preset", default="ultrafast", choices=argtypes.X264_PRESETS,
                   help="x264 preset for MP4 (ultrafast: quickest; veryfast, fast: smaller)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _look(p)
    p.set_defaults(func=lazy("media", "cmd_replay"))

    f = subparsers.add_parser(
        "plot", help="paper-style figure of a run, or min clearance vs C_OA of a tuning CSV",
        description="RUN_DIR: path, plans, obstacle and circles beside clearance(t) and "
                    "s(d)(t). A CSV with columns C_OA and min_clearance_m: the tuning curve.")
    f.add_argument("source", metavar="RUN_DIR|TUNING.csv")
    f.add_argument("-o", "--output", required=True, metavar="FILE",
                   help="figure file; the suffix picks the format (.png, .pdf, .svg)")
    f.add_argument("--dpi", type=argtypes.positive_int, default=150)
    f.add_argument("--safety-distance", type=argtypes.positive_float, metavar="M",
                   help="tuning plot: draw the C_s line at M metres")
    f.set_defaults(func=lazy("plots", "cmd_plot"))
