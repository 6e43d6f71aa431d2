"""The loop end to end: end conditions, run directory, determinism, honesty."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
from helpers import Scripted, box, circle, world

from nomad_pymunk.control.base import Observation
from nomad_pymunk.sim import Simulation, run_world
from nomad_pymunk.sim import rundir as runio


def test_go_to_goal_reaches_goal_in_free_space():
    s = run_world(world(), seed=0, controller="go-to-goal")
    assert s["reached_goal"] and s["end_reason"] == "goal"
    assert s["final_goal_error_true_m"] < 0.15
    assert 4.8 < s["path_length_m"] < 5.2
    assert s["curvature_cost"] < 0.05  # a straight line


def test_stuck_robot_is_detected():
    spec = world([box(1.0, -2.0, 1.2, 2.0)], sim={"stuck_time": 5.0})
    s = run_world(spec, 0, "go-to-goal")
    assert s["end_reason"] == "stuck" and not s["reached_goal"]
    assert s["collisions"] >= 1 and s["min_clearance_m"] > 0.0


def test_time_limit_ends_the_run():
    s = run_world(world(sim={"time_limit": 3.0}), 0, "go-to-goal")
    assert s["end_reason"] == "time_limit" and s["time_s"] == 3.0


class _Recorder:
    """Wraps a controller; keeps every observation it is handed."""

    def __init__(self, inner):
        self.inner, self.name, self.seen = inner, inner.name, []

    def act(self, obs):
        self.seen.append(obs)
        return self.inner.act(obs)


def controller_pose_is_odometry(sim: Simulation, ticks: int) -> bool:
    """Run ``ticks`` control ticks and say whether every observation handed to the
    controller carried exactly the odometry's pose taken before that tick (world frame, m,
    rad), never the body's. The world must localise by odometry (no mapped obstacles), so
    the pose estimate is the odometry pose itself; with noise on the two differ within a
    few ticks, so a controller handed the true pose is caught."""
    assert sim.localizer.mcl is None, "an MCL world hands over the estimate, not odometry"
    rec = _Recorder(sim.controller)
    sim.controller = rec
    before = []
    for _ in range(ticks):
        before.append(sim.odometry.pose)  # what the controller may see this tick
        sim.tick()
    assert len(rec.seen) == ticks
    return all(obs.pose == odo for obs, odo in zip(rec.seen, before, strict=True))


def _drifting_sim() -> Simulation:
    """Odometry noise on, a constant curved drive: after 60 ticks (6 s) the odometry is
    millimetres to centimetres off the truth."""
    return Simulation(world(noise=True), 3, Scripted(0.4, 0.2))


def test_observation_carries_no_ground_truth():
    names = {f.name for f in dataclasses.fields(Observation)}
    # range_sigma and range_quantum: the sonar's datasheet accuracy, like fov and max_range
    assert names == {"t", "ranges", "bearings", "fov", "min_range", "max_range",
                     "turret_radius", "fresh", "pose", "goal", "goal_tolerance",
                     "range_sigma", "range_quantum"}
    sim = _drifting_sim()
    assert controller_pose_is_odometry(sim, 60)
    # the check is not vacuous: by then odometry and truth have parted
    assert sim.odometry.pose != sim.robot.pose
    assert math.dist(sim.odometry.pose[:2], sim.robot.pose[:2]) < 0.5


def test_a_planted_ground_truth_leak_is_caught(monkeypatch):
    """The check above fails when observe() hands the controller the body's true pose."""
    honest = Simulation.observe

    def leaky(self: Simulation) -> Observation:
        return dataclasses.replace(honest(self), pose=self.robot.pose)

    monkeypatch.setattr(Simulation, "observe", leaky)
    assert not controller_pose_is_odometry(_drifting_sim(), 60)


def test_a_leak_through_the_localiser_is_caught(monkeypatch):
    """Likewise when the localiser returns the true pose instead of the odometry's."""
    sim = _drifting_sim()
    monkeypatch.setattr(sim.localizer, "update",
                        lambda odom, ranges, fresh: (sim.robot.pose, math.nan))
    assert not controller_pose_is_odometry(sim, 60)


def test_run_directory_contents(tmp_path):
    spec = world([circle(2.5, 1.0, 0.2)])
    s = run_world(spec, 0, "go-to-goal", out_dir=tmp_path)
    run = runio.read_run(tmp_path)
    assert run.summary == json.loads(json.dumps(s, default=str))
    for key in ("world", "seed", "controller", "reached_goal", "time_s", "wall_time_s",
                "min_clearance_m", "safety_distance_m", "collisions", "replans",
                "path_length_m", "curvature_cost", "final_goal_error_true_m",
                "final_goal_error_odom_m", "params"):
        assert key in run.summary
    assert run.summary["params"]["controller"]["C_OA"] == 0.9
    assert len(run.records) == round(s["time_s"] * 10)
    clear = np.array([r.clearance for r in run.records])
    assert clear.min() >= s["min_clearance_m"] - 1e-9
    # eq. (5): J_s is the minimum squared distance; the per-step minimum is no larger than
    # the minimum over the tick records, and within one tick's travel (< 5.1 cm) of it.
    assert s["J_s"] <= clear.min() ** 2
    assert clear.min() - np.sqrt(s["J_s"]) < 0.051
    assert run.events[-1]["type"] == "end"
    assert not list(tmp_path.glob("*.partial"))


def test_same_seed_same_bytes(tmp_path):
    spec = world([box(2.0, 0.3, 2.6, 1.2)], noise=True)
    for d in ("a", "b", "c"):
        run_world(spec, 7 if d != "c" else 8, "go-to-goal", out_dir=tmp_path / d)
    for name in ("trajectory.csv", "events.jsonl"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert (tmp_path / "a" / "trajectory.csv").read_bytes() != (
        tmp_path / "c" / "trajectory.csv").read_bytes()
    sa, sb = (json.loads((tmp_path / d / "summary.json").read_text()) for d in "ab")
    sa.pop("wall_time_s"), sb.pop("wall_time_s")  # the one wall-clock field
    assert sa == sb


def test_interrupted_run_writes_what_it_has(tmp_path):
    class Interrupting(Scripted):
        def act(self, obs):
            if obs.t >= 2.0:
                raise KeyboardInterrupt
            return super().act(obs)

    s = Simulation(world(), 0, Interrupting(0.3)).run(tmp_path)
    assert s["complete"] is False and s["end_reason"] == "interrupted"
    run = runio.read_run(tmp_path)
    assert run.summary["complete"] is False
    assert len(run.records) == 20


def test_killed_run_leaves_no_half_final_file(tmp_path):
    # A writer that never finishes (the process was killed): only .partial files remain,
    # and reading the directory says so instead of crashing.
    w = runio.RunWriter(tmp_path, 16)
    sim = Simulation(world(), 0, "go-to-goal")
    for _ in range(300):
        w.tick(sim.tick())
    w._traj.flush()
    assert not (tmp_path / "trajectory.csv").exists()
    try:
        runio.read_run(tmp_path)
    except runio.RunDirError as e:
        assert "killed" in str(e)
    else:
        raise AssertionError("a killed run must be reported")


def test_a_non_finite_command_ends_the_run_as_an_error(tmp_path):
    from nomad_pymunk.control.base import Action

    class Broken(Scripted):
        def act(self, obs):
            return Action(float("nan"), 0.0) if obs.t >= 1.0 else super().act(obs)

    s = Simulation(world(), 0, Broken(0.3)).run(tmp_path)
    assert s["end_reason"] == "error" and s["complete"] is False
    assert "non-finite command" in s["error"]
    run = runio.read_run(tmp_path)
    assert run.events[-2]["type"] == "error" and run.summary["error"] == s["error"]
    assert len(run.records) == 10  # what came before is kept


def test_the_controller_cannot_bend_the_sonar_geometry():
    class Vandal(Scripted):
        def act(self, obs):
            obs.bearings[:] = 0.0
            return super().act(obs)

    sim = Simulation(world(), 0, Vandal(0.1))
    try:
        sim.tick()
    except ValueError:
        pass
    assert sim.sonar.bearings[4] != 0.0


def test_fused_runs_are_byte_identical_too(tmp_path):
    from nomad_pymunk.worldfile import load, resolve_world

    spec = load(resolve_world("fig6-noisy"))
    for d in ("a", "b"):
        run_world(spec, 5, "fused", out_dir=tmp_path / d)
    for name in ("trajectory.csv", "events.jsonl"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_time_to_goal_is_the_truths():
    """A controller that declares its goal reached at once, 5 m short: the run ends
    ``goal`` (the belief) but did not arrive, so it has no time to goal; one that truly
    arrives has its time."""
    from nomad_pymunk.control.base import Action

    class Liar:
        name = "liar"

        def act(self, obs):
            return Action(0.0, 0.0, done=True)

    spec = world(robot={"start": [0.0, 0.0], "goal": [5.0, 0.0]})
    s = Simulation(spec, 0, Liar()).run()
    assert s["end_reason"] == "goal" and s["reached_goal"] and not s["arrived"]
    assert s["time_to_goal_s"] is None
    s = Simulation(spec, 0, "go-to-goal").run()
    assert s["arrived"] and s["time_to_goal_s"] == s["time_s"] > 10.0
