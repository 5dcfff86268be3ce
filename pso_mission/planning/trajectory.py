"""From a planned polyline to the path a mission flies: spline, waypoints, altitude ramp.

Steps:

1. **Horizontal smoothing.** The planner's nodes (x, y) are fitted by a parametric
   cubic smoothing spline (``scipy.interpolate.splprep``, parameter = chord length),
   pinned at both ends, allowed to move about ``smoothing_m`` from the nodes.
2. **Altitude ramp.** A vertical take-off at the start to ``takeoff_alt_m``, then the
   steepest climb (or descent) the climb limit allows, along the horizontal arc, to the
   endpoint's altitude, then level flight. The take-off goes higher when the path is too
   short to climb the rest within the limit.
3. **Waypoints.** The 3-D curve is sampled densely and reduced by Douglas–Peucker to the
   fewest points whose polyline stays within ``tolerance_m`` of it: few points on
   straight legs, more in turns.
4. **Level legs.** Where the ramp ends a waypoint is inserted, so every leg either
   climbs (at the limit) or is level at exactly the serving altitude: no centimetre
   steps, which make PX4's smoother hunt in altitude and miss a waypoint vertically
   (``NAV_MC_ALT_RAD`` 0.8 m, AUTOPILOT-NOTES).
5. **Re-check.** The waypoint polyline (what the vehicle flies between waypoints) is
   checked exactly against the obstacles with clearance and the area, **with every
   corner rounded the way an autopilot flies it**: it switches to the next waypoint
   within the acceptance radius ``r`` and cuts the corner inside the triangle of the
   waypoint and the points ``r`` before and after it (:func:`corner_regions`). A corner
   whose triangle is blocked gets radius 0: the vehicle stops on it (a hold of
   :data:`CORNER_STOP_S` in the mission item) instead of cutting it. Where the polyline
   itself is blocked the spline is tightened (less smoothing, then an interpolating
   spline); if that is still blocked the planner's straight legs are kept on the
   blocked intervals; as a last resort the planner's own polyline (which the planner
   checked) is flown.

A leg between two points in the air (a tour's leg from one serving point to the next)
gets the same steps without the take-off (:func:`smooth_leg`): spline, ramp from the
first point's altitude, waypoints, re-check, tightened spline, then the planner's own
polyline as the last resort.

Obstacles stand on the ground, so a point that is clear stays clear when raised: a path
that is never lower than a clear path over the same ground track is clear. The
last-resort path uses that fact.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import splev, splprep

from ..errors import InfeasibleError, InputError
from ..model.world import World

__all__ = [
    "TrajectoryOptions",
    "Trajectory",
    "build_trajectory",
    "simplify",
    "altitude_ramp",
    "max_deviation_m",
    "corner_regions",
    "corner_segments",
    "corner_radii",
    "smooth_leg",
    "CORNER_STOP_S",
]

#: Hold (s) on a waypoint whose corner cannot be cut: the vehicle stops on it. ArduPilot
#: keeps the waypoint delay in whole seconds, so 1 s is the shortest stop both honour.
CORNER_STOP_S = 1.0


@dataclass(frozen=True)
class TrajectoryOptions:
    """Smoothing and flight-profile parameters (metres, degrees).

    tolerance_m: largest distance between the waypoint polyline and the spline.
    smoothing_m: how far the smoothing spline may move from the planner's nodes (rms).
    takeoff_alt_m: vertical take-off height above the start before the ramp.
    climb_limit_deg: steepest climb or descent of the ramp (90 = vertical allowed).
    sample_spacing_m: spacing of the dense samples of the spline.
    corner_radius_m: the acceptance radius the autopilot switches waypoints within,
      i.e. how far before a waypoint it starts cutting the corner (PX4: the item's
      param2; ArduCopter: ``WPNAV_RADIUS``, default 2 m).
    """

    tolerance_m: float = 1.0
    smoothing_m: float = 5.0
    takeoff_alt_m: float = 10.0
    climb_limit_deg: float = 30.0
    sample_spacing_m: float = 0.5
    corner_radius_m: float = 2.0

    def __post_init__(self) -> None:
        checks = {
            "tolerance_m": self.tolerance_m > 0,
            "smoothing_m": self.smoothing_m >= 0,
            "takeoff_alt_m": self.takeoff_alt_m > 0,
            "climb_limit_deg": 0 < self.climb_limit_deg <= 90,
            "sample_spacing_m": self.sample_spacing_m > 0,
            "corner_radius_m": self.corner_radius_m >= 0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (math.isfinite(value) and ok):
                raise InputError(f"trajectory option {name}={value!r} is out of range")


@dataclass(frozen=True)
class Trajectory:
    """The flown path.

    path_enu: (k, 3) metres: the start on the ground, the top of the vertical take-off,
      the waypoints, and last the endpoint (the hold position). Straight lines between.
    method: "spline", "spline-tightened", "spline-interpolating", "hybrid" or "polyline".
    max_deviation_m: largest distance of the path from the smoothed 3-D curve (0 for
      "polyline").
    corner_radius_m: (k,) the acceptance radius each waypoint's corner was checked with:
      ``options.corner_radius_m``, or 0 where the vehicle must stop on the waypoint
      (its rounded corner would enter the clearance); NaN for the ground start, the
      take-off top and the endpoint, which are not rounded.
    """

    path_enu: np.ndarray
    takeoff_alt_m: float
    method: str
    max_deviation_m: float
    corner_radius_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.corner_radius_m is None:
            radii = np.full(len(self.path_enu), np.nan)
            object.__setattr__(self, "corner_radius_m", radii)

    @property
    def endpoint_enu(self) -> np.ndarray:
        return self.path_enu[-1]


def _dedupe(points: np.ndarray) -> np.ndarray:
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9
    return points[keep]


def _arc(points_xy: np.ndarray) -> np.ndarray:
    """Cumulative horizontal arc length ``(n,)`` of a polyline ``(n, 2+)``."""
    steps = np.hypot(*np.diff(points_xy[:, :2], axis=0).T) if len(points_xy) > 1 else np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    length2 = float(d @ d)
    if length2 <= 0:
        return np.linalg.norm(points - a, axis=1)
    t = np.clip((points - a) @ d / length2, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * d), axis=1)


def simplify(points: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Douglas–Peucker: indices ``(m,)`` of the points kept, ends included.

    Every input point lies within ``tolerance_m`` of the polyline of the kept ones.

    >>> simplify(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.]]), 0.1).tolist()
    [0, 2]
    """
    pts = np.asarray(points, dtype=float)
    n = len(pts)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        dist = _point_segment_distance(pts[i + 1 : j], pts[i], pts[j])
        k = int(np.argmax(dist))
        if dist[k] > tolerance_m:
            mid = i + 1 + k
            keep[mid] = True
            stack.extend([(i, mid), (mid, j)])
    return np.nonzero(keep)[0]


def max_deviation_m(path: np.ndarray, curve: np.ndarray) -> float:
    """Largest distance from the points of ``curve`` (n, 3) to the polyline ``path`` (k, 3)."""
    path = np.asarray(path, dtype=float)
    curve = np.asarray(curve, dtype=float)
    if len(path) == 1:
        return float(np.max(np.linalg.norm(curve - path[0], axis=1)))
    best = np.full(len(curve), np.inf)
    for a, b in zip(path[:-1], path[1:]):
        best = np.minimum(best, _point_segment_distance(curve, a, b))
    return float(best.max())


def altitude_ramp(arc_m: np.ndarray, z_takeoff_m: float, z_end_m: float, climb_limit_deg: float) -> np.ndarray:
    """Altitude ``(n,)`` along horizontal arc ``(n,)``: steepest allowed change, then level."""
    if climb_limit_deg >= 90:
        return np.full(len(arc_m), z_end_m, dtype=float)
    slope = math.tan(math.radians(climb_limit_deg))
    arc_m = np.asarray(arc_m, dtype=float)
    change = np.clip(z_end_m - z_takeoff_m, -arc_m * slope, arc_m * slope)
    # Exactly z_end_m once the ramp is done (z0 + (z1 - z0) is not always z1 in floating point).
    return np.where(arc_m * slope >= abs(z_end_m - z_takeoff_m), float(z_end_m), z_takeoff_m + change)


def _insert_knee(path: np.ndarray, end_z: float, climb_limit_deg: float, tolerance_m: float) -> np.ndarray:
    """``path`` (k, 3) with a waypoint where its ramp ends, so the rest is exactly level.

    ``path[0]`` is the ground start, ``path[1]`` the take-off top; the altitudes from
    there follow :func:`altitude_ramp` along the horizontal chords. The leg on which the
    ramp ends climbs to the next waypoint more gently than the limit; splitting it at the
    knee gives a leg at the limit and a level leg at ``end_z`` (a leg with a step of a few
    centimetres makes PX4 main hunt in altitude). The ground track is unchanged.
    """
    if len(path) < 3 or climb_limit_deg >= 90:
        return path
    top = float(path[1, 2])
    delta = end_z - top
    if delta == 0:
        return path
    slope = math.tan(math.radians(climb_limit_deg))
    arc = _arc(path[1:])
    knee_m = abs(delta) / slope
    level = np.nonzero(path[1:, 2] == end_z)[0]
    if not len(level):
        return path
    j = int(level[0])  # first level point, index into path[1:]
    if j == 0 or not arc[j - 1] < knee_m <= arc[j] + 1e-9:
        return path
    if knee_m < arc[j] - 1e-6:
        t = (knee_m - arc[j - 1]) / (arc[j] - arc[j - 1])
        a, b = path[j], path[j + 1]
        knee = np.array([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), end_z])
        out = np.vstack([path[: j + 1], knee[None, :], path[j + 1 :]])
    else:
        out, knee = path, path[j + 1]  # a waypoint is already at the knee
    # The waypoint just before the knee is often the simplifier's stand-in for it: drop it
    # when the leg straight to the knee keeps the climb limit and stays within the tolerance.
    # The knee slides forward along the level leg until the straight climb to it keeps
    # the limit exactly.
    if j >= 2:
        a, before = path[j], path[j - 1]
        k = j + 1  # index of the knee in ``out``
        nxt = out[k + 1] if k + 1 < len(out) else None
        need_m = abs(knee[2] - before[2]) / slope
        d = knee[:2] - before[:2]
        shift_m = 0.0
        if nxt is not None and math.hypot(*d) < need_m:
            u = (nxt[:2] - knee[:2]) / max(math.hypot(*(nxt[:2] - knee[:2])), 1e-12)
            # |d + u s| = need_m, s >= 0
            bq = float(d @ u)
            shift_m = -bq + math.sqrt(max(bq * bq - (float(d @ d) - need_m**2), 0.0))
            if shift_m > math.hypot(*(nxt[:2] - knee[:2])):
                return out
            knee = np.array([knee[0] + u[0] * shift_m, knee[1] + u[1] * shift_m, end_z])
        if shift_m <= tolerance_m and _point_segment_distance(a[None, :], before, knee)[0] <= tolerance_m:
            out = out.copy()
            out[k] = knee
            out = np.delete(out, j, axis=0)
    return out


def _snap_levels(path: np.ndarray, end_z: float, tolerance_m: float = 0.1) -> np.ndarray:
    """Waypoints within ``tolerance_m`` below ``end_z`` raised to it (raising keeps a path clear)."""
    out = path.copy()
    near = (out[:, 2] < end_z) & (out[:, 2] > end_z - tolerance_m)
    near[0] = False
    out[near, 2] = end_z
    return out


def corner_regions(path_enu: np.ndarray, radius_m) -> list[tuple[int, np.ndarray]]:
    """Where an autopilot may fly at each rounded corner: ``[(index, triangle (3, 3)), ...]``.

    The vehicle switches to the next waypoint ``radius_m`` before a waypoint and turns
    towards the next leg; its path through the corner stays inside the triangle of the
    point ``radius_m`` before the waypoint (on the incoming leg), the waypoint, and the
    point ``radius_m`` after it (on the outgoing leg), shortened to the legs' lengths.
    ``radius_m`` is a number or ``(k,)`` per point; corners are the points 2 .. k-2 (not
    the ground start, the vertical take-off's top or the endpoint, where the vehicle
    stops) with a positive finite radius.

    >>> tri = corner_regions(np.array([[0, 0, 0], [0, 0, 10], [10, 0, 10], [10, 10, 10.]]), 2.0)
    >>> [(i, t.tolist()) for i, t in tri]
    [(2, [[8.0, 0.0, 10.0], [10.0, 0.0, 10.0], [10.0, 2.0, 10.0]])]
    """
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    radii = np.broadcast_to(np.asarray(radius_m, dtype=float), (len(path),))
    out = []
    for i in range(2, len(path) - 1):
        r = float(radii[i])
        if not (math.isfinite(r) and r > 0):
            continue
        a, w, b = path[i - 1], path[i], path[i + 1]
        la, lb = float(np.linalg.norm(a - w)), float(np.linalg.norm(b - w))
        if la <= 0 or lb <= 0:
            continue
        p_in = w + (a - w) * min(1.0, r / la)
        p_out = w + (b - w) * min(1.0, r / lb)
        out.append((i, np.array([p_in, w, p_out])))
    return out


def corner_segments(triangle: np.ndarray, spacing_m: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Segments ``(starts (n, 3), ends (n, 3))`` that sweep a corner triangle.

    A fan from the waypoint (``triangle[1]``) to points on the cut chord at most
    ``spacing_m`` apart, plus the chord itself: together they cover the triangle up to
    gaps narrower than ``spacing_m`` next to the chord.
    """
    p_in, w, p_out = np.asarray(triangle, dtype=float)
    n = max(int(math.ceil(float(np.linalg.norm(p_out - p_in)) / spacing_m)), 1)
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    chord = p_in + t * (p_out - p_in)
    starts = np.vstack([np.repeat(w[None, :], len(chord), axis=0), p_in[None, :]])
    ends = np.vstack([chord, p_out[None, :]])
    return starts, ends


def corner_radii(world: World, path_enu: np.ndarray, radius_m: float) -> np.ndarray:
    """(k,) radius per point of ``path_enu`` (k, 3): ``radius_m`` where the corner rounded
    within it is clear (:func:`corner_regions`), 0 where it is not (the vehicle must stop
    on that waypoint), NaN for the start, the take-off top and the endpoint."""
    path = np.asarray(path_enu, dtype=float).reshape(-1, 3)
    radii = np.full(len(path), np.nan)
    radii[2:-1] = radius_m
    if radius_m <= 0:
        return radii
    for i, triangle in corner_regions(path, radii):
        starts, ends = corner_segments(triangle)
        if np.any(world.segments_blocked(starts, ends)) or not np.all(world.points_in_area(ends)):
            radii[i] = 0.0
    return radii


def _takeoff_alt(start_z: float, end_z: float, length_m: float, options: TrajectoryOptions) -> float:
    """Top of the vertical take-off: ``takeoff_alt_m`` up, higher if the ramp is too short."""
    if end_z <= start_z:
        return start_z if start_z > 0 else start_z + options.takeoff_alt_m
    if options.climb_limit_deg >= 90:
        return end_z
    top = min(start_z + options.takeoff_alt_m, end_z)
    return max(top, end_z - length_m * math.tan(math.radians(options.climb_limit_deg)))


def _spline_xy(nodes_xy: np.ndarray, smoothing_m: float, spacing_m: float) -> np.ndarray:
    """Dense samples ``(n, 2)`` of a cubic spline through/near the nodes, ends pinned."""
    u = _arc(nodes_xy)
    k = min(3, len(nodes_xy) - 1)
    weights = np.ones(len(nodes_xy))
    weights[[0, -1]] = 1e4
    s = len(nodes_xy) * smoothing_m**2
    with warnings.catch_warnings():
        # FITPACK warns when it cannot meet ``s``; the result is then re-checked like any.
        warnings.simplefilter("ignore")
        tck, _ = splprep([nodes_xy[:, 0], nodes_xy[:, 1]], u=u, w=weights, k=k, s=s)
    n = max(int(math.ceil(u[-1] / spacing_m)) + 1, 2)
    x, y = splev(np.linspace(0.0, u[-1], n), tck)
    samples = np.column_stack([x, y])
    samples[0], samples[-1] = nodes_xy[0], nodes_xy[-1]
    return samples


def _profile(samples_xy: np.ndarray, start: np.ndarray, end_z: float, options: TrajectoryOptions) -> tuple[np.ndarray, float]:
    """3-D curve ``(n, 3)`` along a horizontal track, and the take-off altitude."""
    arc = _arc(samples_xy)
    top = _takeoff_alt(float(start[2]), end_z, float(arc[-1]), options)
    z = altitude_ramp(arc, top, end_z, options.climb_limit_deg)
    return np.column_stack([samples_xy, z]), top


def _reramp(waypoints: np.ndarray, ground_z: float, end_z: float, options: TrajectoryOptions) -> np.ndarray:
    """The ramp again, along the waypoints' own chords ``(m, 3)``.

    A chord is shorter than the arc it cuts, so a ramp laid along the arc would make
    chords climb a little steeper than the limit; laid along the chords it cannot.
    """
    arc = _arc(waypoints)
    top = _takeoff_alt(ground_z, end_z, float(arc[-1]), options)
    out = waypoints.copy()
    out[:, 2] = altitude_ramp(arc, top, end_z, options.climb_limit_deg)
    return out


def _pick(curve: np.ndarray, select, reramp, options: TrajectoryOptions):
    """Waypoints ``select(curve, tol)`` re-ramped by ``reramp(waypoints)``, tightening until
    within the tolerance: (kept indices, waypoints (m, 3), deviation m)."""
    tolerance = options.tolerance_m
    for _ in range(12):
        kept = select(curve, tolerance)
        waypoints = reramp(curve[kept])
        deviation = max_deviation_m(waypoints, curve)
        if deviation <= options.tolerance_m:
            break
        tolerance *= 0.7
    return kept, waypoints, deviation


def _assemble(start: np.ndarray, curve: np.ndarray, end_z: float, options: TrajectoryOptions) -> tuple[np.ndarray, float, float]:
    """Ground start + waypoints of the curve (its first point is the take-off top)."""
    _, waypoints, deviation = _pick(curve, simplify, lambda w: _reramp(w, float(start[2]), end_z, options), options)
    path = _dedupe(np.vstack([start[None, :], waypoints]))
    return path, float(waypoints[0, 2]), deviation


def _clear(world: World, path: np.ndarray) -> bool:
    return not world.path_blocked(path) and bool(np.all(world.points_in_area(path)))


def _segment_clear(world: World, path: np.ndarray) -> np.ndarray:
    """(k-1,) whether each segment of ``path`` is clear and inside the area."""
    ok = ~world.segments_blocked(path[:-1], path[1:])
    inside = world.points_in_area(path)
    return ok & inside[:-1] & inside[1:]


def _hybrid(nodes: np.ndarray, start_ground: np.ndarray, end_z: float, options: TrajectoryOptions, world: World):
    """Interpolating spline between nodes, the planner's straight leg where that is blocked."""
    nodes_xy = nodes[:, :2]
    dense = _spline_xy(nodes_xy, 0.0, options.sample_spacing_m)
    arc_nodes = _arc(nodes_xy)
    dense_u = np.linspace(0.0, arc_nodes[-1], len(dense))
    n_legs = len(nodes) - 1
    straight = np.zeros(n_legs, dtype=bool)
    while True:
        pieces, owners = [nodes_xy[:1]], [np.zeros(1, dtype=int)]
        for i in range(n_legs):
            inner = dense[(dense_u > arc_nodes[i]) & (dense_u < arc_nodes[i + 1])] if not straight[i] else np.zeros((0, 2))
            piece = np.vstack([inner, nodes_xy[i + 1 : i + 2]])
            pieces.append(piece)
            owners.append(np.full(len(piece), i))
        track, owner = np.vstack(pieces), np.concatenate(owners)
        curve, _ = _profile(track, start_ground, end_z, options)
        # Simplify each leg on its own, so that a kept straight leg stays exactly straight.
        ends = [0] + [int(np.nonzero(owner == i)[0].max()) for i in range(n_legs)]

        def per_leg(points, tolerance):
            return sorted({a + int(k) for a, b in zip(ends[:-1], ends[1:]) for k in simplify(points[a : b + 1], tolerance)})

        kept, waypoints, deviation = _pick(curve, per_leg, lambda w: _reramp(w, float(start_ground[2]), end_z, options),
                                           options)
        path = np.vstack([start_ground[None, :], waypoints])
        ok = _segment_clear(world, path)
        if np.all(ok):
            return path, float(waypoints[0, 2]), deviation
        # Segment j (path[j] -> path[j + 1], j >= 1) lies on the leg of its end point.
        blamed = {int(owner[kept[j]]) for j in np.nonzero(~ok)[0] if j >= 1}
        newly = [i for i in blamed if not straight[i]]
        if not ok[0] or not newly:
            return None
        straight[newly] = True


def build_trajectory(planner_path_enu: np.ndarray, world: World, options: TrajectoryOptions = TrajectoryOptions()) -> Trajectory:
    """The flown path for a planner's polyline ``(k, 3)``; see the module docstring.

    The path starts on the ground below the planner's start and ends exactly at the
    planner's endpoint. Raises InfeasibleError if no variant is clear (the planner's
    path itself was not).
    """
    nodes = _dedupe(np.asarray(planner_path_enu, dtype=float).reshape(-1, 3))
    if not np.all(np.isfinite(nodes)):
        raise InputError("the planned path has non-finite coordinates")
    start = nodes[0]
    ground = np.array([start[0], start[1], 0.0])
    end_z = float(nodes[-1, 2])
    if len(nodes) == 1 or np.allclose(nodes[:, :2], nodes[0, :2]):
        top = max(float(nodes[-1, 2]), float(start[2]))
        path = _dedupe(np.vstack([ground, [start[0], start[1], top], nodes[-1]]))
        if not _clear(world, path):
            raise InfeasibleError("the vertical take-off at the start is blocked: move the start")
        return Trajectory(path, top, "polyline", 0.0, corner_radii(world, path, options.corner_radius_m))

    # The spline needs strictly increasing arc length: merge nodes on one vertical.
    track_nodes = nodes[np.concatenate([[True], np.hypot(*np.diff(nodes[:, :2], axis=0).T) > 1e-6])]
    track_nodes[-1] = nodes[-1]
    candidates = []
    if len(track_nodes) > 2 and options.smoothing_m > 0:
        candidates += [("spline", options.smoothing_m), ("spline-tightened", options.smoothing_m / 4)]
    candidates.append(("spline-interpolating", 0.0))
    def result(path: np.ndarray, top: float, method: str, deviation: float) -> Trajectory:
        knee = _insert_knee(path, end_z, options.climb_limit_deg, options.tolerance_m)
        if knee is not path and _clear(world, knee):
            path = knee
        return Trajectory(path, top, method, deviation, corner_radii(world, path, options.corner_radius_m))

    for method, smoothing in candidates:
        track = _spline_xy(track_nodes[:, :2], smoothing, options.sample_spacing_m)
        curve, _ = _profile(track, ground, end_z, options)
        path, top, deviation = _assemble(ground, curve, end_z, options)
        if _clear(world, path):
            return result(path, top, method if len(track_nodes) > 2 else "polyline", deviation)
    if len(track_nodes) > 2:
        hybrid = _hybrid(track_nodes, ground, end_z, options, world)
        if hybrid is not None:
            path, top, deviation = hybrid
            return result(path, top, "hybrid", deviation)
    # Last resort: the planner's own polyline, after a vertical take-off no higher than
    # its second node (so the path is never below the planner's, hence clear).
    top = float(start[2]) if start[2] > 0 else min(options.takeoff_alt_m, float(nodes[1, 2]))
    top = max(top, float(start[2]))
    first = [ground, [start[0], start[1], top]]
    path = _dedupe(np.vstack([np.array(first), nodes[1:] if top > start[2] else nodes]))
    if not _clear(world, path):
        hits = world.blocking_obstacles(path)
        raise InfeasibleError(f"the planned path runs into obstacle(s) {hits}: no safe trajectory")
    snapped = _snap_levels(path, end_z)
    if _clear(world, snapped):
        path = snapped
    return Trajectory(path, top, "polyline", 0.0, corner_radii(world, path, options.corner_radius_m))


def _leg_waypoints(curve: np.ndarray, options: TrajectoryOptions) -> tuple[np.ndarray, float]:
    """Douglas-Peucker waypoints of a leg's curve ``(n, 3)``, re-ramped along their chords from
    the first point's altitude, tightened until within the tolerance: ((m, 3), deviation m)."""
    z0, z1 = float(curve[0, 2]), float(curve[-1, 2])

    def reramp(waypoints: np.ndarray) -> np.ndarray:
        out = waypoints.copy()
        out[:, 2] = altitude_ramp(_arc(waypoints), z0, z1, options.climb_limit_deg)
        return out

    _, waypoints, deviation = _pick(curve, simplify, reramp, options)
    return waypoints, deviation


def smooth_leg(planner_path_enu: np.ndarray, world: World, options: TrajectoryOptions = TrajectoryOptions()) -> Trajectory:
    """A planner's polyline ``(k, 3)`` between two points in the air, smoothed like
    :func:`build_trajectory` (same spline, tolerance and re-check) but without the ground
    start and the take-off: the result's ``path_enu`` (m, 3) runs from the polyline's first
    point to its last, the altitude ramping from the first's to the last's at the climb
    limit along the chords, then level (exactly the last point's altitude). A candidate
    that cannot reach the last altitude within the limit, or whose waypoint polyline is not
    clear and inside the area, is dropped; the last resort is the planner's polyline itself
    (``method`` "polyline"). ``corner_radius_m``: NaN at both ends (the vehicle stops
    there), else :func:`corner_radii`'s rule.

    >>> leg = smooth_leg(np.array([[0, 0, 30], [50, 0, 30], [50, 50, 30.]]), World(()))
    >>> leg.method, leg.path_enu[0].tolist(), leg.path_enu[-1].tolist(), len(leg.path_enu) > 3
    ('spline', [0.0, 0.0, 30.0], [50.0, 50.0, 30.0], True)
    """
    nodes = _dedupe(np.asarray(planner_path_enu, dtype=float).reshape(-1, 3))
    if not np.all(np.isfinite(nodes)):
        raise InputError("the planned leg has non-finite coordinates")

    def finish(path: np.ndarray, method: str, deviation: float) -> Trajectory:
        # corner_radii leaves its first two points unrounded (ground and take-off): give it one in front.
        radii = corner_radii(world, np.vstack([path[:1], path]), options.corner_radius_m)[1:]
        radii[0] = np.nan
        return Trajectory(path, float(path[0, 2]), method, deviation, radii)

    track_nodes = nodes[np.concatenate([[True], np.hypot(*np.diff(nodes[:, :2], axis=0).T) > 1e-6])]
    track_nodes[-1] = nodes[-1]
    if len(track_nodes) <= 2:
        return finish(nodes, "polyline", 0.0)
    z0, z1 = float(nodes[0, 2]), float(nodes[-1, 2])
    slope = math.inf if options.climb_limit_deg >= 90 else math.tan(math.radians(options.climb_limit_deg))
    candidates = [("spline", options.smoothing_m), ("spline-tightened", options.smoothing_m / 4)] if options.smoothing_m > 0 else []
    candidates.append(("spline-interpolating", 0.0))
    for method, smoothing in candidates:
        track = _spline_xy(track_nodes[:, :2], smoothing, options.sample_spacing_m)
        arc = _arc(track)
        if arc[-1] * slope < abs(z1 - z0) - 1e-9:
            continue  # this track is too short to change altitude within the limit
        curve = np.column_stack([track, altitude_ramp(arc, z0, z1, options.climb_limit_deg)])
        waypoints, deviation = _leg_waypoints(curve, options)
        path = _dedupe(waypoints)
        if abs(float(path[-1, 2]) - z1) > 1e-9:
            continue  # the chords are too short to change altitude within the limit
        path[0], path[-1] = nodes[0], nodes[-1]
        if _clear(world, path):
            return finish(path, method, deviation)
    return finish(nodes, "polyline", 0.0)
