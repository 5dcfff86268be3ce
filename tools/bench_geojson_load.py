"""Load time and peak memory of a district-sized GeoJSON (OSM-export style), with a peer.

Makes a seeded district of ``--buildings`` buildings around a home (rectangles, L- and
U-shapes with many vertices, MultiPolygons with courtyards, heights as ``height``
numbers and strings, ``building:levels``, ``min_height``; like an OSM export converted
with osmtogeojson / ogr2ogr), writes it to a temporary file and times, in one run:

- ``pso_mission.model.geojson.load_obstacles_for_flight`` (what ``plan --obstacles`` does:
  checks, conversion to local metres, keeping the obstacles within the planning area);
- ``pso_mission.model.geojson.load_obstacles`` (every obstacle, no area);
- the peer: ``json.load`` + ``shapely.geometry.shape`` per feature + ``pyproj``-free
  ``pymap3d.geodetic2enu`` of every vertex at once (the usual hand-written loader).

Each is timed best of ``--repeat`` in this process (wall clock and CPU time of the
process, which a busy machine inflates less); peak memory is ``tracemalloc``'s peak
above the start of each load (Python allocations, numpy included).

    python tools/bench_geojson_load.py --buildings 10000
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pso_mission.model.geodesy import GeoPoint, enu_to_geodetic  # noqa: E402

HOME = GeoPoint(47.397742, 8.545594, 488.0)


def _lonlat(points_xy: np.ndarray, origin: GeoPoint) -> list[list[float]]:
    geo = enu_to_geodetic(np.column_stack([points_xy, np.zeros(len(points_xy))]), origin)
    return [[round(float(lon), 8), round(float(lat), 8)] for lat, lon, _ in geo]


def _shape(rng: np.random.Generator, cx: float, cy: float, size: float) -> np.ndarray:
    """A building footprint around (cx, cy): rectangle, L, U or a many-sided round tower."""
    kind = rng.integers(0, 4)
    w, d = size * rng.uniform(0.5, 1.0), size * rng.uniform(0.5, 1.0)
    if kind == 0:
        pts = [(0, 0), (w, 0), (w, d), (0, d)]
    elif kind == 1:
        pts = [(0, 0), (w, 0), (w, d / 2), (w / 2, d / 2), (w / 2, d), (0, d)]
    elif kind == 2:
        pts = [(0, 0), (w, 0), (w, d), (2 * w / 3, d), (2 * w / 3, d / 3), (w / 3, d / 3), (w / 3, d), (0, d)]
    else:
        n = int(rng.integers(12, 33))
        a = np.linspace(0, 2 * math.pi, n, endpoint=False)
        return np.column_stack([cx + w / 2 * np.cos(a), cy + w / 2 * np.sin(a)])
    angle = rng.uniform(0, math.pi)
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    return (np.asarray(pts, dtype=float) - (w / 2, d / 2)) @ rot.T + (cx, cy)


def make_district(n_buildings: int, seed: int = 0, origin: GeoPoint = HOME, spacing_m: float = 30.0) -> dict:
    """A FeatureCollection of ``n_buildings`` on a jittered grid centred on ``origin``."""
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(n_buildings))
    features = []
    for k in range(n_buildings):
        i, j = divmod(k, side)
        cx = (i - side / 2) * spacing_m + rng.uniform(-3, 3)
        cy = (j - side / 2) * spacing_m + rng.uniform(-3, 3)
        if abs(cx) < 40 and abs(cy) < 40:  # keep home's square open
            cx += 80
        props: dict = {"building": "yes", "osm_id": f"way/{1000000 + k}"}
        style = rng.integers(0, 5)
        if style == 0:
            props["height"] = round(float(rng.uniform(6, 60)), 1)
        elif style == 1:
            props["height"] = f"{rng.uniform(6, 60):.1f}"
        elif style == 2:
            props["height"] = f"{rng.uniform(6, 60):.0f} m"
            props["min_height"] = "3"
        else:
            props["building:levels"] = str(int(rng.integers(1, 12)))
        outer = _shape(rng, cx, cy, 20.0)
        ring = _lonlat(outer, origin)
        if k % 10 == 9:  # a MultiPolygon: two parts, the first with a courtyard
            hole = _lonlat((outer - outer.mean(axis=0)) * 0.3 + outer.mean(axis=0), origin)
            part = _lonlat(_shape(rng, cx + 12, cy + 12, 6.0), origin)
            hole = hole[::-1]
            geometry = {"type": "MultiPolygon", "coordinates": [[ring + ring[:1], hole + hole[:1]], [part + part[:1]]]}
        else:
            geometry = {"type": "Polygon", "coordinates": [ring + ring[:1]]}
        features.append({"type": "Feature", "id": props["osm_id"], "properties": props, "geometry": geometry})
    return {"type": "FeatureCollection", "features": features}


def _peer(path: Path, origin: GeoPoint):
    import pymap3d
    import shapely.geometry

    with open(path, encoding="utf-8") as handle:
        data = json.load(handle)
    shapes = [shapely.geometry.shape(f["geometry"]) for f in data["features"]]
    coords = np.concatenate([np.asarray(
        g.exterior.coords if g.geom_type == "Polygon" else g.geoms[0].exterior.coords) for g in shapes])
    e, n, _ = pymap3d.geodetic2enu(coords[:, 1], coords[:, 0], origin.alt_m, origin.lat_deg, origin.lon_deg, origin.alt_m)
    return shapes, e, n


def _measure(fn, repeat: int) -> tuple[float, float, float, object]:
    best = best_cpu = math.inf
    result = None
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = fn()
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - start_cpu)
    tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    fn()
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    return best, best_cpu, peak / 2**20, result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--buildings", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--keep", metavar="FILE.geojson", help="also write the district here")
    args = parser.parse_args(argv)

    from pso_mission.model.geojson import load_obstacles, load_obstacles_for_flight

    district = make_district(args.buildings, args.seed)
    text = json.dumps(district)
    if args.keep:
        Path(args.keep).write_text(text)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "district.geojson"
        path.write_text(text)
        size_mb = path.stat().st_size / 1e6
        user = enu_to_geodetic(np.array([[600.0, 450.0, 0.0]]), HOME)[0]
        user_point = GeoPoint(float(user[0]), float(user[1]), HOME.alt_m)
        rows = []
        t, cpu, mem, loaded = _measure(lambda: load_obstacles_for_flight(path, HOME, user_point), args.repeat)
        rows.append(("load_obstacles_for_flight (plan)", t, cpu, mem,
                     f"{len(loaded.obstacles)} kept, {loaded.n_ignored} outside the area"))
        t, cpu, mem, every = _measure(lambda: load_obstacles(path, HOME), args.repeat)
        rows.append(("load_obstacles (all)", t, cpu, mem, f"{len(every)} obstacles"))
        t, cpu, mem, peer = _measure(lambda: _peer(path, HOME), args.repeat)
        rows.append(("peer: json + shapely.shape + pymap3d", t, cpu, mem, f"{len(peer[0])} shapes, no checks"))
    print(f"district: {args.buildings} buildings, {size_mb:.1f} MB GeoJSON, seed {args.seed}; best of {args.repeat}")
    print(f"{'loader':40}{'wall (s)':>10}{'CPU (s)':>10}{'peak (MiB)':>12}  result")
    for name, t, cpu, mem, note in rows:
        print(f"{name:40}{t:>10.3f}{cpu:>10.3f}{mem:>12.1f}  {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
