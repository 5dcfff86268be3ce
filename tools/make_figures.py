"""Regenerate the example figures in docs/img/ (run from the repository root).

    python tools/make_figures.py [--out docs/img]

Writes plan-paper-3.png (``pso-mission plot REPORT.json``), flight-city.png
(``pso-mission plot FLIGHT.csv --report REPORT.json``: the example city mission really
flown by ``pso-mission fly`` on the built-in simulated vehicle, ``pso-mission sim``,
at 10x) and sweep-paper-2.png (``pso-mission sweep``, the paper's planner and ours).
``synthetic_flight_csv`` is kept for drawing a report's path without a simulator.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a source checkout

from pso_mission.cli import main
from pso_mission.vehicle.flightlog import FlightLogger
from pso_mission.model.geodesy import enu_to_geodetic
from pso_mission.plot import densify
from pso_mission.report import read_report


def synthetic_flight_csv(report_path: Path, csv_path: Path, dt_s: float = 1.0) -> None:
    """A telemetry CSV for flying the report's path at its speed (no wind, no noise)."""
    plan = read_report(report_path).plan
    problem = plan.problem
    speed = problem.speed_m_s
    points, s_m, _ = densify(plan.path_enu, speed * dt_s / 10)
    t_grid = np.arange(0.0, s_m[-1] / speed + dt_s, dt_s)
    s_at = np.minimum(t_grid * speed, s_m[-1])
    enu = np.column_stack([np.interp(s_at, s_m, points[:, k]) for k in range(3)])
    geo = enu_to_geodetic(enu, problem.origin)
    logger = FlightLogger(problem.origin, problem=problem)  # home = the origin, on the ground
    for t, (lat, lon, _), z in zip(t_grid, geo, enu[:, 2]):
        logger.add(float(t), float(lat), float(lon), float(z))
    logger.write_csv(csv_path)


def run(argv: list[str]) -> int:
    code = main(argv)
    if code != 0:
        raise SystemExit(f"pso-mission {' '.join(argv)} failed with exit code {code}")
    return code


def shrink_png(path: Path) -> None:
    """Quantise to 256 colours: a third of the size, no visible change for line art."""
    from PIL import Image  # pillow comes with matplotlib

    with Image.open(path) as image:
        small = image.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    small.save(path, optimize=True)


def fly_city(tmp: Path) -> tuple[Path, Path]:
    """Plan the example city mission and fly it on the built-in vehicle; (report, log)."""
    import socket
    import subprocess

    root = Path(__file__).resolve().parent.parent
    report, mission, log = tmp / "city.json", tmp / "city.plan", tmp / "flight-city.csv"
    run(["plan", "--home", "47.397742,8.545594,488", "--user", "47.4008448,8.5499654",
         "--obstacles", str(root / "missions" / "city" / "city.geojson"), "--out", str(mission), "--report", str(report)])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    sim = subprocess.Popen([sys.executable, "-m", "pso_mission", "sim", "--connect", f"udpout://127.0.0.1:{port}",
                            "--speedup", "10", "--home", "47.397742,8.545594,488", "--duration", "300"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        run(["fly", str(mission), "--connect", f"udpin://127.0.0.1:{port}", "--log", str(log), "--time-scale", "10",
             "--flight-timeout", "200"])
    finally:
        sim.terminate()
        sim.wait(15)
    return report, log


def make(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "paper-3.json"
        run(["plan", "--scenario", "paper-3", "--seed", "0", "--report", str(report)])
        run(["plot", str(report), "--dpi", "80", "--out", str(out / "plan-paper-3.png")])
        city_report, flight = fly_city(Path(tmp))
        run(["plot", str(flight), "--report", str(city_report), "--dpi", "80", "--out", str(out / "flight-city.png")])
        run(["sweep", "--scenario", "paper-2", "--grid", "1500:1950:4,1950", "--seeds", "3", "--quiet",
             "--out", str(Path(tmp) / "sweep-paper-2")])
        run(["plot", str(Path(tmp) / "sweep-paper-2.csv"), "--dpi", "80", "--out", str(out / "sweep-paper-2.png")])
    for name in ("plan-paper-3.png", "flight-city.png", "sweep-paper-2.png"):
        shrink_png(out / name)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/img"))
    make(parser.parse_args().out)
    sys.exit(0)
