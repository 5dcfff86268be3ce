"""Air-to-ground channel of docs/model.md §2: LoS probability, gain, SNR and Shannon rate.

Positions are local ENU metres. UAV positions are arrays ``(n, 3)`` (or ``(3,)``);
the user position is ``(3,)``. Every result has one value per UAV position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError

__all__ = [
    "ChannelParams",
    "PRESETS",
    "preset",
    "db_to_linear",
    "elevation_deg",
    "plos_from_elevation",
    "plos",
    "gain",
    "snr",
    "rate_mbps",
    "LinkQuality",
    "link_quality",
]

SPEED_OF_LIGHT_M_S = 299_792_458.0


def db_to_linear(value_db: float) -> float:
    """Power ratio in dB to a linear factor (3 dB -> 1.995)."""
    return 10.0 ** (value_db / 10.0)


@dataclass(frozen=True)
class ChannelParams:
    """Every parameter of the channel model, with units in the names.

    ``mu_los`` / ``mu_nlos`` are the *linear* excess-attenuation factors that
    multiply the path loss. Build them from dB with :func:`db_to_linear`; the
    ``paper`` preset uses the paper's printed numbers as linear factors (docs/model.md §2).
    """

    b1: float = 0.36
    b2: float = 0.21
    zeta_deg: float = 15.0
    alpha: float = 2.0
    carrier_hz: float = 2.0e9
    mu_los: float = db_to_linear(3.0)
    mu_nlos: float = db_to_linear(23.0)
    noise_dbm_per_hz: float = -170.0
    bandwidth_hz: float = 1.0e6
    tx_power_w: float = 1.0

    def __post_init__(self) -> None:
        for name in ("b1", "b2", "alpha", "carrier_hz", "mu_los", "mu_nlos", "bandwidth_hz", "tx_power_w"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"channel parameter {name}={value!r} must be a positive number")

    @property
    def k0(self) -> float:
        """Free-space constant K0 = (4 pi f_c / c)^2."""
        return (4.0 * math.pi * self.carrier_hz / SPEED_OF_LIGHT_M_S) ** 2

    @property
    def noise_w(self) -> float:
        """Noise power sigma^2 = B * N0 in watts."""
        return self.bandwidth_hz * 10.0 ** ((self.noise_dbm_per_hz - 30.0) / 10.0)

    def with_(self, **changes: float) -> "ChannelParams":
        return replace(self, **changes)


#: Named parameter sets. ``default`` converts the paper's dB figures properly and
#: assumes a 1 W (30 dBm) transmitter; ``paper`` reproduces the paper's Table 2
#: (linear 3 and 23, p = 60.4 W; see docs/model.md §2).
PRESETS: dict[str, ChannelParams] = {
    "default": ChannelParams(),
    "paper": ChannelParams(mu_los=3.0, mu_nlos=23.0, tx_power_w=60.4),
}


def preset(name: str) -> ChannelParams:
    """The named channel preset.

    >>> preset("paper").mu_los
    3.0
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise InputError(f"unknown channel preset {name!r}: use one of {', '.join(sorted(PRESETS))}") from None


def _as_points(uav_enu: np.ndarray) -> np.ndarray:
    points = np.asarray(uav_enu, dtype=float)
    return points.reshape(-1, 3)


def elevation_deg(uav_enu: np.ndarray, user_enu: np.ndarray) -> np.ndarray:
    """Elevation angle of the UAV seen from the user, degrees, shape ``(n,)``.

    A UAV at the user's own position (d = 0) counts as straight overhead (90°).
    """
    delta = _as_points(uav_enu) - np.asarray(user_enu, dtype=float).reshape(1, 3)
    distance_m = np.linalg.norm(delta, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(distance_m > 0, delta[:, 2] / np.where(distance_m > 0, distance_m, 1.0), 1.0)
    return np.degrees(np.arcsin(np.clip(ratio, -1.0, 1.0)))


def plos_from_elevation(theta_deg: np.ndarray, params: ChannelParams) -> np.ndarray:
    """P_LoS = b1 (theta - zeta)^b2 for theta > zeta, else 0, clipped to [0, 1]."""
    theta = np.asarray(theta_deg, dtype=float)
    excess = np.maximum(theta - params.zeta_deg, 0.0)
    return np.clip(params.b1 * excess**params.b2, 0.0, 1.0)


def plos(uav_enu: np.ndarray, user_enu: np.ndarray, params: ChannelParams) -> np.ndarray:
    """LoS probability for each UAV position, shape ``(n,)``."""
    return plos_from_elevation(elevation_deg(uav_enu, user_enu), params)


def gain(uav_enu: np.ndarray, user_enu: np.ndarray, params: ChannelParams) -> np.ndarray:
    """Channel power gain g = 1 / (K0 d^alpha (P_LoS mu_LoS + P_NLoS mu_NLoS)), ``(n,)``."""
    points = _as_points(uav_enu)
    distance_m = np.linalg.norm(points - np.asarray(user_enu, dtype=float).reshape(1, 3), axis=1)
    p_los = plos(points, user_enu, params)
    attenuation = p_los * params.mu_los + (1.0 - p_los) * params.mu_nlos
    with np.errstate(divide="ignore"):
        return 1.0 / (params.k0 * np.maximum(distance_m, 1e-9) ** params.alpha * attenuation)


def snr(uav_enu: np.ndarray, user_enu: np.ndarray, params: ChannelParams) -> np.ndarray:
    """Signal-to-noise ratio (linear), ``(n,)``; no interference (docs/model.md §2)."""
    return params.tx_power_w * gain(uav_enu, user_enu, params) / params.noise_w


def rate_mbps(uav_enu: np.ndarray, user_enu: np.ndarray, params: ChannelParams) -> np.ndarray:
    """Shannon rate B log2(1 + SNR) in Mbit/s, ``(n,)``."""
    return params.bandwidth_hz * np.log2(1.0 + snr(uav_enu, user_enu, params)) / 1e6


@dataclass(frozen=True)
class LinkQuality:
    """The link figures at one set of UAV positions; arrays of shape ``(n,)``."""

    distance_m: np.ndarray
    elevation_deg: np.ndarray
    plos: np.ndarray
    rate_mbps: np.ndarray
    rate_fraction: np.ndarray


def link_quality(
    uav_enu: np.ndarray, user_enu: np.ndarray, params: ChannelParams, reference_alt_m: float
) -> LinkQuality:
    """Distance, elevation, P_LoS, rate and rate as a fraction of the rate at B.

    B is the point ``reference_alt_m`` straight above the user (docs/model.md §1).
    """
    points = _as_points(uav_enu)
    user = np.asarray(user_enu, dtype=float).reshape(3)
    point_b = np.array([user[0], user[1], reference_alt_m])
    rate = rate_mbps(points, user, params)
    rate_b = rate_mbps(point_b, user, params)[0]
    return LinkQuality(
        distance_m=np.linalg.norm(points - user, axis=1),
        elevation_deg=elevation_deg(points, user),
        plos=plos(points, user, params),
        rate_mbps=rate,
        rate_fraction=rate / rate_b,
    )
