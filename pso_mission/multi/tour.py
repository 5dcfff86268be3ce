"""Visit one serving point of each user: a travelling-salesman problem with neighbourhoods.

Problem. From ``start_enu`` visit one point ``p_i`` of each user's serving disc
``D_i = {|p - c_i| <= r_i}`` at the serving altitude, in some order, optionally
returning to ``return_enu``; minimise the total flown length (3D: a leg from the
start climbs from its altitude). The flown energy of docs/model.md §4 is ``E0`` times that
length plus the turn terms, which the legs' polylines add later.

Method.

- **Points for a fixed order** (convex: a sum of Euclidean norms over discs). Block
  coordinate descent (all even-numbered stops at once, then all odd ones: stops that
  are not neighbours do not interact), each point solved exactly given its two neighbours
  ``a``, ``b`` (``min |p - a| + |p - b|`` over ``D_i``, with the legs' height
  differences): the unconstrained optimum lies on the segment ``ab`` (at
  ``t = h_a / (h_a + h_b)``, or anywhere on it when both are level); if that point is
  in the disc it is the answer, else the optimum is on the circle, found by a
  24-angle scan and a golden-section search. Sweeps alternate direction until the
  length changes by less than ``tol_m``. A final joint polish (SLSQP on the lengths
  smoothed by 0.1 mm, exact gradients) removes what coordinate descent leaves at
  coinciding points. All orders of a batch are solved at once with numpy.
- **Small K** (``K <= exact_max_users``, default 7): every order, its points solved as
  above (every order screened with ``screen_sweeps`` sweeps, the ``screen_keep`` best
  solved to convergence and polished); the best order wins. That is the exact optimum up to the point solver's
  tolerance (checked against an interior-point SOCP solve in the tests and the bench).
- **Larger K**: starts from nearest-neighbour orders (over the disc centres, and from
  ``min(n_restarts, max(2, 160 // K))`` random perturbations drawn from ``rng``), then alternates until no
  move helps: optimise the points; *reinsert* each user at the position where its
  exactly re-optimised point adds least (Or-opt with neighbourhoods, every position at
  once); *2-opt* on the current points.

Degenerate input: overlapping discs may share a point (legs of length 0); a user
whose disc contains the previous point costs nothing.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from scipy.optimize import minimize

from ..errors import InputError

__all__ = ["TourProblem", "TourResult", "solve_tour", "optimise_points", "tour_lengths_m", "DEFAULTS"]

DEFAULTS: dict[str, Any] = {
    "exact_max_users": 7,
    "n_restarts": 8,
    "tol_m": 1e-6,
    "max_sweeps": 200,
    "screen_sweeps": 12,
    "screen_keep": 8,
    "polish": True,
    "time_budget_s": None,
}

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_SCAN = 16


@dataclass(frozen=True)
class TourProblem:
    """Serving discs at one altitude, a start, and optionally a point to return to.

    start_enu: (3,) metres; centres_xy: (K, 2); radii_m: (K,) (each >= 0);
    alt_m: local z of every serving point; return_enu: (3,) or None (the tour ends at
    its last serving point).
    """

    start_enu: tuple[float, float, float]
    centres_xy: np.ndarray
    radii_m: np.ndarray
    alt_m: float
    return_enu: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        c = np.asarray(self.centres_xy, dtype=float).reshape(-1, 2)
        r = np.asarray(self.radii_m, dtype=float).reshape(-1)
        if len(c) != len(r) or len(c) == 0:
            raise InputError(f"a tour needs one radius per user and at least one user ({len(c)} centres, {len(r)} radii)")
        if np.any(r < 0) or not (np.all(np.isfinite(c)) and np.all(np.isfinite(r))):
            raise InputError("every serving disc needs a finite centre and a radius >= 0")
        object.__setattr__(self, "centres_xy", c)
        object.__setattr__(self, "radii_m", r)

    @property
    def n_users(self) -> int:
        return len(self.radii_m)

    @property
    def start(self) -> np.ndarray:
        return np.asarray(self.start_enu, dtype=float)


@dataclass(frozen=True)
class TourResult:
    """The order (``order``: (K,) user indices) and points (``points_enu``: (K, 3), in
    visiting order) of a tour, its length and how it was found."""

    order: np.ndarray
    points_enu: np.ndarray
    length_m: float
    method: str
    n_orders: int = 0
    solve_time_s: float = 0.0
    info: Mapping[str, Any] = field(default_factory=dict)


def _dist(p: np.ndarray, q: np.ndarray, dz: np.ndarray | float) -> np.ndarray:
    return np.sqrt((p[..., 0] - q[..., 0]) ** 2 + (p[..., 1] - q[..., 1]) ** 2 + np.asarray(dz) ** 2)


def tour_lengths_m(problem: TourProblem, points_xy: np.ndarray) -> np.ndarray:
    """Length of each tour, ``points_xy`` (B, K, 2) in visiting order -> (B,) metres."""
    pts = np.asarray(points_xy, dtype=float)
    start = problem.start
    dz0 = problem.alt_m - start[2]
    total = _dist(pts[:, 0], start[None, :2], dz0)
    if pts.shape[1] > 1:
        total = total + _dist(pts[:, 1:], pts[:, :-1], 0.0).sum(axis=1)
    if problem.return_enu is not None:
        ret = np.asarray(problem.return_enu, dtype=float)
        total = total + _dist(pts[:, -1], ret[None, :2], problem.alt_m - ret[2])
    return total


def _best_on_disc(a, ha, b, hb, has_b, c, r):
    """Exact ``argmin_p sqrt(|p-a|^2+ha^2) + [has_b] sqrt(|p-b|^2+hb^2)`` over discs (c, r).

    All arguments are batches: a, b, c (n, 2); ha, hb, r (n,); has_b (n,) bool.
    Returns p (n, 2).
    """
    ha = np.abs(ha)
    hb = np.where(has_b, np.abs(hb), 0.0)
    seg = b - a
    seg2 = (seg**2).sum(axis=1)
    t_level = np.clip(((c - a) * seg).sum(axis=1) / np.where(seg2 > 0, seg2, 1.0), 0.0, 1.0)
    hsum = ha + hb
    t_star = np.where(hsum > 0, ha / np.where(hsum > 0, hsum, 1.0), t_level)
    q = np.where(has_b[:, None], a + t_star[:, None] * seg, a)
    inside = np.hypot(*(q - c).T) <= r
    out = q.copy()
    todo = np.nonzero(~inside)[0]
    if len(todo) == 0:
        return out
    a, b, c, r, ha, hb, has_b = a[todo], b[todo], c[todo], r[todo], ha[todo], hb[todo], has_b[todo]

    def f(theta):
        p = c[:, None, :] + r[:, None, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        value = np.sqrt(((p - a[:, None, :]) ** 2).sum(-1) + ha[:, None] ** 2)
        value = value + np.where(has_b[:, None], np.sqrt(((p - b[:, None, :]) ** 2).sum(-1) + hb[:, None] ** 2), 0.0)
        return value

    # Single objective point (no b, or b with equal pull): the projection is exact.
    n = len(todo)
    scan = np.linspace(0.0, 2 * np.pi, _SCAN, endpoint=False)[None, :] + np.zeros((n, 1))
    base = np.arctan2(*(q[todo] - c).T[::-1])
    scan = scan + base[:, None]
    k = np.argmin(f(scan), axis=1)
    step = 2 * np.pi / _SCAN
    lo = scan[np.arange(n), k] - step
    hi = scan[np.arange(n), k] + step
    x1 = hi - _GOLDEN * (hi - lo)
    x2 = lo + _GOLDEN * (hi - lo)
    f1, f2 = f(x1[:, None])[:, 0], f(x2[:, None])[:, 0]
    for _ in range(32):
        left = f1 < f2
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x2n = np.where(left, x1, lo + _GOLDEN * (hi - lo))
        x1n = np.where(left, hi - _GOLDEN * (hi - lo), x2)
        new = np.where(left, x1n, x2n)
        fn = f(new[:, None])[:, 0]
        f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
        x1, x2 = x1n, x2n
    theta = 0.5 * (lo + hi)
    out[todo] = c + r[:, None] * np.column_stack([np.cos(theta), np.sin(theta)])
    return out


def _update_points(problem: TourProblem, pts: np.ndarray, c: np.ndarray, r: np.ndarray, idx: np.ndarray) -> None:
    """Re-solve points ``idx`` (no two adjacent) of every tour of the batch in place.

    pts, c: (B, K, 2); r: (B, K). Non-adjacent points do not interact, so they are
    solved together exactly.
    """
    bsz, k, _ = pts.shape
    start = problem.start
    n = len(idx)
    prev = np.where((idx > 0)[None, :, None], pts[:, np.maximum(idx - 1, 0)], start[:2])
    ha = np.where(idx > 0, 0.0, problem.alt_m - start[2])[None, :].repeat(bsz, axis=0)
    last = idx == k - 1
    nxt = pts[:, np.minimum(idx + 1, k - 1)].copy()
    hb = np.zeros((bsz, n))
    has_b = np.ones((bsz, n), dtype=bool)
    if problem.return_enu is not None:
        ret = np.asarray(problem.return_enu, dtype=float)
        nxt[:, last] = ret[:2]
        hb[:, last] = problem.alt_m - ret[2]
    else:
        has_b[:, last] = False
    new = _best_on_disc(prev.reshape(-1, 2), ha.ravel(), nxt.reshape(-1, 2), hb.ravel(), has_b.ravel(),
                        c[:, idx].reshape(-1, 2), r[:, idx].ravel())
    pts[:, idx] = new.reshape(bsz, n, 2)


def optimise_points(problem: TourProblem, orders: np.ndarray, init_xy: np.ndarray | None = None, *,
                    tol_m: float = 1e-6, max_sweeps: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Best points for each order: orders (B, K) -> (points (B, K, 2), lengths (B,)).

    ``init_xy`` (B, K, 2): starting points (default: the disc centres).
    """
    orders = np.asarray(orders, dtype=int).reshape(-1, problem.n_users)
    c = problem.centres_xy[orders]
    r = problem.radii_m[orders]
    pts = c.copy() if init_xy is None else np.array(init_xy, dtype=float)
    k = problem.n_users
    length = tour_lengths_m(problem, pts)
    even, odd = np.arange(0, k, 2), np.arange(1, k, 2)
    for sweep in range(max_sweeps):
        for idx in ((even, odd) if sweep % 2 == 0 else (odd, even)):
            if len(idx):
                _update_points(problem, pts, c, r, idx)
        new = tour_lengths_m(problem, pts)
        done = np.max(length - new) < tol_m
        length = new
        if done:
            break
    return pts, length


def polish(problem: TourProblem, order: np.ndarray, points_xy: np.ndarray, smoothing_m: float = 1e-4) -> np.ndarray:
    """Joint refinement of one tour's points (K, 2); never returns a longer tour.

    Minimises ``sum sqrt(|leg_j|^2 + smoothing_m^2)`` (smooth and convex, within
    ``n_legs x smoothing_m`` of the length) over the discs by SLSQP with exact gradients:
    it moves coinciding points together, where coordinate descent stalls.
    """
    order = np.asarray(order, dtype=int)
    c, r = problem.centres_xy[order], problem.radii_m[order]
    k = len(order)
    start = problem.start
    ret = None if problem.return_enu is None else np.asarray(problem.return_enu, dtype=float)
    eps2 = smoothing_m**2
    dz0 = (problem.alt_m - start[2]) ** 2
    dzr = 0.0 if ret is None else (problem.alt_m - ret[2]) ** 2

    def cost_grad(x):
        p = x.reshape(k, 2)
        anchors = [start[:2][None, :], p]
        if ret is not None:
            anchors.append(ret[:2][None, :])
        chain = np.vstack(anchors)
        d = np.diff(chain, axis=0)
        dz = np.zeros(len(d))
        dz[0] = dz0
        if ret is not None:
            dz[-1] = dzr
        norm = np.sqrt((d**2).sum(axis=1) + dz + eps2)
        unit = d / norm[:, None]
        grad = unit[:-1] - unit[1:] if len(d) > k else unit.copy()
        if len(d) == k:  # no return leg: the last point has only its incoming leg
            grad = np.vstack([unit[:-1] - unit[1:], unit[-1:]])
        return float(norm.sum()), grad.ravel()

    def in_discs(x):
        p = x.reshape(k, 2)
        return r**2 - ((p - c) ** 2).sum(axis=1)

    def in_discs_jac(x):
        p = x.reshape(k, 2)
        jac = np.zeros((k, 2 * k))
        rows = np.arange(k)
        jac[rows, 2 * rows] = -2 * (p[:, 0] - c[:, 0])
        jac[rows, 2 * rows + 1] = -2 * (p[:, 1] - c[:, 1])
        return jac

    try:
        res = minimize(cost_grad, points_xy.ravel(), jac=True, method="SLSQP", options={"maxiter": 200, "ftol": 1e-10},
                       constraints=[{"type": "ineq", "fun": in_discs, "jac": in_discs_jac}])
        p = res.x.reshape(k, 2)
    except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - SLSQP numerical failure: keep the input
        return points_xy
    # Back inside the discs exactly (SLSQP's constraint tolerance), then keep the better.
    offset = p - c
    dist = np.hypot(*offset.T)
    p = np.where((dist > r)[:, None], c + offset * (r / np.where(dist > 0, dist, 1.0))[:, None], p)
    before = tour_lengths_m(problem, points_xy[None])[0]
    after = tour_lengths_m(problem, p[None])[0]
    return p if after < before else points_xy


def _nearest_neighbour(problem: TourProblem, first: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
    """Greedy order over the disc centres, gaps ``|c - x| - r`` from the start (noise (K,) optional)."""
    k = problem.n_users
    left = list(range(k))
    here = problem.start[:2]
    order = []
    while left:
        gaps = np.hypot(*(problem.centres_xy[left] - here).T) - problem.radii_m[left]
        if noise is not None:
            gaps = gaps + noise[left]
        j = left.pop(int(np.argmin(gaps)))
        order.append(j)
        here = problem.centres_xy[j]
    return np.array(order, dtype=int)


def _reinsert(problem: TourProblem, order: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Or-opt with neighbourhoods: move one user to the position where it adds least."""
    k = len(order)
    length = tour_lengths_m(problem, pts[None])[0]
    for idx in range(k):
        rest_order = np.delete(order, idx)
        rest_pts = np.delete(pts, idx, axis=0)
        user = order[idx]
        # Insertion slots 0..k-1 into the rest: between anchor a (start or rest[s-1]) and b.
        start = problem.start
        anchors = np.vstack([start[None, :2], rest_pts])  # slot s uses anchors[s] as a
        ha = np.zeros(k)
        ha[0] = problem.alt_m - start[2]
        nxt = np.vstack([rest_pts, np.zeros((1, 2))])
        has_b = np.ones(k, dtype=bool)
        hb = np.zeros(k)
        if problem.return_enu is not None:
            ret = np.asarray(problem.return_enu, dtype=float)
            nxt[-1] = ret[:2]
            hb[-1] = problem.alt_m - ret[2]
        else:
            has_b[-1] = False
        c = np.broadcast_to(problem.centres_xy[user], (k, 2)).copy()
        r = np.full(k, problem.radii_m[user])
        best = _best_on_disc(anchors.copy(), ha, nxt.copy(), hb, has_b, c, r)
        trial = np.empty((k, k, 2))
        for s in range(k):
            trial[s] = np.insert(rest_pts, s, best[s], axis=0)
        lengths = tour_lengths_m(problem, trial)
        s = int(np.argmin(lengths))
        if lengths[s] < length - 1e-9:
            return np.insert(rest_order, s, user), trial[s], True
    return order, pts, False


def _two_opt(problem: TourProblem, order: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """One improving 2-opt move (reverse a run of visits) on fixed points, if any."""
    k = len(order)
    if k < 3:
        return order, pts, False
    length = tour_lengths_m(problem, pts[None])[0]
    trials, moves = [], []
    for i in range(k - 1):
        for j in range(i + 1, k):
            trial = pts.copy()
            trial[i: j + 1] = pts[i: j + 1][::-1]
            trials.append(trial)
            moves.append((i, j))
    lengths = tour_lengths_m(problem, np.array(trials))
    best = int(np.argmin(lengths))
    if lengths[best] < length - 1e-9:
        i, j = moves[best]
        new_order = order.copy()
        new_order[i: j + 1] = order[i: j + 1][::-1]
        return new_order, trials[best], True
    return order, pts, False


def _local_search(problem: TourProblem, order: np.ndarray, opts: Mapping[str, Any], deadline: float) -> tuple[np.ndarray, np.ndarray, float]:
    pts, _ = optimise_points(problem, order[None], tol_m=opts["tol_m"], max_sweeps=opts["max_sweeps"])
    pts = pts[0]
    while time.perf_counter() < deadline:
        order, pts, moved = _reinsert(problem, order, pts)
        if not moved:
            order, pts, moved = _two_opt(problem, order, pts)
        if not moved:
            break
        new, _ = optimise_points(problem, order[None], pts[None], tol_m=opts["tol_m"], max_sweeps=opts["max_sweeps"])
        pts = new[0]
    return order, pts, float(tour_lengths_m(problem, pts[None])[0])


def solve_tour(problem: TourProblem, *, rng: np.random.Generator, options: Mapping[str, Any] | None = None) -> TourResult:
    """The shortest tour found through every user's disc; see the module docstring.

    >>> p = TourProblem((0.0, 0.0, 60.0), np.array([[100.0, 0.0], [200.0, 0.0]]), np.array([10.0, 10.0]), 60.0)
    >>> r = solve_tour(p, rng=np.random.default_rng(0))
    >>> r.order.tolist(), round(r.length_m, 6)
    ([0, 1], 190.0)
    """
    opts = dict(DEFAULTS)
    unknown = set(options or {}) - set(DEFAULTS)
    if unknown:
        raise InputError(f"unknown tour option(s) {sorted(unknown)}: valid are {sorted(DEFAULTS)}")
    opts.update(options or {})
    t0 = time.perf_counter()
    deadline = math.inf if opts["time_budget_s"] is None else t0 + float(opts["time_budget_s"])
    k = problem.n_users
    if k <= opts["exact_max_users"]:
        orders = np.array(list(itertools.permutations(range(k))), dtype=int)
        # Screen every order with a few sweeps, then solve the best ones to convergence
        # and polish them jointly (coordinate descent may stop a hair short).
        pts, lengths = optimise_points(problem, orders, tol_m=opts["tol_m"], max_sweeps=opts["screen_sweeps"])
        top = np.argsort(lengths)[: min(int(opts["screen_keep"]), len(lengths))]
        pts_top, _ = optimise_points(problem, orders[top], pts[top], tol_m=opts["tol_m"], max_sweeps=opts["max_sweeps"])
        best_len, best = math.inf, None
        for index, p in zip(top, pts_top):
            p = polish(problem, orders[index], p) if opts["polish"] else p
            value = float(tour_lengths_m(problem, p[None])[0])
            if value < best_len:
                best_len, best = value, (orders[index], p)
        order, points = best
        method, n_orders = "exact-enumeration", len(orders)
    else:
        starts = [_nearest_neighbour(problem, None)]
        scale = float(np.median(problem.radii_m) + 1.0)
        # Each restart is a whole local search: fewer of them for many users (8 up to K = 20, 3 at K = 50).
        restarts = min(int(opts["n_restarts"]), max(2, 160 // k))
        for _ in range(restarts):
            starts.append(_nearest_neighbour(problem, None, rng.normal(0.0, 2.0 * scale, k)))
        best_len, order, points = math.inf, None, None
        for start_order in starts:
            o, p, value = _local_search(problem, start_order, opts, deadline)
            if value < best_len:
                best_len, order, points = value, o, p
            if time.perf_counter() > deadline:
                break
        if opts["polish"]:
            points = polish(problem, order, points)
        method, n_orders = "nearest-neighbour+reinsert+2opt", len(starts)
    length = float(tour_lengths_m(problem, points[None])[0])
    points_enu = np.column_stack([points, np.full(k, problem.alt_m)])
    return TourResult(np.asarray(order, dtype=int), points_enu, length, method, n_orders, time.perf_counter() - t0)
