"""Scenario files: everything one planning problem needs, as JSON.

A scenario is a name and a :class:`~pso_mission.planning.contract.PlanProblem`. Its file is the
problem's dict of the plan contract (:meth:`PlanProblem.to_dict
<pso_mission.planning.contract.PlanProblem.to_dict>`, read by the same reader) with a format,
version, name and description beside it. Format (version 1), all lengths in metres in
the local ENU frame (x east, y north, z up) whose (0, 0, 0) is ``origin``::

    {
      "format": "pso-mission-scenario", "version": 1,
      "name": "paper-1", "description": "...",
      "origin": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0},
      "area_m": [[0, 2000], [0, 2000]],
      "start_enu": [50, 50, 800], "user_enu": [1950, 1950, 0],
      "altitude_m": 800,                      # serving altitude, local z of B (above the user)
      "altitude_limits_m": [800, 800],        # optional: endpoint altitude search range
      "channel": "paper" | {"preset": "default", "tx_power_w": 0.5, ...},
      "requirement": {"min_plos": 0.83} | {"min_rate_fraction": 0.97} | {"min_rate_mbps": 10},
      "clearance_m": {"horizontal": 0, "vertical": 0},
      "speed_m_s": 46, "climb_limit_deg": 90,
      "serving_margin_m": 0,                  # optional: endpoint this far inside the region
      "energy": {"e0_j_per_m": 0.7, "e1_j": 0, "e2_j_per_m": 0, "mu0": 1},
      "obstacles": [
        {"type": "square", "center": [275, 575], "radius": 150, "height": 800},
        {"type": "rectangle", "center": [0, 0], "size": [40, 20], "height": 30},
        {"type": "circle", "center": [1500, 1200], "radius": 100, "height": 500},
        {"type": "polygon", "vertices": [[0, 0], [10, 0], [0, 10]], "height": 12}
      ]
    }

``circle`` and ``cylinder`` are synonyms, as are ``polygon`` and ``prism``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from .contract import PlanProblem
from ..errors import FileFormatError, InputError
from ..jsonfile import read_json_file

__all__ = ["Scenario", "load_scenario", "scenario_names", "scenario_from_dict", "scenario_to_dict"]

FORMAT = "pso-mission-scenario"
VERSION = 1
#: Keys of a scenario file beside the problem's; ``paper_table5`` is the paper's results.
_OWN_KEYS = ("format", "version", "name", "description")
_EXTRA_KEYS = ("paper_table5",)


@dataclass(frozen=True)
class Scenario:
    """A named planning problem; see the module docstring for the file format.

    ``extra`` keeps what the file records beside the problem (the paper's Table 5).
    """

    name: str
    problem: PlanProblem
    description: str = ""
    extra: dict = field(default_factory=dict, compare=False)

    def with_problem(self, **changes: Any) -> "Scenario":
        """This scenario with some of its problem's fields changed."""
        return replace(self, problem=replace(self.problem, **changes))


def scenario_names() -> dict[str, Path]:
    """Built-in scenario names (file stem) and their files (package data of :mod:`pso_mission.scenarios`)."""
    root = resources.files("pso_mission.scenarios")
    files = sorted((p for p in root.iterdir() if p.name.endswith(".json")), key=lambda p: p.name)
    return {Path(p.name).stem: p for p in files if _looks_like_scenario(p)}


def _looks_like_scenario(path: Path) -> bool:
    try:
        return json.loads(path.read_text()).get("format") == FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name (``paper-1``) or a scenario JSON file by path."""
    text = str(name_or_path)
    names = scenario_names()
    if text in names:
        path = names[text]
    else:
        path = Path(text)
        if not path.suffix:
            known = ", ".join(names) or "none"
            raise InputError(f"unknown scenario {text!r}: use one of {known}, or a path to a scenario .json file")
        if not path.is_file():
            raise InputError(f"scenario file {text} does not exist: check the path")
    data = read_json_file(path, "scenario file")
    try:
        return scenario_from_dict(data)
    except FileFormatError as exc:
        raise FileFormatError(f"scenario file {path}: {exc}") from exc


def scenario_from_dict(data: Any) -> Scenario:
    """Validate and build a Scenario from parsed JSON; raises FileFormatError."""
    if not isinstance(data, Mapping):
        raise FileFormatError("a scenario must be a JSON object")
    if data.get("format") != FORMAT:
        raise FileFormatError(f"'format' must be {FORMAT!r}")
    if data.get("version") != VERSION:
        raise FileFormatError(f"unsupported scenario version {data.get('version')!r}: this tool reads version {VERSION}")
    if data.get("origin") is None:
        raise FileFormatError("missing origin {lat_deg, lon_deg, alt_m}")
    skip = set(_OWN_KEYS) | set(_EXTRA_KEYS)
    problem = PlanProblem.from_dict({k: v for k, v in data.items() if k not in skip})
    return Scenario(
        name=str(data.get("name", "unnamed")),
        problem=problem,
        description=str(data.get("description", "")),
        extra={k: data[k] for k in _EXTRA_KEYS if k in data},
    )


def scenario_to_dict(scenario: Scenario) -> dict:
    """The JSON form of a scenario (inverse of :func:`scenario_from_dict`)."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "name": scenario.name,
        "description": scenario.description,
        **scenario.problem.to_dict(),
        **scenario.extra,
    }
