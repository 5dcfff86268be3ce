"""Seeded random city maps: cylinders and prisms mixed, for benchmarks and fuzzing.

``random_city(rng, n_obstacles)`` places towers (cylinders), blocks (rotated
rectangles) and irregular convex buildings (prisms) without overlap in a square area,
leaving discs around ``keep_clear_m`` points free (start, user). Footprint sizes scale
so that about ``coverage`` of the area is built up whatever the count; heights are
drawn between ``height_range_m``, so some buildings can be overflown and some not.
The same generator state gives the same map.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .errors import InputError
from .world import Clearance, Cylinder, Prism, World

__all__ = ["random_city"]


def random_city(
    rng: np.random.Generator,
    n_obstacles: int,
    area_m: float = 2000.0,
    *,
    coverage: float = 0.2,
    height_range_m: tuple[float, float] = (20.0, 300.0),
    keep_clear_m: Sequence[tuple[float, float, float]] = (),
    clearance: Clearance | None = None,
    cylinder_fraction: float = 0.4,
) -> World:
    """A random city of ``n_obstacles`` in ``[0, area_m]^2``.

    keep_clear_m: ``(x, y, radius)`` discs no obstacle may touch (the start, the user).
    The map may hold fewer obstacles than asked when the area is too crowded to place
    them without overlap (after 50 tries per obstacle).

    >>> world = random_city(np.random.default_rng(0), 5)
    >>> len(world.obstacles), world.area_m
    (5, ((0.0, 2000.0), (0.0, 2000.0)))
    >>> len(random_city(np.random.default_rng(0), 0).obstacles)
    0
    """
    if n_obstacles < 0:
        raise InputError(f"n_obstacles={n_obstacles} must be non-negative")
    if not (area_m > 0 and 0 < coverage < 1):
        raise InputError("random_city needs area_m > 0 and 0 < coverage < 1")
    base_radius_m = math.sqrt(coverage * area_m**2 / (math.pi * max(n_obstacles, 1)))
    keep = np.asarray(keep_clear_m, dtype=float).reshape(-1, 3)
    obstacles: list[Cylinder | Prism] = []
    # Bounding discs of the obstacles placed so far, for the overlap test.
    centres = np.zeros((0, 2))
    radii = np.zeros(0)
    for index in range(n_obstacles):
        for _ in range(50):
            radius = base_radius_m * rng.uniform(0.5, 1.4)
            centre = rng.uniform(radius, area_m - radius, 2)
            if len(keep) and np.any(np.hypot(*(keep[:, :2] - centre).T) < keep[:, 2] + radius):
                continue
            if len(radii) and np.any(np.hypot(*(centres - centre).T) < radii + radius + 2.0):
                continue
            break
        else:
            continue
        height = float(rng.uniform(*height_range_m))
        kind = rng.uniform()
        name = f"b{index}"
        if kind < cylinder_fraction:
            obstacles.append(Cylinder((float(centre[0]), float(centre[1])), float(radius * rng.uniform(0.6, 1.0)), height, name))
        elif kind < cylinder_fraction + (1 - cylinder_fraction) / 2:
            obstacles.append(Prism(_rotated_rectangle(rng, centre, radius), height, name))
        else:
            obstacles.append(Prism(_convex_blob(rng, centre, radius), height, name))
        centres = np.vstack([centres, centre])
        radii = np.append(radii, radius)
    return World(tuple(obstacles), clearance or Clearance(), ((0.0, float(area_m)), (0.0, float(area_m))))


def _rotated_rectangle(rng: np.random.Generator, centre: np.ndarray, radius: float) -> tuple[tuple[float, float], ...]:
    """A rectangle inscribed in the disc (centre, radius), random aspect and heading."""
    aspect = rng.uniform(0.3, 1.0)
    heading = rng.uniform(0.0, math.pi)
    half_diag_angle = math.atan(aspect)
    angles = heading + np.array([half_diag_angle, math.pi - half_diag_angle, math.pi + half_diag_angle, -half_diag_angle])
    return tuple((float(centre[0] + radius * math.cos(a)), float(centre[1] + radius * math.sin(a))) for a in angles)


def _convex_blob(rng: np.random.Generator, centre: np.ndarray, radius: float) -> tuple[tuple[float, float], ...]:
    """A convex polygon of 5-8 vertices on the circle (centre, radius)."""
    n = int(rng.integers(5, 9))
    angles = np.sort(rng.uniform(0.0, 2 * math.pi, n))
    # Keep vertices apart so the polygon never degenerates.
    angles = angles[np.concatenate([[True], np.diff(angles) > 0.2])]
    if len(angles) < 3:
        angles = np.array([0.0, 2.1, 4.2]) + angles[0]
    return tuple((float(centre[0] + radius * math.cos(a)), float(centre[1] + radius * math.sin(a))) for a in angles)
