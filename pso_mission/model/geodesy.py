"""Local ENU metres <-> WGS84, through pymap3d (a well-tested geodesy library).

The origin is always explicit: a :class:`GeoPoint` whose
position is local (0, 0, 0). Altitudes are metres above mean sea level (WGS84
ellipsoid heights; the difference does not matter for the short local frames used).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

from ..errors import InputError

__all__ = ["GeoPoint", "enu_to_geodetic", "geodetic_to_enu", "great_circle_m", "check_lat_lon", "parse_lat_lon", "EARTH_RADIUS_M"]

#: The mean Earth radius (IUGG), metres: for great-circle distances far beyond a local frame.
EARTH_RADIUS_M = 6_371_008.8


@dataclass(frozen=True)
class GeoPoint:
    """A WGS84 position; ``alt_m`` is AMSL (metres)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0


def enu_to_geodetic(enu_m: np.ndarray, origin: GeoPoint) -> np.ndarray:
    """ENU metres ``(n, 3)`` to ``(n, 3)`` of (lat_deg, lon_deg, alt_m AMSL)."""
    enu = np.asarray(enu_m, dtype=float).reshape(-1, 3)
    lat, lon, alt = pymap3d.enu2geodetic(
        enu[:, 0], enu[:, 1], enu[:, 2], origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return np.column_stack([lat, lon, alt])


def geodetic_to_enu(geo: np.ndarray, origin: GeoPoint) -> np.ndarray:
    """``(n, 3)`` of (lat_deg, lon_deg, alt_m) to ENU metres ``(n, 3)``."""
    g = np.asarray(geo, dtype=float).reshape(-1, 3)
    e, n, u = pymap3d.geodetic2enu(g[:, 0], g[:, 1], g[:, 2], origin.lat_deg, origin.lon_deg, origin.alt_m)
    return np.column_stack([e, n, u])


def great_circle_m(lat1_deg, lon1_deg, lat2_deg, lon2_deg) -> np.ndarray:
    """Great-circle distance on the mean sphere, metres (haversine; scalars or arrays that broadcast).

    Within 0.5 % of the ellipsoidal distance anywhere; for messages about far-away data,
    where a local ENU frame means nothing.

    >>> round(float(great_circle_m(0.0, 179.5, 0.0, -179.5)))
    111195
    """
    lat1, lon1, lat2, lon2 = (np.radians(np.asarray(v, dtype=float)) for v in (lat1_deg, lon1_deg, lat2_deg, lon2_deg))
    h = np.sin((lat2 - lat1) / 2) ** 2 + np.cos(lat1) * np.cos(lat2) * np.sin((lon2 - lon1) / 2) ** 2
    return 2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))


def check_lat_lon(lat_deg: float, lon_deg: float, what: str = "position") -> None:
    """Raise :class:`InputError` unless (lat, lon) is a finite, in-range WGS84 position."""
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
        raise InputError(f"{what} {lat_deg},{lon_deg} is not a number: give LAT,LON in decimal degrees")
    if not -90.0 <= lat_deg <= 90.0:
        hint = " (it looks like LON,LAT: swap them)" if -90.0 <= lon_deg <= 90.0 and abs(lat_deg) <= 180 else ""
        raise InputError(f"{what} latitude {lat_deg} is outside -90..90{hint}")
    if not -180.0 <= lon_deg <= 180.0:
        raise InputError(f"{what} longitude {lon_deg} is outside -180..180: give LAT,LON in decimal degrees")


def parse_lat_lon(text: str, what: str = "position", with_alt: bool = False) -> GeoPoint:
    """Parse ``"LAT,LON"`` (or ``"LAT,LON,ALT"`` when ``with_alt``) into a GeoPoint.

    >>> parse_lat_lon("47.3977,8.5456")
    GeoPoint(lat_deg=47.3977, lon_deg=8.5456, alt_m=0.0)
    """
    parts = [p.strip() for p in str(text).split(",")]
    allowed = (2, 3) if with_alt else (2,)
    form = "LAT,LON[,ALT]" if with_alt else "LAT,LON"
    if len(parts) not in allowed:
        raise InputError(f"{what} {text!r} is not {form}: give decimal degrees, e.g. 47.3977,8.5456")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"{what} {text!r} is not {form}: give decimal degrees, e.g. 47.3977,8.5456") from None
    check_lat_lon(values[0], values[1], what)
    if len(values) == 3 and not math.isfinite(values[2]):
        raise InputError(f"{what} altitude {parts[2]!r} is not a number of metres")
    return GeoPoint(values[0], values[1], values[2] if len(values) == 3 else 0.0)
