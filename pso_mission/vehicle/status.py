"""What the vehicle reports about itself right now: one :class:`VehicleStatus` snapshot.

Used by ``pso-mission status`` and by the preflight checks of :func:`~.flight.fly`. Each
field is the first value the vehicle reports within a short wait, or ``None`` when it
reports nothing (ArduPilot streams only what was asked for; a field it never sends
stays unknown rather than guessed).
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import asdict, dataclass

from pso_mission.model.geodesy import GeoPoint

__all__ = ["VehicleStatus", "read_status", "first_value"]


@dataclass(frozen=True)
class VehicleStatus:
    """One snapshot of the vehicle's state; ``None`` = not reported.

    position, home: AMSL altitudes. landed_state: ``ON_GROUND``, ``IN_AIR``,
    ``TAKING_OFF``, ``LANDING`` or ``UNKNOWN``. gps_fix: MAVSDK's ``FixType`` name
    (``FIX_3D`` ...). health: MAVSDK's health flags by name (``is_global_position_ok`` ...).
    mission_current / mission_total: the mission progress (item index, item count).
    """

    autopilot: str
    url: str
    armed: bool | None = None
    in_air: bool | None = None
    landed_state: str | None = None
    flight_mode: str | None = None
    position: GeoPoint | None = None
    alt_rel_m: float | None = None
    home: GeoPoint | None = None
    gps_fix: str | None = None
    satellites: int | None = None
    battery_remaining_pct: float | None = None
    battery_voltage_v: float | None = None
    health: dict | None = None
    mission_current: int | None = None
    mission_total: int | None = None

    @property
    def has_fix(self) -> bool | None:
        """A 3-D (or better) fix or a global position estimate; None when neither is reported."""
        if self.gps_fix is not None and self.gps_fix not in ("NO_GPS", "NO_FIX", "FIX_2D"):
            return True
        if self.health is not None and "is_global_position_ok" in self.health:
            return bool(self.health["is_global_position_ok"])
        return None if self.gps_fix is None else False

    @property
    def on_ground(self) -> bool | None:
        """Landed, from the landed state (or ``in_air`` when that is all the vehicle reports)."""
        if self.landed_state not in (None, "UNKNOWN"):
            return self.landed_state == "ON_GROUND"
        return None if self.in_air is None else not self.in_air

    def to_dict(self) -> dict:
        """Plain JSON-able values (positions as {lat_deg, lon_deg, alt_m})."""
        out = asdict(self)
        for key in ("position", "home"):
            point = getattr(self, key)
            out[key] = None if point is None else {"lat_deg": point.lat_deg, "lon_deg": point.lon_deg, "alt_m": point.alt_m}
        out["has_fix"] = self.has_fix
        out["on_ground"] = self.on_ground
        return out


def _set(lat: float, lon: float) -> bool:
    """A position that is set: finite and not PX4's (0, 0) placeholder (AUTOPILOT-NOTES)."""
    return math.isfinite(lat) and math.isfinite(lon) and not (lat == 0.0 and lon == 0.0)


async def first_value(agen, timeout_s: float, accept=lambda value: True):
    """The first value of ``agen`` that ``accept`` takes within ``timeout_s``, else None; closes ``agen``."""

    async def take():
        async for value in agen:
            if accept(value):
                return value
        return None

    try:
        return await asyncio.wait_for(take(), timeout_s)
    except asyncio.TimeoutError:
        return None
    finally:
        await agen.aclose()


async def read_status(link, timeout_s: float = 3.0, optional_timeout_s: float = 1.2) -> VehicleStatus:
    """A :class:`VehicleStatus` of the vehicle behind ``link`` (a :class:`~.link.VehicleLink`).

    Waits at most ``timeout_s`` (wall clock) for what the preflight needs (arming, air,
    mode, position, home) and ``optional_timeout_s`` for the rest (landed state, fix,
    battery, health), all at once. The mission progress is the link's own record.
    """
    telemetry = link.telemetry
    position_ok = lambda p: _set(p.latitude_deg, p.longitude_deg)  # noqa: E731
    optional_s = min(timeout_s, optional_timeout_s)
    (armed, in_air, landed, mode, position, home, gps, battery, health) = await asyncio.gather(
        first_value(telemetry.subscribe_armed(), timeout_s),
        first_value(telemetry.subscribe_in_air(), timeout_s),
        first_value(telemetry.subscribe_landed_state(), optional_s),
        first_value(telemetry.subscribe_flight_mode(), timeout_s),
        first_value(telemetry.subscribe_position(), timeout_s, position_ok),
        first_value(telemetry.subscribe_home(), timeout_s, position_ok),
        first_value(telemetry.subscribe_gps_info(), optional_s),
        first_value(telemetry.subscribe_battery(), optional_s),
        first_value(telemetry.subscribe_health(), optional_s),
    )
    progress = link.mission_progress
    await link.ensure_single_vehicle()  # a status read from two vehicles with one id would mix them

    def name(value) -> str | None:
        return None if value is None else getattr(value, "name", str(value))

    def finite(value) -> float | None:
        return float(value) if value is not None and math.isfinite(value) else None

    health_flags = None
    if health is not None:
        health_flags = {k: bool(v) for k, v in vars(health).items() if k.startswith("is_")}
    return VehicleStatus(
        autopilot=link.autopilot.value,
        url=link.url,
        armed=None if armed is None else bool(armed),
        in_air=None if in_air is None else bool(in_air),
        landed_state=name(landed),
        flight_mode=name(mode),
        position=None if position is None else GeoPoint(position.latitude_deg, position.longitude_deg, position.absolute_altitude_m),
        alt_rel_m=None if position is None else finite(position.relative_altitude_m),
        home=None if home is None else GeoPoint(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m),
        gps_fix=None if gps is None else name(gps.fix_type),
        satellites=None if gps is None else int(gps.num_satellites),
        battery_remaining_pct=None if battery is None else finite(battery.remaining_percent),
        battery_voltage_v=None if battery is None else finite(battery.voltage_v),
        health=health_flags,
        mission_current=None if progress is None else progress[0],
        mission_total=None if progress is None else progress[1],
    )
