"""Whether the controller runs its optional compiled kernels (:mod:`.kernels`, numba).

:func:`kernels` is the one switch: the kernels module when numba is installed (the
``fast`` extra) and ``NOMAD_PYMUNK_JIT`` is not ``0``, else None, and the callers
(:mod:`.echomap`, :mod:`.viapoints`, :mod:`.planner`, :mod:`.tracking`, :mod:`.navigator`) then run
their numpy / Python code. The results are the same bit for bit either way; only the
speed differs (tests/test_kernels.py).
"""

from __future__ import annotations

import functools
import os
from types import ModuleType

#: Values of ``NOMAD_PYMUNK_JIT`` that turn the kernels off.
OFF = ("0", "false", "no", "off")


@functools.cache
def kernels() -> ModuleType | None:
    """The compiled kernels (:mod:`.kernels`), or None: numba not installed, or
    ``NOMAD_PYMUNK_JIT=0`` in the environment. Imports numba on the first call, not with
    the package (``nomad-sim --help`` never pays for it); ``kernels.cache_clear()`` reads
    the environment again."""
    if os.environ.get("NOMAD_PYMUNK_JIT", "1").strip().lower() in OFF:
        return None
    try:
        from . import kernels as compiled
    except ImportError:  # numba is an optional extra ('fast')
        return None
    return compiled
