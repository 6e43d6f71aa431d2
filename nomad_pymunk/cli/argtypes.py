"""argparse types for the nomad-sim command: a bad number is a usage error (exit 2 with
the option named), never a traceback from deep inside a run."""

from __future__ import annotations

import argparse
import math

#: x264's speed/size presets, fastest first.
X264_PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow",
                "slower", "veryslow")


def _number(text: str, kind: type) -> float:
    try:
        v = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a {kind.__name__}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return v


def positive_int(text: str) -> int:
    """An int >= 1 (counts, --every, --workers)."""
    v = int(_number(text, int))
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {v}")
    return v


def seed(text: str) -> int:
    """A seed: an int >= 0 (numpy's SeedSequence takes no negative entropy)."""
    v = int(_number(text, int))
    if v < 0:
        raise argparse.ArgumentTypeError(f"a seed must be >= 0, got {v}")
    return v


def count(text: str) -> int:
    """A count that may be 0: an int >= 0 (worst runs drawn)."""
    v = int(_number(text, int))
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def positive_float(text: str) -> float:
    """A finite float > 0 (seconds, metres, frames per second)."""
    v = _number(text, float)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {v}")
    return v


def nonnegative_float(text: str) -> float:
    """A finite float >= 0 (metres)."""
    v = _number(text, float)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def controller(text: str) -> str:
    """A controller kind the registry knows (a built-in name, an entry point or an import
    path ``module:Class``); anything else is a usage error naming the choices."""
    from ..control import registry

    problem = registry.check_kind(text)
    if problem is not None:
        raise argparse.ArgumentTypeError(problem)
    return text


def add_progress(parser: argparse.ArgumentParser, what: str = "progress bar") -> None:
    """``--progress/--no-progress``, the one convention of every long command: on by
    default when stderr is a terminal."""
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                        help=f"{what} on stderr (default: on when stderr is a terminal)")


def progress_on(args: argparse.Namespace) -> bool:
    """Whether ``--progress/--no-progress`` (or a terminal on stderr) asks for a bar."""
    import sys

    choice = getattr(args, "progress", None)
    return sys.stderr.isatty() if choice is None else bool(choice)
