"""``fly`` and the vehicle link when the vehicle misbehaves (#11): a vehicle just booted
(no fix yet), a vehicle that vanishes or restarts mid-flight, a fast telemetry stream,
failures under ``--json``, and the service share the summary and the plot both report.
All on the built-in vehicle, sped up."""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import re
import threading
import time

import numpy as np
import pytest
from vehicle_support import HOME, free_udp_port, line_mission, mission_file, plan_metadata, sim_running, wait_until

from pso_mission.cli import main
from pso_mission.sim import SimConfig
from pso_mission.sim.thread import SimThread
from pso_mission.vehicle.flight import SampleFeed
from pso_mission.vehicle.flightlog import read_csv

SPEEDUP = 20.0


def run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def _user_at(lat_offset_deg):
    return {"lat_deg": HOME.lat_deg + lat_offset_deg, "lon_deg": HOME.lon_deg, "alt_m": HOME.alt_m}


def _mission(tmp_path, n=2, spacing_deg=1.5e-4, user_offset_deg=3e-4, name="m.plan", alt_m=6.0):
    mission = line_mission(n, spacing_deg=spacing_deg, alt_m=alt_m, speed_m_s=10.0,
                           metadata=plan_metadata(_user_at(user_offset_deg)))
    return mission_file(tmp_path, mission, name)


def _summary_value(out: str, key: str) -> str:
    return next(line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith(key))


# ------------------------------------------------------------------ a vehicle just booted
def test_fly_waits_for_the_fix_and_home_of_a_vehicle_just_booted_then_flies(tmp_path):
    path = _mission(tmp_path)
    # 100 vehicle seconds without a fix (5 s of wall clock), as ArduCopter SITL after boot.
    with sim_running(speedup=SPEEDUP, heartbeat_hz=10.0, fix_after_s=100.0) as (url, _sim):
        code, out, err = run(["fly", path, "--connect", url, "--time-scale", SPEEDUP, "--serve-s", "1",
                              "--fix-timeout", "60", "--json"])
    assert code == 0, err
    waiting = [line for line in err.splitlines() if "waiting up to 60 s" in line]
    assert len(waiting) == 1, err
    assert "position, 3-D fix and home" in waiting[0] and "NO_GPS" in waiting[0]
    data = json.loads(out)
    assert data["ok"] is True and data["exit_code"] == 0 and data["error"] is None and data["reached"] is True


def test_fly_refuses_in_one_line_when_the_fix_never_comes(tmp_path):
    path = _mission(tmp_path)
    with sim_running(speedup=SPEEDUP, heartbeat_hz=10.0, fix_after_s=1e9) as (url, sim):
        start = time.monotonic()
        code, out, err = run(["fly", path, "--connect", url, "--time-scale", SPEEDUP, "--fix-timeout", "2", "--json"])
        took_s = time.monotonic() - start
        mode, alt = sim.sim.state_snapshot()[3], sim.sim.state_snapshot()[2]
    assert code == 4
    lines = [line for line in err.splitlines() if line.startswith("pso-mission:")]
    assert len(lines) == 2 and "waiting up to 2 s" in lines[0], err
    assert "still has no position and no 3-D fix and no home after 2 s" in lines[1] and "--fix-timeout" in lines[1]
    assert took_s < 15.0 and alt == 0.0, "refused without arming, soon after the time-out"
    data = json.loads(out)
    assert data == {"command": "fly", "ok": False, "error": lines[1].split("error: ", 1)[1], "exit_code": 4}


# ------------------------------------------------------------------ the vehicle vanishes
KILL_SPEEDUP = 10.0

def _fly_and_kill(tmp_path, restart: bool):
    """Fly a long line at 20 m, kill the vehicle once it is 12 m up (and start a fresh one on the
    same port if ``restart``); returns (code, out, err, wall-clock marks, log)."""
    path = _mission(tmp_path, n=3, spacing_deg=6e-4, user_offset_deg=2e-3, alt_m=20.0)
    log = tmp_path / "f.csv"
    port = free_udp_port()
    config = SimConfig(connect_url=f"udpout://127.0.0.1:{port}", speedup=KILL_SPEEDUP, heartbeat_hz=10.0)
    sims = [SimThread(config).__enter__()]
    marks: dict = {}

    def kill():
        if wait_until(lambda: sims[0].sim.state_snapshot()[2] > 12.0, 60.0):
            marks["killed"] = time.monotonic()
            sims[0].__exit__(None, None, None)
            if restart:
                time.sleep(1.5)  # a restart takes its time (PX4 and ArduCopter SITL boot for seconds)
                sims.append(SimThread(config).__enter__())

    killer = threading.Thread(target=kill, daemon=True)
    try:
        killer.start()
        marks["start"] = time.monotonic()
        code, out, err = run(["fly", path, "--connect", f"udpin://127.0.0.1:{port}", "--time-scale", KILL_SPEEDUP,
                              "--log", log, "--link-timeout", "5" if restart else "2", "--flight-timeout", "120"])
        marks["end"] = time.monotonic()
        killer.join(10)
    finally:
        for sim in sims[1:]:
            sim.__exit__(None, None, None)
    assert "killed" in marks, "the vehicle never climbed to 12 m"
    return code, out, err, marks, log


def test_a_vehicle_that_vanishes_mid_flight_ends_the_flight_in_one_line_within_the_link_timeout(tmp_path):
    code, out, err, marks, log = _fly_and_kill(tmp_path, restart=False)
    assert code == 4
    errors = [line for line in err.splitlines() if line.startswith("pso-mission: error")]
    assert len(errors) == 1, err
    line = errors[0]
    assert "lost the link to the vehicle: no telemetry for 2 s" in line
    assert "last seen armed, in the air, mode MISSION" in line and f"the log so far is in {log}" in line
    assert marks["end"] - marks["killed"] < 2.0 + 8.0, "ends soon after the link time-out, not at --flight-timeout"
    rows = read_csv(log)
    assert len(rows) > 5 and rows["alt_rel_m"][-1] > 8.0, "the log is kept up to the last sample"


def test_a_vehicle_restarted_mid_flight_is_named_as_such_and_its_new_boot_is_not_counted(tmp_path):
    code, out, err, marks, log = _fly_and_kill(tmp_path, restart=True)
    assert code == 4
    errors = [line for line in err.splitlines() if line.startswith("pso-mission: error")]
    assert len(errors) == 1, err
    assert "the vehicle restarted mid-flight" in errors[0] and "last seen armed, in the air" in errors[0]
    assert "left the mission (disarmed)" not in err
    rows = read_csv(log)
    # Only this flight's samples: the last one is in the air (the restarted vehicle's, on the
    # ground at home, are not), and the time flown is no longer than fly ran before the kill.
    assert rows["alt_rel_m"][-1] > 8.0
    flown_s = float(_summary_value(out, "time flown").split()[0])
    assert flown_s <= (marks["killed"] - marks["start"]) * KILL_SPEEDUP + 1.0
    assert flown_s == pytest.approx(rows["time_s"][-1] - rows["time_s"][0], abs=0.05)


# ------------------------------------------------------------------ keeping up with the telemetry
class _FastLink:
    """A stand-in for VehicleLink.samples(): ``n`` samples as fast as the loop runs."""

    def __init__(self, n):
        self.n = n
        self.latest = -1

    async def samples(self, clock=None):
        for k in range(self.n):
            self.latest = k
            yield k
            await asyncio.sleep(0)


def test_sample_feed_keeps_the_newest_samples_for_a_slow_supervisor_and_counts_the_rest():
    async def go():
        link = _FastLink(500)
        feed = SampleFeed(link, size=8)
        got, behind = [], []
        while True:
            sample = await feed.next(0.5)
            if sample is None:
                break
            got.append(sample)
            behind.append(link.latest - sample)
            await asyncio.sleep(0.002)  # a supervisor slower than the stream
        await feed.close()
        return got, behind, feed.skipped

    got, behind, skipped = asyncio.run(go())
    assert got == sorted(got) and got[-1] == 499, "in order, up to the newest"
    assert len(got) + skipped == 500 and skipped > 0
    # Never more than the queue (8) behind the stream, plus the one sample on its way into it.
    assert max(behind) <= 8 + 1


def test_a_fast_stream_at_x10_drops_no_subscription_callbacks(tmp_path, capfd):
    # 100 position reports per wall second (PX4 at ten times real time sends about 50), MAVSDK's
    # own log shown from WARN up: it says "Dropping subscription callbacks" when a subscriber lags.
    path = _mission(tmp_path, n=2, spacing_deg=3e-4, user_offset_deg=6e-4)
    with sim_running(speedup=10.0, heartbeat_hz=10.0, position_hz=100.0) as (url, _sim):
        code = main(["fly", path, "--connect", url, "--time-scale", "10", "--serve-s", "10", "--mavsdk-log", "WARN"])
    captured = capfd.readouterr()
    assert code == 0, captured.err
    assert "Dropping subscription callbacks" not in captured.err + captured.out
    samples = int(_summary_value(captured.out, "samples").split()[0])
    flown_s = float(_summary_value(captured.out, "time flown").split()[0])
    assert samples >= 0.5 * 100.0 * flown_s / 10.0, "the stream was really that fast"


# ------------------------------------------------------------------ the vehicle's clock
def test_sample_clock_spaces_a_burst_by_the_vehicles_time_and_starts_anew_after_a_restart():
    from pso_mission.vehicle.link import SampleClock

    clock = SampleClock(time_scale=10.0)
    # Five reports one vehicle second apart that reach the ground in one burst at 3 s.
    stamps = [clock.stamp(0.5, 100.0)] + [clock.stamp(3.0, 100.0 + k) for k in range(1, 5)]
    assert stamps == pytest.approx([0.5, 0.6, 0.7, 0.8, 0.9]), "the vehicle's spacing over the scale"
    assert clock.name == "vehicle"
    # A restart: the vehicle's time goes back; the clock goes on from the later arrival.
    assert clock.stamp(9.0, 2.0) == pytest.approx(9.0)
    assert clock.stamp(9.0, 3.0) == pytest.approx(9.1)
    # No vehicle time: the arrival, never earlier than the last stamp.
    assert clock.stamp(9.05, None) == pytest.approx(9.1) and clock.name == "vehicle and arrival"
    only = SampleClock()
    assert [only.stamp(t, None) for t in (1.0, 2.0)] == [1.0, 2.0] and only.name == "arrival"


def test_a_slow_ground_does_not_stretch_a_short_lapse_over_the_hold_on_the_vehicles_clock(tmp_path):
    """The ground stalls (a blocking 1.5 s in ``on_sample``) on the one sample at the serving point
    where the requirement failed; the reports of the stall reach it in a burst. On the vehicle's
    clock the lapse lasts one report (0.1 s of 1.5 s of hold, wall): the flight succeeds, and the
    share is the one of the vehicle's own times. On the arrival clock the lapse would cover the
    stall, most of the hold: the same good flight would fail."""
    from pso_mission.vehicle import LinkOptions, VehicleLink
    from pso_mission.vehicle.flight import FlightOptions, fly
    from pso_mission.vehicle.items import serving_index
    from pso_mission.vehicle.service import held_share

    scale, serve_s, stall_s = 10.0, 15.0, 1.5
    mission = line_mission(2, spacing_deg=1.5e-4, alt_m=6.0, speed_m_s=10.0, metadata=plan_metadata(_user_at(3e-4)))
    target = serving_index(mission.items)
    seen: list = []

    def on_sample(sample, togo_m):
        lapse = not any(not m for _, m in seen) and sample.mission_current >= target and togo_m <= 1.9
        seen.append((sample, not lapse))
        if lapse:
            time.sleep(stall_s)  # the ground is slow: the loop (and the link's task) stand still
        return not lapse

    async def go(url):
        options = LinkOptions(connect_timeout_s=10.0, transfer_timeout_s=10.0, retries=2, retry_delay_s=0.2)
        async with await VehicleLink.connect(url, options) as link:
            return await fly(link, mission, FlightOptions(time_scale=scale, serve_s=serve_s, min_share=0.9),
                             on_sample=on_sample)

    with sim_running(speedup=scale, heartbeat_hz=10.0) as (url, _sim):
        outcome = asyncio.run(go(url))
    samples = [s for s, _ in seen]
    met = [m for _, m in seen]
    assert outcome.clock == "vehicle" and all(s.vehicle_time_s is not None for s in samples)
    lapse = met.index(False)
    assert outcome.success, outcome.reason
    # The built-in vehicle stamps its reports on its simulated clock: it runs ``scale`` times
    # faster than the wall clock (the stall included: the simulator has its own thread).
    a_span, v_span = samples[-1].arrival_s - samples[0].arrival_s, samples[-1].vehicle_time_s - samples[0].vehicle_time_s
    assert 0.7 * scale * a_span < v_span < 1.1 * scale * a_span
    # The reports of the stall came in a burst: on the arrival clock they share (about) one time.
    after = [s.arrival_s for s in samples[lapse + 1:lapse + 6]]
    assert after[0] - samples[lapse].arrival_s >= stall_s - 0.05 and max(after) - min(after) < 0.1
    # The hold and its share on the vehicle's own times (seconds since boot, in vehicle seconds).
    v = np.array([s.vehicle_time_s for s in samples])
    start = next(s.vehicle_time_s for s in samples if s.time_s == outcome.served_time_s)
    assert outcome.serve_window_s[1] - outcome.serve_window_s[0] == pytest.approx(serve_s / scale)
    by_vehicle = held_share(v, met, start, start + serve_s)
    assert outcome.held_share == pytest.approx(by_vehicle, abs=0.02)
    assert outcome.held_share >= 0.9
    # The same samples on the ground's arrival clock: the lapse would hold through the stall.
    a = np.array([s.arrival_s for s in samples])
    a_start = next(s.arrival_s for s in samples if s.time_s == outcome.served_time_s)
    assert held_share(a, met, a_start, a_start + serve_s / scale) < 0.9


# ------------------------------------------------------------------ one service share
def test_plot_and_summary_report_the_same_time_weighted_share_of_the_hold(tmp_path):
    # The hold is declared 25 m before the serving point (--arrival-radius 25): the vehicle
    # flies on into the region where the requirement holds, so the share is partial.
    path = _mission(tmp_path, n=2, spacing_deg=2.5e-4, user_offset_deg=7.5e-4)
    log = tmp_path / "f.csv"
    with sim_running(speedup=SPEEDUP, heartbeat_hz=10.0) as (url, _sim):
        code, out, err = run(["fly", path, "--connect", url, "--time-scale", SPEEDUP, "--serve-s", "6",
                              "--min-share", "0", "--arrival-radius", "25", "--log", log])
    assert code == 0, err
    assert "# clock: vehicle\n" in log.read_text(), "the log says its times are the vehicle's"
    summary_pct = float(_summary_value(out, "service at hold").split()[0])
    flight = read_csv(log)
    share, over = flight.requirement_share()
    assert over == "the hold"
    assert 100 * share == pytest.approx(summary_pct, abs=0.051)
    # Independently: the hold's share on a fine grid, each instant taking the last sample before it.
    t, met = flight["time_s"], flight["requirement_met"] > 0.5
    start, end = flight.hold_s
    grid = np.linspace(start, end, 20001)
    idx = np.searchsorted(t, grid, side="right") - 1
    assert 100 * np.where(idx >= 0, met[np.clip(idx, 0, None)], False).mean() == pytest.approx(summary_pct, abs=0.2)
    from pso_mission.plot import flight_figure

    title = flight_figure(flight)._suptitle.get_text()
    assert f"requirement held {summary_pct:.1f} % of the hold (time-weighted)" in title


# ------------------------------------------------------------------ failures under --json
def test_a_failed_upload_json_prints_one_error_object_and_one_line(tmp_path):
    path = _mission(tmp_path)
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    code, out, err = run(["upload", path, "--connect", url, "--connect-timeout", "1", "--json"])
    assert code == 4
    lines = [line for line in err.splitlines() if line.startswith("pso-mission: error: ")]
    assert len(lines) == 1
    data = json.loads(out)
    assert data == {"command": "upload", "ok": False, "error": lines[0][len("pso-mission: error: "):], "exit_code": 4}
    code, out, err = run(["fly", tmp_path / "missing.plan", "--connect", url, "--json"])
    assert code == 2 and json.loads(out)["exit_code"] == 2 and json.loads(out)["ok"] is False
    assert re.search(r"missing\.plan", json.loads(out)["error"])


# ------------------------------------------------------------------ two vehicles with one id
def test_two_vehicles_with_one_id_are_refused_by_status_and_hold_too_and_neither_is_commanded():
    # connect no longer sits out the duplicate window: the reads run during it, and status
    # and hold wait for its end before they report or command.
    port = free_udp_port()
    sims = [SimThread(SimConfig(connect_url=f"udpout://127.0.0.1:{port}", system_id=1)) for _ in range(2)]
    with sims[0], sims[1]:
        url = f"udpin://127.0.0.1:{port}"
        status = run(["status", "--connect", url, "--json"])
        hold = run(["hold", "--connect", url])
        modes = [sim.sim.state_snapshot()[3] for sim in sims]
    for code, out, err in (status, hold):
        lines = [line for line in err.splitlines() if line.startswith("pso-mission: error: ")]
        assert code == 4 and len(lines) == 1 and "two vehicles answer as system 1" in lines[0], err
    assert json.loads(status[1])["ok"] is False
    assert "hold" not in modes
