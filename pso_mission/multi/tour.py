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
  in the disc it is the answer, else the optimum is on the circle: a 16-angle scan, then
  safeguarded Newton on the angle from each of the scan's two best local minima (the
  objective on a circle may have two), the projections of ``a`` and ``b`` as candidates
  for its kinks. Sweeps alternate direction until the
  length changes by less than ``tol_m``. A final joint polish (SLSQP on the lengths
  smoothed by 0.1 mm, exact gradients) removes what coordinate descent leaves at
  coinciding points. All orders of a batch are solved at once with numpy.
- **Small K** (``K <= exact_max_users``, default 7): every order, its points solved as
  above (every order screened with ``screen_sweeps`` sweeps, the ``screen_keep`` best
  solved to convergence and polished); the best order wins. That is the exact optimum up to the point solver's
  tolerance (checked against an interior-point SOCP solve in the tests and the bench).
- **Larger K**: local searches from a plain TSP order over the disc centres (nearest
  neighbour, Or-opt and 2-opt on the fixed centres, ``centre_kicks`` double-bridge kicks
  each kept if shorter), the nearest-neighbour order
  and ``n_restarts`` random perturbations of it drawn from ``rng``, then ``n_kicks``
  iterated-local-search kicks (a double bridge of the best tour, searched again, kept
  if shorter). A local search alternates until no move helps: the best *reinsertion*
  of one user at another position, its point re-solved exactly there (Or-opt with
  neighbourhoods, every user and position at once; a move whose lower bound, each leg its
  gap to the disc, cannot gain is not solved); the best move of a run of 2 or 3
  visits, kept or reversed (Or-opt of runs); *2-opt* on the current points; after each
  move the points are re-optimised to ``search_tol_m``, at the end to ``tol_m``.
- **Turns** (``turn_m > 0``): the energy's turn term at the stops (docs/model.md §4,
  ``E1 mu0 (1 - cos turn)``, as a length ``E1 mu0 / E0``) joins the length in
  :func:`tour_costs_m`; it picks the order among the shortest ones (within
  :data:`TURN_TIE` of the shortest length: screened orders for small K, local optima for
  larger K), whose points are then moved jointly within their discs for length plus
  turns (:func:`polish_turns`).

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

__all__ = ["TourProblem", "TourResult", "solve_tour", "optimise_points", "tour_lengths_m", "tour_costs_m", "polish_turns",
           "DEFAULTS"]

DEFAULTS: dict[str, Any] = {
    "exact_max_users": 7,
    "n_restarts": 8,
    "n_kicks": 6,
    "centre_kicks": 10,
    "tol_m": 1e-6,
    "search_tol_m": 1e-3,
    "max_sweeps": 200,
    "screen_sweeps": 12,
    "screen_keep": 8,
    "polish": True,
    "time_budget_s": None,
}

_SCAN = 16
_NEWTON_ITERS = 24
#: Orders whose length is within this share of the shortest compete on length plus turns;
#: a longer one is not taken for its turns (the length leaves out the legs' detours
#: around obstacles, which are larger than the turns' worth).
TURN_TIE = 1e-4


@dataclass(frozen=True)
class TourProblem:
    """Serving discs at one altitude, a start, and optionally a point to return to.

    start_enu: (3,) metres; centres_xy: (K, 2); radii_m: (K,) (each >= 0);
    alt_m: local z of every serving point; return_enu: (3,) or None (the tour ends at
    its last serving point). turn_m: the turn term of the energy (docs/model.md §4) as a
    length, metres per unit of ``1 - cos(turn)`` at each stop (``E1 mu0 / E0``; 0: length only).
    """

    start_enu: tuple[float, float, float]
    centres_xy: np.ndarray
    radii_m: np.ndarray
    alt_m: float
    return_enu: tuple[float, float, float] | None = None
    turn_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.turn_m) and self.turn_m >= 0):
            raise InputError(f"turn_m {self.turn_m!r} must be zero or a positive length (m)", field="turn_m")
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


def _turn_sums(problem: TourProblem, pts: np.ndarray) -> np.ndarray:
    """Sum of ``1 - cos(turn)`` over the stops of each tour, ``pts`` (B, K, 2) -> (B,)."""
    pts = np.asarray(pts, dtype=float)
    bsz, k, _ = pts.shape
    nodes = [np.broadcast_to(problem.start, (bsz, 1, 3)),
             np.concatenate([pts, np.full((bsz, k, 1), problem.alt_m)], axis=2)]
    if problem.return_enu is not None:
        nodes.append(np.broadcast_to(np.asarray(problem.return_enu, dtype=float), (bsz, 1, 3)))
    chain = np.concatenate(nodes, axis=1)
    seg = np.diff(chain, axis=1)
    norm = np.linalg.norm(seg, axis=2)
    u, v = seg[:, :-1], seg[:, 1:]
    denom = norm[:, :-1] * norm[:, 1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(denom > 1e-9, (u * v).sum(axis=2) / np.where(denom > 1e-9, denom, 1.0), 1.0)
    return (1.0 - np.clip(cos, -1.0, 1.0)).sum(axis=1)


def tour_costs_m(problem: TourProblem, points_xy: np.ndarray) -> np.ndarray:
    """What the tour minimises, metres: length plus ``turn_m`` times the turns at the stops,
    ``points_xy`` (B, K, 2) -> (B,)."""
    lengths = tour_lengths_m(problem, points_xy)
    if problem.turn_m <= 0:
        return lengths
    return lengths + problem.turn_m * _turn_sums(problem, points_xy)


def _into_discs(points_xy: np.ndarray, centres_xy: np.ndarray, radii_m: np.ndarray) -> np.ndarray:
    """Each point ``(k, 2)`` moved radially onto its disc when it lies outside (SLSQP's constraint tolerance)."""
    offset = points_xy - centres_xy
    dist = np.hypot(*offset.T)
    scale = radii_m / np.where(dist > 0, dist, 1.0)
    return np.where((dist > radii_m)[:, None], centres_xy + offset * scale[:, None], points_xy)


def polish_turns(problem: TourProblem, order: np.ndarray, points_xy: np.ndarray) -> np.ndarray:
    """The points (K, 2) of one tour moved within their discs to lower :func:`tour_costs_m`
    (length and turns together; SLSQP, numerical gradient); never a costlier tour."""
    if problem.turn_m <= 0:
        return points_xy
    order = np.asarray(order, dtype=int)
    c, r = problem.centres_xy[order], problem.radii_m[order]
    k = len(order)

    def cost(x):
        return float(tour_costs_m(problem, x.reshape(1, k, 2))[0])

    try:
        res = minimize(cost, points_xy.ravel(), method="SLSQP", options={"maxiter": 100, "ftol": 1e-9},
                       constraints=[{"type": "ineq", "fun": lambda x: r**2 - ((x.reshape(k, 2) - c) ** 2).sum(axis=1)}])
        p = res.x.reshape(k, 2)
    except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - SLSQP numerical failure: keep the input
        return points_xy
    p = _into_discs(p, c, r)
    return p if cost(p.ravel()) < cost(points_xy.ravel()) else points_xy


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
        """Objective at angles ``theta`` (n, m) -> (n, m)."""
        px = c[:, 0, None] + r[:, None] * np.cos(theta)
        py = c[:, 1, None] + r[:, None] * np.sin(theta)
        value = np.sqrt((px - a[:, 0, None]) ** 2 + (py - a[:, 1, None]) ** 2 + ha[:, None] ** 2)
        value = value + np.where(has_b[:, None], np.sqrt((px - b[:, 0, None]) ** 2 + (py - b[:, 1, None]) ** 2
                                                          + hb[:, None] ** 2), 0.0)
        return value

    # A 16-angle scan; on a circle the objective may have two local minima, so the two best
    # local minima of the scan are each bracketed and refined by safeguarded Newton on the
    # angle (bisection where Newton leaves the bracket or the curvature is not positive), to
    # ~1e-12 rad. The projections of a and b onto the circle are candidates too: there the
    # objective has a kink (a or b on the circle), where Newton only bisects.
    n = len(todo)
    base = np.arctan2(*(q[todo] - c).T[::-1])
    scan = base[:, None] + np.linspace(0.0, 2 * np.pi, _SCAN, endpoint=False)[None, :]
    values = f(scan)
    local = (values <= np.roll(values, 1, axis=1)) & (values <= np.roll(values, -1, axis=1))
    ranked = np.argsort(np.where(local, values, np.inf), axis=1)[:, :2]
    second_ok = local[np.arange(n), ranked[:, 1]]
    ranked[:, 1] = np.where(second_ok, ranked[:, 1], ranked[:, 0])
    rows = np.concatenate([np.arange(n), np.arange(n)])
    x = np.concatenate([scan[np.arange(n), ranked[:, 0]], scan[np.arange(n), ranked[:, 1]]])
    step = 2 * np.pi / _SCAN
    lo, hi = x - step, x + step
    ar, br, cr, rr, har, hbr, onr = a[rows], b[rows], c[rows], r[rows], ha[rows], hb[rows], has_b[rows]
    active = np.arange(len(rows))
    for _ in range(_NEWTON_ITERS):
        xa, ca, sa = x[active], cr[active], rr[active]
        cos, sin = np.cos(xa), np.sin(xa)
        ux, uy = ca[:, 0] + sa * cos - ar[active, 0], ca[:, 1] + sa * sin - ar[active, 1]
        tx, ty = -sa * sin, sa * cos  # dp/dtheta; d2p/dtheta2 = -(p - c)
        da = np.maximum(np.sqrt(ux**2 + uy**2 + har[active] ** 2), 1e-12)
        ut = ux * tx + uy * ty
        g1 = ut / da
        g2 = (sa**2 - sa * (ux * cos + uy * sin)) / da - ut**2 / da**3
        vx, vy = ca[:, 0] + sa * cos - br[active, 0], ca[:, 1] + sa * sin - br[active, 1]
        db = np.maximum(np.sqrt(vx**2 + vy**2 + hbr[active] ** 2), 1e-12)
        vt = vx * tx + vy * ty
        on = onr[active]
        g1 = g1 + np.where(on, vt / db, 0.0)
        g2 = g2 + np.where(on, (sa**2 - sa * (vx * cos + vy * sin)) / db - vt**2 / db**3, 0.0)
        lo[active] = np.where(g1 < 0, xa, lo[active])
        hi[active] = np.where(g1 < 0, hi[active], xa)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = xa - g1 / g2
        ok = (g2 > 0) & (newton >= lo[active]) & (newton <= hi[active])
        # Converged (a Newton step below 1e-11 rad), or a kink bracketed to 1e-10 m of the objective: keep xa.
        done = (ok & (np.abs(newton - xa) < 1e-11)) | (np.abs(g1) * (hi[active] - lo[active]) < 1e-10)
        x[active] = np.where(done, xa, np.where(ok, newton, 0.5 * (lo[active] + hi[active])))
        active = active[~done]
        if len(active) == 0:
            break
    cands = np.column_stack([x[:n], x[n:], scan[np.arange(n), ranked[:, 0]],
                             np.arctan2(a[:, 1] - c[:, 1], a[:, 0] - c[:, 0]),
                             np.arctan2(b[:, 1] - c[:, 1], b[:, 0] - c[:, 0])])
    theta = cands[np.arange(n), np.argmin(f(cands), axis=1)]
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
    p = _into_discs(p, c, r)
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


def _centre_descent(problem: TourProblem, order: np.ndarray) -> tuple[np.ndarray, float]:
    """Or-opt of runs of 1-3 and 2-opt on the fixed disc centres until none helps: (order, length)."""
    pts = problem.centres_xy[order].copy()
    for _ in range(20 * problem.n_users):
        order, pts, moved = _or_opt(problem, order, pts, lengths=(1, 2, 3))
        if not moved:
            order, pts, moved = _two_opt(problem, order, pts)
        if not moved:
            break
    return order, float(tour_lengths_m(problem, pts[None])[0])


def _centre_tour(problem: TourProblem, n_kicks: int) -> np.ndarray:
    """A good order over the disc centres as points (a plain TSP): nearest neighbour, then
    :func:`_centre_descent`, then ``n_kicks`` double-bridge kicks, each kept if shorter (an
    iterated local search). A start for the local search with neighbourhoods, whose basin
    the perturbed nearest-neighbour orders can miss at large K. The kicks are a fixed
    schedule (a generator of their own, seeded by K), so the caller's ``rng`` stream, which
    draws the restarts, is the same with or without this start."""
    k = problem.n_users
    rng = np.random.default_rng(k)
    order, length = _centre_descent(problem, _nearest_neighbour(problem, None))
    for _ in range(n_kicks if k >= 8 else 0):
        cut = np.sort(rng.choice(np.arange(1, k), size=3, replace=False))
        kicked = np.concatenate([order[: cut[0]], order[cut[2]:], order[cut[1]: cut[2]], order[cut[0]: cut[1]]])
        o, value = _centre_descent(problem, kicked)
        if value < length - 1e-9:
            order, length = o, value
    return order


def _nodes3(problem: TourProblem, pts: np.ndarray) -> np.ndarray:
    """The tour's points (K, 2) as 3-D nodes at the serving altitude, (K, 3)."""
    return np.column_stack([pts, np.full(len(pts), problem.alt_m)])


def _d3(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    return np.sqrt(((p - q) ** 2).sum(axis=-1))


def _removal_saving(problem: TourProblem, nodes: np.ndarray, first: np.ndarray, last: np.ndarray) -> np.ndarray:
    """Length saved by cutting out the runs ``first[j]..last[j]`` of the chain (j,) and joining their neighbours."""
    k = len(nodes)
    start = problem.start
    ret = None if problem.return_enu is None else np.asarray(problem.return_enu, dtype=float)
    prev = np.where((first > 0)[:, None], nodes[np.maximum(first - 1, 0)], start)
    has_next = (last < k - 1) | (ret is not None)
    nxt = np.where((last < k - 1)[:, None], nodes[np.minimum(last + 1, k - 1)], ret if ret is not None else start)
    saving = _d3(prev, nodes[first]) + np.where(has_next, _d3(nodes[last], nxt) - _d3(prev, nxt), 0.0)
    return saving


def _reinsert(problem: TourProblem, order: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Or-opt with neighbourhoods: the best move of one user to another position, its point
    re-solved exactly there (every user and every position at once)."""
    k = len(order)
    if k < 2:
        return order, pts, False
    nodes = _nodes3(problem, pts)
    start = problem.start
    ret = None if problem.return_enu is None else np.asarray(problem.return_enu, dtype=float)
    users = np.repeat(np.arange(k), k)  # removed position i, slot s in the rest (k - 1 points, k slots)
    slots = np.tile(np.arange(k), k)
    keep = slots != users  # slot i is where it was
    users, slots = users[keep], slots[keep]
    # rest index j of the original position: j if j < i else j + 1
    def rest_node(j):
        return nodes[np.where(j < users, j, j + 1)]
    a = np.where((slots > 0)[:, None], rest_node(np.maximum(slots - 1, 0)), start)
    at_end = slots == k - 1
    b = np.where(at_end[:, None], ret if ret is not None else start, rest_node(np.minimum(slots, k - 2)))
    has_b = ~at_end | (ret is not None)
    ha = np.where(slots > 0, 0.0, problem.alt_m - start[2])
    hb = np.where(at_end & (ret is not None), problem.alt_m - (ret[2] if ret is not None else 0.0), 0.0)
    c = problem.centres_xy[order[users]]
    r = problem.radii_m[order[users]]
    index = np.arange(k)
    saving = _removal_saving(problem, nodes, index, index)[users]
    # Lower bound of each insertion (each leg at least its gap to the disc): moves that cannot
    # gain are not solved; the best move is the same as when every one is solved.
    gap_a = np.maximum(np.hypot(*(a[:, :2] - c).T) - r, 0.0)
    gap_b = np.maximum(np.hypot(*(b[:, :2] - c).T) - r, 0.0)
    bound = np.sqrt(gap_a**2 + ha**2) + np.where(has_b, np.sqrt(gap_b**2 + hb**2) - _d3(a, b), 0.0) - saving
    hopeful = np.nonzero(bound < -1e-6)[0]
    if len(hopeful) == 0:
        return order, pts, False
    a, b, ha, hb, has_b, c, r = a[hopeful], b[hopeful], ha[hopeful], hb[hopeful], has_b[hopeful], c[hopeful], r[hopeful]
    users, slots, saving = users[hopeful], slots[hopeful], saving[hopeful]
    best = _best_on_disc(a[:, :2].copy(), ha, b[:, :2].copy(), hb, has_b, c, r)
    p3 = np.column_stack([best, np.full(len(best), problem.alt_m)])
    insert = _d3(a, p3) + np.where(has_b, _d3(p3, b) - _d3(a, b), 0.0)
    delta = insert - saving
    j = int(np.argmin(delta))
    if delta[j] >= -1e-6:
        return order, pts, False
    i, slot = int(users[j]), int(slots[j])
    rest_order, rest_pts = np.delete(order, i), np.delete(pts, i, axis=0)
    return np.insert(rest_order, slot, order[i]), np.insert(rest_pts, slot, best[j], axis=0), True


def _or_opt(problem: TourProblem, order: np.ndarray, pts: np.ndarray, lengths=(2, 3)) -> tuple[np.ndarray, np.ndarray, bool]:
    """Or-opt of runs: the best move of 2 or 3 consecutive visits (kept or reversed, their
    points fixed) to another position."""
    k = len(order)
    nodes = _nodes3(problem, pts)
    start = problem.start
    ret = None if problem.return_enu is None else np.asarray(problem.return_enu, dtype=float)
    best = (-1e-6, None)
    for run in lengths:
        if k < run + 1:
            continue
        for i in range(k - run + 1):
            first, last = i, i + run - 1
            saving = _removal_saving(problem, nodes, np.array([first]), np.array([last]))[0]
            rest = np.delete(nodes, np.arange(first, last + 1), axis=0)
            m = len(rest)
            slots = np.arange(m + 1)
            slots = slots[slots != first]
            a = np.where((slots > 0)[:, None], rest[np.maximum(slots - 1, 0)], start)
            at_end = slots == m
            b = np.where(at_end[:, None], ret if ret is not None else start, rest[np.minimum(slots, m - 1)])
            has_b = ~at_end | (ret is not None)
            for flip in (False, True):
                head, tail = (nodes[last], nodes[first]) if flip else (nodes[first], nodes[last])
                cost = _d3(a, head) + np.where(has_b, _d3(tail, b) - _d3(a, b), 0.0) - saving
                j = int(np.argmin(cost))
                if cost[j] < best[0]:
                    best = (float(cost[j]), (first, last, int(slots[j]), flip))
    if best[1] is None:
        return order, pts, False
    first, last, slot, flip = best[1]
    run_order, run_pts = order[first: last + 1], pts[first: last + 1]
    if flip:
        run_order, run_pts = run_order[::-1], run_pts[::-1]
    rest_order = np.delete(order, np.arange(first, last + 1))
    rest_pts = np.delete(pts, np.arange(first, last + 1), axis=0)
    return (np.concatenate([rest_order[:slot], run_order, rest_order[slot:]]),
            np.concatenate([rest_pts[:slot], run_pts, rest_pts[slot:]]), True)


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
    """Moves until none helps (reinsert one user, then runs of 2-3, then 2-opt), the points
    re-optimised after each to ``search_tol_m``, at the end to ``tol_m``."""
    loose = dict(tol_m=max(opts["search_tol_m"], opts["tol_m"]), max_sweeps=opts["max_sweeps"])
    pts, _ = optimise_points(problem, order[None], **loose)
    pts = pts[0]
    while time.perf_counter() < deadline:
        order, pts, moved = _reinsert(problem, order, pts)
        if not moved:
            order, pts, moved = _or_opt(problem, order, pts)
        if not moved:
            order, pts, moved = _two_opt(problem, order, pts)
        if not moved:
            break
        new, _ = optimise_points(problem, order[None], pts[None], **loose)
        pts = new[0]
    new, _ = optimise_points(problem, order[None], pts[None], tol_m=opts["tol_m"], max_sweeps=opts["max_sweeps"])
    return order, new[0], float(tour_lengths_m(problem, new[0][None])[0])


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
        candidates = []
        for index, p in zip(top, pts_top):
            p = polish(problem, orders[index], p) if opts["polish"] else p
            candidates.append((float(tour_lengths_m(problem, p[None])[0]), index, p))
        shortest = min(value for value, _, _ in candidates)
        best_len, best = math.inf, None
        for value, index, p in candidates:
            if value > shortest * (1.0 + TURN_TIE) + 1e-9:
                continue
            p = polish_turns(problem, orders[index], p)
            cost = float(tour_costs_m(problem, p[None])[0])
            if cost < best_len:
                best_len, best = cost, (orders[index], p)
        order, points = best
        method, n_orders = "exact-enumeration", len(orders)
    else:
        starts = [_centre_tour(problem, int(opts["centre_kicks"])), _nearest_neighbour(problem, None)]
        scale = float(np.median(problem.radii_m) + 1.0)
        restarts = int(opts["n_restarts"])
        for _ in range(restarts):
            starts.append(_nearest_neighbour(problem, None, rng.normal(0.0, 2.0 * scale, k)))
        best_len, order, points = math.inf, None, None
        found = []  # every local optimum: the turns choose among the shortest
        for start_order in starts:
            o, p, value = _local_search(problem, start_order, opts, deadline)
            found.append((value, o, p))
            if value < best_len:
                best_len, order, points = value, o, p
            if time.perf_counter() > deadline:
                break
        # Iterated local search: a double-bridge kick of the best tour, searched again, kept if shorter.
        kicks = int(opts["n_kicks"]) if k >= 8 else 0
        for _ in range(kicks):
            if time.perf_counter() > deadline:
                break
            cut = np.sort(rng.choice(np.arange(1, k), size=3, replace=False))
            kicked = np.concatenate([order[: cut[0]], order[cut[2]:], order[cut[1]: cut[2]], order[cut[0]: cut[1]]])
            o, p, value = _local_search(problem, kicked, opts, deadline)
            found.append((value, o, p))
            if value < best_len - 1e-9:
                best_len, order, points = value, o, p
        if opts["polish"]:
            points = polish(problem, order, points)
        if problem.turn_m > 0:  # length and turns together, among the few shortest distinct tours
            seen, best_cost = set(), math.inf
            for value, o, p in sorted(found, key=lambda item: item[0]):
                if tuple(o) in seen or value > best_len * (1.0 + TURN_TIE) + 1e-9:
                    continue
                seen.add(tuple(o))
                p = polish_turns(problem, o, p)
                cost = float(tour_costs_m(problem, p[None])[0])
                if cost < best_cost:
                    best_cost, order, points = cost, o, p
                if len(seen) >= 4:
                    break
        method, n_orders = "nearest-neighbour+reinsert+or-opt+2opt+kicks", len(starts) + kicks
    length = float(tour_lengths_m(problem, points[None])[0])
    points_enu = np.column_stack([points, np.full(k, problem.alt_m)])
    info = {"cost_m": float(tour_costs_m(problem, points[None])[0]), "turns": float(_turn_sums(problem, points[None])[0])}
    return TourResult(np.asarray(order, dtype=int), points_enu, length, method, n_orders, time.perf_counter() - t0, info)
