"""Flight-log geometry, the requirement judged by the plan's own test, summary figures, the CSV round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest
import pymap3d
from hypothesis import given, settings, strategies as st

from pso_mission.model import channel as ch
from pso_mission.planning.contract import PlanProblem
from pso_mission.model.endpoint import Requirement
from pso_mission.errors import FileFormatError, InputError
from pso_mission.vehicle.flightlog import FlightLogger, problem_for_user, read_csv, summarize, world_ray_check, write_csv
from pso_mission.model.geodesy import GeoPoint
from pso_mission.model.world import Clearance, Cylinder, World

HOME = GeoPoint(47.397742, 8.545594, 488.0)
USER = GeoPoint(47.3990, 8.5470, 480.0)


def reference_link(uav, user):
    """docs/model.md §2 written out independently: b1 = 0.36, b2 = 0.21, zeta = 15 deg, 1 W, dB factors."""
    uav = np.atleast_2d(uav)
    d = np.linalg.norm(uav - user, axis=1)
    theta = np.degrees(np.arcsin((uav[:, 2] - user[2]) / d))
    p = np.clip(0.36 * np.clip(theta - 15.0, 0.0, None) ** 0.21, 0.0, 1.0)
    k0 = (4 * np.pi * 2e9 / 299792458.0) ** 2
    g = 1.0 / (k0 * d**2 * (p * 10**0.3 + (1 - p) * 10**2.3))
    snr = 1.0 * g / (1e6 * 10 ** ((-170 - 30) / 10))
    return p, 1e6 * np.log2(1 + snr) / 1e6


def problem(requirement=Requirement("min_plos", 0.8), *, origin=USER, altitude_m=300.0, margin_m=0.0, world=None):
    """A problem whose user stands at ``USER``, in a frame around ``origin``."""
    e, n, u = pymap3d.geodetic2enu(USER.lat_deg, USER.lon_deg, USER.alt_m, origin.lat_deg, origin.lon_deg, origin.alt_m)
    user = (float(e), float(n), float(u))
    return PlanProblem(
        world=world or World(), start_enu=(user[0], user[1], user[2] + 10.0), user_enu=user,
        channel=ch.preset("default"), requirement=requirement, altitude_m=user[2] + altitude_m,
        serving_margin_m=margin_m, origin=origin,
    )


def at_enu(e, n, u, origin=USER):
    lat, lon, alt = pymap3d.enu2geodetic(e, n, u, origin.lat_deg, origin.lon_deg, origin.alt_m)
    return float(lat), float(lon), float(alt) - HOME.alt_m  # relative to home


def test_geometry_directly_above_and_at_45_degrees():
    logger = FlightLogger(HOME, user=USER)
    above = logger.add(0.0, *at_enu(0.0, 0.0, 100.0))
    assert above.distance_to_user_m == pytest.approx(100.0, abs=1e-6)
    assert above.elevation_deg == pytest.approx(90.0, abs=1e-4)
    diagonal = logger.add(1.0, *at_enu(60.0, 80.0, 100.0))
    assert diagonal.distance_to_user_m == pytest.approx(100.0 * math.sqrt(2), abs=1e-6)
    assert diagonal.elevation_deg == pytest.approx(45.0, abs=1e-4)
    below = logger.add(2.0, *at_enu(100.0, 0.0, -5.0))
    assert below.elevation_deg < 0
    # A mission planned elsewhere: no requirement is known, so none is claimed met, and no ray is checked.
    assert not above.requirement_met and above.ray_blocked is None


def test_link_and_requirement_are_the_plans_own_per_sample():
    logger = FlightLogger(HOME, problem=problem())
    near = logger.add(0.0, *at_enu(10.0, 0.0, 300.0))
    far = logger.add(1.0, *at_enu(900.0, 0.0, 300.0))
    p_ref, r_ref = reference_link(np.array([[10.0, 0.0, 300.0], [900.0, 0.0, 300.0]]), np.zeros(3))
    assert near.plos == pytest.approx(p_ref[0], abs=1e-6) and far.rate_mbps == pytest.approx(r_ref[1], rel=1e-5)
    assert near.requirement_met and not far.requirement_met


@pytest.mark.parametrize("requirement", [Requirement("min_plos", 0.8), Requirement("min_rate_fraction", 0.97),
                                         Requirement("min_rate_mbps", 12.0)])
def test_every_requirement_kind_is_judged_by_the_link_itself(requirement):
    """The requirement is met where the independently computed link meets it (no margin on the flight side)."""
    logger = FlightLogger(HOME, problem=problem(requirement, margin_m=5.0))
    distances_m = np.linspace(0.0, 400.0, 81)
    rows = [logger.add(float(k), *at_enu(r, 0.0, 300.0)) for k, r in enumerate(distances_m)]
    uav = np.column_stack([distances_m, np.zeros_like(distances_m), np.full_like(distances_m, 300.0)])
    p_ref, r_ref = reference_link(uav, np.zeros(3))
    metric = {"min_plos": p_ref, "min_rate_mbps": r_ref, "min_rate_fraction": r_ref / r_ref[0]}[requirement.kind.value]
    expected = metric >= requirement.value
    assert expected.any() and not expected.all(), "the samples must cross the requirement"
    assert [r.requirement_met for r in rows] == expected.tolist()


def test_the_rate_fraction_is_relative_to_the_point_above_the_user():
    plan_problem = problem(Requirement("min_rate_fraction", 0.97))
    logger = FlightLogger(HOME, problem=plan_problem)
    b = logger.add(0.0, *at_enu(0.0, 0.0, 300.0))
    assert b.requirement_met and logger.rate_b_mbps == pytest.approx(b.rate_mbps, rel=1e-6)


def test_an_origin_other_than_the_user_changes_no_geometry():
    origin = GeoPoint(47.3970, 8.5440, 470.0)
    around_user = FlightLogger(HOME, problem=problem())
    around_origin = FlightLogger(HOME, problem=problem(origin=origin))
    position = at_enu(120.0, -40.0, 200.0)
    a, b = around_user.add(0.0, *position), around_origin.add(0.0, *position)
    assert b.distance_to_user_m == pytest.approx(a.distance_to_user_m, abs=1e-6)
    assert b.elevation_deg == pytest.approx(a.elevation_deg, abs=1e-6)
    assert b.rate_mbps == pytest.approx(a.rate_mbps, rel=1e-4)  # the frames tilt a little apart


def test_the_plans_obstacles_decide_the_ray_without_the_planning_clearance():
    # A 50 m tower 100 m east of the user, with a planning clearance that must not count.
    world = World.of([Cylinder((100.0, 0.0), 10.0, 50.0)], Clearance(30.0, 30.0))
    logger = FlightLogger(HOME, problem=problem(world=world))
    behind_low = logger.add(0.0, *at_enu(200.0, 0.0, 60.0))   # ray passes x = 100 at 30 m: blocked
    behind_high = logger.add(1.0, *at_enu(200.0, 0.0, 140.0))  # at 70 m: clear
    beside = logger.add(2.0, *at_enu(0.0, 200.0, 60.0))        # other direction: clear
    assert behind_low.ray_blocked is True
    assert behind_high.ray_blocked is False and beside.ray_blocked is False
    assert world_ray_check(world)(np.array([[200.0, 0.0, 60.0]]), np.zeros(3))[0]


def test_problem_for_user_moves_only_the_user():
    moved = problem_for_user(problem(origin=HOME), GeoPoint(HOME.lat_deg + 1e-3, HOME.lon_deg))
    assert moved.user_enu[0] == pytest.approx(0.0, abs=1e-6) and moved.user_enu[1] == pytest.approx(111.2, abs=0.5)
    assert moved.user_enu[2] == problem(origin=HOME).user_enu[2]


def test_summary_of_a_straight_constant_speed_flight():
    logger = FlightLogger(HOME, problem=problem())
    # 1 m/s toward the user at 300 m, crossing P_LoS = 0.8 at about 175 m out: 101 samples.
    for k in range(101):
        logger.add(float(k), *at_enu(-250.0 + k, 0.0, 300.0))
    rows = logger.rows
    summary = summarize(rows, energy_j_per_m=0.7, home=HOME)
    assert summary.time_flown_s == pytest.approx(100.0)
    assert summary.distance_m == pytest.approx(100.0, rel=1e-4)
    assert summary.energy_j == pytest.approx(70.0, rel=1e-4)
    rates = np.array([r.rate_mbps for r in rows])
    assert summary.mean_rate_mbps == pytest.approx(rates.mean())
    assert summary.min_rate_mbps == pytest.approx(rates.min())
    met = [r.requirement_met for r in rows]
    assert not met[0] and met[-1], "the fixture must cross the requirement"
    first = met.index(True)
    assert summary.time_to_serve_s == pytest.approx(float(first))
    assert summary.fraction_requirement_met == pytest.approx(sum(met[:-1]) / 100.0)
    assert summarize(rows, served_time_s=42.0).time_to_serve_s == pytest.approx(42.0)


def test_summary_of_nothing_and_of_one_sample():
    assert summarize([]).samples == 0
    logger = FlightLogger(HOME, problem=problem(Requirement("min_plos", 0.1)))
    logger.add(0.0, *at_enu(0.0, 0.0, 50.0))
    one = summarize(logger.rows)
    assert one.distance_m == 0.0 and one.time_flown_s == 0.0 and one.samples == 1


def test_a_logger_needs_a_plan_or_a_user():
    with pytest.raises(InputError, match="user"):
        FlightLogger(HOME)


# -- the CSV: writer and reader round trip -------------------------------------------------


@pytest.mark.parametrize("requirement", [Requirement("min_plos", 0.8), Requirement("min_rate_fraction", 0.97),
                                         Requirement("min_rate_mbps", 20.0)])
def test_csv_round_trip_keeps_rows_requirement_and_rate_at_b(tmp_path, requirement):
    plan_problem = problem(requirement, margin_m=3.0)
    logger = FlightLogger(HOME, problem=plan_problem)
    for k in range(5):
        logger.add(k * 0.5, *at_enu(40.0 * k, 0.0, 300.0), mission_item=k)
    path = tmp_path / "log.csv"
    logger.write_csv(path)
    log = read_csv(path)
    assert len(log) == 5
    assert log.requirement == requirement
    assert log.rate_b_mbps == pytest.approx(plan_problem.service_region.rate_b_mbps, rel=1e-12)
    assert log.serving_margin_m == 3.0
    for name in ("time_s", "lat_deg", "lon_deg", "alt_rel_m", "distance_to_user_m", "elevation_deg", "plos", "rate_mbps"):
        assert np.array_equal(log[name], [getattr(r, name) for r in logger.rows]), name
    assert log["mission_item"].tolist() == list(range(5))
    assert log["requirement_met"].tolist() == [float(r.requirement_met) for r in logger.rows]
    assert np.all(np.isnan(log["ray_blocked"]))  # no obstacles: not checked, an empty cell


def test_csv_without_a_plan_has_no_requirement_headers(tmp_path):
    logger = FlightLogger(HOME, user=USER)
    logger.add(0.0, *at_enu(0.0, 0.0, 50.0))
    logger.add(1.0, *at_enu(10.0, 0.0, 50.0))
    path = tmp_path / "log.csv"
    logger.write_csv(path)
    log = read_csv(path)
    assert log.requirement is None and log.rate_b_mbps is None and len(log) == 2


def test_csv_is_written_atomically(tmp_path, monkeypatch):
    path = tmp_path / "log.csv"
    path.write_text("the old log\n")
    logger = FlightLogger(HOME, user=USER)
    logger.add(0.0, *at_enu(0.0, 0.0, 50.0))
    import pso_mission.atomic as atomic

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", broken_replace)
    with pytest.raises(Exception):
        write_csv(path, logger.rows)
    assert path.read_text() == "the old log\n"
    assert [p.name for p in tmp_path.iterdir()] == ["log.csv"]


def _written(tmp_path) -> str:
    logger = FlightLogger(HOME, problem=problem())
    for k in range(4):
        logger.add(float(k), *at_enu(10.0 * k, 0.0, 300.0))
    path = tmp_path / "w.csv"
    logger.write_csv(path)
    return path.read_text()


def test_reader_names_missing_columns_and_bad_cells(tmp_path):
    text = _written(tmp_path)
    lines = text.splitlines()
    header_at = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    names = lines[header_at].split(",")
    keep = [k for k, name in enumerate(names) if name not in ("plos", "lon_deg")]
    dropped = [",".join(line.split(",")[k] for k in keep) if i >= header_at else line for i, line in enumerate(lines)]
    path = tmp_path / "d.csv"
    path.write_text("\n".join(dropped) + "\n")
    with pytest.raises(FileFormatError) as info:
        read_csv(path)
    assert "plos" in str(info.value) and "lon_deg" in str(info.value) and "\n" not in str(info.value)
    cells = lines[header_at + 2].split(",")
    cells[names.index("rate_mbps")] = "fast"
    lines[header_at + 2] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(FileFormatError, match="rate_mbps.*'fast'"):
        read_csv(path)


def test_reader_refuses_a_log_cut_short_naming_the_line(tmp_path):
    text = _written(tmp_path).rstrip("\n")
    last = text.rsplit("\n", 1)[1]
    line_no = text.count("\n") + 1  # the last row's line in the file
    path = tmp_path / "cut.csv"
    for comma in [k for k, c in enumerate(last) if c == ","]:  # cut after each cell of the last row
        path.write_text(text[: len(text) - len(last) + comma])
        with pytest.raises(FileFormatError, match=rf"line {line_no} has \d+ of the header's \d+ columns.*cut short") as info:
            read_csv(path)
        assert "\n" not in str(info.value)
    path.write_text(text + "\n")
    assert len(read_csv(path)) == 4  # the whole log reads


def test_reader_rejects_a_bad_requirement_header(tmp_path):
    path = tmp_path / "h.csv"
    path.write_text(_written(tmp_path).replace("# requirement: min_plos=0.8", "# requirement: min_plos=1.5"))
    with pytest.raises(FileFormatError, match="requirement.min_plos 1.5"):
        read_csv(path)


@settings(max_examples=60, deadline=None)
@given(text=st.text(alphabet=st.sampled_from(list("0123456789.,-#:e \nabcdtimes_latlonplosrate")), max_size=300))
def test_reader_fails_only_with_our_errors(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("f") / "f.csv"
    path.write_text(text)
    try:
        log = read_csv(path)
    except InputError as exc:
        assert "\n" not in str(exc)
    else:
        assert len(log) >= 1
