"""Planning time and peak memory of ``plan`` over a 10,000-building district with terrain.

Writes a seeded district (``tools/bench_geojson_load.make_district``: OSM-style
buildings on a 30 m grid around home) and a hilly DEM covering it (a GeoTIFF in UTM
32N, 10 m pixels, three hills up to 90 m), then runs, each in its own process so that
peak memory is the process's own (``ru_maxrss``):

- ``plan --obstacles district.geojson --terrain dem.tif --out m.plan`` (this work),
- the peer in the same run: the same command without ``--terrain`` (flat ground).

It prints, per variant, the whole command's wall and CPU time (on a shared machine the
CPU time is the steadier figure), the planner's own (wall) time, the
terrain step (DEM read, grid, buildings on the ground), the peak RSS, the cells and
buildings kept, and the lowest height above the DEM along the flown path checked with
rasterio's own ``sample`` of the file (nearest pixel, an independent reader).

    nice -n 10 python tools/bench_terrain.py --buildings 10000
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from bench_geojson_load import HOME, make_district  # noqa: E402

from pso_mission.model.geodesy import enu_to_geodetic  # noqa: E402

USER_ENU = (600.0, 450.0)


def write_hilly_dem(path: Path, half_m: float) -> None:
    import rasterio
    from affine import Affine
    from rasterio.crs import CRS
    from rasterio.warp import transform

    utm = CRS.from_epsg(32632)
    (x,), (y,) = transform(CRS.from_epsg(4326), utm, [HOME.lon_deg], [HOME.lat_deg])
    pixel = 10.0
    n = int(2 * half_m / pixel) + 4
    west, north = x - half_m - 2 * pixel, y + half_m + 2 * pixel
    cols, rows = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5)
    e = west + cols * pixel - x
    nn = north - rows * pixel - y
    z = HOME.alt_m + 0.02 * e
    for cx, cy, h, s in ((300.0, 250.0, 90.0, 120.0), (-400.0, 500.0, 60.0, 200.0), (800.0, -300.0, 40.0, 150.0)):
        z = z + h * np.exp(-((e - cx) ** 2 + (nn - cy) ** 2) / (2 * s**2))
    profile = dict(driver="GTiff", width=n, height=n, count=1, dtype="float32", crs=utm,
                   transform=Affine(pixel, 0.0, west, 0.0, -pixel, north), nodata=-9999.0)
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(z.astype("float32"), 1)


def run_variant(folder: Path, terrain: bool) -> dict:
    """One ``plan`` in this process; prints a JSON line of its figures."""
    from pso_mission.cli import main

    lat, lon, _ = enu_to_geodetic(np.array([[*USER_ENU, 0.0]]), HOME)[0]
    report = folder / ("t.json" if terrain else "f.json")
    argv = ["plan", "--home", f"{HOME.lat_deg},{HOME.lon_deg},{HOME.alt_m:g}", "--user", f"{lat:.7f},{lon:.7f}",
            "--obstacles", str(folder / "district.geojson"), "--out", str(folder / "m.plan"), "--report", str(report)]
    if terrain:
        argv += ["--terrain", str(folder / "dem.tif")]
    import pso_mission.pipeline as pipeline

    spent = {"terrain_s": 0.0}
    original = pipeline.problem_over_terrain

    def timed(*a, **k):
        t0 = time.perf_counter()
        try:
            return original(*a, **k)
        finally:
            spent["terrain_s"] += time.perf_counter() - t0

    import pso_mission.cli.plan as cli_plan

    cli_plan.problem_over_terrain = timed
    t0, c0 = time.perf_counter(), time.process_time()
    code = main(argv)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    data = json.loads(report.read_text())
    out = {"code": code, "wall_s": wall, "cpu_s": cpu, "planning_time_s": data["planning_time_s"], "terrain_s": spent["terrain_s"],
           "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
           # The plan's obstacles: those the report carries (within reach of the flight, #16) and those it left out.
           "obstacles": len(data["plan"]["problem"]["obstacles"])
           + (data["plan"]["problem"].get("obstacle_scope") or {}).get("n_left_out", 0),
           "carried": len(data["plan"]["problem"]["obstacles"]), "distance_m": data["distance_m"],
           "min_height_above_ground_m": data["min_height_above_ground_m"]}
    terrain_grid = data["plan"]["problem"].get("terrain")
    out["cells"] = 0 if terrain_grid is None else int(np.size(terrain_grid["top_m"]))
    if terrain:
        import rasterio

        from pso_mission.planning.contract import Plan

        plan = Plan.from_dict(data["plan"])
        path = plan.path_enu
        dense = np.vstack([a + np.linspace(0, 1, 200)[:, None] * (b - a) for a, b in zip(path[1:-1], path[2:])])
        geo = enu_to_geodetic(dense, plan.problem.origin)
        from rasterio.crs import CRS
        from rasterio.warp import transform

        with rasterio.open(folder / "dem.tif") as ds:
            xs, ys = transform(CRS.from_epsg(4326), ds.crs, list(geo[:, 1]), list(geo[:, 0]))
            ground = np.array([v[0] for v in ds.sample(zip(xs, ys))], dtype=float)
        out["min_height_rasterio_sample_m"] = float(np.min(geo[:, 2] - ground))
    print(json.dumps(out))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--buildings", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--variant", choices=["terrain", "flat"], help=argparse.SUPPRESS)
    parser.add_argument("--folder", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.variant:
        run_variant(Path(args.folder), args.variant == "terrain")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        district = make_district(args.buildings, args.seed)
        (folder / "district.geojson").write_text(json.dumps(district))
        half = 0.5 * 30.0 * np.ceil(np.sqrt(args.buildings)) + 600.0
        write_hilly_dem(folder / "dem.tif", half)
        rows = {}
        for variant in ("terrain", "flat"):
            done = subprocess.run([sys.executable, __file__, "--variant", variant, "--folder", str(folder)],
                                  capture_output=True, text=True, check=False)
            if done.returncode != 0:
                print(done.stdout, done.stderr, file=sys.stderr)
                return 1
            rows[variant] = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"district: {args.buildings} buildings (seed {args.seed}), DEM 10 m pixels in EPSG:32632, user {USER_ENU} m")
    print(f"{'variant':22}{'wall (s)':>10}{'CPU (s)':>9}{'planner (s)':>13}{'terrain (s)':>13}{'peak RSS (MiB)':>16}"
          f"{'obstacles':>11}{'cells':>8}{'min AGL (m)':>13}")
    for name, label in (("terrain", "plan --terrain"), ("flat", "peer: flat ground")):
        r = rows[name]
        print(f"{label:22}{r['wall_s']:>10.2f}{r['cpu_s']:>9.2f}{r['planning_time_s']:>13.2f}{r['terrain_s']:>13.2f}"
              f"{r['peak_rss_mib']:>16.0f}{r['obstacles']:>11}{r['cells']:>8}{r['min_height_above_ground_m']:>13.1f}")
    print(f"lowest height above the DEM along the flown path, by rasterio's sample (nearest pixel): "
          f"{rows['terrain']['min_height_rasterio_sample_m']:.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
