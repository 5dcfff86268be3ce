"""Channel model against the paper's Table 2 (docs/model.md §2)."""

import math

import numpy as np
import pytest

from pso_mission.model import channel as ch

USER = np.array([1950.0, 1950.0, 0.0])
# UAV x = y, distance, P_LoS (truncated to 4 decimals in the paper), % rate
TABLE2 = [
    (1000, 1563.6495, 0.6424, 83.84),
    (1100, 1443.9529, 0.6654, 85.49),
    (1200, 1328.5330, 0.6891, 87.23),
    (1300, 1218.6057, 0.7137, 89.06),
    (1400, 1115.7956, 0.7394, 90.96),
    (1500, 1022.2524, 0.7662, 92.90),
    (1600, 940.7443, 0.7940, 94.84),
    (1700, 874.6427, 0.8225, 96.68),
    (1800, 827.6472, 0.8510, 98.30),
    (1900, 803.1189, 0.8784, 99.54),
    (1950, 800.0, 0.8913, 100.0),
]


@pytest.fixture(scope="module")
def table2_link():
    xs = np.array([row[0] for row in TABLE2], dtype=float)
    points = np.column_stack([xs, xs, np.full_like(xs, 800.0)])
    return ch.link_quality(points, USER, ch.preset("paper"), reference_alt_m=800.0)


def test_table2_distance(table2_link):
    expected = np.array([row[1] for row in TABLE2])
    # The paper truncates the fourth decimal.
    assert np.all(np.abs(table2_link.distance_m - expected) <= 1.01e-4)


def test_table2_plos_truncated(table2_link):
    expected = np.array([row[2] for row in TABLE2])
    truncated = np.floor(table2_link.plos * 1e4) / 1e4
    assert np.allclose(truncated, expected, atol=1e-12)
    assert np.all(np.abs(table2_link.plos - expected) <= 1e-4)


def test_table2_percent_rate(table2_link):
    expected = np.array([row[3] for row in TABLE2])
    assert np.all(np.abs(100 * table2_link.rate_fraction - expected) <= 0.02)


def test_db_conversion_is_the_default_and_breaks_table2():
    """With 3/23 dB converted properly the % rate column does not reproduce (docs/model.md §2)."""
    default = ch.preset("default")
    assert default.mu_los == pytest.approx(10 ** 0.3)
    assert default.mu_nlos == pytest.approx(10 ** 2.3)
    point = np.array([1000.0, 1000.0, 800.0])
    q = ch.link_quality(point, USER, default.with_(tx_power_w=60.4), 800.0)
    assert abs(100 * q.rate_fraction[0] - 83.84) > 0.5


def test_plos_zero_below_zeta_and_clipped():
    p = ch.preset("default")
    theta = np.array([-10.0, 0.0, 15.0, 15.0001, 90.0])
    values = ch.plos_from_elevation(theta, p)
    assert values[0] == values[1] == values[2] == 0.0
    assert 0 < values[3] < 0.1
    assert values[4] == pytest.approx(0.36 * 75 ** 0.21)
    big = ch.plos_from_elevation(np.array([90.0]), p.with_(b1=5.0))
    assert big[0] == 1.0


def test_rate_is_shannon_of_snr():
    p = ch.preset("default")
    points = np.array([[0.0, 0.0, 100.0], [300.0, 0.0, 100.0]])
    user = np.zeros(3)
    snr = ch.snr(points, user, p)
    assert np.allclose(ch.rate_mbps(points, user, p), p.bandwidth_hz * np.log2(1 + snr) / 1e6)
    # Independent computation of the gain for the first point (straight overhead).
    k0 = (4 * math.pi * 2e9 / 299_792_458.0) ** 2
    plos = 0.36 * 75 ** 0.21
    g = 1 / (k0 * 100.0**2 * (plos * p.mu_los + (1 - plos) * p.mu_nlos))
    assert snr[0] == pytest.approx(p.tx_power_w * g / (1e6 * 1e-20))


def test_rate_falls_with_horizontal_distance():
    p = ch.preset("paper")
    xs = np.linspace(0, 3000, 50)
    points = np.column_stack([xs, np.zeros_like(xs), np.full_like(xs, 500.0)])
    rate = ch.rate_mbps(points, np.zeros(3), p)
    assert np.all(np.diff(rate) < 0)


def test_bad_parameters_are_rejected():
    from pso_mission.errors import InputError

    with pytest.raises(InputError, match="tx_power_w"):
        ch.ChannelParams(tx_power_w=-1)
    with pytest.raises(InputError, match="unknown channel preset"):
        ch.preset("nope")
