"""Mission files: exact round trips, malformed files, and two independent readers.

The independent readers are MAVSDK's mission importers (C++, through the native
binding, fed a heartbeat of the autopilot whose rules they apply) and pymavlink's
``mavwp``.
"""

import json
import math
import time

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pso_mission.errors import FileFormatError, InputError
from pso_mission.mavlink.files import (
    items_equal,
    missions_equal,
    plan_to_dict,
    read_mission,
    sidecar_path,
    write_mission,
)
from pso_mission.mavlink.mission import Autopilot, FenceZone, MavCmd, MavFrame, Mission, MissionItem, VehicleType, deg_to_e7
from pso_mission.model.geodesy import GeoPoint
from pso_mission.mavlink.missionbuild import MissionOptions, build_mission
from pso_mission.model.world import Clearance, Cylinder, World, rectangle

ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)

# -- strategies ------------------------------------------------------------------
lat_e7 = st.integers(-900_000_000, 900_000_000)
lon_e7 = st.integers(-1_800_000_000, 1_800_000_000)
param = st.one_of(st.floats(allow_nan=False, allow_infinity=False, width=64), st.just(math.nan))
finite = st.floats(-1e6, 1e6, allow_nan=False)
global_frames = st.sampled_from([MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL, MavFrame.GLOBAL_TERRAIN_ALT])


@st.composite
def items(draw, index):
    frame = draw(st.one_of(global_frames, st.just(MavFrame.MISSION)))
    is_global = frame is not MavFrame.MISSION
    return MissionItem(
        seq=index,
        frame=frame,
        command=draw(st.sampled_from([c for c in MavCmd if c < 5000])),
        autocontinue=draw(st.sampled_from([0, 1])),
        param1=draw(param), param2=draw(param), param3=draw(param), param4=draw(param),
        x=draw(lat_e7) if is_global else 0,
        y=draw(lon_e7) if is_global else 0,
        z=draw(finite),
    )


latlon = st.tuples(st.floats(-89, 89), st.floats(-179, 179))


@st.composite
def missions(draw):
    n = draw(st.integers(0, 6))
    zones = draw(st.lists(st.one_of(
        st.builds(lambda c, r, inc: FenceZone(inc, center_deg=c, radius_m=r), latlon, st.floats(0.1, 1e4), st.booleans()),
        st.builds(lambda vs, inc: FenceZone(inc, vertices_deg=tuple(vs)), st.lists(latlon, min_size=3, max_size=6), st.booleans()),
    ), max_size=3))
    home = GeoPoint(*draw(latlon), draw(finite))
    meta = draw(st.dictionaries(st.text(max_size=5), st.one_of(st.integers(), st.text(max_size=5), finite), max_size=3))
    return Mission(
        items=tuple(draw(items(i)) for i in range(n)),
        home=home,
        fence=tuple(sorted(zones, key=lambda z: z.is_circle)),  # .plan keeps polygons, then circles
        rally=tuple(GeoPoint(*draw(latlon), draw(finite)) for _ in range(draw(st.integers(0, 2)))),
        autopilot=draw(st.sampled_from(list(Autopilot))),
        vehicle_type=draw(st.sampled_from(list(VehicleType))),
        cruise_speed_m_s=draw(st.one_of(st.none(), st.floats(0.1, 50))),
        hover_speed_m_s=draw(st.one_of(st.none(), st.floats(0.1, 50))),
        metadata=meta,
    )


@pytest.mark.parametrize("suffix", [".plan", ".waypoints"])
@settings(max_examples=60, deadline=None)
@given(mission=missions())
def test_write_then_read_gives_back_the_same_mission(tmp_path_factory, suffix, mission):
    path = tmp_path_factory.mktemp("rt") / f"m{suffix}"
    write_mission(path, mission)
    back = read_mission(path)
    assert missions_equal(back, mission)


@settings(max_examples=200, deadline=None)
@given(lat=st.floats(-90, 90), lon=st.floats(-180, 180))
def test_plan_positions_round_to_within_half_e7(lat, lon):
    item = MissionItem(0, MavFrame.GLOBAL_RELATIVE_ALT, MavCmd.NAV_WAYPOINT, x=deg_to_e7(lat), y=deg_to_e7(lon), z=10)
    assert abs(item.x / 1e7 - lat) <= 0.5e-7 + 1e-15 and abs(item.y / 1e7 - lon) <= 0.5e-7 + 1e-15


# -- a realistic mission -----------------------------------------------------------
WORLD = World.of([Cylinder((60.0, 30.0), 8.0, 40.0), rectangle((150.0, 150.0), (30.0, 20.0), 25.0)], Clearance(5.0, 5.0))
PATH = np.array([[0, 0, 0], [0, 0, 10], [30, -10, 27], [90, 10, 60], [140, 110, 60], [200, 200, 60.0]])


def realistic(autopilot, **kw):
    return build_mission(PATH, ORIGIN, MissionOptions(autopilot=autopilot, fence=True, **kw), world=WORLD, metadata={"k": 1})


# -- malformed files -----------------------------------------------------------------
def _plan_text(mutate):
    data = plan_to_dict(realistic("px4"))
    mutate(data)
    return json.dumps(data)


@pytest.mark.parametrize(
    "mutate,needle",
    [
        (lambda d: d.pop("geoFence"), "geoFence"),
        (lambda d: d.pop("rallyPoints"), "rallyPoints"),
        (lambda d: d.pop("mission"), "mission"),
        (lambda d: d.update(version=2), "version"),
        (lambda d: d["mission"].update(version=1), "mission version"),
        (lambda d: d["geoFence"].update(version=1), "geoFence version"),
        (lambda d: d["mission"].pop("plannedHomePosition"), "plannedHomePosition"),
        (lambda d: d["mission"]["items"][0].update(params=[0, 0, 0]), "exactly 7"),
        (lambda d: d["mission"]["items"][0].update(type="ComplexItem"), "SimpleItem"),
        (lambda d: d["mission"]["items"][0].update(command=9999), "command"),
        (lambda d: d.update(fileType="Mission"), "fileType"),
    ],
)
def test_malformed_plan_is_a_one_line_file_format_error(tmp_path, mutate, needle):
    path = tmp_path / "bad.plan"
    path.write_text(_plan_text(mutate))
    with pytest.raises(FileFormatError) as info:
        read_mission(path)
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_truncated_and_empty_files_are_file_format_errors(tmp_path):
    good = tmp_path / "good.plan"
    write_mission(good, realistic("px4"))
    text = good.read_text()
    for name, content in (("trunc.plan", text[: len(text) // 2]), ("empty.plan", "")):
        path = tmp_path / name
        path.write_text(content)
        with pytest.raises(FileFormatError):
            read_mission(path)
    wp = tmp_path / "good.waypoints"
    write_mission(wp, realistic("ardupilot"))
    lines = wp.read_text().splitlines()
    cut = tmp_path / "cut.waypoints"
    cut.write_text("\n".join(lines[:-1]) + "\n" + "\t".join(lines[-1].split("\t")[:7]) + "\n")
    with pytest.raises(FileFormatError, match="12"):
        read_mission(cut)
    bad = tmp_path / "hdr.waypoints"
    bad.write_text("QGC WPL 100\n" + "\n".join(lines[1:]))
    with pytest.raises(FileFormatError, match="QGC WPL 110"):
        read_mission(bad)


def test_unknown_extension_and_missing_file_are_input_errors(tmp_path):
    with pytest.raises(InputError, match=".plan or .waypoints"):
        write_mission(tmp_path / "m.txt", realistic("px4"))
    with pytest.raises(InputError, match="does not exist"):
        read_mission(tmp_path / "none.plan")


def test_plan_file_has_all_sections_and_right_types(tmp_path):
    for autopilot, firmware in (("ardupilot", 3), ("px4", 12)):
        data = plan_to_dict(realistic(autopilot))
        assert data["fileType"] == "Plan" and data["version"] == 1 and isinstance(data["groundStation"], str)
        assert data["mission"]["version"] == 2 and data["geoFence"]["version"] == 2 and data["rallyPoints"]["version"] == 2
        assert data["mission"]["firmwareType"] == firmware and data["mission"]["vehicleType"] == 2
        assert len(data["mission"]["plannedHomePosition"]) == 3
        for item in data["mission"]["items"]:
            assert len(item["params"]) == 7 and item["type"] == "SimpleItem"
        for zone in data["geoFence"]["polygons"] + data["geoFence"]["circles"]:
            assert zone["version"] == 1 and zone["inclusion"] is False


def test_waypoints_file_is_tab_separated_lf_with_8_decimals(tmp_path):
    path = tmp_path / "m.waypoints"
    write_mission(path, realistic("ardupilot"))
    raw = path.read_bytes()
    assert b"\r" not in raw
    lines = raw.decode().splitlines()
    assert lines[0] == "QGC WPL 110"
    for line in lines[1:]:
        fields = line.split("\t")
        assert len(fields) == 12
        assert len(fields[8].split(".")[1]) >= 8 and len(fields[9].split(".")[1]) >= 8
    assert lines[1].split("\t")[0] == "0" and lines[1].split("\t")[2] == "0"  # home, frame 0
    assert sidecar_path(path).is_file()


def test_waypoints_without_sidecar_still_read(tmp_path):
    path = tmp_path / "m.waypoints"
    mission = realistic("ardupilot")
    write_mission(path, mission)
    sidecar_path(path).unlink()
    back = read_mission(path)
    assert len(back.items) == len(mission.items) and all(items_equal(a, b) for a, b in zip(back.items, mission.items))
    assert back.home == mission.home


# -- pymavlink mavwp -----------------------------------------------------------------
def test_pymavlink_mavwp_reads_the_waypoints_file(tmp_path):
    from pymavlink import mavwp

    path = tmp_path / "m.waypoints"
    mission = realistic("ardupilot", hold_s=20, then="rtl")
    write_mission(path, mission)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(mission.items) + 1
    home = loader.wp(0)
    assert home.x == pytest.approx(mission.home.lat_deg, abs=1e-9) and home.y == pytest.approx(mission.home.lon_deg, abs=1e-9)
    for index, item in enumerate(mission.items, start=1):
        wp = loader.wp(index)
        assert (wp.seq, wp.frame, wp.command) == (index, int(item.frame), int(item.command))
        assert deg_to_e7(wp.x) == item.x and deg_to_e7(wp.y) == item.y
        assert wp.z == pytest.approx(item.z, abs=1e-6)


# -- MAVSDK importers ----------------------------------------------------------------
def _mavsdk_importer(autopilot_number):
    """A MissionRaw plugin on a system that is only a heartbeat fed through ``raw://``."""
    from mavsdk.component_type import ComponentType
    from mavsdk.mavsdk import Configuration, Mavsdk
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw
    from pymavlink.dialects.v20 import common as mavlink

    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.add_any_connection("raw://")

    class Sink:
        def write(self, data):
            pass

    encoder = mavlink.MAVLink(Sink(), srcSystem=1, srcComponent=1)
    heartbeat = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, autopilot_number, 0, 0, mavlink.MAV_STATE_STANDBY, 3
    )
    deadline = time.monotonic() + 5
    while not sdk.system_count() and time.monotonic() < deadline:
        sdk.pass_received_raw_bytes(heartbeat.pack(encoder))
        time.sleep(0.02)
    assert sdk.system_count() == 1
    return sdk, MissionRaw(sdk.get_systems()[0])


@pytest.fixture(scope="module", params=[("ardupilot", 3), ("px4", 12)], ids=["ardupilot", "px4"])
def importer(request):
    name, number = request.param
    sdk, plugin = _mavsdk_importer(number)
    yield name, plugin
    sdk.destroy()


def _same_position(theirs, ours):
    assert (theirs.command, theirs.x, theirs.y) == (int(ours.command), ours.x, ours.y)
    assert theirs.z == pytest.approx(ours.z, abs=1e-3)  # MAVSDK keeps z as float32
    assert theirs.frame == int(ours.frame)


def test_mavsdk_imports_the_plan_file_with_the_same_positions(tmp_path, importer):
    name, plugin = importer
    mission = realistic(name, hold_s=15, then="rtl")
    path = tmp_path / "m.plan"
    write_mission(path, mission)
    data = plugin.import_qgroundcontrol_mission(str(path))
    got = list(data.mission_items)
    if name == "ardupilot":  # MAVSDK prepends plannedHomePosition as seq 0 on ArduPilot
        home, got = got[0], got[1:]
        assert (home.x, home.y) == (deg_to_e7(mission.home.lat_deg), deg_to_e7(mission.home.lon_deg))
    assert len(got) == len(mission.items)
    for theirs, ours in zip(got, mission.items):
        _same_position(theirs, ours)
    assert len(data.geofence_items) == sum(1 if z.is_circle else len(z.vertices_deg) for z in mission.fence) > 0


def test_mavsdk_imports_the_waypoints_file_with_the_same_positions(tmp_path, importer):
    name, plugin = importer
    mission = realistic(name, hold_s=15, then="land")
    path = tmp_path / "m.waypoints"
    write_mission(path, mission)
    got = list(plugin.import_mission_planner_mission(str(path)).mission_items)
    # Line 0 is home; on ArduPilot MAVSDK prepends a copy of the first line as home too.
    skip = 2 if name == "ardupilot" else 1
    for home in got[:skip]:
        assert (home.x, home.y) == (deg_to_e7(mission.home.lat_deg), deg_to_e7(mission.home.lon_deg))
    got = got[skip:]
    assert len(got) == len(mission.items)
    for theirs, ours in zip(got, mission.items):
        _same_position(theirs, ours)
