"""The README's library example runs as printed (the ```python block of "Using it as a library")."""

from __future__ import annotations

import re
from pathlib import Path

from independent import collisions
from pso_mission.planning.contract import plan_from_metadata
from pso_mission.mavlink.files import read_mission
from pso_mission.report import read_report

README = Path(__file__).resolve().parent.parent / "README.md"


def library_example() -> str:
    section = README.read_text(encoding="utf-8").split("## Using it as a library", 1)[1].split("\n## ", 1)[0]
    (code,) = re.findall(r"```python\n(.*?)```", section, re.S)
    return code


def test_the_library_example_plans_and_writes_its_files(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(library_example(), "README.md", "exec"), namespace)
    out = capsys.readouterr().out
    assert "Mbit/s" in out and "mission items" in out
    outcome = namespace["outcome"]
    problem = namespace["problem"]
    # The files it wrote carry the plan it returned, and the plan serves the user.
    assert read_report(tmp_path / "serve.json").plan == outcome.plan
    assert plan_from_metadata(read_mission(tmp_path / "serve.plan").metadata) == outcome.plan
    end = outcome.plan.path_enu[-1]
    assert problem.service_region.satisfied(end)[0]
    assert collisions(problem.world, outcome.plan.path_enu) == []  # judged by shapely
