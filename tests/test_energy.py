import math

import numpy as np
import pytest

from pso_mission.model.energy import EnergyParams, batch_energy_j, path_metrics


def test_straight_path_costs_e0_per_metre_only():
    path = np.array([[0, 0, 0], [100, 0, 0], [200, 0, 0], [300, 0, 0]], dtype=float)
    m = path_metrics(path, EnergyParams(e1_j=5.0), 46.0)
    assert m.distance_m == pytest.approx(300.0)
    assert m.energy_j == pytest.approx(0.7 * 300.0)
    assert m.time_s == pytest.approx(300 / 46)


def test_reversal_and_right_angle_curve_energy():
    params = EnergyParams(e0_j_per_m=0.0, e1_j=1.0, mu0=2.0)
    back = np.array([[0, 0, 0], [10, 0, 0], [0, 0, 0]], dtype=float)
    right = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0]], dtype=float)
    # interior angle 0 deg: 1 + cos = 2; 90 deg: 1 + cos = 1
    assert batch_energy_j(back, params) == pytest.approx(2.0 * 2.0)
    assert batch_energy_j(right, params) == pytest.approx(2.0 * 1.0)


def test_climb_energy_counts_absolute_height_change():
    params = EnergyParams(e0_j_per_m=0.0, e1_j=0.0, e2_j_per_m=3.0)
    path = np.array([[0, 0, 0], [0, 0, 10], [0, 0, 4]], dtype=float)
    assert batch_energy_j(path, params) == pytest.approx(3.0 * 16)


def test_batch_matches_single():
    rng = np.random.default_rng(1)
    paths = rng.uniform(0, 100, (7, 5, 3))
    params = EnergyParams()
    batch = batch_energy_j(paths, params)
    single = [path_metrics(p, params, 10.0).energy_j for p in paths]
    assert np.allclose(batch, single)
    # independent: lengths summed by hand
    lengths = [sum(math.dist(a, b) for a, b in zip(p[:-1], p[1:])) for p in paths]
    assert np.allclose([path_metrics(p, params, 10.0).distance_m for p in paths], lengths)
