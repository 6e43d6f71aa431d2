"""Frames out of a run, live and replayed: the exporter that feeds records to a
:class:`~nomad_pymunk.output.render.Renderer` and its frames to the sinks of
:mod:`.encoders`.

:func:`live_output` is what ``nomad-sim run --frames/--video`` calls; :func:`replay`
draws a finished run (``nomad-sim replay``), framed by :func:`replay_options`;
:func:`spec_of_run` rebuilds the world a run was made with from its summary.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..sim.records import TickRecord
from ..worldfile import WorldSpec
from .encoders import DEFAULT_PRESET, FrameSink, MediaError, VideoWriter, open_sinks


def parse_size(text: str) -> tuple[int, int]:
    """``"800x600"`` -> (800, 600) px; MediaError if malformed or out of 16..8192."""
    parts = str(text).lower().replace(" ", "").split("x")
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        raise MediaError(f"--size {text!r}: expected WIDTHxHEIGHT in pixels, e.g. 800x800")
    w, h = int(parts[0]), int(parts[1])
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise MediaError(f"--size {text!r}: width and height must be 16..8192 px")
    return w, h


# --------------------------------------------------------------------------- driving


class FrameExporter:
    """Feeds records to a Renderer and its frames to sinks, one frame per ``every`` ticks.

    ``on_record(rec, events=())`` takes every tick (so the trail stays whole);
    ``close()`` finishes the sinks. With ``progress`` a tqdm bar counts ticks.
    """

    def __init__(self, spec: WorldSpec, sinks: Sequence[FrameSink], every: int = 1,
                 size: tuple[int, int] = (800, 800), options: Any = None,
                 progress: bool = False, total: int | None = None):
        from . import render

        if every < 1:
            raise MediaError(f"--every {every}: must be 1 or more")
        opts = options or render.RenderOptions()
        from dataclasses import replace

        self.renderer = render.Renderer(spec, replace(opts, width=size[0], height=size[1]))
        self.sinks = list(sinks)
        # every sink done with a frame inside write(): pass the renderer's pixels, no copy
        self._borrow = all(getattr(s, "borrows", False) for s in self.sinks)
        self.every = every
        self.ticks = 0
        self.frames = 0
        self._bar = None
        if progress:
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="tick", desc="frames", file=sys.stderr,
                             dynamic_ncols=True)

    def on_record(self, rec: TickRecord, events: Iterable[dict[str, Any]] = ()) -> None:
        self.renderer.update(rec, events)
        if self.ticks % self.every == 0:
            self.emit()
        self.ticks += 1
        if self._bar is not None:
            self._bar.update(1)

    def emit(self) -> None:
        """Draw the current state and hand the frame to every sink."""
        frame = self.renderer.frame_view() if self._borrow else self.renderer.frame()
        for s in self.sinks:
            s.write(frame)
        self.frames += 1

    def close(self) -> None:
        errors = []
        for s in self.sinks:
            try:
                s.close()
            except Exception as e:  # close every sink, then report the first failure
                errors.append(e)
        if self._bar is not None:
            self._bar.total = self.ticks  # the run may end before its time limit
            self._bar.refresh()
            self._bar.close()
        if errors:
            raise errors[0]


def live_output(spec: WorldSpec, frames_dir: str | None, video_path: str | None, every: int,
                size_str: str, progress: bool
                ) -> tuple[Callable[..., None], Callable[[], None]]:
    """For ``nomad-sim run --frames DIR --video FILE``: ``(on_record, close)``.

    ``on_record(rec, events=())`` is called each control tick (pass the tick's events to
    see the planned paths); ``close()`` finishes the files. Video runs in real time:
    ``control_hz / every`` frames per second. Bad options raise errors.UsageError.
    """
    from ..errors import UsageError

    try:
        size = parse_size(size_str)
        if every < 1:
            raise MediaError(f"--every {every}: must be 1 or more")
        sinks = open_sinks(frames_dir, video_path, spec.sim.control_hz / every)
    except MediaError as e:
        raise UsageError(str(e)) from None
    # no total: a run may end long before its time limit, and a bar that jumps at the end
    # says nothing; the bar counts the ticks drawn
    exp = FrameExporter(spec, sinks, every, size, progress=progress, total=None)
    return exp.on_record, exp.close


def spec_of_run(summary: dict[str, Any]) -> WorldSpec:
    """The WorldSpec a run was made with, from its summary's ``world`` and ``params``."""
    from ..worldfile import from_dict

    params = dict(summary.get("params") or {})
    kind = (params.get("controller") or {}).get("kind")
    if isinstance(kind, str):
        from ..control import registry

        if registry.check_kind(kind) is not None:
            # drawing a run needs no controller: a world whose controller.kind (an import
            # path, an entry point) does not import here still replays and plots
            params["controller"] = {**params["controller"], "kind": "fused"}
    return from_dict({"name": summary.get("world") or "run", **params}, "summary.json")


def events_by_tick(records: Sequence[TickRecord], events: Sequence[dict[str, Any]]
                   ) -> list[list[dict[str, Any]]]:
    """Events grouped under the record they belong to: an event at time t goes with the
    last record whose time is <= t (the tick that produced it); earlier ones with the first."""
    out: list[list[dict[str, Any]]] = [[] for _ in records]
    if not records:
        return out
    times = np.array([r.t for r in records])
    for ev in events:
        t = ev.get("t")
        i = 0 if t is None else int(np.searchsorted(times, float(t) + 1e-9, side="right")) - 1
        out[max(0, min(i, len(records) - 1))].append(ev)
    return out


def replay_options(spec: WorldSpec, run: Any, options: Any = None,
                   view: tuple[float, float, float, float] | str | None = None) -> Any:
    """The RenderOptions of a replay: with the fit camera, ``view`` (xmin, ymin, xmax,
    ymax, m) if given, the whole world for ``"world"``, else the run framed with the
    options' margin (:func:`nomad_pymunk.output.view.run_extent`)."""
    from dataclasses import replace

    from . import render
    from .view import run_extent

    opts = options or render.RenderOptions()
    if opts.camera != "fit" or view == "world":
        return replace(opts, view=None)
    if view is None:
        view = run_extent(spec, run.records, run.events, opts.margin)
    return replace(opts, view=tuple(view))


def replay(run: Any, video: str | Path | None = None, frames: str | Path | None = None,
           every: int = 1, size: tuple[int, int] = (800, 800), fps: float | None = None,
           options: Any = None, progress: bool = False, preset: str = DEFAULT_PRESET,
           view: tuple[float, float, float, float] | str | None = None) -> int:
    """Render a finished run (a ``rundir.Run``) to a video and/or PNG frames; returns the
    number of frames written. ``fps`` defaults to real time, control_hz / every. The fit
    camera frames the run, or shows ``view`` (see :func:`replay_options`)."""
    spec = spec_of_run(run.summary)
    options = replay_options(spec, run, options, view)
    fps = fps or spec.sim.control_hz / every
    made = frames is not None and not Path(frames).exists()
    sinks = open_sinks(frames, video, fps, preset)
    try:
        exp = FrameExporter(spec, sinks, every, size, options, progress, total=len(run.records))
    except ValueError as e:  # the view cannot be drawn (a follow canvas too large)
        _abort(sinks)
        if made and not any(Path(frames).iterdir()):
            Path(frames).rmdir()
        raise MediaError(str(e)) from None
    ok = False
    try:
        for rec, evs in zip(run.records, events_by_tick(run.records, run.events), strict=True):
            exp.on_record(rec, evs)
        if run.records and (len(run.records) - 1) % every:
            exp.emit()  # always end on the last tick
        ok = True
    finally:
        if ok:
            exp.close()
        else:
            _abort(sinks)
    return exp.frames


def _abort(sinks: Sequence[FrameSink]) -> None:
    """Drop a video's temporary file; close the frame folders (the frames written stay)."""
    for s in sinks:
        (s.abort if isinstance(s, VideoWriter) else s.close)()
