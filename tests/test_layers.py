"""Imports flow one way: each group of modules imports only the groups below it.

The layers, bottom first (docs/architecture.md draws them; a group on a level imports
neither the other groups of its level nor anything above):

0. ``foundation``: ``errors``, ``atomic``, ``jsonfile``, ``progress``, the package root.
1. ``model/``: the frame (``geodesy.GeoPoint``), obstacles, link, serving region, energy.
2. ``planning/``: the plan contract (problem, result, trajectory), scenario files, the
   trajectory builder.
3. ``mavlink/``: mission items, the mission builder (plan -> items), mission files, the
   autopilot models (storage, flight time).
4. ``planners/``: the path planners (their cost may use the autopilots' flight time).
5. ``pipeline``, ``report``, ``sweep`` (the stages run in order); ``vehicle/`` (the
   ground side of the link).
6. ``sim/`` (the built-in vehicle, driven through the ground side in its trials);
   ``multi/`` (several users).
7. ``plot`` (figures of reports, flight logs and sweeps).
8. ``cli/`` and ``__main__``: the only code that prints and exits.

Every import counts: module level, inside functions, under ``TYPE_CHECKING``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "pso_mission"

LAYERS: tuple[tuple[tuple[str, tuple[str, ...]], ...], ...] = (
    (("foundation", ("errors", "atomic", "jsonfile", "progress", "")),),
    (("model", ("model",)),),
    (("planning", ("planning", "scenarios")),),
    (("mavlink", ("mavlink",)),),
    (("planners", ("planners",)),),
    (("pipeline", ("pipeline", "report", "sweep")), ("vehicle", ("vehicle",))),
    (("sim", ("sim",)), ("multi", ("multi",))),
    (("plot", ("plot",)),),
    (("cli", ("cli", "__main__")),),
)


def group_of(module: str) -> tuple[int, str]:
    """(level, group) of ``pso_mission.<...>``; the package root is ``foundation``."""
    parts = module.split(".")
    assert parts[0] == "pso_mission", module
    head = parts[1] if len(parts) > 1 else ""
    for level, groups in enumerate(LAYERS):
        for name, members in groups:
            if head in members:
                return level, name
    raise AssertionError(f"{module} is in no layer: add it to LAYERS in {Path(__file__).name} and to docs/architecture.md")


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(source: str, module: str, is_package: bool) -> set[str]:
    """Every ``pso_mission`` module ``source`` imports (relative imports resolved)."""
    package = module if is_package else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.add(target)
            # ``from .. import errors`` imports the submodule ``errors`` (a name, not a module: nothing more)
            found.update(f"{target}.{alias.name}" for alias in node.names if is_module(f"{target}.{alias.name}"))
    return {name for name in found if name == "pso_mission" or name.startswith("pso_mission.")}


def is_module(name: str) -> bool:
    """Whether ``pso_mission.a.b`` is a module or package of this tree."""
    parts = name.split(".")
    if parts[0] != "pso_mission":
        return False
    path = PACKAGE.joinpath(*parts[1:])
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def all_modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_the_import_reader_resolves_every_form():
    source = (
        "import os\n"
        "import pso_mission.model.world as w\n"
        "from .. import errors\n"
        "from ..model.geodesy import GeoPoint\n"
        "from .mission import MavCmd\n"
        "def f():\n"
        "    from ..planners import plan\n"
        "if False:\n"
        "    from pso_mission.cli import main\n"
    )
    got = imported_modules(source, "pso_mission.mavlink.files", is_package=False)
    assert got == {
        "pso_mission.model.world", "pso_mission", "pso_mission.errors", "pso_mission.model.geodesy",
        "pso_mission.mavlink.mission", "pso_mission.planners", "pso_mission.cli",
    }
    assert imported_modules("from . import files\n", "pso_mission.mavlink", is_package=True) == {
        "pso_mission.mavlink", "pso_mission.mavlink.files"}


def test_a_group_above_is_refused():
    level, _ = group_of("pso_mission.model.world")
    above, _ = group_of("pso_mission.planners.swarm")
    assert above > level


def test_every_module_is_in_a_layer():
    for path in all_modules():
        group_of(module_name(path))


@pytest.mark.parametrize("path", all_modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_go_only_down(path):
    module = module_name(path)
    level, group = group_of(module)
    wrong = []
    for target in sorted(imported_modules(path.read_text(encoding="utf-8"), module, path.name == "__init__.py")):
        t_level, t_group = group_of(target)
        if t_group != group and t_level >= level:
            wrong.append(f"{target} ({t_group}, level {t_level})")
    assert not wrong, f"{module} ({group}, level {level}) imports upward or sideways: {', '.join(wrong)}"


def test_geopoint_is_imported_from_geodesy_only():
    """``GeoPoint`` lives in ``model/geodesy.py``; ``mavlink.mission`` uses it but does not export it."""
    root = PACKAGE.parent
    wrong = []
    for path in sorted([*PACKAGE.rglob("*.py"), *(root / "tests").glob("*.py"), *(root / "tools").glob("*.py")]):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and any(a.name == "GeoPoint" for a in node.names):
                if not (node.module or "").endswith("geodesy"):
                    wrong.append(f"{path.relative_to(root)}:{node.lineno} from {'.' * node.level}{node.module}")
    assert not wrong, "import GeoPoint from pso_mission.model.geodesy: " + ", ".join(wrong)
