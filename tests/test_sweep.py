"""Sweeps: the product and its order, seeds, bad input, failures, kill -9 and resume, Dask."""

from __future__ import annotations

import contextlib
import csv
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import FIRST_ROWS_S

from nomad_pymunk.batch import sweep
from nomad_pymunk.cli.main import main
from nomad_pymunk.errors import UsageError

WORLD = """\
name = "tiny"
[robot]
start = [0.0, 0.0]
goal = [2.5, 0.0]
[sim]
time_limit = 4.0
[[obstacle]]
circle = { center = [1.5, 0.7], radius = 0.3 }
"""

#: the flags of the small sweep most tests use: 2 seeds x 2 grid values x 1 controller
SMALL = ["--seeds", "2", "--grid", "controller.C_OA=0.4,0.5", "--controller", "go-to-goal",
         "--no-progress"]


@pytest.fixture
def world(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(WORLD, encoding="utf-8")
    return p


def rows_of(out: Path) -> list[dict[str, str]]:
    return sweep.canonical_rows(out)


# --------------------------------------------------------------------------- grid syntax


def test_range_includes_stop_and_prints_as_typed() -> None:
    vals = sweep.parse_range("0.3:1.5:0.1")
    assert len(vals) == 13 and vals[0] == 0.3 and vals[-1] == 1.5 and vals[1] == 0.4
    assert sweep.parse_range("1:5:2") == [1, 3, 5]
    assert sweep.parse_range("1.0:0.0:-0.5") == [1.0, 0.5, 0.0]
    assert sweep.parse_range("0:1:0.3") == [0.0, 0.3, 0.6, 0.9]  # 1.0 is not on the grid
    for bad in ("0:1", "a:1:0.1", "0:1:0", "1:0:0.1"):
        with pytest.raises(ValueError):
            sweep.parse_range(bad)


def test_grid_lists_and_errors() -> None:
    a = sweep.parse_grid("controller.safety_distance=0.4, 0.5")
    assert a.key == "controller.safety_distance" and a.values == (0.4, 0.5)
    assert sweep.parse_grid("sonar.noise=true,false").values == (True, False)
    for bad in ("controller.C_OA", "=1,2", "controller.C_OA=", "controller.C_OA=1,,2",
                "controller.C_OA=1,1"):
        with pytest.raises(ValueError):
            sweep.parse_grid(bad)


def test_product_order_and_columns(world: Path) -> None:
    plan = sweep.plan_sweep([str(world), "box"], seeds=2,
                            grid=["controller.C_OA=0.4,0.5", "controller.safety_distance=0.4,0.5"],
                            controllers=["go-to-goal", "fused"])
    assert len(plan.tasks) == 2 * 2 * 4 * 2
    assert [t.index for t in plan.tasks] == list(range(32))
    t = plan.tasks
    # controllers vary fastest, then grid points (last axis fastest), then seeds, then worlds
    assert (t[0].controller, t[1].controller) == ("go-to-goal", "fused")
    assert t[2].point == (("controller.C_OA", 0.4), ("controller.safety_distance", 0.5))
    assert t[4].point[0] == ("controller.C_OA", 0.5)
    assert t[8].replicate == 1 and t[16].world == "box"
    assert t[3].spec.controller.safety_distance == 0.5 and t[5].spec.controller.C_OA == 0.5
    assert "controller.C_OA" in plan.columns and plan.columns[-1] == "wall_time_s"
    assert len({x.key for x in t}) == 32


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("args, needle", [
    (["no-such-world"], "no such file"),
    (["WORLD", "--grid", "controller.C_OA=0.3:1.5"], "start:stop:step"),
    (["WORLD", "--grid", "controller.C_OAX=0.3,0.4"], "controller.C_OAX: unknown key"),
    (["WORLD", "--grid", "controller.C_OA=-1,0.5"], "controller.C_OA=-1"),
    (["WORLD", "--controller", "fused,nope"], "unknown"),
    (["WORLD", "--seeds", "0"], "--seeds"),
])
def test_bad_input_exits_2_before_any_run(world: Path, tmp_path: Path, capsys,
                                          args: list[str], needle: str) -> None:
    out = tmp_path / "out"
    argv = ["sweep", *[str(world) if a == "WORLD" else a for a in args], "--out", str(out),
            "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not (out / "runs.csv").exists()


def test_resume_with_other_arguments_is_refused(world: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["sweep", str(world), *SMALL, "--out", str(out)]) == 0
    assert main(["sweep", str(world), *SMALL, "--master-seed", "7", "--out", str(out)]) == 2
    assert "holds a different sweep (differs in: master_seed)" in capsys.readouterr().err
    world.write_text(WORLD.replace("4.0", "3.0"), encoding="utf-8")
    assert main(["sweep", str(world), *SMALL, "--out", str(out)]) == 2
    assert "worlds (or their file contents)" in capsys.readouterr().err
    assert main(["sweep", str(world), *SMALL, "--out", str(out), "--force-new"]) == 0
    assert len(rows_of(out)) == 4 and list(out.glob("runs.csv.replaced-*"))


# --------------------------------------------------------------------------- seeds


def test_seeds_do_not_depend_on_worker_count(world: Path, tmp_path: Path) -> None:
    args = [str(world), "box", "--seeds", "3", "--grid", "controller.C_OA=0.4,0.8",
            "--controller", "go-to-goal,fused", "--set", "sim.time_limit=3", "--no-progress",
            "--master-seed", "11"]
    assert main(["sweep", *args, "--workers", "1", "--out", str(tmp_path / "w1")]) == 0
    assert main(["sweep", *args, "--workers", "2", "--out", str(tmp_path / "w2")]) == 0
    one, two = rows_of(tmp_path / "w1"), rows_of(tmp_path / "w2")
    assert len(one) == 2 * 3 * 2 * 2 and one == two
    # the seed of replicate r of world w is child w*N+r of SeedSequence(master)
    kids = np.random.SeedSequence(11).spawn(2 * 3)
    for row in one:
        w = 0 if row["world"] == "tiny" else 1
        assert int(row["seed"]) == sweep.seed_of(kids[w * 3 + int(row["replicate"])])
    # common random numbers: one seed per (world, replicate), distinct across replicates
    by_rep = {(r["world"], r["replicate"]): set() for r in one}
    for r in one:
        by_rep[(r["world"], r["replicate"])].add(r["seed"])
    assert all(len(s) == 1 for s in by_rep.values()) and len(
        {next(iter(s)) for s in by_rep.values()}) == 6
    # the file itself is rewritten in index order once complete
    with open(tmp_path / "w2" / "runs.csv", newline="") as f:
        assert [int(r["index"]) for r in csv.DictReader(f)] == list(range(24))


def test_seed_per_run_gives_every_run_its_own_seed(world: Path) -> None:
    plan = sweep.plan_sweep([str(world)], seeds=2, grid=["controller.C_OA=0.4,0.5"],
                            controllers=["go-to-goal"], seed_per_run=True, master_seed=3)
    kids = np.random.SeedSequence(3).spawn(4)
    assert [t.seed for t in plan.tasks] == [sweep.seed_of(k) for k in kids]


# --------------------------------------------------------------------------- failures


def failing_runner(spec, seed, controller, out_dir):  # noqa: ANN001 (pool-side test hook)
    """Raises for C_OA = 0.5; a real run otherwise."""
    if spec.controller.C_OA == 0.5:
        raise RuntimeError("boom at C_OA 0.5")
    from nomad_pymunk.sim import run_world

    return run_world(spec, seed, controller, out_dir)


def nan_runner(spec, seed, controller, out_dir):  # noqa: ANN001 (pool-side test hook)
    """For C_OA = 0.5 a run whose controller returns a non-finite command at 1 s."""
    from nomad_pymunk.control.base import Action
    from nomad_pymunk.sim import Simulation

    class Broken:
        name = "broken"

        def act(self, obs):  # noqa: ANN001
            return Action(float("nan") if obs.t >= 1.0 else 0.2, 0.0)

    if spec.controller.C_OA == 0.5:
        return Simulation(spec, seed, Broken()).run(out_dir)
    from nomad_pymunk.sim import run_world

    return run_world(spec, seed, controller, out_dir)


def dying_runner(spec, seed, controller, out_dir):  # noqa: ANN001
    """Kills its worker process for C_OA = 0.5 (like an OOM kill)."""
    if spec.controller.C_OA == 0.5:
        os._exit(3)
    from nomad_pymunk.sim import run_world

    return run_world(spec, seed, controller, out_dir)


@pytest.mark.parametrize("runner, needle", [
    (failing_runner, "RuntimeError: boom at C_OA 0.5"),
    (dying_runner, "worker process died (3 attempts alone"),
])
def test_a_failing_run_is_recorded_and_the_sweep_goes_on(world: Path, tmp_path: Path,
                                                         runner, needle: str) -> None:
    plan = sweep.plan_sweep([str(world)], seeds=3, grid=["controller.C_OA=0.4,0.5"],
                            controllers=["go-to-goal"], runner=runner)
    out = tmp_path / "out"
    res = sweep.run_sweep(plan, out, workers=2, progress=False, log=lambda m: None)
    assert res.complete and res.errors == 3 and res.ran == 6
    rows = rows_of(out)
    assert [r["status"] for r in rows] == ["ok", "error"] * 3
    bad = [r for r in rows if r["status"] == "error"]
    assert all(needle in r["error"] for r in bad) and all(r["reached_goal"] == "" for r in bad)
    assert all(r["end_reason"] for r in rows if r["status"] == "ok")
    assert len(list((out / "errors").iterdir())) == 3
    # a resume does not rerun failures unless asked
    again = sweep.run_sweep(plan, out, workers=1, progress=False, log=lambda m: None)
    assert again.ran == 0 and again.errors == 3
    ok_plan = sweep.plan_sweep([str(world)], seeds=3, grid=["controller.C_OA=0.4,0.5"],
                               controllers=["go-to-goal"])
    fixed = sweep.run_sweep(ok_plan, out, workers=2, progress=False, retry_errors=True,
                            log=lambda m: None)
    assert fixed.ran == 3 and fixed.errors == 0
    assert [r["status"] for r in rows_of(out)] == ["ok"] * 6


# --------------------------------------------------------------------------- kill -9, resume


def test_kill_9_half_way_then_resume_equals_uninterrupted(world: Path, tmp_path: Path) -> None:
    args = [str(world), "--seeds", "8", "--grid", "controller.C_OA=0.4:0.7:0.1",
            "--controller", "go-to-goal", "--set", "sim.time_limit=20", "--no-progress",
            "--workers", "1"]
    total = 8 * 4
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "nomad_pymunk.cli.main", "sweep", *args,
                             "--out", str(out)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + FIRST_ROWS_S
        while time.monotonic() < deadline and proc.poll() is None:
            p = out / "runs.csv"
            if p.exists() and p.read_bytes().count(b"\n") >= 1 + 4:
                break
            time.sleep(0.01)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    data = (out / "runs.csv").read_bytes()
    done = data.count(b"\n") - 1
    assert proc.returncode == -signal.SIGKILL and 4 <= done < total, done
    # as if killed mid-write as well: a torn last line
    with open(out / "runs.csv", "ab") as f:
        f.write(data.splitlines(keepends=True)[1][:40])
    assert main(["sweep", *args, "--out", str(out)]) == 0
    assert main(["sweep", *args, "--out", str(tmp_path / "clean")]) == 0
    resumed = rows_of(out)
    assert [int(r["index"]) for r in resumed] == list(range(total))  # each exactly once
    assert resumed == rows_of(tmp_path / "clean")


def test_ctrl_c_finishes_runs_in_flight_and_exits_130(world: Path, tmp_path: Path) -> None:
    args = [str(world), "--seeds", "20", "--controller", "go-to-goal", "--set",
            "sim.time_limit=20", "--no-progress", "--workers", "2"]
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "nomad_pymunk.cli.main", "sweep", *args,
                             "--out", str(out)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + FIRST_ROWS_S
        while time.monotonic() < deadline and proc.poll() is None:
            p = out / "runs.csv"
            if p.exists() and p.read_bytes().count(b"\n") >= 1 + 2:
                break
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)  # like Ctrl-C in a terminal: the whole group
        _, err = proc.communicate(timeout=30)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and b"interrupted" in err and b"Traceback" not in err
    rows = sweep.read_runs_csv(out / "runs.csv")
    assert not rows.torn and 2 <= len(rows.rows) < 20
    assert all(r["status"] == "ok" and r["complete"] == "true" for r in rows.rows)
    assert main(["sweep", *args, "--out", str(out)]) == 0
    assert [int(r["index"]) for r in rows_of(out)] == list(range(20))


# --------------------------------------------------------------------------- Dask


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def test_dask_cluster_gives_the_same_rows_as_local(world: Path, tmp_path: Path) -> None:
    from distributed import Client

    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    log = open(tmp_path / "dask.log", "wb")
    procs: list[subprocess.Popen] = []
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
             "--port", str(port), "--no-dashboard"], cwd=tmp_path, stdout=log, stderr=log))
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nthreads", "1",
             "--no-nanny", "--no-dashboard", "--host", "127.0.0.1", "--death-timeout", "60",
             "--local-directory", str(tmp_path / "dask-worker")],
            cwd=tmp_path, stdout=log, stderr=log))
        with Client(addr, timeout=60) as c:
            c.wait_for_workers(1, timeout=60)
        args = [str(world), "box", *SMALL, "--set", "sim.time_limit=3"]
        assert main(["sweep", *args, "--scheduler", addr, "--out", str(tmp_path / "dask")]) == 0
        assert main(["sweep", *args, "--scheduler", "local", "--out",
                     str(tmp_path / "local")]) == 0
        with Client(addr, timeout=30) as c:  # the runs really went through the cluster
            assert c.run_on_scheduler(
                lambda dask_scheduler: "nomad-run" in dask_scheduler.task_prefixes)
        remote, local = rows_of(tmp_path / "dask"), rows_of(tmp_path / "local")
        assert len(remote) == 8 and all(r["status"] == "ok" for r in remote)
        assert remote == local
    finally:
        for p in reversed(procs):
            _stop(p)
        log.close()
    assert all(p.returncode is not None for p in procs)


def test_unreachable_scheduler_is_a_usage_error(world: Path, tmp_path: Path, capsys,
                                              monkeypatch) -> None:
    import dask

    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", f"tcp://127.0.0.1:{_free_port()}")
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        assert main(["sweep", str(world), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    assert "cannot connect" in capsys.readouterr().err


def test_row_params_leave_the_obstacles_out_and_old_huge_rows_still_read(tmp_path: Path
                                                                         ) -> None:
    params = {"robot": {"start": [0, 0]}, "obstacle": [{"polygon": [[0, 0]] * 9}] * 3,
              "map": {"file": "m.yaml", "tolerance": 0.03, "cells": [[1, 2]]}}
    assert sweep.row_params(params) == {"robot": {"start": [0, 0]},
                                        "map": {"file": "m.yaml", "tolerance": 0.03}}
    assert sweep.row_params(None) is None
    # runs.csv written before: a 300 KB params cell (beyond csv's default 128 KB limit)
    big = "x" * 300_000
    (tmp_path / "runs.csv").write_text(f"index,params\n0,{big}\n", encoding="utf-8")
    assert sweep.read_runs_csv(tmp_path / "runs.csv").rows == [{"index": "0", "params": big}]


def test_label_only_adds_a_column_when_given(world: Path) -> None:
    plain = sweep.plan_sweep([str(world)], seeds=1, controllers=["go-to-goal"])
    named = sweep.plan_sweep([str(world)], seeds=1, controllers=["go-to-goal"], label="A")
    assert "label" not in plain.columns and "label" not in plain.manifest()
    assert named.columns == [*plain.columns[:8], "label", *plain.columns[8:]]
    assert named.manifest()["label"] == "A" and named.tasks[0].key == plain.tasks[0].key
    with pytest.raises(UsageError, match="--label"):
        sweep.plan_sweep([str(world)], seeds=1, label="two\nlines")


# --------------------------------------------------------------------------- kept data


def keeping_runner(spec, seed, controller, out_dir):  # noqa: ANN001 (pool-side test hook)
    """A real run whose summary also carries (seed, controller) under the KEEP key."""
    from nomad_pymunk.batch.sweep.backends import KEEP
    from nomad_pymunk.sim import run_world

    summary = run_world(spec, seed, controller, out_dir)
    summary[KEEP] = (seed, controller)
    return summary


def test_what_a_runner_keeps_reaches_on_row_and_not_the_file(world: Path,
                                                            tmp_path: Path) -> None:
    """A runner's KEEP data travels from the worker to ``on_row`` beside its row, and is no
    cell of runs.csv: the rows equal those of the plain runner."""
    kw = dict(seeds=2, grid=["controller.C_OA=0.4,0.5"], controllers=["go-to-goal"])
    got: list[tuple[str, object]] = []
    plan = sweep.plan_sweep([str(world)], runner=keeping_runner, **kw)
    sweep.run_sweep(plan, tmp_path / "kept", workers=2, progress=False, log=lambda m: None,
                    on_row=lambda row, kept: got.append((row["index"], kept)))
    by_index = {t.index: t for t in plan.tasks}
    assert sorted(int(i) for i, _ in got) == list(range(4))
    assert all(k == (by_index[int(i)].seed, "go-to-goal") for i, k in got)
    sweep.run_sweep(sweep.plan_sweep([str(world)], **kw), tmp_path / "plain", workers=1,
                    progress=False, log=lambda m: None)

    def strip(rows: list[dict[str, str]]) -> list[dict[str, str]]:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]

    assert strip(rows_of(tmp_path / "kept")) == strip(rows_of(tmp_path / "plain"))
    header = (tmp_path / "kept" / "runs.csv").read_text(encoding="utf-8").splitlines()[0]
    assert "_kept" not in header


def test_a_run_its_controller_ended_says_why(world: Path, tmp_path: Path) -> None:
    """A controller's non-finite command ends its run (end_reason "error"): the row's error
    is the run's own message, not "run interrupted before its end"."""
    plan = sweep.plan_sweep([str(world)], seeds=1, grid=["controller.C_OA=0.4,0.5"],
                            controllers=["go-to-goal"], runner=nan_runner)
    out = tmp_path / "out"
    res = sweep.run_sweep(plan, out, workers=1, progress=False, log=lambda m: None)
    assert res.complete and res.errors == 1
    bad = [r for r in rows_of(out) if r["status"] == "error"]
    assert len(bad) == 1 and bad[0]["end_reason"] == "error"
    assert "returned a non-finite command" in bad[0]["error"], bad[0]["error"]
