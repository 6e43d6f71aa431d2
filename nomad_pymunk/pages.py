"""Memory pages of the large arrays a run's set-up builds: ordinary 4 KiB pages, not huge ones.

numpy asks the kernel for transparent huge pages (``madvise(MADV_HUGEPAGE)``) for every
array of 4 MiB or more. With the kernel's usual ``defrag = madvise`` setting, a fault on
such an array, when no free 2 MiB page is at hand (memory fragmented by a machine that has
been up a while), makes the kernel compact memory there and then, on the process's clock.
The set-up of a mapped world allocates some hundred MB of fresh, short-lived arrays (the
map import's grids, the route grid's distance transforms and its 4 M-edge graph, the
likelihood field): measured on the 2-core project machine, the warehouse's set-up spent
0.23 s of system time with huge pages and 0.07 s without, the same user time, and the same
loop time afterwards (best of 6 fresh processes each, interleaved).

:func:`small_pages` turns numpy's request off while the set-up builds its arrays and puts
the previous setting back. It changes where the bytes live, never what they are: every
array is bit for bit the same. ``NUMPY_MADVISE_HUGEPAGE`` still decides everything else.
The setting is numpy's, process-wide: another thread allocating meanwhile shares it (which
again changes only where its pages come from).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

try:  # numpy >= 2
    from numpy._core.multiarray import _set_madvise_hugepage
except ImportError:  # numpy 1.x
    try:
        from numpy.core.multiarray import _set_madvise_hugepage  # type: ignore[no-redef]
    except ImportError:  # a numpy without the switch: nothing to turn off
        _set_madvise_hugepage = None  # type: ignore[assignment]


@contextlib.contextmanager
def small_pages() -> Iterator[None]:
    """Within the block, numpy allocates without asking for huge pages (nestable)."""
    if _set_madvise_hugepage is None:
        yield
        return
    before = _set_madvise_hugepage(False)
    try:
        yield
    finally:
        _set_madvise_hugepage(before)
