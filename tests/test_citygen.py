"""The seeded random city generator."""

import numpy as np

from pso_mission.citygen import random_city
from pso_mission.world import Cylinder, Prism


def test_same_seed_same_city_and_mixed_shapes():
    a = random_city(np.random.default_rng(7), 80)
    b = random_city(np.random.default_rng(7), 80)
    c = random_city(np.random.default_rng(8), 80)
    assert a.obstacles == b.obstacles
    assert a.obstacles != c.obstacles
    kinds = {type(o) for o in a.obstacles}
    assert kinds == {Cylinder, Prism}
    assert len(a.obstacles) == 80


def test_keep_clear_discs_and_area_respected():
    keep = [(50.0, 50.0, 80.0), (1950.0, 1950.0, 120.0)]
    world = random_city(np.random.default_rng(1), 200, keep_clear_m=keep)
    probe = np.array([[x, y, 0.0] for x, y, r in keep])
    assert not np.any(world.points_blocked(probe))
    box = world.bounds_xy
    assert np.all(box[:, :2] >= -1e-9) and np.all(box[:, 2:] <= 2000 + 1e-9)
    for x, y, r in keep:
        nearest = np.maximum(np.maximum(box[:, 0] - x, x - box[:, 2]), 0) ** 2 + np.maximum(np.maximum(box[:, 1] - y, y - box[:, 3]), 0) ** 2
        # bounding boxes may reach into the disc only by their corner slack
        assert np.all(np.sqrt(nearest) >= r * 0.29)
