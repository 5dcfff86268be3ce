"""Figures: every kind rendered headless to PNG and SVG, inputs checked, link along the path."""

import json
import sys
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest
import shapely
from hypothesis import given, settings, strategies as st

from independent import footprints
from pso_mission import plot
from pso_mission.cli import main
from pso_mission.planning.contract import Plan
from pso_mission.model.endpoint import Requirement
from pso_mission.vehicle.flightlog import FlightLogger, read_csv
from pso_mission.planners import plan
from pso_mission.report import build_report, read_report, write_report
from pso_mission.planning.scenario import load_scenario

pytest.importorskip("matplotlib")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def report3():
    scenario = load_scenario("paper-3")
    problem = scenario.problem
    result = plan(problem, "paper", rng=0)
    return build_report(Plan(problem, result), scenario=scenario.name)


@pytest.fixture
def report_file(tmp_path, report3):
    path = tmp_path / "r.json"
    write_report(path, report3)
    return path


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def svg_texts(path):
    root = ET.fromstring(path.read_bytes())  # well-formed XML
    return " ".join(el.text or "" for el in root.iter() if el.tag.endswith("}title") or el.tag.endswith("}text")) + path.read_text()


def labelled(fig):
    """Every data axes (not colour bars) has a y label and an x label with units (or shares one)."""
    for ax in fig.axes:
        if ax.get_label() == "<colorbar>":
            continue
        xlabel = ax.get_xlabel() or next((s.get_xlabel() for s in ax.get_shared_x_axes().get_siblings(ax) if s.get_xlabel()), "")
        assert xlabel and ax.get_ylabel(), ax.get_title()
        assert "(" in xlabel and ")" in xlabel, xlabel


def test_report_round_trips_with_its_obstacles(report3, report_file):
    scenario = load_scenario("paper-3")
    back = read_report(report_file)
    assert back.plan.problem == scenario.problem and back.scenario == "paper-3"
    assert np.array_equal(back.plan.path_enu, report3.plan.path_enu)
    assert back.figures == pytest.approx(report3.figures)
    obstacles = back.plan.problem.world.obstacles
    assert len(obstacles) == len(scenario.problem.world.obstacles) == 12
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(0, 2000, (2000, 2)), rng.uniform(0, 1800, 2000)])
    from pso_mission.model.world import World

    assert np.array_equal(World(obstacles).points_blocked(points), scenario.problem.world.points_blocked(points))
    assert json.loads(report_file.read_text())["plan"]["problem"]["area_m"] == [[0.0, 2000.0], [0.0, 2000.0]]


def test_report_figure_png_and_svg(tmp_path, report3):
    fig = plot.report_figure(report3)
    titles = {ax.get_title() for ax in fig.axes}
    assert {"top view", "3D view", "altitude profile", "P_LoS along the path", "rate along the path"} <= titles
    labelled(fig)
    top = next(ax for ax in fig.axes if ax.get_title() == "top view")
    legend = [t.get_text() for t in top.get_legend().get_texts()]
    assert any("serving region" in t for t in legend) and any("endpoint" in t for t in legend)
    # the requirement line sits at the report's threshold
    ax_plos = next(ax for ax in fig.axes if ax.get_title() == "P_LoS along the path")
    levels = [line.get_ydata()[0] for line in ax_plos.get_lines() if len(set(np.ravel(line.get_ydata()))) == 1]
    assert 0.83 in levels
    png = plot.save_figure(fig, tmp_path / "r.png")
    width, height = png_size(png)
    assert width > 1200 and height > 700
    svg = plot.save_figure(plot.report_figure(report3), tmp_path / "r.svg")
    assert "altitude profile" in svg_texts(svg)


def test_profile_matches_the_channel_formula_and_report(report3):
    problem = report3.plan.problem
    profile = plot.path_link_profile(problem, report3.plan.path_enu, spacing_m=10.0)
    # independent LoS probability, from docs/model.md §2 with the report's parameters
    p = vars(problem.channel)
    user = problem.user
    report3 = report3.figures
    d = np.linalg.norm(profile.points_enu - user, axis=1)
    theta = np.degrees(np.arcsin((profile.points_enu[:, 2] - user[2]) / d))
    expected = np.clip(p["b1"] * np.maximum(theta - p["zeta_deg"], 0) ** p["b2"], 0, 1)
    assert np.allclose(profile.plos, expected, atol=1e-12)
    assert profile.plos[-1] == pytest.approx(report3["plos_endpoint"], abs=1e-12)
    assert profile.rate_mbps[-1] == pytest.approx(report3["rate_mbps_endpoint"], rel=1e-12)
    assert profile.meets[-1] and not profile.meets[0]
    assert profile.s_m[-1] == pytest.approx(report3["distance_m"])


@settings(max_examples=40, deadline=None)
@given(
    path=st.lists(st.tuples(*[st.floats(-500, 500)] * 3), min_size=1, max_size=6),
    spacing=st.floats(0.5, 200),
)
def test_densify_covers_the_polyline(path, spacing):
    path = np.array(path, dtype=float)
    points, s_m, vertex_s = plot.densify(path, spacing)
    assert np.all(np.diff(s_m) <= spacing + 1e-9) and np.all(np.diff(s_m) >= 0)
    for vertex in path:  # every waypoint is sampled
        assert np.min(np.linalg.norm(points - vertex, axis=1)) < 1e-9
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert s_m[-1] == pytest.approx(seg.sum(), abs=1e-9)
    assert vertex_s[-1] == pytest.approx(s_m[-1])
    # consecutive samples are as far apart as their arc lengths say (they lie on the path)
    assert np.allclose(np.linalg.norm(np.diff(points, axis=0), axis=1), np.diff(s_m), atol=1e-6)


def test_obstacle_height_under_agrees_with_shapely():
    scenario = load_scenario("paper-3")
    rng = np.random.default_rng(3)
    points = np.column_stack([rng.uniform(0, 2000, (3000, 2)), np.full(3000, 700.0)])
    heights = plot.obstacle_height_under(scenario.problem.world.obstacles, points)
    expected = np.zeros(len(points))
    for geom, top in footprints(scenario.problem.world):
        inside = shapely.contains_xy(geom, points[:, 0], points[:, 1])
        expected = np.where(inside, np.maximum(expected, top), expected)
    assert np.array_equal(heights, expected)
    assert np.count_nonzero(heights) > 100


# -- flight logs -------------------------------------------------------------------------

def write_flight(path, report, *, n=40):
    """A synthetic flight along the report's path, logged and written as ``fly`` does."""
    from pso_mission.model.geodesy import enu_to_geodetic

    problem = report.plan.problem
    points, s_m, _ = plot.densify(report.plan.path_enu, 50.0)
    t = np.linspace(0, s_m[-1] / 10.0, n)
    enu = np.column_stack([np.interp(t * 10.0, s_m, points[:, k]) for k in range(3)])
    logger = FlightLogger(problem.origin, problem=problem)
    for k, ((lat, lon, _), z) in enumerate(zip(enu_to_geodetic(enu, problem.origin), enu[:, 2])):
        logger.add(float(t[k]), float(lat), float(lon), float(z), mission_item=k // 5)
    logger.write_csv(path)
    return path


def test_flight_figure_has_requirement_line_and_track(tmp_path, report3):
    log = read_csv(write_flight(tmp_path / "f.csv", report3))
    for report in (None, report3):
        fig = plot.flight_figure(log, report=report)
        labelled(fig)
        titles = {ax.get_title() for ax in fig.axes}
        assert {"track on the map", "position against time"} <= titles
        ax_plos = next(ax for ax in fig.axes if ax.get_ylabel() == "P_LoS")
        assert any(np.allclose(line.get_ydata(), 0.83) for line in ax_plos.get_lines())
        assert png_size(plot.save_figure(fig, tmp_path / "f.png"))[0] > 1000
    # an explicit requirement overrides the header; a rate requirement moves the line to the rate axes
    fig = plot.flight_figure(log, requirement=Requirement.parse("min_rate_mbps=15"))
    ax_rate = next(ax for ax in fig.axes if ax.get_ylabel() == "rate (Mbit/s)")
    assert any(np.allclose(line.get_ydata(), 15) for line in ax_rate.get_lines())


def test_flight_figure_draws_a_rate_fraction_line_from_the_log_alone(tmp_path, report3):
    problem = replace(report3.plan.problem, requirement=Requirement("min_rate_fraction", 0.97))
    report = build_report(Plan(problem, report3.plan.result))
    log = read_csv(write_flight(tmp_path / "f.csv", report))
    fig = plot.flight_figure(log)  # the log's headers carry the requirement and the rate at B
    ax_rate = next(ax for ax in fig.axes if ax.get_ylabel() == "rate (Mbit/s)")
    level = 0.97 * problem.service_region.rate_b_mbps
    assert any(np.allclose(line.get_ydata(), level) for line in ax_rate.get_lines())


# -- CLI -------------------------------------------------------------------------------

def test_cli_plot_report_default_and_svg(capsys, tmp_path, report_file):
    code, out, err = run(capsys, "plot", str(report_file))
    assert code == 0, err
    assert png_size(report_file.with_suffix(".png"))[0] > 0
    code, out, err = run(capsys, "plot", str(report_file), "--out", str(tmp_path / "x.svg"))
    assert code == 0, err
    assert "top view" in svg_texts(tmp_path / "x.svg")


def test_cli_plot_flight_with_report_and_requirement(capsys, tmp_path, report3, report_file):
    flight = write_flight(tmp_path / "f.csv", report3)
    code, out, err = run(capsys, "plot", str(flight), "--report", str(report_file), "--requirement", "min_plos=0.8",
                         "--out", str(tmp_path / "f.png"))
    assert code == 0, err
    assert "flight figure" in out and png_size(tmp_path / "f.png")[0] > 0


def drop_column(path, name):
    """The CSV at ``path`` without column ``name`` (a log from some other tool)."""
    lines = path.read_text().splitlines()
    header = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    index = lines[header].split(",").index(name)
    path.write_text("\n".join(
        line if line.startswith("#") else ",".join(c for k, c in enumerate(line.split(",")) if k != index) for line in lines
    ) + "\n")
    return path


def cut_short(path):
    """The CSV at ``path`` cut in the middle of its last row (a copy stopped early)."""
    text = path.read_text().rstrip("\n")
    path.write_text(text[: text.rindex(",") - 1])
    return path


def old_report(path):
    path.write_text(json.dumps({"format": "pso-mission-report", "version": 1, "path_enu": [[0, 0, 0]]}))
    return path


@pytest.mark.parametrize(
    "make,extra,needle",
    [
        (lambda d, r: drop_column(write_flight(d / "f.csv", r), "time_s"), [], "time_s"),
        (lambda d, r: cut_short(write_flight(d / "f.csv", r)), [], "cut short"),
        (lambda d, r: old_report(d / "old.json"), [], "report version"),
        (lambda d, r: (d / "x.txt").write_text("hi") and d / "x.txt", [], "cannot tell"),
        (lambda d, r: (d / "b.json").write_text("{") and d / "b.json", [], "not valid JSON"),
        (lambda d, r: (d / "n.json").write_text("{}") and d / "n.json", [], "not a pso-mission report"),
        (lambda d, r: d / "missing.json", [], "does not exist"),
        (lambda d, r: write_flight(d / "f.csv", r), ["--out", "f.gif"], ".png"),
        (lambda d, r: write_flight(d / "f.csv", r), ["--requirement", "plos>3"], "KIND=VALUE"),
    ],
)
def test_cli_plot_bad_input_is_one_line_exit_2(capsys, tmp_path, report3, make, extra, needle):
    path = make(tmp_path, report3)
    code, out, err = run(capsys, "plot", str(path), *extra)
    assert code == 2
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_cli_plot_without_matplotlib_says_how_to_install(capsys, monkeypatch, report_file):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    code, out, err = run(capsys, "plot", str(report_file))
    assert code == 2
    assert 'pip install "pso-mission[plot]"' in err
    assert not report_file.with_suffix(".png").exists()


def test_rate_requirement_moves_the_line_to_the_rate_panel(report3):
    problem = replace(report3.plan.problem, requirement=Requirement("min_rate_fraction", 0.97))
    report = build_report(Plan(problem, report3.plan.result))
    fig = plot.report_figure(report)
    ax_rate = next(ax for ax in fig.axes if ax.get_title() == "rate along the path")
    ax_plos = next(ax for ax in fig.axes if ax.get_title() == "P_LoS along the path")
    level = 0.97 * report3.figures["rate_mbps_b"]
    assert any(np.allclose(line.get_ydata(), level) for line in ax_rate.get_lines())
    assert not any(np.allclose(line.get_ydata(), 0.83) for line in ax_plos.get_lines())


def test_core_package_does_not_import_matplotlib():
    import subprocess

    code = (
        "import sys; from pso_mission.cli import build_parser; build_parser();"
        "import pso_mission.plot, pso_mission.sweep, pso_mission.progress;"
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_sweep_figure_with_identical_seeds_draws(tmp_path):
    """Equal values over seeds give a mean a rounding error below the minimum."""
    from pso_mission.plot import save_figure, sweep_figure

    value = 1706.44  # np.mean of three copies is 2.3e-13 below it
    rows = [
        {"planner": "swarm", "user_x_m": "1.0", "user_y_m": "2.0", "status": "ok", "distance_m": str(value),
         "energy_j": str(value), "time_s": str(value), "rate_mbps": str(value), "plos": "0.8", "rate_fraction": "0.9",
         "seed_index": str(i)}
        for i in range(3)
    ]
    path = tmp_path / "s.png"
    save_figure(sweep_figure(rows, title="t"), path)
    assert path.stat().st_size > 1000
