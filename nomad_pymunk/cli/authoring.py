"""Subcommands for authoring worlds: ``new``, ``generate``, ``edit``, ``import-svg``,
``import-map``.

Only argparse is imported here; each command's module is loaded when it runs, so that
``nomad-sim --help`` stays fast.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from ..authoring import GENERATOR_KINDS, TEMPLATE_NAMES
from . import argtypes

Lazy = Callable[[str, str], Callable[[argparse.Namespace], int]]


def add_commands(sub: Any, lazy: Lazy) -> None:
    """Register the authoring subcommands on the ``nomad-sim`` subparsers."""
    n = sub.add_parser("new", help="print a commented world file to start from")
    n.add_argument("name", help="the world's name (goes into name = ...)")
    n.add_argument("--template", choices=TEMPLATE_NAMES, default="empty",
                   help="starting layout (default empty)")
    n.add_argument("--schema", metavar="PATH",
                   help="first line '#:schema PATH' for Taplo / Even Better TOML")
    n.set_defaults(func=lazy("authoring.templates", "cmd_new"))

    g = sub.add_parser("generate", help="write procedural worlds (Monte Carlo studies)")
    g.add_argument("--kind", choices=GENERATOR_KINDS, default="scattered",
                   help="layout family (default scattered)")
    g.add_argument("--count", type=argtypes.positive_int, default=10, metavar="N",
                   help="worlds (default 10)")
    g.add_argument("--seed", type=argtypes.seed, default=0, metavar="S", help="seed (default 0)")
    g.add_argument("--out", required=True, metavar="DIR", help="directory for the .toml files")
    g.add_argument("--clearance", type=argtypes.nonnegative_float, default=None, metavar="M",
                   help="guarantee a path with this clearance, m (default the robot radius)")
    g.add_argument("--force", action="store_true",
                   help="write into a folder that already holds world files (overwriting)")
    g.set_defaults(func=lazy("authoring.generate", "cmd_generate"))

    e = sub.add_parser("edit", help="interactive editor for a world file (pygame window); "
                       "saving keeps the file's comments and key order (tomlkit)")
    e.add_argument("world", help="world file (created from the empty template if missing)")
    e.add_argument("--size", default="1000x700", metavar="WxH", help="window size, pixels")
    e.add_argument("--grid", type=argtypes.positive_float, default=0.1, metavar="M",
                   help="snap grid, m")
    e.set_defaults(func=lazy("authoring.editor", "cmd_edit"))

    s = sub.add_parser("import-svg", help="obstacles from an SVG drawing -> world TOML on stdout "
                       "or -o FILE")
    s.add_argument("svg", metavar="FILE.svg")
    s.add_argument("--scale", type=float, required=True, metavar="M_PER_UNIT",
                   help="metres per SVG user unit of the root <svg> (a viewBox unit; px "
                        "without a viewBox), or per --scale-per unit")
    s.add_argument("--scale-per", choices=("user", "px", "mm", "cm", "in"), default="user",
                   help="what one --scale is for: a user unit (default) or a length of the "
                        "drawing as printed (its width/height through the viewBox, 96 px/in)")
    s.add_argument("--flip-y", action="store_true",
                   help="SVG y points down; make it point up by mirroring about the "
                        "drawing's own height: y' = H - y with H the viewBox height (or the "
                        "height attribute), so the drawing's top edge ends at y = "
                        "scale * H + offset and its bottom at the offset")
    s.add_argument("--offset", default="0,0", metavar="X,Y", help="add this after scaling, m")
    s.add_argument("--robot-start", metavar="X,Y", help="robot start, m (world frame)")
    s.add_argument("--goal", metavar="X,Y", help="goal, m (world frame)")
    s.add_argument("--name", help="world name (default: the SVG file's stem)")
    s.add_argument("--merge", metavar="WORLD", help="add the obstacles to this world instead")
    s.add_argument("--ellipse-segments", type=int, default=32, metavar="N",
                   help="at least this many polygon sides for an ellipse (default 32; more "
                        "if --curve-tolerance needs them)")
    s.add_argument("--curve-tolerance", type=argtypes.positive_float, default=0.01,
                   metavar="M", help="flatten curves, arcs and ellipses so that no chord is "
                   "farther than this from the curve, m in the world (default 0.01)")
    s.add_argument("--allow-empty", action="store_true",
                   help="write the world even if nothing in the drawing could be imported")
    s.add_argument("-o", "--output", metavar="FILE",
                   help="write the world here (atomically: nothing is written when the import "
                        "fails) instead of stdout")
    s.set_defaults(func=lazy("authoring.svgimport", "cmd_import_svg"))

    m = sub.add_parser("import-map", help="mapped obstacles from an occupancy map (ROS "
                       "map_server YAML, or --image) -> world TOML on stdout or -o FILE")
    m.add_argument("map", nargs="?", metavar="MAP.yaml",
                   help="a ROS map_server map (YAML naming a PGM/PNG image)")
    m.add_argument("--image", metavar="FILE", help="a plain bitmap instead (dark = occupied); "
                   "with --size or --resolution, and --origin")
    m.add_argument("--size", metavar="W,H", help="--image: the whole image's width and height, m")
    m.add_argument("--resolution", type=float, metavar="M", help="--image: m per pixel")
    m.add_argument("--origin", metavar="X,Y",
                   help="--image: world position of the image's lower-left corner, m "
                        "(default 0,0)")
    m.add_argument("--robot-start", metavar="X,Y",
                   help="robot start, m (required; in free space; a negative X needs the = "
                        "form: --robot-start=-5.5,-18)")
    m.add_argument("--goal", metavar="X,Y", help="goal, m (required; in free space)")
    m.add_argument("--name", help="world name (default: the map file's stem)")
    m.add_argument("--tolerance", type=float, default=0.03, metavar="M",
                   help="outline simplification tolerance, m (default 0.03; capped at 0.75 px)")
    m.add_argument("--unknown-free", action="store_true",
                   help="unknown cells count as free (default: occupied)")
    m.add_argument("--no-fill", action="store_true",
                   help="do not fill free space unreachable from --robot-start (default: fill, "
                        "so specks inside closed rooms do not become obstacles)")
    m.add_argument("--reference", action="store_true",
                   help="write [map] file = MAP.yaml (relative to the output file) instead of "
                        "inlining the polygons (default inline: a self-contained world)")
    m.add_argument("-o", "--output", metavar="FILE",
                   help="write the world here (atomically) instead of stdout")
    m.set_defaults(func=lazy("authoring.mapimport", "cmd_import_map"))
