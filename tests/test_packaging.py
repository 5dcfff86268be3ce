"""The wheel a plain `pip install .` builds carries the scenarios and the console script."""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
        capture_output=True, text=True, timeout=300,
    )
    if proc.returncode != 0:
        pytest.fail(f"wheel build failed: {proc.stderr[-2000:]}")
    (path,) = out.glob("pso_mission-*.whl")
    return path


def test_wheel_ships_scenarios_and_entry_point(wheel):
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        for n in (1, 2, 3):
            assert f"pso_mission/missions/paper/paper-{n}.json" in names
        entry = next(n for n in names if n.endswith("entry_points.txt"))
        assert "pso-mission = pso_mission.cli:main" in zf.read(entry).decode()
    repo_files = {p.relative_to(ROOT).as_posix() for p in (ROOT / "pso_mission").rglob("*.py")}
    assert {f for f in repo_files} <= names
