"""Exact geometry of serving discs: the nearest point of an intersection of discs.

At one altitude every user's serving region is a disc (``ServingRegion.radius_at``),
so the points that serve every user at once form an intersection of discs, a convex
set. Its point nearest to a start ``s`` solves ``min |x - s|^2`` subject to
``|x - c_i| <= r_i``. By the KKT conditions the optimum is either ``s`` itself (no
constraint active), the projection of ``s`` onto one disc (one constraint active), or
a point where two of the circles cross (two or more active: in the plane two distinct
circles share at most two points). :func:`nearest_point_of_discs` enumerates exactly
these candidates and keeps the nearest feasible one, so the answer is exact (up to
floating point), with no sampling and no iteration: O(K^2) candidates checked against
K discs.
"""

from __future__ import annotations

import numpy as np

__all__ = ["nearest_point_of_discs", "discs_intersect", "circle_crossings"]

#: Feasibility tolerance, metres: candidates within this of a disc count as inside.
TOLERANCE_M = 1e-7


def circle_crossings(centres_xy: np.ndarray, radii_m: np.ndarray) -> np.ndarray:
    """Every point where two of the circles cross, ``(K, 2), (K,) -> (m, 2)``.

    Concentric pairs and pairs that do not meet give no point; tangent pairs give
    their touching point (twice).

    >>> circle_crossings(np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([1.0, 1.0])).round(9).tolist()
    [[1.0, 0.0], [1.0, 0.0]]
    >>> circle_crossings(np.array([[0.0, 0.0], [5.0, 0.0]]), np.array([1.0, 1.0])).shape
    (0, 2)
    """
    c = np.asarray(centres_xy, dtype=float).reshape(-1, 2)
    r = np.asarray(radii_m, dtype=float).reshape(-1)
    i, j = np.triu_indices(len(c), k=1)
    if len(i) == 0:
        return np.zeros((0, 2))
    delta = c[j] - c[i]
    d = np.hypot(delta[:, 0], delta[:, 1])
    scale = np.maximum(np.maximum(r[i], r[j]), 1.0)
    # Allow tangency within the tolerance: then h is clipped to 0.
    ok = (d > 1e-12 * scale) & (d <= r[i] + r[j] + TOLERANCE_M) & (d >= np.abs(r[i] - r[j]) - TOLERANCE_M)
    i, j, delta, d = i[ok], j[ok], delta[ok], d[ok]
    a = (r[i] ** 2 - r[j] ** 2 + d**2) / (2 * d)
    h = np.sqrt(np.maximum(r[i] ** 2 - a**2, 0.0))
    unit = delta / d[:, None]
    normal = np.column_stack([-unit[:, 1], unit[:, 0]])
    base = c[i] + a[:, None] * unit
    return np.concatenate([base + h[:, None] * normal, base - h[:, None] * normal])


def _inside_all(points: np.ndarray, c: np.ndarray, r: np.ndarray) -> np.ndarray:
    dist = np.hypot(points[:, None, 0] - c[None, :, 0], points[:, None, 1] - c[None, :, 1])
    return np.all(dist <= r[None, :] + TOLERANCE_M, axis=1)


def nearest_point_of_discs(start_xy: np.ndarray, centres_xy: np.ndarray, radii_m: np.ndarray) -> np.ndarray | None:
    """The point of the intersection of the discs nearest to ``start_xy``, or None if it is empty.

    start_xy: (2,); centres_xy: (K, 2); radii_m: (K,) (a negative radius is an empty
    disc). Returns (2,) metres. Exact: see the module docstring.

    >>> c = np.array([[0.0, 0.0], [10.0, 0.0]])
    >>> nearest_point_of_discs(np.array([5.0, 20.0]), c, np.array([6.0, 6.0])).round(6).tolist()
    [5.0, 3.316625]
    >>> nearest_point_of_discs(np.array([5.0, 1.0]), c, np.array([6.0, 6.0])).tolist()  # already inside
    [5.0, 1.0]
    >>> nearest_point_of_discs(np.array([5.0, 20.0]), c, np.array([4.0, 4.0])) is None  # apart
    True
    >>> nearest_point_of_discs(np.array([5.0, 20.0]), c[:0], np.zeros(0)).tolist()  # no disc: no constraint
    [5.0, 20.0]
    """
    s = np.asarray(start_xy, dtype=float).reshape(2)
    c = np.asarray(centres_xy, dtype=float).reshape(-1, 2)
    r = np.asarray(radii_m, dtype=float).reshape(-1)
    if len(c) != len(r):
        raise ValueError(f"{len(c)} centres but {len(r)} radii")
    if np.any(r < 0):
        return None
    offset = s - c
    dist = np.hypot(offset[:, 0], offset[:, 1])
    unit = np.where(dist[:, None] > 0, offset / np.where(dist > 0, dist, 1.0)[:, None], 0.0)
    projections = c + unit * np.minimum(dist, r)[:, None]
    candidates = np.concatenate([s[None, :], projections, circle_crossings(c, r)])
    feasible = candidates[_inside_all(candidates, c, r)]
    if len(feasible) == 0:
        return None
    gap = np.hypot(feasible[:, 0] - s[0], feasible[:, 1] - s[1])
    return feasible[int(np.argmin(gap))].copy()


def discs_intersect(centres_xy: np.ndarray, radii_m: np.ndarray) -> bool:
    """Whether the discs have a common point (exactly, via :func:`nearest_point_of_discs`).

    >>> discs_intersect(np.array([[0.0, 0.0], [3.0, 0.0]]), np.array([2.0, 2.0]))
    True
    """
    c = np.asarray(centres_xy, dtype=float).reshape(-1, 2)
    if len(c) == 0:
        return True
    return nearest_point_of_discs(c[0], c, radii_m) is not None
