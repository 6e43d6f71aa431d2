"""Shared pytest configuration: the hypothesis profiles.

``ci`` (the default) is fast and bounded: few examples per property, derandomised so a CI
run is reproducible, no per-example deadline (the simulation examples are seconds-long by
design and the machine is shared). ``long`` is for a soak run before a release or after a
change to the physics, sensing or world loader::

    HYPOTHESIS_PROFILE=long python -m pytest tests/test_properties_worldfile.py \
        tests/test_properties_sim.py

``explore`` is ci's size with a fresh random seed each run: loop it over seeds to meet the
examples a different hypothesis version or a different path would draw in CI::

    for i in 1 2 3; do HYPOTHESIS_PROFILE=explore python -m pytest -q tests/test_faults.py; done

All are registered here and picked by the ``HYPOTHESIS_PROFILE`` environment variable.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

from hypothesis import HealthCheck, settings

# The imported-map cache (worldfile.mapcache) of this test session goes to a folder of its
# own, removed at the end: the suite never writes into the user's cache.
if "NOMAD_PYMUNK_CACHE_DIR" not in os.environ:
    _CACHE = tempfile.mkdtemp(prefix="nomad_pymunk_test_cache_")
    os.environ["NOMAD_PYMUNK_CACHE_DIR"] = _CACHE
    atexit.register(shutil.rmtree, _CACHE, True)

_SLOW_OK = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]

settings.register_profile(
    "ci",
    max_examples=40,
    deadline=None,
    derandomize=True,
    print_blob=True,
    suppress_health_check=_SLOW_OK,
)
settings.register_profile(
    "long",
    max_examples=2000,
    deadline=None,
    print_blob=True,
    suppress_health_check=_SLOW_OK,
)
settings.register_profile(  # ci's size, but a fresh random seed each run: what CI would
    "explore",               # meet if it were not derandomised (loop it over seeds)
    max_examples=40,
    deadline=None,
    print_blob=True,
    suppress_health_check=_SLOW_OK,
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

