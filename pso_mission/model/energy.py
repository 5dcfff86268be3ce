"""Energy and travel time of a path (docs/model.md §4, paper eqs. 7–9, 14, 15).

E = E_path + E_curve, E_path = E0 * sum |p_{i+1} - p_i|,
E_curve = E1 * sum mu0 (1 + cos theta_i) + E2 * sum |dz_i|,
theta_i being the interior angle at node i (180° = straight on).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["EnergyParams", "PathMetrics", "path_metrics", "path_lengths_m", "batch_energy_j"]


@dataclass(frozen=True)
class EnergyParams:
    """Energy coefficients. The paper gives only E0 = 0.7 J/m; E1, E2, mu0 are ours.

    Defaults: a full reversal (1 + cos theta = 2) costs ``2 * e1_j * mu0`` = 2.8 J,
    i.e. as much as flying 4 m, and climbing costs nothing beyond its length
    (``e2_j_per_m = 0``). The paper scenarios set E1 = E2 = 0 so that E = 0.7 d as in
    its Table 5.
    """

    e0_j_per_m: float = 0.7
    e1_j: float = 1.4
    e2_j_per_m: float = 0.0
    mu0: float = 1.0

    def __post_init__(self) -> None:
        for name in ("e0_j_per_m", "e1_j", "e2_j_per_m", "mu0"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"energy parameter {name}={value!r} must be a non-negative number")


@dataclass(frozen=True)
class PathMetrics:
    distance_m: float
    energy_j: float
    energy_path_j: float
    energy_curve_j: float
    time_s: float


def path_lengths_m(paths_enu: np.ndarray) -> np.ndarray:
    """3D lengths of a batch of polylines: ``(..., k, 3) -> (...)``."""
    paths = np.asarray(paths_enu, dtype=float)
    return np.linalg.norm(np.diff(paths, axis=-2), axis=-1).sum(axis=-1)


def batch_energy_j(paths_enu: np.ndarray, params: EnergyParams) -> np.ndarray:
    """Total energy for a batch of polylines: ``(..., k, 3) -> (...)``."""
    paths = np.asarray(paths_enu, dtype=float)
    seg = np.diff(paths, axis=-2)
    seg_len = np.linalg.norm(seg, axis=-1)
    energy = params.e0_j_per_m * seg_len.sum(axis=-1)
    if params.e1_j and paths.shape[-2] > 2:
        v_in, v_out = seg[..., :-1, :], seg[..., 1:, :]
        denom = seg_len[..., :-1] * seg_len[..., 1:]
        with np.errstate(invalid="ignore", divide="ignore"):
            cos_turn = np.where(denom > 1e-12, np.einsum("...k,...k->...", v_in, v_out) / np.where(denom > 1e-12, denom, 1.0), 1.0)
        # interior angle theta = pi - turn angle, so 1 + cos(theta) = 1 - cos(turn)
        energy = energy + params.e1_j * params.mu0 * (1.0 - np.clip(cos_turn, -1.0, 1.0)).sum(axis=-1)
    if params.e2_j_per_m:
        energy = energy + params.e2_j_per_m * np.abs(seg[..., 2]).sum(axis=-1)
    return energy


def path_metrics(path_enu: np.ndarray, params: EnergyParams, speed_m_s: float) -> PathMetrics:
    """Distance, energy split and travel time (d / v) of one polyline ``(k, 3)``."""
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    if not (math.isfinite(speed_m_s) and speed_m_s > 0):
        raise InputError(f"speed {speed_m_s!r} m/s must be positive")
    distance = float(path_lengths_m(path)) if len(path) > 1 else 0.0
    total = float(batch_energy_j(path, params)) if len(path) > 1 else 0.0
    e_path = params.e0_j_per_m * distance
    return PathMetrics(distance, total, e_path, total - e_path, distance / speed_m_s)
