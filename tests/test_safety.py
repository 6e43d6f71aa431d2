"""Monte Carlo safety evidence on the shipped worlds (a small `nomad-sim safety`).

Every shipped world x SEEDS noise seeds, sonar and odometry noise forced on, ``fused``
(the tuned C_OA in force) and ``switching``, through the sweep machinery. Acceptance:

- zero collisions, for both controllers;
- at least 95% of the noisy fused runs keep ``min_clearance_m >= C_s - 0.05 m``.

On failure the message lists every offending run (world, seed, clearance) so the numbers
can be reported as measured; the thresholds are not to be weakened to make it pass.
"""

from __future__ import annotations

from pathlib import Path

import pytest

SEEDS = 4
KEEP_SHARE = 0.95
ROOT = Path(__file__).resolve().parents[1]


from nomad_pymunk.batch import safety as study  # noqa: E402


@pytest.fixture(scope="module")
def shipped_study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    out = tmp_path_factory.mktemp("safety")
    rows = study.run_study(study.shipped_world_paths(), SEEDS, ["fused", "switching"], out,
                           workers=2)
    return out, rows


def _describe(rows: list) -> str:
    return "\n".join(f"  {r.world} seed {r.seed} {r.controller}: min clearance "
                     f"{r.min_clearance_m:.3f} m (C_s {r.safety_distance_m}), collisions "
                     f"{r.collisions}, {r.end_reason}" for r in rows)


def test_every_run_completed(shipped_study: tuple[Path, list]) -> None:
    _, rows = shipped_study
    n_worlds = len(study.shipped_world_paths())
    assert len(rows) == n_worlds * SEEDS * 2
    bad = [r for r in rows if r.status != "ok"]
    assert not bad, "\n".join(f"{r.world} {r.seed} {r.controller}: {r.error}" for r in bad)


def test_noise_was_on_and_the_default_c_oa_in_force(shipped_study: tuple[Path, list]) -> None:
    """The study measures what it says: noise forced on, the default C_OA for fused."""
    out, _ = shipped_study
    import json

    from nomad_pymunk import worldfile
    from nomad_pymunk.batch import sweep

    rows = sweep.canonical_rows(out / "sweep")
    default_c_oa = worldfile.ControllerSpec().C_OA
    for r in rows:
        params = json.loads(r["params"])
        assert params["sonar"]["noise"] is True and params["odometry"]["noise"] is True
        assert params["controller"]["C_OA"] == default_c_oa, r["world"]


@pytest.mark.parametrize("controller", ["fused", "switching"])
def test_zero_collisions(shipped_study: tuple[Path, list], controller: str) -> None:
    _, rows = shipped_study
    hit = [r for r in rows if r.controller == controller and r.collisions > 0]
    assert not hit, f"{len(hit)} {controller} run(s) touched an obstacle:\n{_describe(hit)}"


def test_fused_keeps_the_safety_distance(shipped_study: tuple[Path, list]) -> None:
    _, rows = shipped_study
    fused = [r for r in rows if r.controller == "fused" and r.status == "ok"]
    below = [r for r in fused if r.margin < -study.TOLERANCE]
    share = 1 - len(below) / len(fused)
    assert share >= KEEP_SHARE, (
        f"only {share:.1%} of {len(fused)} noisy fused runs kept C_s - 0.05 m; below:\n"
        f"{_describe(below)}")


def test_report_is_written(shipped_study: tuple[Path, list]) -> None:
    out, rows = shipped_study
    path = study.write_report(rows, out, "test", {}, worst=2)
    text = path.read_text(encoding="utf-8")
    assert "| fused |" in text and "| switching |" in text and "## Worst runs" in text
    s = study.stats("fused", [r for r in rows if r.controller == "fused"])
    assert s.runs == len(study.shipped_world_paths()) * SEEDS


def test_stats_count_violations() -> None:
    """The figures themselves, on hand-made rows (a run 0.1 m inside C_s, one collision)."""
    base = dict(world="w", world_file="w.toml", family="shipped", controller="fused",
                status="ok", error="", reached_goal=True, end_reason="goal", time_s=1.0,
                safety_distance_m=0.5, c_oa=0.9)
    rows = [study.RunRow(index=0, seed=0, min_clearance_m=0.4, collisions=0, **base),
            study.RunRow(index=1, seed=1, min_clearance_m=0.48, collisions=0, **base),
            study.RunRow(index=2, seed=2, min_clearance_m=0.2, collisions=1, **base),
            study.RunRow(index=3, seed=3, min_clearance_m=0.9, collisions=0, **base)]
    s = study.stats("g", rows)
    assert (s.below_cs, s.below_cs_tol, s.collisions, s.runs_with_collision) == (3, 2, 1, 1)
    assert s.shortfall_max == pytest.approx(0.3)
    assert s.keep_share == pytest.approx(0.5)
    assert [r.index for r in study.worst_runs(rows, 2)] == [2, 0]


def test_success_is_the_truth_and_the_belief_is_counted_beside_it() -> None:
    """Hand-made rows: all four believed they reached the goal, one truly arrived; and a
    run in a doorway is judged against the C_s in force (its margin), not the world's."""
    base = dict(world="w", world_file="w.toml", family="office", controller="fused",
                status="ok", error="", reached_goal=True, end_reason="goal", time_s=1.0,
                safety_distance_m=0.5, c_oa=0.9, collisions=0)
    rows = [study.RunRow(index=i, seed=i, min_clearance_m=0.6, arrived=(i == 0), **base)
            for i in range(4)]
    rows.append(study.RunRow(index=4, seed=4, min_clearance_m=0.33, arrived=True,
                             safety_margin_m=0.01, **base))  # 0.32 m in force there
    s = study.stats("g", rows)
    assert (s.reached, s.believed, s.ok) == (2, 5, 5)
    assert s.below_cs == 0  # the doorway run kept the C_s in force
    line = study.table([s])[2]
    assert "| 40.0% (" in line and "| 100.0% |" in line


def test_a_recorded_run_writes_the_files_of_a_rerun(tmp_path: Path) -> None:
    """The worst-run pictures come from the sweep's own records, not a re-run: the run
    directory written from them is the one ``run_world`` writes (trajectory and events
    byte for byte, the summary but for its wall time), and so is the summary."""
    from nomad_pymunk import worldfile
    from nomad_pymunk.batch.sweep.backends import KEEP
    from nomad_pymunk.sim import run_world

    over = dict(worldfile.parse_override(s) for s in study.NOISE_SETS)
    spec = worldfile.load(worldfile.resolve_world("fig3-hidden-extent"), over)
    summary = study.recording_runner(spec, 5, "fused")
    kept = summary.pop(KEEP)
    kept.write(tmp_path / "kept")
    again = run_world(spec, 5, "fused", tmp_path / "rerun")
    for name in ("trajectory.csv", "events.jsonl"):
        assert ((tmp_path / "kept" / name).read_bytes()
                == (tmp_path / "rerun" / name).read_bytes()), name
    import json

    def no_wall(d: dict) -> dict:
        return {k: v for k, v in d.items() if k != "wall_time_s"}

    written = json.loads((tmp_path / "kept" / "summary.json").read_text(encoding="utf-8"))
    rerun = json.loads((tmp_path / "rerun" / "summary.json").read_text(encoding="utf-8"))
    assert no_wall(written) == no_wall(rerun)
    assert no_wall(summary) == no_wall(again) and KEEP not in summary


def _cells(index: int, controller: str, margin: float, collisions: int,
           status: str = "ok") -> dict[str, str]:
    """A runs.csv row (cells) with what parse_rows reads."""
    return {"index": str(index), "world": "w", "world_file": "w.toml", "seed": str(index),
            "controller": controller, "status": status, "error": "", "params": "{}",
            "extra": "{}", "reached_goal": "true", "end_reason": "goal", "time_s": "1.0",
            "min_clearance_m": repr(0.5 + margin), "safety_distance_m": "0.5",
            "collisions": str(collisions), "min_safety_margin_m": repr(margin)}


def test_the_worst_keeper_holds_exactly_the_worst_runs() -> None:
    """Rows in random order, two controllers, ties, an error row: what the keeper still
    holds at the end is worst_runs' pick per controller, nothing more."""
    import numpy as np

    rng = np.random.default_rng(3)
    cells = [_cells(i, ("fused", "switching")[i % 2], float(rng.choice([-0.1, 0.0, 0.2])
                                                             + rng.normal(0, 0.05)),
                    int(rng.random() < 0.1), "error" if i == 7 else "ok")
             for i in range(40)]
    keeper = study.WorstKeeper(3)
    for i in rng.permutation(len(cells)):
        keeper(cells[i], study.Recorded([], 0.0, "goal", {}, 16))
    rows = study.parse_rows(cells)
    want = {r.index for c in ("fused", "switching")
            for r in study.worst_runs([x for x in rows if x.controller == c], 3)}
    assert set(keeper.recorded) == want and 7 not in want
    assert study.WorstKeeper(0).recorded == {}


def test_every_generator_kind_is_its_own_family():
    """A generated office world is the office family, not "shipped" (the families were
    four names written out, without office)."""
    from nomad_pymunk.authoring import GENERATOR_KINDS
    from nomad_pymunk.authoring.generate import generate
    from nomad_pymunk.batch.safety import family_of

    for kind in GENERATOR_KINDS:
        assert family_of(generate(kind, 0, 3).name) == kind
    assert family_of("several") == family_of("warehouse") == "shipped"
