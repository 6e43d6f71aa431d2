"""Faults: interrupted and killed runs, corrupt run directories, hostile world files.

- Ctrl-C (SIGINT) to ``nomad-sim run ... --out D`` ends the run with what it has: exit
  130, complete final files, ``"complete": false`` in the summary, no ``*.partial`` left.
- ``kill -9`` mid-run leaves only ``*.partial`` streams: never a final name holding half a
  file, and :func:`~nomad_pymunk.sim.rundir.read_run` says the run was killed.
- A corrupt or partial run directory (truncated, garbled, invalid UTF-8, wrong JSON types,
  missing files) is reported by ``read_run`` with :class:`RunDirError` and by
  ``nomad-sim replay`` (and ``report`` once it exists) with exit 2 and a message, never a
  traceback.
- Nothing from a world file is executed or used as a path: hostile names (``../../x``,
  ``$(touch ...)``, absolute paths, NUL) create no file outside ``--out``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers import FIRST_ROWS_S
from hypothesis import given, note, settings
from hypothesis import strategies as st

from nomad_pymunk import worldfile
from nomad_pymunk.cli import main as cli
from nomad_pymunk.sim import Simulation, run_world
from nomad_pymunk.sim import rundir as runio
from nomad_pymunk.sim.rundir import EVENTS, SUMMARY, TRAJECTORY, RunDirError, read_run

FINAL = (SUMMARY, TRAJECTORY, EVENTS)

#: A long run: free space, the goal 2 km away (minutes of simulated time, seconds of wall).
LONG_WORLD = """\
name = "long"
[robot]
start = [0.0, 0.0]
goal = [2000.0, 0.0]
[sonar]
noise = true
[odometry]
noise = true
[sim]
time_limit = 100000.0
[[obstacle]]
circle = { center = [3.0, 2.0], radius = 0.3 }
"""


def nomad_sim(*args: str, cwd: Path | None = None) -> subprocess.Popen[str]:
    """Start ``nomad-sim ARGS`` as a subprocess (the installed console script's module)."""
    return subprocess.Popen([sys.executable, "-m", "nomad_pymunk.cli.main", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def in_process(*args: str) -> tuple[int, str, str]:
    """``cli.main(args)`` in this process: (exit code, stdout, stderr); raises only if the
    CLI does (which is what the tests look for)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(list(args))
    return code, out.getvalue(), err.getvalue()


def wait_for_rows(path: Path, timeout: float = FIRST_ROWS_S) -> None:
    """Until ``path`` has streamed some rows (a flush happened), or fail."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists() and path.stat().st_size > 2000:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} never grew: the run did not start streaming")


def check_final_files_whole(d: Path) -> None:
    """Every final-named file present parses completely (no half file under a final name)."""
    for name in FINAL:
        p = d / name
        if not p.exists():
            continue
        text = p.read_text(encoding="utf-8")
        if name == SUMMARY:
            assert isinstance(json.loads(text), dict)
        elif name == EVENTS:
            for line in text.splitlines():
                json.loads(line)
        else:
            list(runio.iter_records(p))
        assert text.endswith("\n"), f"{p} does not end in a newline: cut short"


@pytest.fixture
def long_world(tmp_path: Path) -> Path:
    p = tmp_path / "long.toml"
    p.write_text(LONG_WORLD, encoding="utf-8")
    return p


# --------------------------------------------------------------------------- interruptions


def test_sigint_mid_run_writes_an_incomplete_but_whole_run(tmp_path: Path,
                                                           long_world: Path) -> None:
    out = tmp_path / "run"
    proc = nomad_sim("run", str(long_world), "--out", str(out))
    try:
        wait_for_rows(out / (TRAJECTORY + ".partial"))
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(FINAL), names  # no *.partial, no temp file left
    check_final_files_whole(out)
    run = read_run(out)
    assert run.summary["complete"] is False
    assert run.summary["end_reason"] == "interrupted"
    assert run.events[-1]["type"] == "end" and run.events[-1]["reason"] == "interrupted"
    assert len(run.records) > 0
    # the summary and the trajectory tell the same story
    assert run.records[-1].t <= run.summary["time_s"]


def test_ctrl_c_inside_a_tick_stops_the_run_between_whole_ticks(tmp_path: Path,
                                                              long_world: Path) -> None:
    """Ctrl-C that lands after a tick has advanced the clock but before its record is
    written (here: from the progress watch, the tick's last step) used to leave summary.json
    one tick ahead of trajectory.csv, a run that read_run rightly calls truncated. Now the
    tick finishes, its row is written and the run stops there."""
    sim = Simulation(worldfile.load(long_world), 0)
    watch, calls = sim._progress.add, []

    def watch_then_ctrl_c(*sample: float) -> object:
        calls.append(1)
        if len(calls) == 20:
            os.kill(os.getpid(), signal.SIGINT)
        return watch(*sample)

    sim._progress.add = watch_then_ctrl_c  # type: ignore[method-assign]
    summary = sim.run(tmp_path / "run")
    assert summary["complete"] is False and summary["end_reason"] == "interrupted"
    run = read_run(tmp_path / "run")  # raises if the rows and the summary disagree
    assert len(run.records) == 20 == sim.ticks
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back


@pytest.mark.parametrize("delay", [0.0, 0.4, 1.5])
def test_kill_9_mid_run_leaves_only_partial_files(tmp_path: Path, long_world: Path,
                                                  delay: float) -> None:
    out = tmp_path / "run"
    out.mkdir()
    # an earlier complete run in the same directory: a rerun must not mix with it
    run_world(worldfile.load(worldfile.shipped_worlds()["point-obstacle"]), 0, None, out)
    assert (out / SUMMARY).exists()
    proc = nomad_sim("run", str(long_world), "--out", str(out))
    try:
        if delay:
            wait_for_rows(out / (TRAJECTORY + ".partial"))
            time.sleep(delay)
        else:  # as soon as the writer has opened its streams
            t0 = time.monotonic()
            while not (out / (TRAJECTORY + ".partial")).exists():
                assert time.monotonic() - t0 < 30
                time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        proc.kill()
    names = {p.name for p in out.iterdir()}
    assert not names & set(FINAL), f"final files after kill -9: {sorted(names)}"
    assert names <= {TRAJECTORY + ".partial", EVENTS + ".partial"}, sorted(names)
    with pytest.raises(RunDirError, match="killed"):
        read_run(out)
    # and a rerun into the same directory gives a whole run
    run_world(worldfile.load(worldfile.shipped_worlds()["point-obstacle"]), 0, None, out)
    assert sorted(p.name for p in out.iterdir()) == sorted(FINAL)
    assert read_run(out).summary["complete"] is True


def test_killed_run_directory_is_reported_by_replay(tmp_path: Path) -> None:
    out = tmp_path / "killed"
    out.mkdir()
    (out / (TRAJECTORY + ".partial")).write_text("t,x\n0.0,1", encoding="utf-8")
    code, _, err = in_process("replay", str(out), "--frames", str(tmp_path / "frames"))
    assert code == 2
    assert "killed" in err or "partial" in err or "summary.json" in err, err
    assert not (tmp_path / "frames").exists() or not any((tmp_path / "frames").iterdir())


# --------------------------------------------------------------------------- corrupt dirs


@pytest.fixture(scope="module")
def good_run() -> Iterator[Path]:
    """A small finished run directory to corrupt (copied per example)."""
    with tempfile.TemporaryDirectory() as d:
        spec = worldfile.load(worldfile.shipped_worlds()["several"], {"sim.time_limit": 4.0})
        run_world(spec, 3, None, Path(d) / "run")
        yield Path(d) / "run"


json_value = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False),
              st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=6,
)


@st.composite
def corruption(draw: st.DrawFn) -> tuple[str, str, Any]:
    """(file, operation, argument) of one corruption of a run directory."""
    name = draw(st.sampled_from(FINAL))
    op = draw(st.sampled_from(["truncate", "garble", "append", "delete", "empty", "dir",
                               "latin1", "summary-field"]))
    if op == "summary-field":
        key = draw(st.sampled_from(["world", "params", "seed", "time_s", "min_clearance_m",
                                    "complete", "controller", "safety_distance_m"]))
        return SUMMARY, op, (key, draw(json_value))
    if op in ("garble", "append"):
        return name, op, (draw(st.floats(0.0, 1.0)), draw(st.binary(min_size=1, max_size=16)))
    return name, op, draw(st.floats(0.0, 1.0))


def corrupt(d: Path, name: str, op: str, arg: Any) -> None:
    """Apply one corruption to the run directory ``d``."""
    p = d / name
    data = p.read_bytes()
    if op == "truncate":
        p.write_bytes(data[: int(arg * len(data))])
    elif op == "garble":
        at, blob = arg
        i = int(at * len(data))
        p.write_bytes(data[:i] + blob + data[i + len(blob):])
    elif op == "append":
        p.write_bytes(data + arg[1])
    elif op == "delete":
        p.unlink()
    elif op == "empty":
        p.write_bytes(b"")
    elif op == "dir":
        p.unlink()
        p.mkdir()
    elif op == "latin1":  # a non-UTF-8 byte inside the file
        i = int(arg * len(data))
        p.write_bytes(data[:i] + b"\xe9\xff" + data[i:])
    elif op == "summary-field":
        key, value = arg
        try:
            s = json.loads(data)
        except ValueError:
            return  # an earlier corruption left no JSON to set a field in
        if not isinstance(s, dict):
            return
        s[key] = value
        p.write_text(json.dumps(s), encoding="utf-8")


@settings(max_examples=60)
@given(st.lists(corruption(), min_size=1, max_size=2))
def test_corrupt_run_directory_is_reported_not_crashed(good_run: Path,
                                                       corruptions: list[Any]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "run"
        shutil.copytree(good_run, d)
        for name, op, arg in corruptions:
            if (d / name).is_file():
                corrupt(d, name, op, arg)
        try:
            run = read_run(d)
        except RunDirError as e:
            note(f"read_run: {e}")
            assert str(e).strip()
            code, _, err = in_process("replay", str(d), "--frames", str(Path(tmp) / "f"),
                                      "--every", "100000", "--no-progress")
            assert code == 2, err
            assert err.strip() and "Traceback" not in err
            return
        assert isinstance(run.summary, dict)
        code, _, err = in_process("replay", str(d), "--frames", str(Path(tmp) / "f"),
                                  "--every", "100000", "--no-progress")
        note(f"replay -> {code}: {err}")
        assert code in (0, 2), err
        if code == 2:
            assert err.strip()


@pytest.mark.parametrize("name", [TRAJECTORY, EVENTS])
def test_invalid_utf8_in_a_stream_is_a_run_dir_error(good_run: Path, tmp_path: Path,
                                                     name: str) -> None:
    """Pinned example of the property above: a non-UTF-8 byte in trajectory.csv or
    events.jsonl (a disk error, a file from elsewhere)."""
    d = tmp_path / "run"
    shutil.copytree(good_run, d)
    corrupt(d, name, "latin1", 0.5)
    with pytest.raises(RunDirError):
        read_run(d)


@pytest.mark.parametrize(("key", "value"), [("params", "0"), ("params", True),
                                            ("params", [1, 2]), ("world", {"a": 1}),
                                            ("time_s", float("inf"))])
def test_a_summary_field_of_the_wrong_type_is_a_corrupt_run(good_run: Path, tmp_path: Path,
                                                            key: str, value: Any) -> None:
    """Pinned examples of the property above that CI drew on a clean clone: ``params`` that
    is not an object crashed ``replay`` with a TypeError; an infinite ``time_s`` overflowed
    the row count check."""
    d = tmp_path / "run"
    shutil.copytree(good_run, d)
    corrupt(d, SUMMARY, "summary-field", (key, value))
    code, _, err = in_process("replay", str(d), "--frames", str(tmp_path / "f"),
                              "--every", "100000", "--no-progress")
    assert code == 2, err
    assert "Traceback" not in err
    assert f"'{key}'" in err and "summary.json" in err


def test_report_of_a_corrupt_sweep_directory(tmp_path: Path) -> None:
    """``nomad-sim report DIR`` on a garbage runs.csv: exit 2 with a message."""
    try:
        in_process("report", "--help")
    except SystemExit as e:
        if e.code != 0:
            pytest.skip("`nomad-sim report` does not exist yet")
    d = tmp_path / "sweep"
    d.mkdir()
    (d / "runs.csv").write_bytes(b"index,key,world\n0,abc\n\xff\xfe garbage\n")
    code, _, err = in_process("report", str(d))
    assert code == 2 and err.strip() and "Traceback" not in err


# --------------------------------------------------------------------------- hostile worlds

HOSTILE_NAMES = [
    "../../etc/x",
    "../outside",
    "/tmp/nomad-absolute-name",
    "$(touch PWNED)",
    "`touch PWNED`",
    "; touch PWNED #",
    "{0.__class__}%s%n",
    "a\u0000b",
    "..",
    "CON",
    "\u202eevil\u202d",
    "x" * 300,
]


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.mark.parametrize("name", HOSTILE_NAMES, ids=range(len(HOSTILE_NAMES)))
def test_world_name_is_never_a_path_or_a_command(tmp_path: Path, name: str,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    work = tmp_path / "work"
    (work / "deep" / "er").mkdir(parents=True)
    monkeypatch.chdir(work / "deep" / "er")
    world = work / "w.toml"
    world.write_text(
        f"name = {json.dumps(name)}\ndescription = {json.dumps(name)}\n"
        "[robot]\nstart = [0.0, 0.0]\ngoal = [2.0, 0.0]\n[sim]\ntime_limit = 3.0\n",
        encoding="utf-8")
    before = _tree(tmp_path)
    abs_target = Path("/tmp/nomad-absolute-name")
    abs_existed = abs_target.exists()
    out = work / "out"
    code, stdout, err = in_process("run", str(world), "--out", str(out), "--json")
    assert code in (0, 2, 3), err
    created = _tree(tmp_path) - before
    assert all(c == "work/out" or c.startswith("work/out/") for c in created), created
    assert not list(tmp_path.rglob("PWNED")) and not Path("PWNED").exists()
    assert abs_target.exists() == abs_existed
    if code == 0:
        assert sorted(p.name for p in out.iterdir()) == sorted(FINAL)
        assert json.loads((out / SUMMARY).read_text(encoding="utf-8"))["world"] == name


def test_hostile_name_through_validate_and_render(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """validate and render take the name as text only; render writes only -o."""
    monkeypatch.chdir(tmp_path)
    world = tmp_path / "w.toml"
    world.write_text('name = "../../$(touch PWNED)/x"\n[robot]\nstart = [0.0, 0.0]\n'
                     'goal = [2.0, 0.0]\n', encoding="utf-8")
    before = _tree(tmp_path)
    code, _, err = in_process("validate", str(world))
    assert code == 0, err
    code, _, err = in_process("render", str(world), "-o", str(tmp_path / "img.png"))
    assert code == 0, err
    assert _tree(tmp_path) - before == {"img.png"}


def test_world_file_cannot_run_code(tmp_path: Path) -> None:
    """TOML has no code, and no value is evaluated: Python-looking strings stay strings."""
    text = ('name = "__import__(\'os\').system(\'touch PWNED\')"\n'
            '[robot]\nstart = [0.0, 0.0]\ngoal = [2.0, 0.0]\n')
    spec = worldfile.loads(text)
    assert spec.name.startswith("__import__")
    with pytest.raises(worldfile.WorldFileError):
        worldfile.loads(text, overrides={"controller.C_OA": "__import__('os')"})
    assert not Path("PWNED").exists() and not (tmp_path / "PWNED").exists()


def test_environment_is_untouched_by_a_run(tmp_path: Path) -> None:
    """A run changes nothing in os.environ and writes nothing in the current directory."""
    env = dict(os.environ)
    cwd_before = set(os.listdir("."))
    run_world(worldfile.load(worldfile.shipped_worlds()["box"], {"sim.time_limit": 2.0}), 0, None,
              tmp_path / "r")
    assert dict(os.environ) == env
    assert set(os.listdir(".")) == cwd_before


def test_ctrl_c_in_the_tick_that_ends_the_run_keeps_its_end(tmp_path: Path) -> None:
    """Ctrl-C during the tick in which the controller declares its goal: that tick ends
    the run, which stays a goal reached (complete), not "interrupted"."""
    from helpers import world

    from nomad_pymunk.control.base import Action

    class DoneAtOnce:
        name = "done-at-once"

        def act(self, obs):  # noqa: ANN001
            if obs.t >= 0.5:
                os.kill(os.getpid(), signal.SIGINT)
                return Action(0.0, 0.0, done=True)
            return Action(0.1, 0.0)

    summary = Simulation(world(), 0, DoneAtOnce()).run(tmp_path / "run")
    assert summary["end_reason"] == "goal" and summary["complete"] is True
    assert read_run(tmp_path / "run").summary["end_reason"] == "goal"


def test_a_controller_exception_leaves_a_run_directory_that_says_why(tmp_path: Path) -> None:
    """A controller that raises: the exception goes on up, and the run directory is whole
    and says why (the summary's ``error``, an ``error`` event); both were empty."""
    from helpers import world

    class Raises:
        name = "raises"

        def act(self, obs):  # noqa: ANN001
            raise ValueError("no idea where I am")

    with pytest.raises(ValueError, match="no idea"):
        Simulation(world(), 0, Raises()).run(tmp_path / "run")
    run = read_run(tmp_path / "run")
    assert run.summary["end_reason"] == "error" and run.summary["complete"] is False
    assert run.summary["error"] == "ValueError: no idea where I am"
    assert [e for e in run.events if e["type"] == "error"][0]["message"] == run.summary["error"]
