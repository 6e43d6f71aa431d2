"""The nomad-sim command as a user types it."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from nomad_pymunk.cli.main import main
from nomad_pymunk.worldfile import resolve_world, shipped_worlds


def nomad(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "nomad_pymunk.cli.main", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_run_a_shipped_world_by_name_writes_the_run(tmp_path):
    out = tmp_path / "demo"
    p = nomad("run", "point-obstacle", "--controller", "go-to-goal", "--out", str(out),
              "--set", "sim.time_limit=40")
    summary = json.loads((out / "summary.json").read_text())
    assert p.returncode == (0 if summary["arrived"] else 3), p.stderr
    assert "outcome      stopped at its goal estimate; truly" in p.stdout
    assert "clearance" in p.stdout
    assert summary["world"] == "point-obstacle" and summary["controller"] == "go-to-goal"
    assert summary["params"]["sim"]["time_limit"] == 40.0


def test_set_overrides_any_key(tmp_path, capsys):
    code = main(["run", "point-obstacle", "--controller", "go-to-goal", "--json",
                 "--set", "controller.C_OA=0.5", "--set", "robot.goal=[2.0, 1.0]",
                 "--set", "sim.time_limit=2"])
    assert code == 3  # the time limit ended it: not arrived
    s = json.loads(capsys.readouterr().out)
    assert s["params"]["controller"]["C_OA"] == 0.5
    assert s["params"]["robot"]["goal"] == [2.0, 1.0]
    assert s["end_reason"] == "time_limit"


@pytest.mark.parametrize("args, needle", [
    (["run", "no-such-world"], "no shipped world"),
    (["run", "point-obstacl"], "did you mean 'point-obstacle'"),
    (["run", "point-obstacle", "--set", "controller.C_AO=1"], "did you mean 'C_OA'"),
    (["run", "point-obstacle", "--set", "novalue"], "key.path=value"),
    (["run", "point-obstacle", "--set", "sonar.noise.x=1"], "sonar.noise: Input should be"),
    (["run", "point-obstacle", "--set", "robot.start.x=1"], "no element x in a list of 2"),
    (["run", "point-obstacle", "--set", "name.x=1"], "not a table"),
])
def test_user_mistakes_exit_2_without_traceback(args, needle):
    p = nomad(*args)
    assert p.returncode == 2
    assert needle in p.stderr
    assert "Traceback" not in p.stderr


def test_worlds_lists_every_shipped_world():
    p = nomad("worlds")
    assert p.returncode == 0
    names = [line.split()[0] for line in p.stdout.splitlines()]
    assert names == sorted(shipped_worlds())
    assert {"point-obstacle", "box", "several", "fig5-worst-case"} <= set(names)


def test_schema_is_json_schema_of_world_files():
    p = nomad("schema")
    schema = json.loads(p.stdout)
    assert schema["title"] == "nomad_pymunk world file"
    assert {"name", "robot"} <= set(schema["required"])
    assert "C_OA" in schema["$defs"]["ControllerSpec"]["properties"]


@pytest.mark.parametrize("args, needle", [
    (["run", "box", "--seed", "-3"], "a seed must be >= 0"),
    (["run", "box", "--every", "0", "--frames", "F"], "must be at least 1"),
    (["run", "box", "--time-limit", "nan"], "not a finite number"),
    (["run", "box", "--time-limit", "-5"], "must be > 0"),
    (["run", "box", "--out", "/proc/nomad-x"], "/proc/nomad-x"),
    (["run", "box", "--size", "abc", "--video", "V.mp4"], "WIDTHxHEIGHT"),
    (["replay", "RUN", "--every", "0"], "must be at least 1"),
    (["replay", "RUN", "--fps", "nan"], "not a finite number"),
    (["replay", "RUN", "--follow", "-1"], "must be > 0"),
    (["replay", "RUN", "--preset", "bogus"], "invalid choice"),
    (["replay", "RUN", "--video", "/proc/nomad-x.mp4"], "/proc/nomad-x.mp4: "),
    (["replay", "NOT_A_RUN", "--video", "V.mp4"], "not a finished run directory"),
    (["plot", "RUN", "-o", "p.xyz"], "unknown figure format"),
    (["plot", "RUN", "-o", "p.png", "--dpi", "0"], "must be at least 1"),
    (["plot", "missing.csv", "-o", "p.png"], "missing.csv: no such file or directory"),
    (["plot", "RUN", "-o", "p.png", "--dpi", "100000"], "--dpi 100000: at most 1200"),
    (["run", "box", "--out", ""], "--out: an empty path"),
    (["run", "box", "--video", "", "--time-limit", "1"], "--video: an empty path"),
    (["run", "box", "--set", "sonar.min_range=5", "--set", "sonar.max_range=1"],
     "min_range 5.0 m must be below max_range 1.0 m"),
    (["run", "box", "--set", "sonar.fov_deg=720"], "sonar.fov_deg"),
    (["replay", "RUN", "--video", "V.mp4", "--frames", "F", "--follow", "0.01"],
     "(--follow) is too small"),
    (["generate", "--count", "1", "--kind", "paper-random", "--clearance", "50", "--out", "G"],
     "nearest surface, less than 50 m"),
    (["render", "box", "-o", "/proc/nomad-w.png"], "/proc/nomad-w.png: "),  # not its .tmp
    (["generate", "--seed", "-1", "--out", "G"], "a seed must be >= 0"),
    (["generate", "--count", "1", "--clearance", "100", "--out", "G"], "no acceptable world"),
    (["sweep", "box", "--seeds", "0"], "must be at least 1"),
    (["tune", "--workers", "0"], "must be at least 1"),
    (["tune", "--offsets", "0,100"], "never comes within d_OA"),
    (["tune", "--detect", "100"], "beyond the sonar's reach"),
    (["tune", "--detect", "0.01"], "--detect 0.01 m: inside the 0.225 m robot"),
    (["tune", "--offsets", "a"], "--offsets 'a': could not convert"),
    (["tune", "--c-oa", ""], "--c-oa '': no values"),
    (["safety", "--out", "G", "--shipped", "--worst", "-1"], "--worst: must be >= 0"),
    (["sweep", "box", "--scheduler", "foo"], "expected an address like tcp://HOST:PORT"),
    (["replay", "TRUNCATED", "--video", "V.mp4"], "truncated"),
    (["replay", "NANROW", "--video", "V.mp4"], "not a finite number"),
])
def test_bad_arguments_exit_2_with_a_message(args, needle, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "box", "--out", str(run), "--time-limit", "1"]) == 3
    (tmp_path / "not-a-run").mkdir()
    import shutil

    for name in ("truncated", "nanrow"):
        shutil.copytree(run, tmp_path / name)
    lines = (run / "trajectory.csv").read_text().splitlines()
    (tmp_path / "truncated" / "trajectory.csv").write_text("\n".join(lines[:5]) + "\n")
    lines[3] = ",".join(["nan"] * len(lines[3].split(",")))
    (tmp_path / "nanrow" / "trajectory.csv").write_text("\n".join(lines) + "\n")
    subs = {"RUN": str(run), "NOT_A_RUN": str(tmp_path / "not-a-run"),
            "TRUNCATED": str(tmp_path / "truncated"), "NANROW": str(tmp_path / "nanrow"),
            "F": str(tmp_path / "f"), "G": str(tmp_path / "g"), "V.mp4": str(tmp_path / "v.mp4")}
    capsys.readouterr()
    assert main([subs.get(a, a) for a in args]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not list(tmp_path.glob("**/*.tmp*"))  # nothing half-written left behind
    assert not (tmp_path / "f").exists() and not (tmp_path / "v.mp4").exists()


def test_python_dash_m_reports_lazy_commands_errors_as_usage_errors(tmp_path):
    # Run as __main__, cli.py must still catch the UsageError the feature modules raise.
    for argv in (["-m", "nomad_pymunk.cli.main"], ["-m", "nomad_pymunk"]):
        p = subprocess.run([sys.executable, *argv, "render", str(tmp_path), "-o", "x.png"],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr


def test_edit_without_a_display_says_so(tmp_path):
    import os

    env = {**os.environ, "SDL_VIDEODRIVER": "dummy"}
    p = subprocess.run([sys.executable, "-m", "nomad_pymunk", "edit", str(tmp_path / "w.toml")],
                       capture_output=True, text=True, timeout=60, env=env)
    assert p.returncode == 2 and "no display available" in p.stderr


def _arrival_world(tmp_path, goal_x: float, wall: bool) -> str:
    """A straight 3 m drive; with ``wall``, a wall across the way at x = 2 m that the
    go-to-goal robot pushes against while its encoders keep counting to the goal."""
    obstacle = ("\n[[obstacle]]\npolygon = [[2.0, -2.0], [2.3, -2.0], [2.3, 2.0], [2.0, 2.0]]\n"
                if wall else "")
    f = tmp_path / "arrive.toml"
    f.write_text(f"""name = "arrive"
[robot]
start = [0.0, 0.0]
goal = [{goal_x}, 0.0]
[controller]
kind = "go-to-goal"
[odometry]
noise = false
[sonar]
noise = false
[sim]
time_limit = 40.0
{obstacle}""")
    return str(f)


def test_run_exit_code_and_words_say_the_truth(tmp_path, capsys):
    """A clean arrival exits 0 and says so; a robot whose odometry 'reaches' a goal behind a
    wall (the wheels slip, the encoders count on) is told apart: exit 3, not arrived."""
    assert main(["run", _arrival_world(tmp_path, 3.0, wall=False), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["reached_goal"] and s["arrived"] and s["final_goal_error_true_m"] < 0.2
    assert main(["run", _arrival_world(tmp_path, 3.0, wall=True)]) == 3
    out = capsys.readouterr().out
    assert "stopped at its goal estimate; truly" in out and "not arrived" in out


@pytest.mark.parametrize("args, needle", [
    (["safety", "--out", "S", "--seeds", "-1"], "must be at least 1"),
    (["safety", "--out", "S", "--kinds", "mazes"], "unknown kind 'mazes'"),
    (["safety", "--out", "S", "--kinds", "", "--count", "0"], "must be at least 1"),
])
def test_safety_study_bad_arguments_exit_2(args, needle, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "S").exists()


@pytest.mark.parametrize("command", [["run", "box"], ["replay", "RUN"], ["sweep", "box"],
                                     ["tune"], ["safety", "--out", "S"]])
def test_every_long_command_takes_progress_and_no_progress(command):
    from nomad_pymunk.cli.main import build_parser

    parser = build_parser()
    for flag, want in (("--progress", True), ("--no-progress", False)):
        assert parser.parse_args([*command, flag]).progress is want
    assert parser.parse_args(command).progress is None  # decided by the terminal later


@pytest.mark.parametrize("flag, bar", [("--progress", True), ("--no-progress", False)])
def test_safety_study_shows_its_sweep_bar_only_when_asked(flag, bar, tmp_path, capsys):
    """The study's sweep draws tqdm's bar on stderr with --progress, none with
    --no-progress (it used to take neither flag and never drew one)."""
    args = ["safety", "--out", str(tmp_path / "S"), "--kinds", "", "--worlds",
            str(resolve_world("box")), "--seeds", "1", "--controllers", "go-to-goal",
            "--worst", "0", flag]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert ("100%|" in err) is bar, err
    assert "sweep done: 1 runs" in err


def test_a_tuning_csv_with_a_word_for_a_number_names_its_row(tmp_path, capsys):
    """A C_OA that is not a number: exit 2 naming the file, the row and the column (it ended
    in a TypeError from sorting str against float)."""
    bad = tmp_path / "t.csv"
    bad.write_text("C_OA,min_clearance_m\n0.5,0.4\nx,y\n")
    assert main(["plot", str(bad), "-o", str(tmp_path / "p.png")]) == 2
    err = capsys.readouterr().err
    assert "row 3: C_OA = 'x'; expected a number" in err and "Traceback" not in err
    assert not (tmp_path / "p.png").exists()


def test_report_does_not_overwrite_the_sweeps_own_csv(tmp_path, capsys):
    """``report SWEEP --sorted-csv SWEEP/runs.csv`` is refused: it replaced the sweep's
    runs.csv with another layout, after which neither report nor a resumed sweep could read
    the folder."""
    out = tmp_path / "sw"
    assert main(["sweep", "box", "--seeds", "1", "--set", "sim.time_limit=2", "--out",
                 str(out), "--no-progress"]) == 0
    before = (out / "runs.csv").read_bytes()
    capsys.readouterr()
    assert main(["report", str(out), "--sorted-csv", str(out / "runs.csv")]) == 2
    assert "would overwrite runs.csv" in capsys.readouterr().err
    assert (out / "runs.csv").read_bytes() == before
    assert main(["report", str(out)]) == 0


@pytest.mark.parametrize("tmp, shown", [
    ("/proc/.x.png.26875.tmp", "/proc/x.png"),  # encoders, rundir: .NAME.PID.tmp
    ("/proc/.a.12345.tmp.gif", "/proc/a.gif"),  # videos: .STEM.PID.tmp.EXT
    ("d/.w.toml.ab12cd_9.tmp", "d/w.toml"),  # mkstemp: .NAME.XXXXXXXX.tmp
    ("g/.x.toml.tmp", "g/x.toml"),  # generate: .NAME.tmp
    ("/proc/x.png", "/proc/x.png"), (".hidden", ".hidden"),
])
def test_an_error_on_a_temporary_file_names_the_users_file(tmp, shown):
    from nomad_pymunk.cli.main import user_path

    assert user_path(tmp) == shown


def test_safety_checks_the_given_worlds_before_writing_generated_ones(tmp_path, capsys):
    """A bad ``--worlds`` file exits 2 before ``--kinds`` writes a world: OUT/worlds held a
    generated world after the error."""
    out = tmp_path / "study"
    assert main(["safety", "--out", str(out), "--kinds", "scattered", "--count", "1",
                 "--seeds", "1", "--worlds", str(tmp_path / "none.toml")]) == 2
    assert "none.toml" in capsys.readouterr().err
    assert not list(tmp_path.glob("study/**/*.toml"))
