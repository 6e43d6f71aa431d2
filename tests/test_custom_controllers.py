"""A user's own controller, in a package of its own, everywhere a controller name goes.

The package is written into a temporary directory (``mypkg/ctl.py``) and reached the way a
user reaches it: by import path (``mypkg.ctl:Careful``) with the directory on PYTHONPATH,
and by entry point, through a minimal installed distribution (a ``*.dist-info`` folder with
``METADATA`` and ``entry_points.txt`` beside the package: importlib.metadata finds it on
sys.path; nothing is pip-installed). Every command runs in a subprocess, as a user runs it.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

CTL = '''\
"""A user's controller: turn toward the goal, slow down near echoes."""
import math

from pydantic import BaseModel, ConfigDict, Field

from nomad_pymunk import Action, ControllerContext, Observation


class Careful:
    """Heading control toward the goal (odometry frame); v = speed * cos(heading error) *
    min(1, nearest echo / 1 m)."""

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid", frozen=True)
        k_heading: float = Field(1.5, gt=0)  # 1/s
        speed: float = Field(0.3, gt=0)  # m/s

    name = "careful"

    def __init__(self, ctx: ControllerContext):
        self.p = ctx.params  # a Params instance: the registry validated [controller.params]

    def act(self, obs: Observation) -> Action:
        x, y, th = obs.pose
        dx, dy = obs.goal[0] - x, obs.goal[1] - y
        if math.hypot(dx, dy) <= obs.goal_tolerance:
            return Action(0.0, 0.0, done=True)
        err = math.remainder(math.atan2(dy, dx) - th, math.tau)
        d = float(obs.ranges.min()) + obs.turret_radius
        v = self.p.speed * max(0.0, math.cos(err)) * min(1.0, d / 1.0)
        return Action(v, self.p.k_heading * err, d=d)


class NoAct:
    """Not a controller: no act()."""

    name = "no-act"

    def __init__(self, ctx):
        pass


def returns_nothing_usable(ctx):
    """A factory whose product does not satisfy the protocol."""
    return object()
'''

BROKEN = 'import a_dependency_that_is_not_installed  # noqa\n'

WORLD = """\
name = "custom"

[robot]
start = [0.0, 0.0]
goal = [4.0, 0.0]

[controller]
kind = "mypkg.ctl:Careful"

[controller.params]
speed = 0.4

[[obstacle]]
circle = { center = [2.0, 1.0], radius = 0.2 }
"""

CLASS = "mypkg.ctl:Careful"
ENTRY = "careful-ep"  # the entry point's name (another spelling than the class's `name`)


@pytest.fixture(scope="module")
def user(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory with the package, its distribution metadata and a world naming it."""
    root = tmp_path_factory.mktemp("user")
    pkg = root / "mypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "ctl.py").write_text(CTL)
    (pkg / "broken.py").write_text(BROKEN)
    dist = root / "mypkg_dist-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mypkg-dist\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[nomad_pymunk.controllers]\n{ENTRY} = {CLASS}\n")
    (root / "world.toml").write_text(WORLD)
    return root


def env_with(path: Path | None) -> dict[str, str]:
    """The environment with PYTHONPATH = ``path`` (None: no PYTHONPATH at all)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if path is not None:
        env["PYTHONPATH"] = str(path)
    return env


def cli(user: Path, *args: str, cwd: Path | None = None, path: bool = True
        ) -> subprocess.CompletedProcess[str]:
    """``nomad-sim ARGS`` in a fresh interpreter, the user's directory on PYTHONPATH."""
    return subprocess.run([sys.executable, "-m", "nomad_pymunk", *args], cwd=cwd or user,
                          env=env_with(user if path else None), capture_output=True,
                          text=True, timeout=300)


def trajectory_v_cmd(run_dir: Path) -> list[float]:
    with open(run_dir / "trajectory.csv", newline="") as f:
        return [float(r["v_cmd"]) for r in csv.DictReader(f)]


# --------------------------------------------------------------------------- run, replay


def test_run_by_import_path_hands_the_params_and_replays(user: Path, tmp_path: Path) -> None:
    """kind = "mypkg.ctl:Careful" in the world, [controller.params] speed = 0.4: the run
    arrives, the summary names the controller, the commands never exceed 0.4 m/s and
    reach it on the open stretch (the default 0.3 would not); --set changes the param."""
    out = tmp_path / "run"
    r = cli(user, "run", "world.toml", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["controller"] == CLASS and s["arrived"] and s["end_reason"] == "goal"
    assert s["params"]["controller"]["params"] == {"speed": 0.4}
    v = trajectory_v_cmd(out)
    assert max(v) <= 0.4 + 1e-12 and max(v) > 0.39
    slow = tmp_path / "slow"
    r = cli(user, "run", "world.toml", "--out", str(slow), "--set",
            "controller.params.speed=0.2")
    assert r.returncode == 0, r.stderr
    assert 0.19 < max(trajectory_v_cmd(slow)) <= 0.2 + 1e-12

    # replay: with the package importable, and without it (drawing needs no controller)
    counts = []
    for path, frames in ((True, tmp_path / "f1"), (False, tmp_path / "f2")):
        r = cli(user, "replay", str(out), "--frames", str(frames), "--every", "50",
                cwd=tmp_path, path=path)
        assert r.returncode == 0, r.stderr
        counts.append(len(list(frames.glob("*.png"))))
    assert counts[0] == counts[1] >= -(-len(v) // 50)  # every 50th tick (and the last)


def test_run_by_command_line_override_and_entry_point(user: Path) -> None:
    """--controller takes the import path and the entry point's name; `controllers` lists
    the installed one; both give the same run (the same class, seed and world)."""
    r = cli(user, "controllers")
    assert r.returncode == 0 and f"{ENTRY}" in r.stdout and CLASS in r.stdout
    got = {}
    for kind in (CLASS, ENTRY):
        r = cli(user, "run", "box", "--controller", kind, "--json", "--time-limit", "20")
        assert r.returncode in (0, 3), r.stderr  # 3: did not arrive within 20 s
        s = json.loads(r.stdout)
        assert s["controller"] == kind
        got[kind] = (s["time_s"], s["min_clearance_m"], s["path_length_m"])
    assert got[CLASS] == got[ENTRY]


# --------------------------------------------------------------------------- sweep


def sweep_rows(out: Path) -> list[dict[str, str]]:
    with open(out / "runs.csv", newline="") as f:
        return sorted(csv.DictReader(f), key=lambda r: int(r["index"]))


def test_sweep_with_two_workers_and_report(user: Path, tmp_path: Path) -> None:
    """fused, the import path and the entry point on 2 local workers: every run ok, the
    two spellings of one controller give identical rows on the same seeds, and report
    puts all three side by side with the paired table against fused."""
    out = tmp_path / "S"
    r = cli(user, "sweep", "world.toml", "--seeds", "2", "--controller",
            f"fused,{CLASS},{ENTRY}", "--workers", "2", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    rows = sweep_rows(out)
    assert [x["controller"] for x in rows] == ["fused", CLASS, ENTRY] * 2
    assert all(x["status"] == "ok" for x in rows), [x["error"] for x in rows]
    for rep in ("0", "1"):
        a, b = (next(x for x in rows if x["replicate"] == rep and x["controller"] == k)
                for k in (CLASS, ENTRY))
        assert a["seed"] == b["seed"]
        assert (a["min_clearance_m"], a["time_s"]) == (b["min_clearance_m"], b["time_s"])
    r = cli(user, "report", str(out))
    assert r.returncode == 0, r.stderr
    assert "paired with fused" in r.stdout
    lines = r.stdout.splitlines()
    assert any(line.startswith(CLASS) for line in lines)
    assert any(line.startswith(ENTRY) for line in lines)


def test_sweep_on_a_dask_cluster_imports_the_controller_in_the_worker(
        user: Path, tmp_path: Path) -> None:
    """A LocalCluster whose worker has no PYTHONPATH: the task carries the planner's
    sys.path, so the worker imports the package (and finds the entry point)."""
    distributed = pytest.importorskip("distributed")
    old = os.environ.pop("PYTHONPATH", None)
    try:
        cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                           dashboard_address=None)
    finally:
        if old is not None:
            os.environ["PYTHONPATH"] = old
    with cluster:
        out = tmp_path / "D"
        r = cli(user, "sweep", "world.toml", "--controller", f"{CLASS},{ENTRY}",
                "--scheduler", cluster.scheduler_address, "--out", str(out), "--no-progress")
        assert r.returncode == 0, r.stderr
        rows = sweep_rows(out)
        assert [x["status"] for x in rows] == ["ok", "ok"], [x["error"] for x in rows]
        assert rows[0]["min_clearance_m"] == rows[1]["min_clearance_m"]


# --------------------------------------------------------------------------- bad inputs


BAD = {
    "mypkg.nowhere:Careful": "cannot be imported",  # no such module
    "mypkg.broken:Careful": "a_dependency_that_is_not_installed",  # raises as it loads
    "mypkg.ctl:Nope": "has no attribute 'Nope'",
    "mypkg.ctl:NoAct": "no act(obs) method",
    "mypkg.ctl:returns_nothing_usable": "does not satisfy the Controller protocol",
    "no-such-controller": "unknown controller",
}


@pytest.mark.parametrize("kind", BAD)
@pytest.mark.parametrize("command", ["run", "sweep"])
def test_a_bad_controller_is_exit_2_with_a_message(user: Path, tmp_path: Path, kind: str,
                                                   command: str) -> None:
    out = tmp_path / "out"
    args = ["box", "--controller", kind, "--out", str(out)]
    r = cli(user, command, *args, *(["--no-progress"] if command == "sweep" else []))
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert BAD[kind] in r.stderr and kind in r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()  # nothing half-written


@pytest.mark.parametrize("command", ["run", "sweep"])
@pytest.mark.parametrize(("setting", "key", "why"), [
    ("controller.params.speed=-1", "controller.params.speed", "greater than 0"),
    ("controller.params.bogus=1", "controller.params.bogus", "unknown key"),
    ('controller.params.k_heading="fast"', "controller.params.k_heading", "valid number"),
])
def test_bad_params_are_exit_2_naming_the_key(user: Path, tmp_path: Path, command: str,
                                              setting: str, key: str, why: str) -> None:
    """[controller.params] is validated by the class's own Params model, before any run."""
    out = tmp_path / "out"
    r = cli(user, command, "world.toml", "--set", setting, "--out", str(out),
            *(["--no-progress"] if command == "sweep" else []))
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert key in r.stderr and why in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def test_the_world_file_names_what_does_not_import(user: Path, tmp_path: Path) -> None:
    """A world whose kind is an import path that does not import here: the file and key."""
    w = tmp_path / "w.toml"
    w.write_text(WORLD.replace(CLASS, "mypkg.nowhere:Careful"))
    r = cli(user, "run", str(w))
    assert r.returncode == 2
    assert f"{w}:8: controller.kind" in r.stderr and "cannot be imported" in r.stderr


def test_safety_study_takes_custom_controllers(user: Path, tmp_path: Path) -> None:
    """--controllers with an import path and an entry point runs and reports both paired
    with fused; a bad one is exit 2 before any world is generated."""
    out = tmp_path / "study"
    r = cli(user, "safety", "--out", str(out), "--kinds", "", "--worlds",
            str(user / "world.toml"), "--seeds", "1", "--controllers", f"fused,{CLASS},{ENTRY}",
            "--worst", "0", "--workers", "2")
    assert r.returncode == 0, r.stderr
    text = (out / "safety_report.md").read_text()
    assert "Paired with fused" in text and f"| {CLASS} | 1 |" in text
    assert f"| {ENTRY} | 1 |" in text
    bad = tmp_path / "bad"
    r = cli(user, "safety", "--out", str(bad), "--count", "1", "--controllers",
            "fused,mypkg.ctl:Nope")
    assert r.returncode == 2 and "has no attribute 'Nope'" in r.stderr
    assert not (bad / "worlds").exists()


def test_the_python_api_takes_an_object_and_calls_reset(user: Path) -> None:
    """Simulation(spec, controller=obj) runs the caller's object and calls its reset()."""
    code = textwrap.dedent("""
        from nomad_pymunk import Action, Simulation, load_world

        class Still:
            name = "still"
            resets = 0
            def reset(self):
                self.resets += 1
            def act(self, obs):
                return Action(0.0, 0.0)

        ctl = Still()
        spec = load_world("box", ["sim.time_limit=1.0"])
        for _ in range(2):
            s = Simulation(spec, 0, controller=ctl).run()
        print(ctl.resets, s["controller"], s["end_reason"], s["path_length_m"])
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=env_with(None), timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["2", "still", "time_limit", "0.0"]
