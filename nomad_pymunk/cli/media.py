"""The ``render``, ``replay`` and ``plot`` subcommands of ``nomad-sim``.

Only argument parsing lives here (nothing heavy is imported): the work is in
:mod:`nomad_pymunk.media` and :mod:`nomad_pymunk.plots`, reached through ``lazy``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from ..errors import UsageError
from . import argtypes

Lazy = Callable[[str, str], Callable[[argparse.Namespace], int]]

CIRCLES = ("obstacle", "echo", "both", "none")


def _look(p: argparse.ArgumentParser, follow: bool = True) -> None:
    p.add_argument("--size", default="800x800", metavar="WxH", help="image size, px (800x800)")
    p.add_argument("--circles", choices=CIRCLES, default="obstacle",
                   help="draw C_s and d_OA around the true obstacles (default), the nearest "
                        "echo, both, or none")
    p.add_argument("--no-hud", action="store_true", help="leave out the text box")
    p.add_argument("--no-legend", action="store_true", help="leave out the colour legend")
    p.add_argument("--view", type=view_arg, metavar="X0,Y0,X1,Y1",
                   help="show this world rectangle, m (default: " +
                        ("the run with a 1 m margin; 'world' for the whole world)" if follow
                         else "the whole world)") + "; write --view=-2,-20,6,-5 when it "
                        "starts with a minus")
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
    r.set_defaults(func=lazy("cli.media", "cmd_render"))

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
    argtypes.add_progress(p)
    _look(p)
    p.set_defaults(func=lazy("cli.media", "cmd_replay"))

    f = subparsers.add_parser(
        "plot", help="paper-style figure of a run, or min clearance vs C_OA of a tuning CSV",
        description="RUN_DIR: path, plans, obstacle and circles beside clearance(t) and "
                    "s(d)(t). A CSV with columns C_OA and min_clearance_m: the tuning curve.")
    f.add_argument("source", metavar="RUN_DIR|TUNING.csv")
    f.add_argument("-o", "--output", required=True, metavar="FILE",
                   help="figure file; the suffix picks the format (.png, .pdf, .svg)")
    f.add_argument("--dpi", type=argtypes.positive_int, default=150)
    f.add_argument("--view", type=view_arg, metavar="X0,Y0,X1,Y1",
                   help="run plot: show this world rectangle, m (default: the run with a "
                        "1 m margin; 'world' for the whole world); write --view=-2,-20,6,-5 "
                        "when it starts with a minus")
    f.add_argument("--safety-distance", type=argtypes.positive_float, metavar="M",
                   help="tuning plot: draw the C_s line at M metres")
    f.set_defaults(func=lazy("cli.media", "cmd_plot"))


def view_arg(text: str) -> tuple[float, float, float, float] | str:
    """``--view X0,Y0,X1,Y1`` (m, lower left then upper right) or ``world``."""
    if text.strip().lower() == "world":
        return "world"
    from ..output.view import parse_view

    try:
        return parse_view(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


# --------------------------------------------------------------------------- handlers


def _options(args: argparse.Namespace) -> Any:
    from ..output import render

    return render.RenderOptions(
        camera="follow" if getattr(args, "follow", None) else "fit",
        follow_span=getattr(args, "follow", None) or 4.0,
        circles=getattr(args, "circles", "obstacle"),
        hud=not getattr(args, "no_hud", False),
        legend=not getattr(args, "no_legend", False),
    )


def cmd_replay(args: argparse.Namespace) -> int:
    """``nomad-sim replay RUN_DIR --video FILE [--frames DIR]``."""
    from ..output import media
    from ..sim import rundir

    if not args.video and not args.frames:
        raise UsageError("give --video FILE.mp4|FILE.gif and/or --frames DIR")
    try:
        run = rundir.read_run(args.run_dir)
        size = media.parse_size(args.size)
        n = media.replay(run, args.video, args.frames, args.every, size, args.fps,
                         _options(args), progress=argtypes.progress_on(args), preset=args.preset,
                         view=args.view)
    except (rundir.RunDirError, media.MediaError) as e:
        raise UsageError(str(e)) from None
    outs = [str(p) for p in (args.video, args.frames) if p]
    if n == 0:
        raise UsageError(f"{args.run_dir}: no tick to draw, nothing written")
    print(f"{n} frames from {len(run.records)} ticks -> {', '.join(outs)}")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    """``nomad-sim render WORLD -o world.png``: the world alone, for world authors."""
    from dataclasses import replace
    from pathlib import Path

    from ..output import encoders, media, render
    from ..worldfile import load_world

    spec = load_world(args.world, args.set)
    try:
        w, h = media.parse_size(args.size)
    except media.MediaError as e:
        raise UsageError(str(e)) from None
    out = Path(args.output)
    if out.suffix.lower() != ".png":
        raise UsageError(f"-o {out}: the picture is written as PNG; name it .png")
    view = None if args.view in (None, "world") else args.view
    opts = replace(_options(args), width=w, height=h, camera="fit", view=view)
    out.parent.mkdir(parents=True, exist_ok=True)
    encoders.write_png(render.render_world(spec, opts), out, compress_level=6)
    print(f"{spec.name} -> {out} ({w}x{h})")
    return 0


#: Highest ``plot --dpi``: 1200 dpi is a print resolution; 100000 ran out of memory.
MAX_DPI = 1200


def cmd_plot(args: argparse.Namespace) -> int:
    """``nomad-sim plot RUN_DIR|TUNING.csv -o FILE``."""
    from pathlib import Path

    from ..geometry import world_extent
    from ..output.media import spec_of_run as run_spec
    from ..output.plots import read_tuning, run_figure, save, tuning_figure
    from ..sim import rundir

    if args.dpi > MAX_DPI:
        raise UsageError(f"--dpi {args.dpi}: at most {MAX_DPI} (a print resolution; the "
                         "figure is about 10 x 5 inches)")
    src = Path(args.source)
    if src.is_dir():
        try:
            run = rundir.read_run(src)
        except rundir.RunDirError as e:
            raise UsageError(str(e)) from None
        view = None if args.view is None else \
            world_extent(run_spec(run.summary)) if args.view == "world" else args.view
        fig = run_figure(run, view=view)
    elif src.is_file() and src.suffix.lower() == ".csv":
        try:
            rows = read_tuning(src)
        except (OSError, ValueError) as e:
            raise UsageError(str(e)) from None
        if not rows:
            raise UsageError(f"{src}: no rows")
        fig = tuning_figure(rows, args.safety_distance)
    elif not src.exists():
        raise UsageError(f"{src}: no such file or directory (expected a run directory or a "
                         "tuning .csv file)")
    else:
        raise UsageError(f"{src}: expected a run directory or a tuning .csv file")
    save(fig, args.output, args.dpi)
    print(f"{src} -> {args.output}")
    return 0
