"""The wheel a plain ``pip wheel .`` builds: scenarios and console script inside, no warning of our making.

The build runs on a copy of the tree in a temporary folder, so it leaves nothing
(``build/``, ``*.egg-info``) in the source tree.
"""

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: Warnings that come from the machine, not from the project (root user, PYTHONDONTWRITEBYTECODE, pip indexes).
ENVIRONMENT_WARNINGS = ("Running pip as the 'root' user", "byte-compiling is disabled",
                        "is ignored: it is neither a file nor a directory")


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    tree = tmp_path_factory.mktemp("tree") / "pso-mission"
    shutil.copytree(ROOT, tree, ignore=shutil.ignore_patterns(
        ".git", "__pycache__", "build", "dist", "*.egg-info", ".pytest_cache", ".hypothesis", ".venv"))
    out = tmp_path_factory.mktemp("wheel")
    before = sorted(p.name for p in ROOT.iterdir())
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-v", "-w", str(out), str(tree)],
        capture_output=True, text=True, timeout=600,
    )
    if proc.returncode != 0:
        pytest.fail(f"wheel build failed: {proc.stderr[-2000:]}")
    (path,) = out.glob("pso_mission-*.whl")
    return path, proc.stdout + proc.stderr, before


def test_wheel_ships_scenarios_and_entry_point(build):
    wheel, _, _ = build
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        for n in (1, 2, 3):
            assert f"pso_mission/scenarios/paper-{n}.json" in names
        entry = next(n for n in names if n.endswith("entry_points.txt"))
        assert "pso-mission = pso_mission.cli:main" in zf.read(entry).decode()
        metadata = zf.read(next(n for n in names if n.endswith("/METADATA"))).decode()
    assert re.search(r"^License-Expression: MIT$", metadata, re.M)
    repo_files = {p.relative_to(ROOT).as_posix() for p in (ROOT / "pso_mission").rglob("*.py")}
    assert repo_files <= names
    assert not any(n.startswith(("missions/", "pso_mission/missions/")) for n in names), "examples are not installed"


def test_the_build_prints_no_warning_of_the_projects_making(build):
    _, log, _ = build
    ours = [line for line in log.splitlines()
            if re.search(r"warn|deprecat|would be ignored", line, re.I) and not any(e in line for e in ENVIRONMENT_WARNINGS)]
    assert ours == []


def test_the_build_leaves_the_source_tree_alone(build):
    _, _, before = build
    assert sorted(p.name for p in ROOT.iterdir()) == before
