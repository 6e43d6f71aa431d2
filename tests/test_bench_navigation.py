"""tools/bench_navigation.py's usage errors: each exits 2 with a message naming what is
wrong, before any run starts (no traceback from a worker); a good --set reaches the runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "tools" / "bench_navigation.py"


def _bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BENCH), *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)


@pytest.mark.parametrize("args, says", [
    (["--families", "mazes"], "no generator 'mazes'"),
    (["--kinds", "--files", "no/such.toml"], "no such world file no/such.toml"),
    (["--set", "bogus"], "must look like key.path=value"),
    (["--families", "scattered", "--set", "controller.navigation.nope=1"],
     "controller.navigation.nope: unknown key"),
    (["--families", "scattered", "--set", "controller.navigation.stall_time=-1"],
     "controller.navigation.stall_time"),
])
def test_bad_input_exits_2_before_any_run(args, says):
    p = _bench(*args)
    assert p.returncode == 2, p.stderr
    assert says in p.stderr, p.stderr
    assert "Traceback" not in p.stderr and "runs," not in p.stdout


def test_a_set_reaches_every_run():
    """The world a run is handed carries the override (C_s 0.45 m), and without one the
    generated world's own value (0.5 m)."""
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import bench_navigation
    finally:
        sys.path.remove(str(ROOT / "tools"))
    spec = bench_navigation.run_spec("scattered", "", {"controller.safety_distance": 0.45})
    assert spec.controller.safety_distance == 0.45
    assert bench_navigation.run_spec("scattered", "", {}).controller.safety_distance == 0.5
