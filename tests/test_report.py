"""``nomad-sim report``: statistics, grouping, plot, and clear errors for bad directories."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from nomad_pymunk.batch import report, stats
from nomad_pymunk.batch.groups import group_stats
from nomad_pymunk.batch.results import load_results
from nomad_pymunk.cli.main import main

WORLD = """\
name = "tiny"
[robot]
start = [0.0, 0.0]
goal = [2.5, 0.0]
[sim]
time_limit = 12.0
[[obstacle]]
circle = { center = [1.5, 0.7], radius = 0.3 }
"""


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("report")
    (d / "tiny.toml").write_text(WORLD, encoding="utf-8")
    out = d / "out"
    assert main(["sweep", str(d / "tiny.toml"), "--seeds", "4", "--grid",
                 "controller.safety_distance=0.4,1.3", "--controller", "go-to-goal",
                 "--out", str(out), "--no-progress"]) == 0
    return out


def _wilson_by_hand(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return mid - half, mid + half


def test_wilson_is_scipys_and_matches_the_formula() -> None:
    assert stats.wilson(0, 6)[0] == 0.0 and stats.wilson(6, 6)[1] == 1.0  # exactly
    assert math.isclose(stats.wilson(0, 6)[1], 0.3903342879, abs_tol=1e-9)  # 6 / (6 + z^2)
    assert math.isclose(stats.wilson(6, 6)[0], 0.6096657121, abs_tol=1e-9)
    for k, n in ((0, 6), (6, 6), (1, 6), (3, 7), (8, 10), (50, 100)):
        lo, hi = _wilson_by_hand(k, n)
        got = stats.wilson(k, n)
        assert math.isclose(got[0], max(0.0, lo), abs_tol=1e-12), (k, n)
        assert math.isclose(got[1], min(1.0, hi), abs_tol=1e-12), (k, n)


def test_curvature_interval_stays_non_negative_where_t_does_not() -> None:
    xs = [0.001, 0.002, 0.001, 0.003, 5.0]  # one very curved path among straight ones
    assert stats.mean_ci(xs)[1][0] < 0  # the t interval: a negative curvature cost
    m, (lo, hi) = stats.positive_mean_ci(xs)
    assert m == pytest.approx(sum(xs) / 5)
    assert 0.0 <= min(xs) <= lo <= m <= hi <= max(xs)
    assert stats.positive_mean_ci(xs) == (m, (lo, hi))  # seeded: the same every time
    assert stats.positive_mean_ci([0.0, 0.0, 0.0]) == (0.0, (0.0, 0.0))
    assert math.isnan(stats.positive_mean_ci([0.5])[1][0])


def test_float_noise_prints_as_zero() -> None:
    assert report._f(2.7755575615628914e-17) == "0.000"
    assert report._f(-3e-12, ".2f") == "0.00"  # not -0.00
    assert report._f(2e-9, ".1e") == "2.0e-09"
    assert report._ci((-1e-17, 0.39)) == "[0.000, 0.390]"
    assert report.clean({"a": (1e-17, 0.5), "b": [-1e-10]}) == {"a": (0.0, 0.5), "b": [0.0]}


def test_wilson_matches_known_values() -> None:
    lo, hi = stats.wilson(8, 10)  # textbook: 0.490, 0.943
    assert math.isclose(lo, 0.4902, abs_tol=1e-3) and math.isclose(hi, 0.9433, abs_tol=1e-3)
    assert stats.wilson(0, 5)[0] == 0.0 and stats.wilson(5, 5)[1] == 1.0
    assert all(math.isnan(x) for x in stats.wilson(0, 0))


def test_mean_ci_is_student_t() -> None:
    m, (lo, hi) = stats.mean_ci([1.0, 2.0, 3.0])  # s = 1, t(0.975, 2) = 4.303
    assert m == 2.0 and math.isclose(hi - m, 4.3027 / math.sqrt(3), rel_tol=1e-3)
    assert math.isclose(m - lo, hi - m)
    assert math.isnan(stats.mean_ci([5.0])[1][0])


def test_groups_and_numbers(results: Path) -> None:
    res = load_results(results)
    stats = group_stats(res)
    assert [g.values for g in stats] == [{"controller.safety_distance": 0.4},
                                         {"controller.safety_distance": 1.3}]
    for g in stats:
        assert g.n == 4 and g.errors == 0 and g.controller == "go-to-goal"
    rows = [r for r in res.rows if r["controller.safety_distance"] == "1.3"]
    clear = sorted(float(r["min_clearance_m"]) for r in rows)
    assert math.isclose(stats[1].clearance_median, (clear[1] + clear[2]) / 2)
    below = sum(c < 1.3 for c in clear)
    assert stats[1].below_cs == below / 4 and below > 0  # go-to-goal passes within 1.3 m
    goal = sum(r["reached_goal"] == "true" for r in rows)
    assert stats[1].success == goal / 4 and stats[1].n_goal == goal


def test_report_prints_plots_and_writes_sorted_csv(results: Path, tmp_path: Path,
                                                   capsys) -> None:
    png, srt = tmp_path / "r.png", tmp_path / "sorted.csv"
    assert main(["report", str(results), "--plot", str(png), "--sorted-csv", str(srt)]) == 0
    out = capsys.readouterr().out
    assert "go-to-goal safety_distance=0.4" in out and "Wilson" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    lines = srt.read_text().splitlines()
    assert len(lines) == 9 and "wall_time_s" not in lines[0]
    assert main(["report", str(results), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data) == 2 and data[0]["n"] == 4


def test_plot_and_sorted_csv_make_missing_folders(results: Path, tmp_path: Path,
                                                  capsys) -> None:
    """``--plot a/b.png`` and ``--sorted-csv c/d.csv`` in missing folders exited 2 (``No such
    file or directory``) after printing the table, where ``plot -o`` makes them: now they
    are made (README). A figure format matplotlib has not (``--plot r.foo``) was a
    ValueError traceback after the table; now exit 2 before anything is printed or made,
    and so is a folder given for a file."""
    png, srt = tmp_path / "a" / "b" / "r.png", tmp_path / "c" / "d" / "s.csv"
    assert main(["report", str(results), "--plot", str(png), "--sorted-csv", str(srt)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(srt.read_text().splitlines()) == 9
    capsys.readouterr()
    assert main(["report", str(results), "--plot", str(tmp_path / "x" / "r.foo")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "unknown figure format '.foo'" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()
    for opt in ("--plot", "--sorted-csv"):
        assert main(["report", str(results), opt, str(tmp_path / "a")]) == 2
        out, err = capsys.readouterr()
        assert out == "" and f"{opt} {tmp_path / 'a'}: is a folder" in err


def test_bad_directories_exit_2(results: Path, tmp_path: Path, capsys) -> None:
    assert main(["report", str(tmp_path / "nope")]) == 2
    assert "no such directory" in capsys.readouterr().err
    bad = tmp_path / "bad"
    bad.mkdir()
    assert main(["report", str(bad)]) == 2
    assert "not a sweep results directory" in capsys.readouterr().err
    for name in ("sweep.json", "runs.csv"):
        (bad / name).write_bytes((results / name).read_bytes())
    lines = (bad / "runs.csv").read_text().splitlines(keepends=True)
    # a partial sweep with a torn last line
    (bad / "runs.csv").write_text("".join(lines[:4]) + lines[4][:30])
    assert main(["report", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "sweep incomplete: 3 of 8" in err and "torn" in err and "Traceback" not in err
    assert main(["report", str(bad), "--partial"]) == 0
    assert "PARTIAL: 3 of 8" in capsys.readouterr().out
    # a corrupt middle row and a corrupt manifest
    (bad / "runs.csv").write_text("".join(lines[:2]) + "1,2,3\n" + "".join(lines[3:]))
    assert main(["report", str(bad)]) == 2
    assert "runs.csv:3: corrupt row" in capsys.readouterr().err
    (bad / "runs.csv").write_text("".join(lines))
    (bad / "sweep.json").write_text("{not json")
    assert main(["report", str(bad)]) == 2
    assert "sweep.json: corrupt" in capsys.readouterr().err


def test_report_into_a_closed_pipe_is_quiet(results: Path) -> None:
    cmd = [sys.executable, "-m", "nomad_pymunk.cli.main", "report", str(results)]
    r, w = os.pipe()
    os.close(r)  # the reader is gone before anything is written
    try:
        proc = subprocess.run(cmd, stdout=w, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(w)
    assert proc.returncode == 0 and "Broken pipe" not in proc.stderr, proc.stderr
    head = subprocess.run(["bash", "-c", 'for i in 1 2 3 4 5 6; do "$@" --json; done | head -1'
                           '; echo "${PIPESTATUS[0]}" >&2', "x", *cmd],
                          capture_output=True, text=True, timeout=300)
    assert head.stdout == "[\n" and "Broken pipe" not in head.stderr, head.stderr
    assert head.stderr.strip() == "0"


def _sweep(world: Path, out: Path, *extra: str) -> None:
    assert main(["sweep", str(world), "--seeds", "2", "--controller", "go-to-goal",
                 "--out", str(out), "--no-progress", "--workers", "1", *extra]) == 0


def test_merged_sweeps_differing_only_by_set_are_labelled_apart(tmp_path: Path,
                                                                capsys) -> None:
    world = tmp_path / "tiny.toml"
    world.write_text(WORLD, encoding="utf-8")
    a, b = tmp_path / "a", tmp_path / "b"
    _sweep(world, a, "--set", "controller.C_OA=0.3")
    _sweep(world, b, "--set", "controller.C_OA=0.9")
    capsys.readouterr()
    assert main(["report", str(a), str(b), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    labels = [g["label"] for g in data]
    assert labels == ["go-to-goal C_OA=0.3", "go-to-goal C_OA=0.9"]
    assert [g["n"] for g in data] == [2, 2]
    assert main(["report", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "go-to-goal C_OA=0.3" in out and "go-to-goal C_OA=0.9" in out
    assert f"4 runs in {a} + {b}" in out
    # one directory alone: labelled as before (the --set value is the same for all runs)
    assert main(["report", str(a), "--json"]) == 0
    assert [g["label"] for g in json.loads(capsys.readouterr().out)] == ["go-to-goal"]


def test_sweep_label_is_kept_and_tells_merged_sweeps_apart(tmp_path: Path, capsys) -> None:
    world = tmp_path / "tiny.toml"
    world.write_text(WORLD, encoding="utf-8")
    a, b = tmp_path / "a", tmp_path / "b"
    _sweep(world, a, "--label", "before fix")
    _sweep(world, b, "--label", "after")
    assert json.loads((a / "sweep.json").read_text())["label"] == "before fix"
    header, first = (a / "runs.csv").read_text().splitlines()[:2]
    assert header.split(",")[8] == "label" and ",before fix," in first
    assert "label" not in (tmp_path / "tiny.toml").read_text()
    capsys.readouterr()
    assert main(["report", str(a), str(b), "--json"]) == 0
    labels = [g["label"] for g in json.loads(capsys.readouterr().out)]
    assert labels == ["before fix go-to-goal", "after go-to-goal"]
    # resuming under another label is another sweep: refused
    assert main(["sweep", str(world), "--seeds", "2", "--controller", "go-to-goal",
                 "--out", str(a), "--no-progress", "--label", "other"]) == 2
    assert "differs in: label" in capsys.readouterr().err


def test_report_of_a_sweep_of_a_world_with_500_polygons(tmp_path: Path, capsys) -> None:
    lines = [WORLD.replace("time_limit = 12.0", "time_limit = 2.0")]
    for i in range(500):  # 0.1 m squares on a 0.3 m lattice, well clear of the path
        x, y = -3.0 + 0.3 * (i % 25), 3.0 + 0.3 * (i // 25)
        lines.append(f"[[obstacle]]\npolygon = [[{x:.2f}, {y:.2f}], [{x + 0.1:.2f}, {y:.2f}], "
                     f"[{x + 0.1:.2f}, {y + 0.1:.2f}], [{x:.2f}, {y + 0.1:.2f}]]\n")
    world = tmp_path / "big.toml"
    world.write_text("\n".join(lines), encoding="utf-8")
    out = tmp_path / "out"
    assert main(["sweep", str(world), "--seeds", "1", "--controller", "go-to-goal",
                 "--out", str(out), "--no-progress", "--workers", "1"]) == 0
    assert max(len(line) for line in (out / "runs.csv").read_text().splitlines()) < 10_000
    row = load_results(out).rows[0]
    params = json.loads(row["params"])
    assert "obstacle" not in params and params["sim"]["time_limit"] == 2.0
    assert row["world_sha256"] and row["status"] == "ok"
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    assert "1 runs in" in capsys.readouterr().out


def test_below_c_s_counts_against_the_c_s_in_force(results: Path) -> None:
    """A run that came 0.35 m from an obstacle while a doorway lowered its C_s to 0.3 m
    (``min_safety_margin_m`` +0.05, in the ``extra`` cell) kept its C_s; one 0.05 m inside
    the lowered C_s did not. The share below C_s compared the clearance with the world's
    C_s (1.3 m here) and counted both."""
    res = load_results(results)
    rows = [dict(r) for r in res.rows if r["controller.safety_distance"] == "1.3"]
    for r, margin in zip(rows, (0.05, 0.05, 0.05, -0.05), strict=True):
        extra = json.loads(r["extra"] or "{}")
        r["min_clearance_m"] = "0.35"
        r["extra"] = json.dumps({**extra, "min_safety_margin_m": margin})
    res.rows[:] = rows
    (g,) = group_stats(res)
    assert g.below_cs == 0.25
    # a sweep written before the margin was kept: clearance against the world's C_s
    for r in rows:
        extra = json.loads(r["extra"])
        del extra["min_safety_margin_m"]
        r["extra"] = json.dumps(extra)
    (g,) = group_stats(res)
    assert g.below_cs == 1.0


def test_time_to_goal_is_over_the_runs_that_truly_arrived(results: Path) -> None:
    """A run that stopped at its goal estimate 5 m from the goal (reached, not arrived)
    counts in ``goal n`` (the belief, so labelled) but not in the time to goal."""
    res = load_results(results)
    rows = [dict(r) for r in res.rows if r["controller.safety_distance"] == "0.4"]
    assert all(r["reached_goal"] == "true" for r in rows)
    extra = json.loads(rows[0]["extra"] or "{}")
    rows[0]["extra"] = json.dumps({**extra, "arrived": False})
    rows[0]["time_to_goal_s"] = "0.1"
    res.rows[:] = rows
    (g,) = group_stats(res)
    assert g.n_goal == 4 and g.success == 0.75
    times = [float(r["time_to_goal_s"]) for r in rows[1:]]
    assert g.time_to_goal == pytest.approx(sum(times) / 3)


def test_report_json_keeps_a_label_that_says_nan(results: Path, tmp_path: Path,
                                                 capsys) -> None:
    """JSON has no NaN: the report writes null for the values, and only for them (it
    replaced the text "NaN" everywhere, so a label "NaN-check" came out "null-check")."""
    world = tmp_path / "tiny.toml"
    world.write_text(WORLD, encoding="utf-8")
    out = tmp_path / "nan"
    _sweep(world, out, "--label", "NaN-check")
    capsys.readouterr()
    assert main(["report", str(out), "--json"]) == 0
    (g,) = json.loads(capsys.readouterr().out)
    assert g["label"] == "NaN-check go-to-goal" and g["tag"] == "NaN-check"
