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
    (["--families", "scattered", "--seeds", "0"], "--seeds: 0; at least 1"),
    (["--families", "scattered", "--workers", "0"], "--workers: 0; at least 1"),
    (["--kinds"], "nothing to run"),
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
    spec = bench_navigation.run_spec("scattered", {"controller.safety_distance": 0.45})
    assert spec.controller.safety_distance == 0.45
    assert bench_navigation.run_spec("scattered", {}).controller.safety_distance == 0.5


def test_a_no_op_set_gives_the_same_run():
    """The world a --set hands a run holds only the keys the generator set plus the one
    overridden: a default written out would count as set by the world (the navigator then
    drops its leg departures; measured: scattered 19 -> 12 of 20 arrived with a no-op
    --set before the fix). 30 s of the same seed give the same true poses."""
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import bench_navigation
    finally:
        sys.path.remove(str(ROOT / "tools"))
    from nomad_pymunk.sim import Simulation

    poses = []
    for sets in ({}, {"controller.navigation.stall_time": 6.0}):
        sim = Simulation(bench_navigation.run_spec("scattered", sets), 0)
        track = []
        while sim.t < 30.0 and sim.end_reason is None:
            sim.tick()
            track.append(sim.robot.pose)
        poses.append(track)
    assert poses[0] == poses[1]
