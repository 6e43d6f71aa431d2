"""The README's Python API example runs as written.

The fenced ``python`` blocks between ``<!-- api:begin -->`` and ``<!-- api:end -->`` are
joined in order into one script and run in a fresh interpreter in a temporary directory
(the example writes a run directory there). Also checked: the public names import from the
top, and importing the package loads neither numpy nor pydantic.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def api_section() -> str:
    text = README.read_text(encoding="utf-8")
    begin, end = text.index("<!-- api:begin -->"), text.index("<!-- api:end -->")
    assert begin < end
    return text[begin:end]


def python_blocks(section: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```$", section, flags=re.S | re.M)


def clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def test_the_readme_example_runs(tmp_path: Path) -> None:
    blocks = python_blocks(api_section())
    assert blocks and "Simulation" in blocks[0] and "def act" in blocks[0]
    script = tmp_path / "example.py"
    script.write_text(blocks[0], encoding="utf-8")
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                       text=True, env=clean_env(), timeout=300)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 3, r.stdout
    # the sonar-aware go-to-goal gets round the box and arrives, with clearance > 0
    m = re.fullmatch(r"box True goal (\d+\.\d\d) m", lines[0])
    assert m and float(m.group(1)) > 0.0
    assert re.fullmatch(r"fused \d+ ticks; \w+", lines[1])
    assert lines[1] == f"fused {ticks(tmp_path / 'pole-run')} ticks; " + lines[1].split()[-1]
    assert re.fullmatch(r"\w+ t=\d+\.\d s true x=-?\d+\.\d\d m, odometry x=-?\d+\.\d\d m",
                        lines[2])
    assert (tmp_path / "pole-run" / "summary.json").exists()
    # and exactly what the README says it prints (it said 275 ticks and t=42.6 s for a
    # tree that printed 271 and 45.5 s)
    assert lines == shown_output(), (lines, shown_output())


def shown_output() -> list[str]:
    """The three lines the README says the example prints: the backquoted parts of its
    "It prints ..." sentence after the API section's first block."""
    text = README.read_text(encoding="utf-8")
    said = text[text.index("It prints `box "):]
    said = said[:said.index(")")]
    return re.findall(r"`([^`]+)`", said)


def ticks(run_dir: Path) -> int:
    """Rows of a run's trajectory.csv (one per control tick), counted independently."""
    return len((run_dir / "trajectory.csv").read_text().splitlines()) - 1


def test_public_names_import_from_the_top_and_stay_lazy() -> None:
    code = (
        "import sys, nomad_pymunk\n"
        "light = not ({'numpy', 'pydantic', 'pymunk'} & set(sys.modules))\n"
        "from nomad_pymunk import (Simulation, load_world, loads, generate, read_run,\n"
        "    Observation, Action, ControllerContext, Controller, Limits, TickRecord,\n"
        "    build_controller, controller_names, ENTRY_POINT_GROUP)\n"
        "from nomad_pymunk.sim import Simulation as S\n"
        "assert Simulation is S and ENTRY_POINT_GROUP == 'nomad_pymunk.controllers'\n"
        "assert 'fused' in controller_names() and 'vfh+' in controller_names()\n"
        "try:\n"
        "    nomad_pymunk.no_such_name\n"
        "except AttributeError as e:\n"
        "    assert 'no_such_name' in str(e)\n"
        "else:\n"
        "    raise SystemExit('no AttributeError')\n"
        "print(light)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=clean_env(), timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "True"


def test_the_readme_controller_package_runs_by_import_path(tmp_path: Path) -> None:
    """The README's ``mypkg`` as a user lays it out: the example's SonarGoToGoal saved as
    mypkg/sonar.py, the second block as mypkg/ctl.py, an empty __init__.py; then its first
    command, ``nomad-sim run box --controller mypkg.ctl:Careful``, with the parameter set.
    (The example's blocks were run as one script, where ctl.py's base class came from the
    block before it; pasted as its own file it raised NameError.)"""
    blocks = python_blocks(api_section())
    first = blocks[0]
    cls = first[first.index("class SonarGoToGoal"):first.index("\n\n\n", first.index(
        "class SonarGoToGoal"))]
    pkg = tmp_path / "mypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("", encoding="utf-8")
    header = first[:first.index("class SonarGoToGoal")]
    (pkg / "sonar.py").write_text(header + cls + "\n", encoding="utf-8")
    (pkg / "ctl.py").write_text(blocks[1], encoding="utf-8")
    env = dict(clean_env(), PYTHONPATH=str(tmp_path))
    r = subprocess.run([sys.executable, "-m", "nomad_pymunk.cli.main", "run", "box",
                        "--controller", "mypkg.ctl:Careful",
                        "--set", "controller.params.avoid=0.8", "--out", str(tmp_path / "r")],
                       cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode in (0, 3), r.stderr  # 3: ran, did not arrive (documented)
    assert "Careful" in (tmp_path / "r" / "summary.json").read_text()
