"""Seeded random city maps: cylinders and prisms mixed, for benchmarks and fuzzing.

``dense_district(rng, n_buildings, area_m)`` fills a jittered street grid with
rotated rectangular blocks (a downtown: 10,000 buildings in 6 x 6 km, heights 15-140 m,
about two thirds taller than a 60 m flight minus a 5 m clearance).

``random_city(rng, n_obstacles)`` places towers (cylinders), blocks (rotated
rectangles) and irregular convex buildings (prisms) without overlap in a square area,
leaving discs around ``keep_clear_m`` points free (start, user); near-linear in the
count (a cell hash for the overlap test: 10,000 obstacles in about 0.3 s). Footprint sizes scale
so that about ``coverage`` of the area is built up whatever the count; heights are
drawn between ``height_range_m``, so some buildings can be overflown and some not.
The same generator state gives the same map.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..errors import InputError
from .world import Clearance, Cylinder, Prism, World

__all__ = ["random_city", "dense_district"]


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
    # Bounding discs of the obstacles placed so far, hashed in square cells wider than two
    # discs and the 2 m gap: a new disc can only overlap discs in its cell's 3 x 3 block,
    # so the overlap test costs the same whatever the count (near-linear in it).
    cell_m = 2 * 1.4 * base_radius_m + 2.0
    placed: dict[tuple[int, int], list[tuple[float, float, float]]] = {}
    for index in range(n_obstacles):
        for _ in range(50):
            radius = base_radius_m * rng.uniform(0.5, 1.4)
            centre = rng.uniform(radius, area_m - radius, 2)
            if len(keep) and np.any(np.hypot(*(keep[:, :2] - centre).T) < keep[:, 2] + radius):
                continue
            ci, cj = int(centre[0] // cell_m), int(centre[1] // cell_m)
            if any(
                math.hypot(x - centre[0], y - centre[1]) < r + radius + 2.0
                for di in (-1, 0, 1) for dj in (-1, 0, 1) for x, y, r in placed.get((ci + di, cj + dj), ())
            ):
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
            # Convex and non-degenerate by construction: no per-prism re-validation.
            obstacles.append(Prism.prechecked(_rotated_rectangle(rng, centre, radius), height, name))
        else:
            obstacles.append(Prism.prechecked(_convex_blob(rng, centre, radius), height, name))
        placed.setdefault((ci, cj), []).append((float(centre[0]), float(centre[1]), float(radius)))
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


def dense_district(
    rng: np.random.Generator,
    n_buildings: int,
    area_m: float = 6000.0,
    *,
    height_range_m: tuple[float, float] = (15.0, 140.0),
    fill: tuple[float, float] = (0.45, 0.8),
    max_rotation_deg: float = 15.0,
    keep_clear_m: Sequence[tuple[float, float, float]] = (),
    clearance: Clearance | None = None,
) -> World:
    """A dense district: ``n_buildings`` rotated rectangles on a jittered grid in ``[0, area_m]^2``.

    The square is cut into ``ceil(sqrt(n))^2`` cells (pitch ``area_m / ceil(sqrt(n))``);
    ``n`` cells (chosen at random, never one touching a ``keep_clear_m`` disc
    ``(x, y, radius)``) hold one building each: a rectangle whose sides are ``fill``
    (uniform in the range) of the pitch, turned by up to ``max_rotation_deg``, shifted
    at random but kept inside its cell, so buildings never overlap and streets between
    them are at least about ``(1 - fill[1]) * pitch * 0.1`` wide at the narrowest.
    Heights are uniform in ``height_range_m``. Fewer than ``n`` buildings when the
    clear discs leave fewer cells. Vectorised: 100,000 buildings in about a second.

    >>> w = dense_district(np.random.default_rng(0), 100, 600.0)
    >>> len(w.obstacles), w.area_m
    (100, ((0.0, 600.0), (0.0, 600.0)))
    >>> len(dense_district(np.random.default_rng(0), 0).obstacles)
    0
    """
    if n_buildings < 0:
        raise InputError(f"n_buildings={n_buildings} must be non-negative")
    if not (area_m > 0 and 0 < fill[0] <= fill[1] < 1):
        raise InputError("dense_district needs area_m > 0 and 0 < fill low <= fill high < 1")
    k = max(1, math.ceil(math.sqrt(n_buildings)))
    pitch = area_m / k
    ij = np.stack(np.meshgrid(np.arange(k), np.arange(k), indexing="ij"), axis=-1).reshape(-1, 2)
    centres = (ij + 0.5) * pitch
    keep = np.asarray(keep_clear_m, dtype=float).reshape(-1, 3)
    ok = np.ones(len(centres), dtype=bool)
    for x, y, r in keep:
        ok &= np.hypot(centres[:, 0] - x, centres[:, 1] - y) > r + pitch * math.sqrt(0.5)
    cells = np.nonzero(ok)[0]
    cells = np.sort(rng.choice(cells, size=min(n_buildings, len(cells)), replace=False)) if len(cells) else cells
    n = len(cells)
    width = rng.uniform(*fill, n) * pitch
    depth = rng.uniform(*fill, n) * pitch
    turn = np.radians(rng.uniform(-max_rotation_deg, max_rotation_deg, n))
    cos, sin = np.cos(turn), np.sin(turn)
    # Half extents of the turned rectangle's bounding box: the slack left in the cell.
    half_x = 0.5 * (np.abs(cos) * width + np.abs(sin) * depth)
    half_y = 0.5 * (np.abs(sin) * width + np.abs(cos) * depth)
    slack_x = np.maximum(0.5 * pitch - half_x, 0.0)
    slack_y = np.maximum(0.5 * pitch - half_y, 0.0)
    cx = centres[cells, 0] + rng.uniform(-1, 1, n) * slack_x * 0.9
    cy = centres[cells, 1] + rng.uniform(-1, 1, n) * slack_y * 0.9
    heights = rng.uniform(*height_range_m, n)
    corner = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    local = corner[None] * np.stack([width, depth], axis=1)[:, None, :]
    xs = cx[:, None] + local[..., 0] * cos[:, None] - local[..., 1] * sin[:, None]
    ys = cy[:, None] + local[..., 0] * sin[:, None] + local[..., 1] * cos[:, None]
    # Rectangles with positive sides: valid by construction, no per-prism re-validation.
    obstacles = tuple(
        Prism.prechecked(tuple(zip(x.tolist(), y.tolist())), float(h), f"d{i}")
        for i, (x, y, h) in enumerate(zip(xs, ys, heights))
    )
    return World(obstacles, clearance or Clearance(), ((0.0, float(area_m)), (0.0, float(area_m))))
