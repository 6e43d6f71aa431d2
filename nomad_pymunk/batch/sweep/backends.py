"""Where runs happen: :func:`execute` (one task -> one row, in the worker), a local
process pool, or a Dask cluster. ``execute`` stays a module-level function so that both
pickle it by reference (``nomad_pymunk.batch.sweep.backends.execute``)."""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing
import os
import re
import signal
import sys
import threading
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as cf_wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Protocol

from ...errors import UsageError
from .plan import RunTask
from .store import ID_COLUMNS, SUMMARY_FIELDS, TAIL_COLUMNS, cell, row_params

#: A runner's summary may carry data for the planning process under this key (not a
#: column): ``execute`` moves it to the row, the driver hands it to ``on_row`` and drops it.
KEEP = "_kept"


def execute(task: RunTask) -> dict[str, Any]:
    """Run one task and return its row (cell strings), or an error row if it raises.

    The row's ``_traceback`` (not a column) carries the traceback of a failed run, its
    ``_kept`` (:data:`KEEP`) what the runner returned under that key.
    """
    row = id_cells(task)
    t0 = time.perf_counter()
    try:
        extend_sys_path(task.sys_path)
        runner = task.runner
        if runner is None:
            from ...sim import run_world as runner
        summary = runner(task.spec, task.seed, task.controller, task.run_dir)
        kept = summary.pop(KEEP, None)
    except Exception as e:  # a failed run is a result, not the end of the sweep
        row.update(status="error", error=cell(error_text(e)),
                   wall_time_s=repr(round(time.perf_counter() - t0, 4)),
                   _traceback=traceback.format_exc())
        return row
    extra = {k: v for k, v in summary.items()
             if k not in SUMMARY_FIELDS and k not in ID_COLUMNS and k not in TAIL_COLUMNS}
    complete = summary.get("complete", True)
    row.update(
        status="ok" if complete else "error",
        # a run the controller ended (a non-finite command) says why; else it was cut short
        error="" if complete else cell(summary.get("error") or "run interrupted before its end"),
        **{k: cell(row_params(summary.get(k)) if k == "params" else summary.get(k))
           for k in SUMMARY_FIELDS},
        extra=cell(extra) if extra else "",
        wall_time_s=cell(summary.get("wall_time_s")),
    )
    if kept is not None:
        row[KEEP] = kept
    return row


def extend_sys_path(entries: tuple[str, ...]) -> None:
    """Append to this worker's ``sys.path`` the planning process's entries it lacks, so that
    a controller given by import path (``mypkg.mod:Ctl``) or by an entry point imports in
    the worker as it did where the sweep was planned (the PYTHONPATH of the ``nomad-sim``
    command, a ``*.dist-info`` folder beside the package). Appended, never prepended: the
    worker's own packages win. A forked local worker has them already (nothing changes);
    a Dask worker on the same machine gains them; a Dask worker on another machine needs
    the package installed there (or on a shared filesystem at the same path)."""
    missing = [p for p in entries if p not in sys.path]
    if missing:
        sys.path.extend(missing)
        importlib.invalidate_caches()


def id_cells(task: RunTask) -> dict[str, Any]:
    """The cells that identify a task's run: index, key, world, seed, controller, the
    sweep's label (if it has one) and the swept values."""
    return {
        "index": str(task.index), "key": task.key, "world": cell(task.world),
        "world_file": cell(task.world_file), "world_sha256": task.world_sha256,
        "replicate": str(task.replicate), "seed": str(task.seed),
        "controller": cell(task.controller),
        **({"label": cell(task.label)} if task.label is not None else {}),
        **{k: cell(v) for k, v in task.point},
    }


def error_text(e: BaseException) -> str:
    """``Type: message (at file:line in function)`` on one line."""
    tb = traceback.extract_tb(e.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno} in {tb[-1].name})" if tb else ""
    msg = " ".join(str(e).split())
    return f"{type(e).__name__}: {msg}{where}"


def error_row(task: RunTask, message: str) -> dict[str, Any]:
    """The row of a run the machinery itself lost (worker died, cluster error)."""
    return {**id_cells(task), "status": "error", "error": cell(" ".join(message.split()))}


class Backend(Protocol):
    """Where tasks run: a local process pool or a Dask cluster."""

    description: str

    def submit(self, task: RunTask) -> Any: ...
    def wait_any(self, futures: set[Any], timeout: float) -> set[Any]: ...
    def slots(self) -> int: ...
    def cancel(self, futures: set[Any]) -> None: ...
    def close(self, abandon: bool = False) -> None: ...


def local_cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


#: File descriptors of the parent that a forked worker closes at once (the sweep's lock).
PARENT_ONLY_FDS: list[int] = []


def _worker_init(parent: int) -> None:
    """In each pool process: leave Ctrl-C to the parent, die with it (kill -9), and drop
    the parent's lock so that it dies with the parent too."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for fd in PARENT_ONLY_FDS:
        with contextlib.suppress(OSError):
            os.close(fd)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


class LocalBackend:
    """``workers`` forked processes; a pool whose process dies is rebuilt."""

    def __init__(self, workers: int):
        from ... import sim  # noqa: F401  (imported once here, inherited by every fork)

        self.workers = max(1, int(workers))
        methods = multiprocessing.get_all_start_methods()
        self._ctx = multiprocessing.get_context("fork" if "fork" in methods else None)
        self.pool = self._new_pool()
        self.description = f"{self.workers} local process{'es' if self.workers > 1 else ''}"

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(self.workers, mp_context=self._ctx,
                                   initializer=_worker_init, initargs=(os.getpid(),))

    def submit(self, task: RunTask) -> Future:
        try:
            return self.pool.submit(execute, task)
        except BrokenProcessPool:
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = self._new_pool()
            return self.pool.submit(execute, task)

    def wait_any(self, futures: set[Any], timeout: float) -> set[Any]:
        return set(cf_wait(futures, timeout=timeout, return_when=FIRST_COMPLETED).done)

    def slots(self) -> int:
        return self.workers

    def cancel(self, futures: set[Any]) -> None:
        for f in futures:
            f.cancel()

    def close(self, abandon: bool = False) -> None:
        if abandon:
            for p in list((getattr(self.pool, "_processes", None) or {}).values()):
                with contextlib.suppress(Exception):
                    p.terminate()
        self.pool.shutdown(wait=not abandon, cancel_futures=True)


class DaskBackend:
    """A ``distributed.Client`` to an existing scheduler; nothing else is started."""

    def __init__(self, address: str):
        """Connect; the timeout is Dask's ``distributed.comm.timeouts.connect`` (30 s by
        default; e.g. DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s)."""
        try:
            from distributed import Client
        except ImportError as e:
            raise UsageError(f"--scheduler needs dask.distributed: {e}") from None
        if not re.fullmatch(r"[a-z]+://[^:/\s]+:\d+/?", address):
            raise UsageError(f"--scheduler {address!r}: expected an address like "
                             "tcp://HOST:PORT")
        try:
            self.client = Client(address, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as e:
            raise UsageError(f"--scheduler {address}: cannot connect: {e}") from None
        self.description = f"Dask scheduler {address}"

    def submit(self, task: RunTask) -> Any:
        return self.client.submit(execute, task, pure=False, key=f"nomad-run-{task.index}-"
                                  f"{task.key[:8]}-{os.urandom(4).hex()}")

    def wait_any(self, futures: set[Any], timeout: float) -> set[Any]:
        from distributed import wait

        try:
            with self.client.as_current():
                return set(wait(list(futures), timeout=timeout,
                                return_when="FIRST_COMPLETED").done)
        except TimeoutError:
            return set()

    def slots(self) -> int:
        try:
            return max(1, sum(self.client.nthreads().values()))
        except Exception:
            return 1

    def cancel(self, futures: set[Any]) -> None:
        with contextlib.suppress(Exception):
            self.client.cancel(list(futures))

    def close(self, abandon: bool = False) -> None:
        with contextlib.suppress(Exception):
            self.client.close(timeout=10)
