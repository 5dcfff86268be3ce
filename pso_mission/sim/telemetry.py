"""The simulated vehicle's telemetry: position, landed state, home, battery via ``telemetry_server``."""

from __future__ import annotations

import asyncio
from typing import Callable

from .commands import home as home_of
from .config import SimConfig
from .physics import SimState

__all__ = ["publish_loop"]


async def publish_loop(telemetry, cfg: SimConfig, snapshot: Callable[[], SimState],
                       on_position: Callable[[float], None] | None = None) -> None:
    """Publish through ``telemetry`` (a ``TelemetryServerAsync``) at ``cfg.position_hz`` until cancelled.

    ``snapshot()`` returns a copy of the state, taken under the simulator's lock;
    ``on_position(sim_time_s)`` is told the simulated time of each position before it is sent
    (the simulator stamps the GLOBAL_POSITION_INT with it).
    """
    from mavsdk.plugins.telemetry_server import (
        Battery,
        FixType,
        GpsInfo,
        Heading,
        LandedState,
        Position,
        RawGps,
        VelocityNed,
        VtolState,
    )

    period_s = 1.0 / cfg.position_hz
    home = cfg.home  # the ground's altitude
    tick = 0
    while True:
        s = snapshot()
        here = home_of(s, cfg)  # where the autopilot keeps its home now
        home_pos = Position(here.lat_deg, here.lon_deg, here.alt_m, 0.0)
        # Before its fix (cfg.fix_after_s) the vehicle reports NO_GPS, position 0 N 0 E and no
        # home, as ArduCopter SITL does right after boot.
        fixed = s.sim_time_s >= cfg.fix_after_s
        if fixed:
            position = Position(s.lat_deg, s.lon_deg, home.alt_m + s.alt_rel_m, s.alt_rel_m)
        else:
            position = Position(0.0, 0.0, 0.0, 0.0)
        try:
            east, north, up = s.vel_enu
            if on_position is not None:
                on_position(s.sim_time_s)
            await telemetry.publish_position(position, VelocityNed(north, east, -up), Heading(0.0))
            if tick % max(1, round(cfg.position_hz / 2)) == 0:  # twice a second, as PX4 sends them
                landed = LandedState.IN_AIR if s.in_air else LandedState.ON_GROUND
                await telemetry.publish_extended_sys_state(VtolState.UNDEFINED, landed)
                if fixed:
                    await telemetry.publish_home(home_pos)
                remaining = max(0.0, 100.0 * (1.0 - s.sim_time_s / cfg.battery_capacity_s))
                # MAVSDK's telemetry_server takes the remaining charge as a fraction (0..1) and
                # sends it as percent; 0..100 here overflowed SYS_STATUS's int8 (status showed -37 %).
                battery = Battery(16.0, remaining / 100.0)
                await telemetry.publish_sys_status(battery, True, True, True, True, fixed)
                await telemetry.publish_battery(battery)
                # GPS_RAW_INT: the fix a ground station checks before flying (a 3-D fix, 10 satellites).
                raw = RawGps(0, position.latitude_deg, position.longitude_deg, position.absolute_altitude_m, 0.8, 1.2, 0.0, 0.0)
                gps = GpsInfo(10, FixType.FIX_3D) if fixed else GpsInfo(0, FixType.NO_GPS)
                await telemetry.publish_raw_gps(raw, gps)
        except Exception:
            pass  # a publish racing shutdown
        tick += 1
        await asyncio.sleep(period_s)
