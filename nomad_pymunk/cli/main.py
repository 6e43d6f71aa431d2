"""The ``nomad-sim`` command.

Parsing is cheap (nothing heavy is imported until a command runs) so ``--help`` answers
at once. A user's mistake (a bad world file, a bad ``--set``, a missing run directory)
gets ``file: key.path: message`` lines on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..control import registry
from ..errors import EXIT_USAGE, UsageError
from . import argtypes

CONTROLLERS = registry.builtin_names()
#: ``nomad-sim run`` exit codes besides 0 (arrived) and 2 (bad input, EXIT_USAGE).
EXIT_ERROR = 1  # the controller returned a command the body cannot execute
EXIT_NOT_ARRIVED = 3  # the run ended (time limit, stuck, looping, no route, or a goal
# belief more than robot.arrival_tolerance from the true goal) without arriving
EXIT_INTERRUPTED = 130  # Ctrl-C


# --------------------------------------------------------------------------- commands


def cmd_run(args: argparse.Namespace) -> int:
    from .. import sim
    from ..worldfile import load_world

    sets = list(args.set)
    if args.time_limit is not None:  # validated like any other override
        sets.append(f"sim.time_limit={args.time_limit!r}")
    spec = load_world(args.world, sets)
    simulation = sim.Simulation(spec, seed=args.seed, controller=args.controller)
    on_record, close = None, None
    if args.frames or args.video:
        from ..output import media

        on_record, close = media.live_output(spec, args.frames, args.video, args.every,
                                             args.size, argtypes.progress_on(args))
    try:
        summary = simulation.run(args.out, on_record=on_record)
    finally:
        if close is not None:
            close()
    if args.json:
        print(json.dumps(summary, indent=2, sort_keys=True, default=str))
    else:
        print(format_summary(summary, args.out))
        if args.video:
            print(f"video        {args.video}")
        if args.frames:
            print(f"frames       {args.frames}/")
    if summary.get("error"):
        print(f"nomad-sim run: {summary['error']}", file=sys.stderr)
        return EXIT_ERROR
    if not summary["complete"]:
        return EXIT_INTERRUPTED
    return 0 if summary["arrived"] else EXIT_NOT_ARRIVED


def outcome_words(s: dict[str, Any]) -> str:
    """The run's end in plain words: what the robot believed and where it truly was."""
    err, tol = s["final_goal_error_true_m"], s["params"]["robot"]["arrival_tolerance"]
    if s["reached_goal"]:
        belief = "stopped at its goal estimate"
        truth = (f"truly {err:.2f} m away: arrived" if s["arrived"]
                 else f"truly {err:.2f} m away (more than {tol:g} m): not arrived")
        return f"{belief}; {truth}"
    why = {"time_limit": "time limit reached", "stuck": "stuck (stalled)",
           "looping": "looping (circling without progress)", "no_route": "no route to the goal",
           "interrupted": "interrupted", "error": "stopped by an error"}
    return f"{why.get(s['end_reason'], s['end_reason'])}; {err:.2f} m from the goal: not arrived"


def format_summary(s: dict[str, Any], out: str | None) -> str:
    """The few lines ``nomad-sim run`` prints."""
    lines = [
        f"world        {s['world']}  (controller {s['controller']}, seed {s['seed']})",
        f"outcome      {outcome_words(s)}",
        f"sim time     {s['time_s']:.1f} s   wall time {s['wall_time_s']:.2f} s "
        f"({s['time_s'] / max(s['wall_time_s'], 1e-9):.0f}x real time)",
        f"clearance    min {s['min_clearance_m']:.3f} m  (C_s {s['safety_distance_m']} m)",
        f"collisions   {s['collisions']}   replans {s['replans']}",
        f"path         {s['path_length_m']:.2f} m   curvature cost {s['curvature_cost']:.3f} 1/m",
        f"goal error   true {s['final_goal_error_true_m']:.3f} m   "
        f"odometry {s['final_goal_error_odom_m']:.3f} m",
    ]
    if out:
        lines.append(f"written to   {out}/ (summary.json, trajectory.csv, events.jsonl)")
    return "\n".join(lines)


def cmd_validate(args: argparse.Namespace) -> int:
    """Every error of every file (``FILE:LINE: key.path: message``, exit 2), then for the
    valid ones the warnings (``FILE:LINE: key.path: warning: message``, still exit 0): the
    goal warnings first, then at most 5 of each kind, the rest counted in one line each
    (``FILE: ... and 791 more 'far from the start-goal line' warnings``)."""
    from .. import worldfile
    from ..worldfile import lint

    bad = 0
    for arg in args.files:
        try:
            path = worldfile.resolve_world(arg)
            spec = worldfile.load(path)
        except worldfile.WorldFileError as e:
            bad += 1
            for p in e.problems:
                print(p.format(arg), file=sys.stderr)
            print(f"{arg}: {len(e.problems)} error(s)", file=sys.stderr)
            continue
        except UsageError as e:
            bad += 1
            print(e, file=sys.stderr)
            continue
        found = lint.findings(spec, path.read_text(encoding="utf-8"))
        shown, notes = lint.condense(found, limit=5)  # goal warnings first and all of them
        for p in shown:
            print(p.format(arg), file=sys.stderr)
        for note in notes:
            print(f"{arg}: {note}", file=sys.stderr)
        print(f"{arg}: OK" + (f" ({len(found)} warning(s))" if found else ""))
    return EXIT_USAGE if bad else 0


def cmd_schema(args: argparse.Namespace) -> int:
    from .. import worldfile

    print(json.dumps(worldfile.json_schema(), indent=2))
    return 0


def cmd_worlds(args: argparse.Namespace) -> int:
    import tomllib

    from ..worldfile.loading import shipped_worlds

    for name, path in sorted(shipped_worlds().items()):
        desc = tomllib.loads(path.read_text(encoding="utf-8")).get("description", "")
        print(f"{name:24s} {desc.splitlines()[0] if desc else ''}")
    return 0


def cmd_controllers(args: argparse.Namespace) -> int:
    """``nomad-sim controllers``: the built-in controllers and the installed ones."""
    for name, entry in registry.BUILTIN.items():
        print(f"{name:18s} {entry.description}")
    for name, ep in sorted(registry.entry_points().items()):
        print(f"{name:18s} (installed: {ep.value})")
    print("\nor any import path: --controller mypkg.module:MyController "
          "(a class or factory called with a ControllerContext)")
    return 0


def _lazy(module: str, func: str) -> Callable[[argparse.Namespace], int]:
    def call(args: argparse.Namespace) -> int:
        return getattr(importlib.import_module(f"nomad_pymunk.{module}"), func)(args)

    return call


# --------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="nomad-sim",
        description="Nomad 200 sonar-robot simulator and Egerstedt & Hu's hybrid controller.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser(
        "run", help="run one world headless and print the summary",
        epilog="exit: 0 arrived (the true final position within robot.arrival_tolerance of the "
               "goal), 3 did not arrive (time limit, stuck, looping, no route, or a goal "
               "belief that is truly too far), 1 the controller failed, 2 bad input, "
               "130 interrupted.")
    r.add_argument("world", help="world file, or the name of a shipped world")
    r.add_argument("--out", metavar="DIR", help="write summary.json, trajectory.csv, events.jsonl")
    r.add_argument("--seed", type=argtypes.seed, default=0, help="random seed (default 0)")
    r.add_argument("--controller", type=argtypes.controller, metavar="KIND",
                   help="override [controller] kind: " + ", ".join(CONTROLLERS) +
                        ", an installed entry point or module:Class")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a world-file key, e.g. --set controller.C_OA=0.5")
    r.add_argument("--time-limit", type=argtypes.positive_float, metavar="S",
                   help="override sim.time_limit, s")
    r.add_argument("--frames", metavar="DIR", help="write a numbered PNG frame sequence")
    r.add_argument("--video", metavar="FILE", help="write FILE.mp4 or FILE.gif")
    r.add_argument("--every", type=argtypes.positive_int, default=1, metavar="N",
                   help="one frame per N ticks")
    r.add_argument("--size", default="800x800", metavar="WxH", help="frame size in pixels")
    argtypes.add_progress(r, "progress bar while writing frames")
    r.add_argument("--json", action="store_true", help="print the whole summary as JSON")
    r.set_defaults(func=cmd_run)

    v = sub.add_parser("validate", help="check world files (OK, or every problem, exit 2)")
    v.add_argument("files", nargs="+", metavar="FILE")
    v.set_defaults(func=cmd_validate)

    s = sub.add_parser("schema", help="print the JSON Schema of world files")
    s.set_defaults(func=cmd_schema)

    w = sub.add_parser("worlds", help="list the shipped worlds")
    w.set_defaults(func=cmd_worlds)

    c = sub.add_parser("controllers", help="list the controllers (built in, installed)")
    c.set_defaults(func=cmd_controllers)

    for name in COMMAND_MODULES:
        if importlib.util.find_spec(f"nomad_pymunk.{name}") is not None:
            importlib.import_module(f"nomad_pymunk.{name}").add_commands(sub, _lazy)
    return p


#: Modules that add the subcommands of the other features. Each has
#: ``add_commands(subparsers, lazy)`` and imports nothing heavy at module level (the
#: command's work is reached through ``lazy(module, function)``), so --help stays fast.
COMMAND_MODULES = ("cli.media", "cli.sweep", "cli.authoring", "cli.tuning")


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # argparse: --help (0) or a usage error (2), already printed
        return int(e.code or 0)
    if hasattr(args, "progress"):  # --progress/--no-progress, else on for a terminal
        args.progress = argtypes.progress_on(args)
    from ..errors import WorldFileError

    try:
        _no_empty_paths(args)
        return int(args.func(args) or 0)
    except WorldFileError as e:
        print(str(e), file=sys.stderr)
        return EXIT_USAGE
    except UsageError as e:
        print(f"nomad-sim {args.command}: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `nomad-sim ... | head`: the reader left; say nothing
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as e:  # a path the user gave: unwritable --out, a directory for a file...
        where = f"{user_path(e.filename)}: " if e.filename else ""
        print(f"nomad-sim {args.command}: {where}{e.strerror or e}", file=sys.stderr)
        return EXIT_USAGE


#: The options that name a file or folder to write (an empty one wrote into the current
#: folder, or was ignored).
PATH_OPTIONS = ("out", "output", "frames", "video", "plot", "sorted_csv")


def _no_empty_paths(args: argparse.Namespace) -> None:
    for name in PATH_OPTIONS:
        if getattr(args, name, None) is not None and not str(getattr(args, name)).strip():
            opt = "-o/--output" if name == "output" else "--" + name.replace("_", "-")
            raise UsageError(f"{opt}: an empty path; give a file or folder name")


#: The temporary names the atomic writers use beside a file: ``.NAME.PID.tmp``,
#: ``.STEM.PID.tmp.EXT`` (videos), ``.NAME.XXXXXXXX.tmp`` (mkstemp) and ``.NAME.tmp``.
_TMP = (re.compile(r"^\.(?P<name>.+)\.(\d+|[a-z0-9_]{8})\.tmp(?P<ext>\.[^.]+)?$"),
        re.compile(r"^\.(?P<name>.+)\.tmp(?P<ext>)$"))


def user_path(filename: object) -> str:
    """The path the user gave for an OSError's ``filename``: an atomic writer's temporary
    file beside it named as the file itself (``/proc/.x.png.26875.tmp`` -> ``/proc/x.png``)."""
    path = Path(str(filename))
    for pattern in _TMP:
        m = pattern.match(path.name)
        if m:
            return str(path.with_name(m.group("name") + (m.group("ext") or "")))
    return str(filename)


if __name__ == "__main__":  # python -m nomad_pymunk.cli: run the package's own module, so
    from nomad_pymunk.cli.main import main as _main  # that its UsageError is the one raised

    sys.exit(_main())
