"""Flight-log geometry, requirement bookkeeping and summary figures."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import pymap3d

from pso_mission.errors import InputError
from pso_mission.flightlog import (
    FlightLogger,
    Requirement,
    link_model_from_metadata,
    requirement_from_metadata,
    summarize,
    user_from_metadata,
    write_csv,
)
from pso_mission.mission import GeoPoint

HOME = GeoPoint(47.397742, 8.545594, 488.0)
USER = GeoPoint(47.3990, 8.5470, 480.0)


def reference_link(uav, user):
    """SPEC §2 written out independently: b1 = 0.36, b2 = 0.21, zeta = 15 deg, 1 W, dB factors."""
    uav = np.atleast_2d(uav)
    d = np.linalg.norm(uav - user, axis=1)
    theta = np.degrees(np.arcsin((uav[:, 2] - user[2]) / d))
    p = np.clip(0.36 * np.clip(theta - 15.0, 0.0, None) ** 0.21, 0.0, 1.0)
    k0 = (4 * np.pi * 2e9 / 299792458.0) ** 2
    g = 1.0 / (k0 * d**2 * (p * 10**0.3 + (1 - p) * 10**2.3))
    snr = 1.0 * g / (1e6 * 10 ** ((-170 - 30) / 10))
    return p, 1e6 * np.log2(1 + snr) / 1e6


def at_enu(e, n, u, origin=USER):
    lat, lon, alt = pymap3d.enu2geodetic(e, n, u, origin.lat_deg, origin.lon_deg, origin.alt_m)
    return float(lat), float(lon), float(alt) - HOME.alt_m  # relative to home


def test_geometry_directly_above_and_at_45_degrees():
    logger = FlightLogger(USER, HOME)
    above = logger.add(0.0, *at_enu(0.0, 0.0, 100.0))
    assert above.distance_to_user_m == pytest.approx(100.0, abs=1e-6)
    assert above.elevation_deg == pytest.approx(90.0, abs=1e-4)
    diagonal = logger.add(1.0, *at_enu(60.0, 80.0, 100.0))
    assert diagonal.distance_to_user_m == pytest.approx(100.0 * math.sqrt(2), abs=1e-6)
    assert diagonal.elevation_deg == pytest.approx(45.0, abs=1e-4)
    below = logger.add(2.0, *at_enu(100.0, 0.0, -5.0))
    assert below.elevation_deg < 0
    # Without a channel model nothing is invented.
    assert math.isnan(above.plos) and math.isnan(above.rate_mbps) and above.ray_blocked is None


def test_link_model_and_ray_check_are_applied_per_sample():
    blocked_east = lambda uav, user: np.asarray(uav)[:, 0] > 50.0  # noqa: E731
    logger = FlightLogger(USER, HOME, link=reference_link, ray_blocked=blocked_east,
                          requirement=Requirement(min_plos=0.8))
    near = logger.add(0.0, *at_enu(10.0, 0.0, 300.0))
    far = logger.add(1.0, *at_enu(900.0, 0.0, 300.0))
    assert near.plos == pytest.approx(reference_link(np.array([10.0, 0.0, 300.0]), np.zeros(3))[0][0], abs=1e-6)
    assert near.requirement_met and not far.requirement_met
    assert near.rate_mbps > far.rate_mbps
    assert far.ray_blocked is True and near.ray_blocked is False


def test_rate_fraction_requirement_is_relative_to_the_point_above_the_user():
    req = Requirement(min_rate_fraction=0.97, reference_alt_m=300.0)
    logger = FlightLogger(USER, HOME, link=reference_link, requirement=req)
    assert logger.add(0.0, *at_enu(0.0, 0.0, 300.0)).requirement_met
    assert not logger.add(1.0, *at_enu(1500.0, 0.0, 300.0)).requirement_met
    with pytest.raises(InputError, match="reference_alt_m"):
        FlightLogger(USER, HOME, link=reference_link, requirement=Requirement(min_rate_fraction=0.9))


def test_summary_of_a_straight_constant_speed_flight():
    logger = FlightLogger(USER, HOME, link=reference_link, requirement=Requirement(min_plos=0.8))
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
    logger = FlightLogger(USER, HOME, requirement=Requirement(min_plos=0.1))
    logger.add(0.0, *at_enu(0.0, 0.0, 50.0))
    one = summarize(logger.rows)
    assert one.distance_m == 0.0 and one.time_flown_s == 0.0 and math.isnan(one.mean_rate_mbps)


def test_csv_has_one_row_per_sample_with_named_columns(tmp_path):
    logger = FlightLogger(USER, HOME, link=reference_link)
    for k in range(5):
        logger.add(k * 0.5, *at_enu(10.0 * k, 0.0, 100.0), mission_item=k)
    path = tmp_path / "log.csv"
    write_csv(path, logger.rows)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 5
    assert {"time_s", "lat_deg", "lon_deg", "alt_rel_m", "distance_to_user_m", "elevation_deg", "plos",
            "rate_mbps", "ray_blocked"} <= set(rows[0])
    assert [int(r["mission_item"]) for r in rows] == list(range(5))
    assert float(rows[3]["rate_mbps"]) == pytest.approx(logger.rows[3].rate_mbps)
    assert rows[0]["ray_blocked"] == ""


def test_metadata_readers():
    meta = {"user": {"lat_deg": 1.5, "lon_deg": 2.5}, "requirement": {"min_plos": 0.83}}
    assert user_from_metadata(meta) == GeoPoint(1.5, 2.5, 0.0)
    assert user_from_metadata({}) is None
    assert requirement_from_metadata(meta) == Requirement(min_plos=0.83)
    with pytest.raises(InputError, match="min_plos"):
        requirement_from_metadata({"requirement": {"plos": 0.8}})
    with pytest.raises(InputError, match="lat_deg"):
        user_from_metadata({"user": {"lat": 1.0}})


def test_channel_module_gives_the_same_link_as_the_spec():
    pytest.importorskip("pso_mission.channel", reason="the channel module is not on this branch yet")
    model = link_model_from_metadata({"channel": {"preset": "default"}})
    uav = np.array([[300.0, -200.0, 400.0], [10.0, 0.0, 100.0]])
    p, r = model(uav, np.zeros(3))
    p_ref, r_ref = reference_link(uav, np.zeros(3))
    np.testing.assert_allclose(p, p_ref, rtol=1e-9)
    np.testing.assert_allclose(r, r_ref, rtol=1e-6)


def test_an_origin_other_than_the_user_changes_no_geometry():
    origin = GeoPoint(47.3970, 8.5440, 470.0)
    around_user = FlightLogger(USER, HOME, link=reference_link)
    around_origin = FlightLogger(USER, HOME, link=reference_link, origin=origin)
    position = at_enu(120.0, -40.0, 200.0)
    a, b = around_user.add(0.0, *position), around_origin.add(0.0, *position)
    assert b.distance_to_user_m == pytest.approx(a.distance_to_user_m, abs=1e-6)
    assert b.elevation_deg == pytest.approx(a.elevation_deg, abs=1e-6)
    assert b.rate_mbps == pytest.approx(a.rate_mbps, rel=1e-4)  # the frames tilt a little apart


def test_world_ray_check_sees_an_obstacle_between_uav_and_user():
    world_module = pytest.importorskip("pso_mission.world", reason="the world module is not on this branch yet")
    from pso_mission.flightlog import world_ray_check

    # User at the origin; a 50 m tower 100 m east of it, with a planning clearance that must not count.
    world = world_module.World.of([world_module.Cylinder((100.0, 0.0), 10.0, 50.0)], world_module.Clearance(30.0, 30.0))
    logger = FlightLogger(USER, HOME, ray_blocked=world_ray_check(world))
    behind_low = logger.add(0.0, *at_enu(200.0, 0.0, 60.0))   # ray passes x = 100 at 30 m: blocked
    behind_high = logger.add(1.0, *at_enu(200.0, 0.0, 140.0))  # at 70 m: clear
    beside = logger.add(2.0, *at_enu(0.0, 200.0, 60.0))        # other direction: clear
    assert behind_low.ray_blocked is True
    assert behind_high.ray_blocked is False and beside.ray_blocked is False
