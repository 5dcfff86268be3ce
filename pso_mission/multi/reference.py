"""Reference tours for the benchmark and the tests (never used to plan).

For a fixed order, the best serving points solve a second-order cone program: minimise
``sum t_j`` subject to ``|leg_j| <= t_j`` (each leg a 3-vector, the first and the
return leg with their height difference) and ``|p_i - c_i| <= r_i``. We hand it to
Clarabel (an interior-point conic solver, ``pip install clarabel``), which shares no
code with :mod:`pso_mission.multi.tour`; the exact optimum over orders is the best of
every order (K! of them, so K <= 7 or so).
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy import sparse

from .tour import TourProblem

__all__ = ["socp_points", "exact_tour"]


def socp_points(problem: TourProblem, order) -> tuple[np.ndarray, float]:
    """Optimal points (K, 2) in visiting order and the tour length for one order (Clarabel)."""
    import clarabel

    order = np.asarray(order, dtype=int)
    k = len(order)
    c, r = problem.centres_xy[order], problem.radii_m[order]
    start = problem.start
    ret = None if problem.return_enu is None else np.asarray(problem.return_enu, dtype=float)
    n_legs = k + (ret is not None)
    n = 2 * k + n_legs
    rows, cols, vals, b, cones = [], [], [], [], []
    row = 0

    def put(rr, cc, vv):
        rows.append(rr)
        cols.append(cc)
        vals.append(vv)

    def leg(j, first, second, dz):
        """|second - first, dz| <= t_j; ``first``/``second`` are point indices or fixed (2,) arrays."""
        nonlocal row
        put(row, 2 * k + j, -1.0)
        b.append(0.0)
        for axis in range(2):
            rhs = 0.0
            if isinstance(second, int):
                put(row + 1 + axis, 2 * second + axis, -1.0)
            else:
                rhs += second[axis]
            if isinstance(first, int):
                put(row + 1 + axis, 2 * first + axis, 1.0)
            else:
                rhs -= first[axis]
            b.append(rhs)
        b.append(dz)
        cones.append(clarabel.SecondOrderConeT(4))
        row += 4

    leg(0, start[:2], 0, problem.alt_m - start[2])
    for j in range(1, k):
        leg(j, j - 1, j, 0.0)
    if ret is not None:
        leg(k, k - 1, ret[:2], ret[2] - problem.alt_m)
    for i in range(k):
        b.append(r[i])
        for axis in range(2):
            put(row + 1 + axis, 2 * i + axis, -1.0)
            b.append(-c[i, axis])
        cones.append(clarabel.SecondOrderConeT(3))
        row += 3
    a_mat = sparse.csc_matrix((vals, (rows, cols)), shape=(row, n))
    q = np.concatenate([np.zeros(2 * k), np.ones(n_legs)])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = 1e-10
    settings.tol_gap_rel = 1e-10
    settings.tol_feas = 1e-10
    solver = clarabel.DefaultSolver(sparse.csc_matrix((n, n)), q, a_mat, np.array(b), cones, settings)
    solution = solver.solve()
    x = np.asarray(solution.x)
    points = x[: 2 * k].reshape(k, 2)
    return points, float(np.sum(x[2 * k:]))


def exact_tour(problem: TourProblem) -> tuple[np.ndarray, np.ndarray, float]:
    """(order (K,), points (K, 2), length) of the optimal tour: every order, each by :func:`socp_points`."""
    best = (None, None, np.inf)
    for order in itertools.permutations(range(problem.n_users)):
        points, length = socp_points(problem, order)
        if length < best[2]:
            best = (np.array(order), points, length)
    return best
