"""docs/architecture.md lists every module of pso_mission/ with its job, under its layer."""

from __future__ import annotations

import ast
import re

from test_layers import PACKAGE, group_of, module_name

DOC = PACKAGE.parent / "docs" / "architecture.md"


def listed() -> dict[str, tuple[str, str]]:
    """``{path relative to pso_mission/: (group heading, job)}`` from the doc's module list."""
    text = DOC.read_text(encoding="utf-8")
    section = text.split("## Every module and its one job", 1)[1]
    entries: dict[str, tuple[str, str]] = {}
    heading = ""
    for line in section.splitlines():
        m = re.match(r"^### \d+\. (\w+)$", line)
        if m:
            heading = m.group(1)
            continue
        m = re.match(r"^- `([\w/]+\.py)`: (.+)$", line)
        if m:
            assert m.group(1) not in entries, f"{m.group(1)} is listed twice"
            entries[m.group(1)] = (heading, m.group(2))
    return entries


def test_every_module_is_listed_once_with_a_job_and_nothing_else():
    modules = {str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")}
    entries = listed()
    assert sorted(modules - set(entries)) == [], "add these modules to docs/architecture.md"
    assert sorted(set(entries) - modules) == [], "these are listed in docs/architecture.md but no longer exist"
    assert all(len(job.split()) >= 3 for _, job in entries.values())


def test_each_module_is_listed_under_its_layer():
    for rel, (heading, _) in listed().items():
        _, group = group_of(module_name(PACKAGE / rel))
        assert heading == group, f"{rel} is listed under {heading!r} but test_layers puts it in {group!r}"


def test_every_module_says_its_job_in_its_docstring():
    missing = [str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
               if not (ast.get_docstring(ast.parse(p.read_text(encoding="utf-8"))) or "").strip()]
    assert missing == []


def test_the_readme_diagram_names_functions_and_modules_that_exist():
    """Every ``module.name`` and ``path.py`` in the README's architecture diagram is in the code."""
    import importlib

    text = (PACKAGE.parent / "README.md").read_text(encoding="utf-8")
    block = text.split("## Architecture: the stages and the contract between them", 1)[1].split("```")[1]
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    by_last = {}
    for name in modules:
        by_last.setdefault(name.rsplit(".", 1)[-1], []).append(name)
    paths = re.findall(r"\b([a-z_]+(?:/[a-z_]+)*\.py)\b", block)
    assert paths and all((PACKAGE / p).is_file() for p in paths), paths
    checked = 0
    for ref, attr in re.findall(r"\b([a-z_]+(?:/[a-z_]+)*)\.([A-Za-z_]\w*)\b", block):
        if attr == "py" or ref == "plan":  # a file name; ``plan.problem``: the Plan value, not a module
            continue
        dotted = "pso_mission." + ref.replace("/", ".")
        candidates = [dotted] if dotted in modules else by_last.get(ref.rsplit("/", 1)[-1], [])
        assert len(candidates) == 1, f"{ref}.{attr}: which module is {ref}? {candidates}"
        module = importlib.import_module(candidates[0])
        assert hasattr(module, attr), f"the README's diagram names {ref}.{attr}, which {candidates[0]} does not have"
        checked += 1
    assert checked >= 10
