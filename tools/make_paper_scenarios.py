"""Write pso_mission/scenarios/paper-{1,2,3}.json (the built-in scenarios) from the paper's Table 4 (docs/model.md §6).

Run from the repository root: ``python tools/make_paper_scenarios.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

# (type, centre, radius, height I, height II, height III) -- docs/model.md §6, radii as printed.
TABLE4 = [
    ("square", (275, 575), 150, 800, 100, 600),
    ("square", (675, 575), 15, 900, 400, 600),
    ("square", (375, 1275), 150, 900, 300, 500),
    ("square", (625, 975), 150, 800, 300, 500),
    ("square", (1650, 575), 150, 900, 300, 300),
    ("square", (1275, 775), 150, 800, 150, 300),
    ("square", (600, 1700), 200, 900, 300, 300),
    ("square", (1700, 1600), 200, 800, 500, 1700),
    ("square", (975, 1075), 150, 900, 300, 1150),
    ("circle", (1500, 1200), 100, 500, 500, 500),
    ("circle", (900, 400), 100, 400, 250, 500),
    ("circle", (1200, 1400), 10, 400, 400, 400),
]

# Table 5 figures (docs/model.md §7), carried for side-by-side printing, never used to plan.
TABLE5 = {
    1: {"SPSA": [2065.91, 2758.22, 59.96, 25.63], "proposed": [1881.78, 2512.39, 54.61, 25.15]},
    2: {"SPSA": [2012, 2687, 58.41, 24.77], "proposed": [1419, 1895, 41.19, 23.57]},
    3: {
        "SPSA": [1833.16, 2447.47, 53.20, 25.52],
        "proposed (B)": [1849.80, 2469.69, 53.68, 25.61],
        "proposed (D)": [1649.94, 2202.8, 47.88, 25.09],
    },
}

# PX4 SITL's default home: local (0, 0, 0) of every paper scenario.
ORIGIN = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0}

DESCRIPTIONS = {
    1: "Paper scenario I: constant altitude 800 m (a 2D problem), tall obstacles.",
    2: "Paper scenario II: take off from the ground, serve at 800 m, low obstacles.",
    3: "Paper scenario III: as II with the user at (1650, 1900) and taller obstacles.",
}


def scenario(number: int) -> dict:
    start = [50, 50, 800] if number == 1 else [50, 50, 0]
    user = [1650, 1900, 0] if number == 3 else [1950, 1950, 0]
    obstacles = [
        {"type": kind, "center": list(centre), "radius": radius, "height": heights[number - 1]}
        for kind, centre, radius, *heights in TABLE4
    ]
    return {
        "format": "pso-mission-scenario",
        "version": 1,
        "name": f"paper-{number}",
        "description": DESCRIPTIONS[number],
        "origin": ORIGIN,
        "area_m": [[0, 2000], [0, 2000]],
        "start_enu": start,
        "user_enu": user,
        "altitude_m": 800,
        "altitude_limits_m": [800, 800],
        "channel": "paper",
        "requirement": {"min_plos": 0.83},
        "clearance_m": {"horizontal": 0, "vertical": 0},
        "speed_m_s": 46,
        "climb_limit_deg": 90,
        "energy": {"e0_j_per_m": 0.7, "e1_j": 0, "e2_j_per_m": 0, "mu0": 1},
        "obstacles": obstacles,
        "paper_table5": {
            "columns": ["energy_j", "distance_m", "time_s", "rate_mbps"],
            **TABLE5[number],
        },
    }


def main() -> None:
    out = Path(__file__).resolve().parent.parent / "pso_mission" / "scenarios"
    out.mkdir(parents=True, exist_ok=True)
    for number in (1, 2, 3):
        path = out / f"paper-{number}.json"
        path.write_text(json.dumps(scenario(number), indent=2) + "\n")
        print(f"wrote {path.relative_to(out.parent.parent)}")


if __name__ == "__main__":
    main()
