"""Figures: every kind rendered headless to PNG and SVG, inputs checked, link along the path."""

import json
import math
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import shapely
from hypothesis import given, settings, strategies as st

from independent import footprints
from pso_mission import plot
from pso_mission.cli import main
from pso_mission.errors import FileFormatError, InputError
from pso_mission.planners import plan, problem_from_scenario
from pso_mission.report import build_report, write_report
from pso_mission.scenario import load_scenario

pytest.importorskip("matplotlib")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def report3():
    scenario = load_scenario("paper-3")
    problem = problem_from_scenario(scenario)
    result = plan(problem, "paper", rng=0)
    return json.loads(json.dumps(build_report(problem, result, scenario.origin, scenario=scenario.name)))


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


def test_report_obstacles_round_trip_through_the_report(report3):
    scenario = load_scenario("paper-3")
    obstacles = plot.report_obstacles(report3)
    assert len(obstacles) == len(scenario.world.obstacles) == 12
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(0, 2000, (2000, 2)), rng.uniform(0, 1800, 2000)])
    from pso_mission.world import World

    assert np.array_equal(World(obstacles).points_blocked(points), scenario.world.points_blocked(points))
    assert report3["area_m"] == [[0.0, 2000.0], [0.0, 2000.0]]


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


def test_old_report_without_obstacles_still_plots(tmp_path, report3):
    old = {k: v for k, v in report3.items() if k not in ("obstacles", "area_m")}
    assert png_size(plot.save_figure(plot.report_figure(old), tmp_path / "old.png"))[0] > 0


def test_profile_matches_the_channel_formula_and_report(report3):
    profile = plot.path_link_profile(report3, spacing_m=10.0)
    # independent LoS probability, from SPEC §2 with the report's parameters
    p = report3["channel"]
    user = np.asarray(report3["user_enu"])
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
    heights = plot.obstacle_height_under(scenario.world.obstacles, points)
    expected = np.zeros(len(points))
    for geom, top in footprints(scenario.world):
        inside = shapely.contains_xy(geom, points[:, 0], points[:, 1])
        expected = np.where(inside, np.maximum(expected, top), expected)
    assert np.array_equal(heights, expected)
    assert np.count_nonzero(heights) > 100


# -- flight logs -------------------------------------------------------------------------

def write_flight(path, report, *, header="# requirement: min_plos=0.83\n", columns=None, n=40, drop=()):
    """A synthetic flight: the report's path interpolated in time, converted to lat/lon."""
    from pso_mission.geodesy import enu_to_geodetic
    from pso_mission.mission import GeoPoint

    points, s_m, _ = plot.densify(np.asarray(report["path_enu"]), 50.0)
    t = np.linspace(0, s_m[-1] / 10.0, n)
    enu = np.column_stack([np.interp(t * 10.0, s_m, points[:, k]) for k in range(3)])
    geo = enu_to_geodetic(enu, GeoPoint(**report["origin"]))
    plos = np.linspace(0, 0.9, n)
    data = {
        "mission_item": np.arange(n) // 5,
        "rate_mbps": np.linspace(10, 18, n),
        "time_s": t,
        "lat_deg": geo[:, 0],
        "lon_deg": geo[:, 1],
        "alt_rel_m": enu[:, 2],
        "plos": plos,
        "ray_blocked": (np.arange(n) % 10 < 3).astype(int),
        "requirement_met": (plos >= 0.83).astype(int),
        "flight_mode": ["MISSION"] * n,
    }
    names = [c for c in (columns or data) if c not in drop]
    lines = [",".join(names)]
    for i in range(n):
        lines.append(",".join(str(data[c][i]) for c in names))
    path.write_text(header + "\n".join(lines) + "\n")
    return path


def test_flight_log_reads_headers_extras_and_any_order(tmp_path, report3):
    path = write_flight(tmp_path / "f.csv", report3)
    log = plot.load_flight_log(path)
    assert log.requirement is not None and log.requirement.to_dict() == {"min_plos": 0.83}
    assert len(log) == 40 and "ray_blocked" in log.columns and "flight_mode" not in log.columns
    assert np.all(np.diff(log["time_s"]) >= 0)


def test_flight_log_missing_columns_are_named(tmp_path, report3):
    path = write_flight(tmp_path / "f.csv", report3, drop=("plos", "lon_deg"))
    with pytest.raises(FileFormatError) as info:
        plot.load_flight_log(path)
    message = str(info.value)
    assert "plos" in message and "lon_deg" in message and "\n" not in message


def test_flight_log_bad_number_names_row_and_column(tmp_path, report3):
    path = write_flight(tmp_path / "f.csv", report3)
    lines = path.read_text().splitlines()
    cells = lines[3].split(",")
    header = lines[1].split(",")
    cells[header.index("rate_mbps")] = "fast"
    lines[3] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(FileFormatError, match="rate_mbps.*'fast'"):
        plot.load_flight_log(path)


def test_flight_figure_has_requirement_line_and_track(tmp_path, report3):
    log = plot.load_flight_log(write_flight(tmp_path / "f.csv", report3))
    for report in (None, report3):
        fig = plot.flight_figure(log, report=report)
        labelled(fig)
        titles = {ax.get_title() for ax in fig.axes}
        assert {"track on the map", "position against time"} <= titles
        ax_plos = next(ax for ax in fig.axes if ax.get_ylabel() == "P_LoS")
        assert any(np.allclose(line.get_ydata(), 0.83) for line in ax_plos.get_lines())
        assert png_size(plot.save_figure(fig, tmp_path / "f.png"))[0] > 1000
    # an explicit requirement overrides the header; a rate requirement moves the line to the rate axes
    fig = plot.flight_figure(log, requirement=plot.parse_requirement("min_rate_mbps=15"))
    ax_rate = next(ax for ax in fig.axes if ax.get_ylabel() == "rate (Mbit/s)")
    assert any(np.allclose(line.get_ydata(), 15) for line in ax_rate.get_lines())


@pytest.mark.parametrize("text", ["min_plos", "min_plos=x", "fast=3", "min_plos=1.5"])
def test_parse_requirement_rejects(text):
    with pytest.raises(InputError):
        plot.parse_requirement(text)


# -- CLI -------------------------------------------------------------------------------

def test_cli_plot_report_default_and_svg(capsys, tmp_path, report_file):
    code, out, err = run(capsys, "plot", str(report_file))
    assert code == 0, err
    assert png_size(report_file.with_suffix(".png"))[0] > 0
    code, out, err = run(capsys, "plot", str(report_file), "--out", str(tmp_path / "x.svg"))
    assert code == 0, err
    assert "top view" in svg_texts(tmp_path / "x.svg")


def test_cli_plot_flight_with_report_and_requirement(capsys, tmp_path, report3, report_file):
    flight = write_flight(tmp_path / "f.csv", report3, header="")
    code, out, err = run(capsys, "plot", str(flight), "--report", str(report_file), "--requirement", "min_plos=0.8",
                         "--out", str(tmp_path / "f.png"))
    assert code == 0, err
    assert "flight figure" in out and png_size(tmp_path / "f.png")[0] > 0


@pytest.mark.parametrize(
    "make,extra,needle",
    [
        (lambda d, r: write_flight(d / "f.csv", r, drop=("time_s",)), [], "time_s"),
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
    report = dict(report3, requirement={"min_rate_fraction": 0.97})
    fig = plot.report_figure(report)
    ax_rate = next(ax for ax in fig.axes if ax.get_title() == "rate along the path")
    ax_plos = next(ax for ax in fig.axes if ax.get_title() == "P_LoS along the path")
    level = 0.97 * report3["rate_mbps_b"]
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


@settings(max_examples=60, deadline=None)
@given(text=st.text(alphabet=st.sampled_from(list("0123456789.,-#:e \nabcdtimes_latlonplosrate")), max_size=300))
def test_flight_log_parser_fails_only_with_our_errors(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("f") / "f.csv"
    path.write_text(text)
    try:
        log = plot.load_flight_log(path)
    except InputError as exc:
        assert "\n" not in str(exc)
    else:
        assert len(log) >= 1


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
