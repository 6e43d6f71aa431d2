"""The driver: lock the results directory, check or write the manifest, feed the backend,
write a row per finished run (errors with their traceback), rerun tasks whose worker
process died, handle Ctrl-C, and sort runs.csv once the sweep is complete."""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import backends
from .backends import KEEP, Backend, LocalBackend, error_row, error_text, local_cores
from .plan import IDENTITY, RunTask, SweepPlan
from .store import MANIFEST, RUNS_CSV, ResultsFile, SweepError, rewrite_sorted

LOCK = ".sweep.lock"
MAX_ATTEMPTS = 3  # a task whose worker process dies this often is recorded as an error


@dataclass
class SweepOutcome:
    """What a sweep did."""

    total: int
    skipped: int  # done by an earlier invocation
    ran: int
    errors: int  # error rows in runs.csv after this invocation (old and new)
    interrupted: bool
    wall_s: float
    out_dir: Path

    @property
    def complete(self) -> bool:
        return not self.interrupted and self.skipped + self.ran == self.total


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    import fcntl

    fd = os.open(out / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepError(f"{out}: another sweep is writing to this directory") from None
        # forked workers must not hold the lock: a killed sweep's workers outlived it by a
        # moment and a resume found the directory still locked
        backends.PARENT_ONLY_FDS.append(fd)
        yield
    finally:
        if fd in backends.PARENT_ONLY_FDS:
            backends.PARENT_ONLY_FDS.remove(fd)
        os.close(fd)


def prepare_dir(plan: SweepPlan, out: Path, force_new: bool = False) -> None:
    """Write the manifest of a new sweep, or check that ``out`` holds this same sweep."""
    from ...atomicfile import write_text

    out.mkdir(parents=True, exist_ok=True)
    man_path, runs = out / MANIFEST, out / RUNS_CSV
    new = plan.manifest()
    if force_new:
        stamp = time.strftime("%Y%m%dT%H%M%S")
        for p in (man_path, runs):
            if p.exists():
                os.replace(p, p.with_name(f"{p.name}.replaced-{stamp}"))
    elif man_path.exists():
        try:
            old = json.loads(man_path.read_text(encoding="utf-8"))
            if not isinstance(old, dict):
                raise ValueError("not a JSON object")
        except (OSError, ValueError) as e:
            raise SweepError(f"{man_path}: corrupt manifest ({e}); use --force-new to start "
                             "over (the old files are kept as *.replaced-TIME)") from None
        norm = json.loads(json.dumps(new))
        diff = [k for k in IDENTITY if old.get(k) != norm.get(k)]
        if [w.get("sha256") for w in old.get("worlds", [])] != [w.sha256 for w in plan.worlds]:
            diff.insert(0, "worlds (or their file contents)")
        if diff:
            raise SweepError(
                f"{out} holds a different sweep (differs in: {', '.join(diff)}). Rerun its "
                f"own command to resume it, use another --out, or pass --force-new to start "
                "over (the old files are kept as *.replaced-TIME)")
        return
    elif runs.exists():
        raise SweepError(f"{out}: has {RUNS_CSV} but no {MANIFEST}; not a sweep directory of "
                         "this program. Use another --out, or --force-new")
    write_text(man_path, json.dumps(new, indent=2) + "\n")


def run_sweep(
    plan: SweepPlan,
    out_dir: str | Path,
    backend: Backend | None = None,
    workers: int | None = None,
    progress: bool = True,
    force_new: bool = False,
    retry_errors: bool = False,
    log: Callable[[str], None] | None = None,
    on_row: Callable[[dict[str, Any], Any], None] | None = None,
) -> SweepOutcome:
    """Run every task of ``plan`` not yet in ``out_dir/runs.csv`` and append their rows.

    ``backend`` defaults to a :class:`LocalBackend` of ``workers`` processes (all cores).
    ``on_row(row, kept)`` is called in this process for every row written, with what the
    task's runner kept (see :data:`~.backends.KEEP`; None if nothing).
    Ctrl-C once: no new runs start, the ones running finish and are written; twice: they
    are abandoned (a rerun does them again).
    """
    out = Path(out_dir)
    say = log or (lambda m: print(m, file=sys.stderr))
    out.mkdir(parents=True, exist_ok=True)
    with _locked(out):
        prepare_dir(plan, out, force_new)
        results = ResultsFile(out / RUNS_CSV, plan.columns)
        try:
            if results.dropped_torn:
                say(f"{out / RUNS_CSV}: dropped a torn last line (the sweep was killed while "
                    "writing it); that run is done again")
            known = {t.key: t for t in plan.tasks}
            stray = [r for r in results.rows if r["key"] not in known]
            if stray:
                raise SweepError(f"{out / RUNS_CSV}: row index {stray[0]['index']} is no run "
                                 "of this sweep; the file was edited or mixed up")
            if retry_errors and any(r["status"] != "ok" for r in results.rows):
                results.close()
                keep = [r for r in results.rows if r["status"] == "ok"]
                rewrite_sorted(out / RUNS_CSV, plan.columns, keep)
                results = ResultsFile(out / RUNS_CSV, plan.columns)
            done = {r["key"] for r in results.rows}
            todo = [t for t in plan.tasks if t.key not in done]
            return _drive(plan, out, results, todo, len(plan.tasks) - len(todo), backend,
                          workers, progress, say, on_row)
        finally:
            results.close()


def _drive(plan: SweepPlan, out: Path, results: ResultsFile, todo: list[RunTask],
           skipped: int, backend: Backend | None, workers: int | None, progress: bool,
           say: Callable[[str], None],
           on_row: Callable[[dict[str, Any], Any], None] | None = None) -> SweepOutcome:
    total = len(plan.tasks)
    errors = sum(r["status"] != "ok" for r in results.rows)
    t0 = time.perf_counter()
    ran = 0
    interrupted = False
    if todo:
        own = backend is None
        if backend is None:
            backend = LocalBackend(min(workers or local_cores(), len(todo)))
        say(f"sweep: {total} runs ({skipped} done before, {len(todo)} to go) on "
            f"{backend.description} -> {out}/")
        queue = deque(todo)
        # tasks in flight when a worker process died: rerun one at a time, so only the one
        # that kills its process (when alone) uses up attempts
        suspects: deque[RunTask] = deque()
        attempts: dict[int, int] = {}
        inflight: dict[Any, tuple[RunTask, bool]] = {}  # future -> (task, ran alone)
        stopping = False
        bar = None
        try:
            while queue or suspects or inflight:
                try:
                    if suspects and not inflight and not stopping:
                        task = suspects.popleft()
                        inflight[backend.submit(task)] = (task, True)
                    limit = 2 * backend.slots() + 2
                    while queue and not suspects and not stopping and len(inflight) < limit:
                        task = queue.popleft()
                        inflight[backend.submit(task)] = (task, False)
                    if bar is None:
                        bar = _bar(total, skipped, progress)
                    if not inflight:
                        break
                    for fut in backend.wait_any(set(inflight), timeout=1.0):
                        task, alone = inflight.pop(fut)
                        row = _result(fut, task)
                        if row is None:
                            continue
                        if row is _DIED:
                            if alone:
                                attempts[task.index] = attempts.get(task.index, 0) + 1
                            n = attempts.get(task.index, 0)
                            if n < MAX_ATTEMPTS and not stopping:
                                suspects.append(task)
                                continue
                            row = error_row(task, f"worker process died ({n} attempts alone "
                                                  "in a pool; killed, or out of memory?)")
                        tb = row.pop("_traceback", None)
                        kept = row.pop(KEEP, None)
                        if row["status"] != "ok":
                            errors += 1
                            _write_traceback(out, task, tb or row.get("error", ""))
                        results.append(row)
                        results.rows.append(row)
                        if on_row is not None:
                            on_row(row, kept)
                        ran += 1
                        if bar is not None:
                            bar.update(1)
                            bar.set_postfix(errors=errors, refresh=False)
                except KeyboardInterrupt:
                    if stopping:
                        raise
                    stopping = interrupted = True
                    queue.clear()
                    suspects.clear()
                    backend.cancel({f for f in inflight if not _running(f)})
                    say("\ninterrupted: finishing the runs in flight (Ctrl-C again to "
                        "abandon them); rerun the same command to resume")
                    inflight = {f: t for f, t in inflight.items() if not f.cancelled()}
        except KeyboardInterrupt:
            if own:
                backend.close(abandon=True)
                own = False
        finally:
            if bar is not None:
                bar.close()
            if own:
                backend.close()
    wall = time.perf_counter() - t0
    outcome = SweepOutcome(total, skipped, ran, errors, interrupted, wall, out)
    if outcome.complete and len({r["key"] for r in results.rows}) == total:
        rewrite_sorted(out / RUNS_CSV, plan.columns, results.rows)
    rate = f" ({ran / wall:.2f} runs/s)" if ran and wall > 0 else ""
    err = f"; {errors} failed (see {out}/errors/)" if errors else ""
    state = "interrupted" if interrupted else "done"
    say(f"sweep {state}: {ran} runs in {wall:.1f} s{rate}, {skipped + ran} of {total} "
        f"in {out / RUNS_CSV}{err}")
    return outcome


def _running(f: Any) -> bool:
    try:
        return bool(f.running())
    except AttributeError:  # dask futures: status
        return getattr(f, "status", "") not in ("pending",)


_DIED: dict[str, Any] = {}  # sentinel: the task's worker process died


def _result(fut: Any, task: RunTask) -> dict[str, Any] | None:
    """The row of a finished future; None if cancelled; ``_DIED`` if its process died."""
    if fut.cancelled():
        return None
    try:
        exc = fut.exception()
    except Exception as e:  # dask: a cancelled or lost future
        exc = e
    if exc is None:
        return fut.result()
    if isinstance(exc, BrokenProcessPool):
        return _DIED
    return error_row(task, f"lost by the executor: {error_text(exc)}")


def _write_traceback(out: Path, task: RunTask, text: str) -> None:
    d = out / "errors"
    d.mkdir(exist_ok=True)
    (d / f"{task.index:06d}.txt").write_text(
        f"run {task.index} key {task.key} world {task.world_file} seed {task.seed} "
        f"controller {task.controller} {dict(task.point)}\n\n{text}\n", encoding="utf-8")


def _bar(total: int, initial: int, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="run", dynamic_ncols=True, smoothing=0.05,
                file=sys.stderr, desc="sweep")


# --------------------------------------------------------------------------- the command


def resolve_scheduler(arg: str | None) -> str | None:
    """``--scheduler``, else ``DASK_SCHEDULER_ADDRESS``; ``local`` means the process pool."""
    addr = arg if arg is not None else os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    return None if addr in (None, "", "local") else addr
