"""Regenerate the example city missions in ``missions/city/``.

    python tools/make_examples.py            # missions from missions/city/city.geojson
    python tools/make_examples.py --city     # also rebuild city.geojson itself (seeded)

The missions are written by the ``pso-mission plan`` command itself (through
``main(argv)``); the commands are printed, so every file can be reproduced by hand.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pso_mission.cli import main  # noqa: E402
from pso_mission.model.geodesy import GeoPoint, enu_to_geodetic  # noqa: E402

CITY = ROOT / "missions" / "city"
HOME = GeoPoint(47.397742, 8.545594, 488.0)  # PX4 SITL's default home (Zurich)
USER_ENU = (330.0, 345.0)  # a street crossing in the north-east of the city

# (name, out file, extra arguments)
MISSIONS = [
    ("open ground, two coordinates only", "open.plan", []),
    ("city, PX4, fence", "city-px4.plan", ["--obstacles", "city.geojson", "--fence"]),
    ("city, ArduPilot, Mission Planner file", "city-ardupilot.waypoints",
     ["--obstacles", "city.geojson", "--hold-s", "120", "--then", "rtl"]),
    ("city, ArduPilot, spline waypoints", "city-ardupilot-spline.plan",
     ["--obstacles", "city.geojson", "--autopilot", "ardupilot", "--spline", "--fence"]),
]


def _lonlat(points_enu) -> list[list[float]]:
    pts = np.asarray(points_enu, dtype=float)
    geo = enu_to_geodetic(np.column_stack([pts, np.zeros(len(pts))]), HOME)
    return [[round(float(lon), 8), round(float(lat), 8)] for lat, lon, _ in geo]


def _rect(cx, cy, w, d, angle_deg=0.0):
    a = math.radians(angle_deg)
    corners = np.array([[-w / 2, -d / 2], [w / 2, -d / 2], [w / 2, d / 2], [-w / 2, d / 2]])
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    return corners @ rot.T + [cx, cy]


def make_city(seed: int = 7) -> dict:
    """A few dozen buildings on a block grid north-east of home, heights 6-90 m."""
    rng = np.random.default_rng(seed)
    features = []
    block, street = 60.0, 24.0
    origin_x, origin_y = 120.0, 110.0  # a park around home
    index = 0
    for row in range(6):
        for col in range(6):
            cx = origin_x + col * (block + street) + block / 2
            cy = origin_y + row * (block + street) + block / 2
            if abs(cx - USER_ENU[0]) < 45 and abs(cy - USER_ENU[1]) < 45:
                continue  # the square where the user stands
            index += 1
            # Towers on the direct line from home force a detour; the rest at random.
            tall = (row, col) in ((1, 1), (0, 1), (2, 2)) or rng.uniform() < 0.15
            height = float(rng.uniform(66, 90) if tall else rng.uniform(6, 45))
            w, d = rng.uniform(30, 52), rng.uniform(30, 52)
            kind = rng.integers(0, 5)
            props = {"name": f"building {index}", "height": round(height, 1)}
            if kind == 0:  # an L-shaped building
                x0, y0 = cx - w / 2, cy - d / 2
                ring = np.array([[x0, y0], [x0 + w, y0], [x0 + w, y0 + d / 2], [x0 + w / 2, y0 + d / 2],
                                 [x0 + w / 2, y0 + d], [x0, y0 + d]])
                geometry = {"type": "Polygon", "coordinates": [_lonlat(np.vstack([ring, ring[:1]]))]}
            elif kind == 1:  # two wings: a MultiPolygon, height from OSM's building:levels
                a = _rect(cx - w / 4, cy, w / 2 - 3, d)
                b = _rect(cx + w / 4 + 1.5, cy, w / 2 - 3, d * 0.7)
                levels = max(2, int(height // 3))
                props = {"name": f"building {index}", "building:levels": str(levels)}
                geometry = {"type": "MultiPolygon",
                            "coordinates": [[_lonlat(np.vstack([a, a[:1]]))], [_lonlat(np.vstack([b, b[:1]]))]]}
            else:  # a rotated block
                ring = _rect(cx, cy, w, d, float(rng.uniform(-20, 20)))
                geometry = {"type": "Polygon", "coordinates": [_lonlat(np.vstack([ring, ring[:1]]))]}
            features.append({"type": "Feature", "properties": props, "geometry": geometry})
    for k, (x, y, r, h) in enumerate([(95.0, 230.0, 3.0, 35.0), (300.0, 80.0, 2.0, 70.0), (560.0, 420.0, 4.0, 50.0)]):
        features.append({"type": "Feature", "properties": {"name": f"mast {k + 1}", "radius": r, "height": h},
                         "geometry": {"type": "Point", "coordinates": _lonlat([[x, y]])[0]}})
    return {"type": "FeatureCollection", "features": features}


def user_latlon() -> str:
    lat, lon, _ = enu_to_geodetic(np.array([[*USER_ENU, 0.0]]), HOME)[0]
    return f"{lat:.7f},{lon:.7f}"


def main_(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--city", action="store_true", help="rebuild city.geojson too")
    args = parser.parse_args(argv)
    CITY.mkdir(parents=True, exist_ok=True)
    if args.city or not (CITY / "city.geojson").exists():
        (CITY / "city.geojson").write_text(json.dumps(make_city(), indent=1) + "\n")
    home = f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m:g}"
    os.chdir(CITY)  # relative names: the reports hold no path of this machine
    for title, out, extra in MISSIONS:
        report = out.rsplit(".", 1)[0] + ".report.json"
        argv = ["plan", "--home", home, "--user", user_latlon(), *extra, "--out", out, "--report", report]
        print(f"# {title} (in missions/city)\npso-mission {' '.join(argv)}")
        code = main(argv)
        if code:
            return code
    return 0


if __name__ == "__main__":
    sys.exit(main_())
