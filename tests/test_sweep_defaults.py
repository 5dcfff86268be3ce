"""``sweep`` with its defaults (#14 item 5): users inside an obstacle are reported as such,
apart from "no path", in the summary, the CSV and the figure."""

from __future__ import annotations

import shapely

from independent import footprints
from pso_mission.cli import main
from pso_mission.planning.scenario import load_scenario
from pso_mission.sweep import default_grid, read_rows_csv


def test_default_sweep_reports_users_inside_obstacles_distinctly(capsys, tmp_path):
    prefix = tmp_path / "sw"
    code = main(["sweep", "--scenario", "paper-2", "--planner", "swarm", "--jobs", "2", "--quiet", "--out", str(prefix)])
    out, err = capsys.readouterr()
    assert code == 0, err
    # Independently: which default grid points lie inside a footprint (shapely, no clearance)?
    world = load_scenario("paper-2").problem.world
    shapes = [geom for geom, _ in footprints(world.with_clearance(type(world.clearance)()))]
    inside = {(float(x), float(y)) for x, y in default_grid(load_scenario("paper-2"))
              if any(shapely.contains_xy(g, x, y) for g in shapes)}
    assert inside, "the paper-2 defaults put users inside an obstacle (the case of the issue)"
    rows = read_rows_csv(f"{prefix}.csv")
    flagged = {(float(r["user_x_m"]), float(r["user_y_m"])) for r in rows if r["status"] == "user_inside_obstacle"}
    assert flagged == inside
    assert all(r["status"] != "infeasible" for r in rows if (float(r["user_x_m"]), float(r["user_y_m"])) in inside)
    header = next(line for line in out.splitlines() if line.startswith("planner"))
    assert "no path" in header and "user inside obstacle" in header
    swarm = next(line for line in out.splitlines() if line.startswith("swarm")).split()
    assert int(swarm[2]) == 0 and int(swarm[3]) == len(inside)  # no path 0, user inside obstacle n
    assert f"({len(inside)} with the user inside an obstacle, not planned)" in out


def test_the_sweep_figure_marks_users_inside_obstacles_apart(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from pso_mission.plot import sweep_figure

    base = {"planner": "swarm", "user_z_m": 0.0, "message": "", "distance_m": 1.0, "energy_j": 1.0, "time_s": 1.0,
            "rate_mbps": 1.0}
    rows = [dict(base, user_x_m=0.0, user_y_m=0.0, status="ok"),
            dict(base, user_x_m=1.0, user_y_m=0.0, status="user_inside_obstacle", distance_m=float("nan")),
            dict(base, user_x_m=2.0, user_y_m=0.0, status="infeasible", distance_m=float("nan"))]
    fig = sweep_figure(rows, title="t")
    markers = [line.get_marker() for line in fig.axes[0].get_lines()]
    assert "s" in markers and "x" in markers
    assert "user inside an obstacle" in fig._suptitle.get_text() and "without a path" in fig._suptitle.get_text()
