"""Terrain: a DEM (GeoTIFF or SRTM ``.hgt``) read with rasterio, sampled at local ENU points.

Two values (docs/model.md §6a):

- :class:`Dem`: the elevation raster (metres above mean sea level) in the CRS the file
  declares; :meth:`Dem.ground_amsl_m` samples it bilinearly between pixel centres at
  local ENU points of an origin, vectorised. A point outside the raster, a pixel with
  no data under it, or a file without a CRS is a one-line
  :class:`~pso_mission.errors.InputError` (the first says how far off the point is).
- :class:`TerrainGrid`: what the planner and every later stage use, in the local frame
  of the plan: a grid of square cells over the planning area holding, per cell, the
  highest ground under it relative to the origin (``top_m``, conservative: the highest
  DEM post of every DEM pixel that touches the cell, and a bilinear surface never rises
  above its four posts) and the ground at the cell corners (``ground_m``, bilinear,
  for reports, flight logs and plots). It travels with the plan in the contract, so
  nothing downstream needs the DEM file.

The world (:mod:`pso_mission.model.world`) turns the cells into obstacles: a cell whose top
plus the vertical clearance rises above ``floor_m`` is a box the UAV keeps the
clearance from (sideways and above); below ``floor_m`` (the lowest altitude any planner
flies: the take-off top or the serving altitude) a single floor stands for all the
lower cells. The vertical take-off column at ``takeoff_xy_m`` starts on the ground and
is exempt; its top is checked like every point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import FileFormatError, InputError
from .geodesy import GeoPoint, enu_to_geodetic, geodetic_to_enu

__all__ = ["Dem", "TerrainGrid", "load_dem", "terrain_grid", "MAX_CELLS"]

#: The planner's grid is coarsened (conservatively) beyond this many cells.
MAX_CELLS = 160_000
#: Cells are never finer than this (metres): finer DEMs are summarised by their maxima.
MIN_CELL_M = 5.0


@dataclass(frozen=True, eq=False)
class Dem:
    """An elevation raster.

    elevation_m: (rows, cols) metres AMSL, NaN where the file has no data.
    transform: the rasterio Affine from (col, row) pixel-edge coordinates to CRS x, y.
    crs: the rasterio CRS the file declares. source: the file name(s), for messages.
    """

    elevation_m: np.ndarray
    transform: Any
    crs: Any
    source: str

    @property
    def pixel_m(self) -> float:
        """The larger pixel side, in metres (at the raster's centre for a geographic CRS)."""
        a, e = abs(self.transform.a), abs(self.transform.e)
        if self.crs.is_geographic:
            rows, _ = self.elevation_m.shape
            lat = math.radians(self.transform.f + self.transform.e * rows / 2)
            return max(a * 111_320.0 * max(math.cos(lat), 1e-6), e * 111_320.0)
        factor = self.crs.linear_units_factor[1] if self.crs.linear_units_factor else 1.0
        return max(a, e) * factor

    def _to_crs(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.crs.is_geographic and self.crs.to_epsg() == 4326:
            return np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float)
        from rasterio.crs import CRS
        from rasterio.warp import transform

        xs, ys = transform(CRS.from_epsg(4326), self.crs, np.asarray(lon_deg).tolist(), np.asarray(lat_deg).tolist())
        return np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)

    def _from_crs(self, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """CRS x, y to (lat_deg, lon_deg)."""
        if self.crs.is_geographic and self.crs.to_epsg() == 4326:
            return np.asarray(ys, dtype=float), np.asarray(xs, dtype=float)
        from rasterio.crs import CRS
        from rasterio.warp import transform

        lons, lats = transform(self.crs, CRS.from_epsg(4326), np.asarray(xs).ravel().tolist(), np.asarray(ys).ravel().tolist())
        return np.asarray(lats, dtype=float).reshape(np.shape(xs)), np.asarray(lons, dtype=float).reshape(np.shape(xs))

    def _pixel(self, points_enu: np.ndarray, origin: GeoPoint) -> tuple[np.ndarray, np.ndarray]:
        """Fractional (col, row) pixel-edge coordinates of local points ``(n, 2|3)``."""
        pts = np.asarray(points_enu, dtype=float).reshape(-1, np.shape(points_enu)[-1])
        enu = np.column_stack([pts[:, 0], pts[:, 1], np.zeros(len(pts))])
        geo = enu_to_geodetic(enu, origin)
        xs, ys = self._to_crs(geo[:, 0], geo[:, 1])
        cols, rows = _affine(~self.transform, xs, ys)
        return np.asarray(cols, dtype=float), np.asarray(rows, dtype=float)

    def ground_amsl_m(self, points_enu: np.ndarray, origin: GeoPoint, what: str = "a point") -> np.ndarray:
        """Ground elevation AMSL under local points ``(n, 2|3)`` of ``origin``, ``(n,)`` metres.

        Bilinear between pixel centres (flat in the outer half pixel). Raises
        InputError when a point lies outside the raster (how far, in metres) or on no data.
        """
        cols, rows = self._pixel(points_enu, origin)
        n_rows, n_cols = self.elevation_m.shape
        outside = (cols < 0) | (cols > n_cols) | (rows < 0) | (rows > n_rows)
        if np.any(outside):
            off_px = np.hypot(np.maximum(np.maximum(-cols, cols - n_cols), 0), np.maximum(np.maximum(-rows, rows - n_rows), 0))
            k = int(np.argmax(off_px))
            geo = enu_to_geodetic(np.array([[*np.asarray(points_enu, dtype=float).reshape(len(cols), -1)[k, :2], 0.0]]), origin)[0]
            raise InputError(
                f"the DEM {self.source} does not cover {what} at {geo[0]:.6f},{geo[1]:.6f}: it lies "
                f"{off_px[k] * self.pixel_m:.0f} m outside the DEM's edge (use a DEM or more tiles that cover it)",
                field="terrain",
            )
        values = _bilinear(self.elevation_m, cols - 0.5, rows - 0.5)
        bad = ~np.isfinite(values)
        if np.any(bad):
            k = int(np.nonzero(bad)[0][0])
            geo = enu_to_geodetic(np.array([[*np.asarray(points_enu, dtype=float).reshape(len(cols), -1)[k, :2], 0.0]]), origin)[0]
            raise InputError(
                f"the DEM {self.source} has no data under {what} at {geo[0]:.6f},{geo[1]:.6f} "
                f"({int(bad.sum())} of {len(bad)} points): use a DEM without holes there",
                field="terrain",
            )
        return values


def _bilinear(grid: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear values of ``grid (rows, cols)`` at fractional centre coordinates (col x, row y), clamped."""
    n_rows, n_cols = grid.shape
    x = np.clip(x, 0.0, n_cols - 1)
    y = np.clip(y, 0.0, n_rows - 1)
    c0 = np.minimum(np.floor(x).astype(np.int64), max(n_cols - 2, 0))
    r0 = np.minimum(np.floor(y).astype(np.int64), max(n_rows - 2, 0))
    c1 = np.minimum(c0 + 1, n_cols - 1)
    r1 = np.minimum(r0 + 1, n_rows - 1)
    fx, fy = x - c0, y - r0
    with np.errstate(invalid="ignore"):
        top = grid[r0, c0] * (1 - fx) + grid[r0, c1] * fx
        bottom = grid[r1, c0] * (1 - fx) + grid[r1, c1] * fx
        values = top * (1 - fy) + bottom * fy
    # A weight of exactly 0 on a NaN neighbour must not poison the value.
    exact = (fx == 0) & (fy == 0)
    return np.where(exact, grid[r0, c0], values)


def load_dem(paths: str | Path | Sequence[str | Path]) -> Dem:
    """Read a DEM: one GeoTIFF, or one or more SRTM ``.hgt`` tiles (merged); heights AMSL.

    Raises InputError for a missing or unreadable file, a file without a CRS, or tiles
    of different CRSs.
    """
    import rasterio
    from rasterio.errors import RasterioIOError

    items = [paths] if isinstance(paths, (str, Path)) else list(paths)
    if not items:
        raise InputError("terrain: give at least one DEM file", field="terrain")
    names = ", ".join(Path(p).name for p in items)
    datasets = []
    try:
        for path in items:
            if not Path(path).is_file():
                raise InputError(f"the DEM {path} does not exist: give a GeoTIFF or an SRTM .hgt file", field="terrain")
            try:
                datasets.append(rasterio.open(path))
            except RasterioIOError as exc:
                raise InputError(
                    f"the DEM {path} cannot be read as a raster ({str(exc).splitlines()[0][:120]}): "
                    "give a GeoTIFF or an SRTM .hgt file", field="terrain"
                ) from None
        for ds in datasets:
            if ds.crs is None:
                raise InputError(
                    f"the DEM {ds.name} declares no coordinate reference system: give a GeoTIFF with its CRS "
                    "(e.g. gdal_edit.py -a_srs EPSG:4326)", field="terrain"
                )
            if ds.crs != datasets[0].crs:
                raise InputError(f"the DEM tiles {names} are in different CRSs: reproject them to one", field="terrain")
        if len(datasets) == 1:
            ds = datasets[0]
            data = ds.read(1, masked=True)
            transform = ds.transform
        else:
            from rasterio.merge import merge

            merged, transform = merge(datasets, masked=True)
            data = merged[0]
        elevation = np.ma.filled(np.ma.asarray(data).astype(float), np.nan)
        # SRTM voids are -32768 even where no nodata value is declared.
        elevation[elevation <= -32767] = np.nan
        return Dem(elevation, transform, datasets[0].crs, names)
    finally:
        for ds in datasets:
            ds.close()


@dataclass(frozen=True, eq=False)
class TerrainGrid:
    """The ground of a plan's area in its local frame (heights relative to the origin).

    corner_m: (x, y) of the grid's south-west corner; cell_m: side of a square cell.
    top_m: (nx, ny) highest ground in each cell (x index first), metres relative to the
      origin's altitude.
    ground_m: (nx + 1, ny + 1) ground at the cell corners, bilinear in between.
    floor_m: below this altitude a single floor stands for every cell (see the module
      docstring); takeoff_xy_m: where the vertical take-off column stands.
    origin_ground_amsl_m: the ground at the origin, AMSL (the origin's altitude).
    source, crs: the DEM file(s) and its CRS, for the record.
    """

    corner_m: tuple[float, float]
    cell_m: float
    top_m: np.ndarray
    ground_m: np.ndarray
    floor_m: float
    takeoff_xy_m: tuple[float, float]
    origin_ground_amsl_m: float
    source: str = ""
    crs: str = ""
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __eq__(self, other: object) -> bool:
        """Equal when their dicts are (what a plan file would say)."""
        return type(other) is type(self) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        top = np.asarray(self.top_m, dtype=float)
        ground = np.asarray(self.ground_m, dtype=float)
        if top.ndim != 2 or ground.shape != (top.shape[0] + 1, top.shape[1] + 1):
            raise InputError("terrain.top_m must be (nx, ny) and terrain.ground_m (nx + 1, ny + 1)", field="terrain")
        if not (np.all(np.isfinite(top)) and np.all(np.isfinite(ground))):
            raise InputError("terrain heights must be finite numbers", field="terrain")
        if not (math.isfinite(self.cell_m) and self.cell_m > 0 and math.isfinite(self.floor_m)):
            raise InputError("terrain.cell_m must be positive and terrain.floor_m finite", field="terrain")
        object.__setattr__(self, "top_m", top)
        object.__setattr__(self, "ground_m", ground)

    @property
    def bounds_m(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((xmin, xmax), (ymin, ymax)) covered by the grid."""
        x0, y0 = self.corner_m
        nx, ny = self.top_m.shape
        return ((x0, x0 + nx * self.cell_m), (y0, y0 + ny * self.cell_m))

    def ground_at(self, points_enu: np.ndarray) -> np.ndarray:
        """Ground under local points ``(n, 2|3)``, relative to the origin, ``(n,)`` (clamped at the edge)."""
        pts = np.asarray(points_enu, dtype=float)
        pts = pts.reshape(-1, pts.shape[-1]) if pts.ndim else pts.reshape(1, -1)
        u = (pts[:, 0] - self.corner_m[0]) / self.cell_m
        v = (pts[:, 1] - self.corner_m[1]) / self.cell_m
        return _bilinear(self.ground_m.T, u, v)

    def top_under(self, points_enu: np.ndarray) -> np.ndarray:
        """Highest ground of the cell under each local point ``(n, 2|3)``, ``(n,)`` (clamped)."""
        pts = np.asarray(points_enu, dtype=float).reshape(-1, np.shape(points_enu)[-1])
        nx, ny = self.top_m.shape
        i = np.clip(np.floor((pts[:, 0] - self.corner_m[0]) / self.cell_m).astype(np.int64), 0, nx - 1)
        j = np.clip(np.floor((pts[:, 1] - self.corner_m[1]) / self.cell_m).astype(np.int64), 0, ny - 1)
        return self.top_m[i, j]

    def with_floor(self, floor_m: float, takeoff_xy_m: tuple[float, float] | None = None) -> "TerrainGrid":
        return TerrainGrid(
            self.corner_m, self.cell_m, self.top_m, self.ground_m, float(floor_m),
            self.takeoff_xy_m if takeoff_xy_m is None else tuple(map(float, takeoff_xy_m)),
            self.origin_ground_amsl_m, self.source, self.crs,
        )

    def blocking_top_m(self, horizontal_m: float, vertical_m: float) -> np.ndarray:
        """(nx, ny) the top a flight must stay above per cell: the highest ground within
        ``horizontal_m`` of the cell (a (2k+1)^2 neighbourhood of cells, k = ceil(horizontal
        / cell), edge cells repeated) plus ``vertical_m``. Conservative: a point within the
        clearance of a cell's ground lies in a cell whose neighbourhood holds that cell.
        Computed once per clearance (a max filter) and cached."""
        key = ("blocking", float(horizontal_m), float(vertical_m))
        if key not in self._cache:
            from scipy.ndimage import maximum_filter

            k = int(math.ceil(horizontal_m / self.cell_m - 1e-9)) if horizontal_m > 0 else 0
            top = maximum_filter(self.top_m, size=2 * k + 1, mode="nearest") if k > 0 else self.top_m
            self._cache[key] = top + float(vertical_m)
        return self._cache[key]

    def crossings(self, a_xy: np.ndarray, b_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The cells each segment ``a_xy -> b_xy`` ``(n, 2)`` passes over, exactly.

        Each crossing of a grid line x = x0 + i h or y = y0 + j h splits the segment, so
        a segment meets every cell it passes over and no other (a point, or a segment
        along a grid line, meets the cell its midpoint lies in). Returns
        (segment (m,), t0 (m,), t1 (m,), i (m,), j (m,)): on ``a + t (b - a)``, t in
        [t0, t1] lies over cell (i, j) (clamped to the grid at its edge).
        """
        a = np.asarray(a_xy, dtype=float).reshape(-1, 2)
        d = np.asarray(b_xy, dtype=float).reshape(-1, 2) - a
        h = self.cell_m
        x0, y0 = self.corner_m
        nx, ny = self.top_m.shape
        cuts = [np.zeros((len(a), 1)), np.ones((len(a), 1))]
        for axis, origin in ((0, x0), (1, y0)):
            lo = np.ceil((np.minimum(a[:, axis], a[:, axis] + d[:, axis]) - origin) / h)
            hi = np.floor((np.maximum(a[:, axis], a[:, axis] + d[:, axis]) - origin) / h)
            count = np.maximum(hi - lo + 1, 0).astype(np.int64)
            count[np.abs(d[:, axis]) <= 1e-12] = 0
            width = int(count.max(initial=0))
            if width:
                k = lo[:, None] + np.arange(width)[None, :]
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = (origin + k * h - a[:, axis, None]) / d[:, axis, None]
                cuts.append(np.where(np.arange(width)[None, :] < count[:, None], np.clip(t, 0.0, 1.0), 1.0))
        t = np.sort(np.concatenate(cuts, axis=1), axis=1)
        t0, t1 = t[:, :-1], t[:, 1:]
        keep = t1 > t0
        keep[:, 0] |= ~keep.any(axis=1)  # a point or a vertical segment: its one cell
        seg = np.broadcast_to(np.arange(len(a))[:, None], t0.shape)[keep]
        t0, t1 = t0[keep], t1[keep]
        mid = a[seg] + (0.5 * (t0 + t1))[:, None] * d[seg]
        i = np.clip(np.floor((mid[:, 0] - x0) / h).astype(np.int64), 0, nx - 1)
        j = np.clip(np.floor((mid[:, 1] - y0) / h).astype(np.int64), 0, ny - 1)
        return seg, t0, t1, i, j

    def blocking_boxes(self, tops_m: np.ndarray, above_m: float) -> tuple[np.ndarray, np.ndarray]:
        """The cells whose ``tops_m`` (nx, ny) exceed ``above_m`` as few boxes: runs of cells
        along x merged with identical runs in the next rows. Returns boxes ``(m, 4)``
        (xmin, ymin, xmax, ymax; their union is exactly those cells) and each box's highest
        top ``(m,)``."""
        mask = np.asarray(tops_m) > above_m
        nx, ny = mask.shape
        if not mask.any():
            return np.zeros((0, 4)), np.zeros(0)
        # Runs along x in each row j: starts and ends (inclusive) of True stretches.
        padded = np.zeros((nx + 2, ny), dtype=np.int8)
        padded[1:-1] = mask
        step = np.diff(padded, axis=0)
        start_j, start_i = np.nonzero(step.T == 1)  # row by row, west to east
        _, end_i = np.nonzero(step.T == -1)
        runs: dict[tuple[int, int], list[int]] = {}
        for j, i0, i1 in zip(start_j, start_i, end_i - 1):
            runs.setdefault((int(i0), int(i1)), []).append(int(j))
        boxes, tops = [], []
        x0, y0 = self.corner_m
        h = self.cell_m
        for (i0, i1), rows in runs.items():
            rows = np.array(rows)
            breaks = np.nonzero(np.diff(rows) != 1)[0]
            for lo, hi in zip(np.concatenate([[0], breaks + 1]), np.concatenate([breaks, [len(rows) - 1]])):
                j0, j1 = int(rows[lo]), int(rows[hi])
                boxes.append((x0 + i0 * h, y0 + j0 * h, x0 + (i1 + 1) * h, y0 + (j1 + 1) * h))
                tops.append(float(np.max(tops_m[i0 : i1 + 1, j0 : j1 + 1])))
        return np.array(boxes, dtype=float), np.array(tops, dtype=float)

    def cell_boxes(self, min_top_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Cells whose top exceeds ``min_top_m``: boxes ``(m, 4)`` (xmin, ymin, xmax, ymax) and tops ``(m,)``."""
        i, j = np.nonzero(self.top_m > min_top_m)
        x0, y0 = self.corner_m
        h = self.cell_m
        boxes = np.column_stack([x0 + i * h, y0 + j * h, x0 + (i + 1) * h, y0 + (j + 1) * h]).astype(float)
        return boxes.reshape(-1, 4), self.top_m[i, j]

    # -- the contract's form ---------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "crs": self.crs,
            "origin_ground_amsl_m": float(self.origin_ground_amsl_m),
            "corner_m": [float(v) for v in self.corner_m],
            "cell_m": float(self.cell_m),
            "floor_m": float(self.floor_m),
            "takeoff_xy_m": [float(v) for v in self.takeoff_xy_m],
            # Centimetres: far below any clearance; the file stays small.
            "top_m": np.round(self.top_m, 2).tolist(),
            "ground_m": np.round(self.ground_m, 2).tolist(),
        }

    @staticmethod
    def from_dict(data: Any, where: str = "terrain") -> "TerrainGrid":
        if not isinstance(data, Mapping):
            raise FileFormatError(f"{where} must be an object or null")
        known = {"source", "crs", "origin_ground_amsl_m", "corner_m", "cell_m", "floor_m", "takeoff_xy_m", "top_m", "ground_m"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise FileFormatError(f"{where}.{unknown[0]} is not a terrain field: valid are {', '.join(sorted(known))}")
        try:
            top = np.asarray(data["top_m"], dtype=float)
            ground = np.asarray(data["ground_m"], dtype=float)
            corner = tuple(float(v) for v in data["corner_m"])
            takeoff = tuple(float(v) for v in data["takeoff_xy_m"])
            numbers = [float(data[k]) for k in ("cell_m", "floor_m", "origin_ground_amsl_m")]
        except KeyError as exc:
            raise FileFormatError(f"missing {where}.{exc.args[0]}") from None
        except (TypeError, ValueError):
            raise FileFormatError(f"{where} holds a value that is not a number or a grid of numbers") from None
        if len(corner) != 2 or len(takeoff) != 2:
            raise FileFormatError(f"{where}.corner_m and {where}.takeoff_xy_m must be [x, y]")
        try:
            return TerrainGrid(corner, numbers[0], top, ground, numbers[1], takeoff, numbers[2],
                               str(data.get("source", "")), str(data.get("crs", "")))
        except InputError as exc:
            raise FileFormatError(f"{where}: {exc}") from None


def terrain_grid(
    dem: Dem,
    origin: GeoPoint,
    area_m: tuple[tuple[float, float], tuple[float, float]],
    *,
    cell_m: float | None = None,
    floor_m: float = 0.0,
    takeoff_xy_m: tuple[float, float] = (0.0, 0.0),
) -> TerrainGrid:
    """The :class:`TerrainGrid` of ``dem`` over ``area_m`` (local metres of ``origin``).

    origin.alt_m is taken as the ground at the origin (heights are relative to it).
    cell_m: the cell side (default: the DEM's pixel, at least MIN_CELL_M, coarser when
    the area would need more than MAX_CELLS cells). Raises InputError when the DEM does
    not cover the area (how far off) or has no data in it.
    """
    (x0, x1), (y0, y1) = area_m
    pixel = dem.pixel_m
    h = max(float(cell_m) if cell_m else pixel, pixel, MIN_CELL_M)
    h = max(h, math.sqrt((x1 - x0) * (y1 - y0) / MAX_CELLS))
    nx, ny = max(int(math.ceil((x1 - x0) / h - 1e-9)), 1), max(int(math.ceil((y1 - y0) / h - 1e-9)), 1)
    # The grid covers the area exactly or a little more (its last cells).
    x1, y1 = x0 + nx * h, y0 + ny * h
    # The area's whole boundary must lie on the DEM (how far off it is, if not).
    edge = np.linspace(0.0, 1.0, 64)
    ring = np.concatenate([
        np.column_stack([x0 + (x1 - x0) * edge, np.full(64, y0)]), np.column_stack([x0 + (x1 - x0) * edge, np.full(64, y1)]),
        np.column_stack([np.full(64, x0), y0 + (y1 - y0) * edge]), np.column_stack([np.full(64, x1), y0 + (y1 - y0) * edge]),
    ])
    cols, rows = dem._pixel(ring, origin)
    n_rows, n_cols = dem.elevation_m.shape
    off_px = np.hypot(np.maximum(np.maximum(-cols, cols - n_cols), 0), np.maximum(np.maximum(-rows, rows - n_rows), 0))
    if np.any(off_px > 0):
        k = int(np.argmax(off_px))
        # The side the area sticks out of (pixel columns grow east, rows south, on a north-up DEM).
        east = max(cols[k] - n_cols, 0.0) - max(-cols[k], 0.0)
        north = max(-rows[k], 0.0) - max(rows[k] - n_rows, 0.0)
        side = _compass(east * math.copysign(1.0, dem.transform.a), north * math.copysign(1.0, -dem.transform.e))
        raise InputError(
            f"the DEM {dem.source} does not cover the planning area ({x1 - x0:.0f} x {y1 - y0:.0f} m around home and "
            f"user): it ends {off_px[k] * pixel:.0f} m short on the {side}: use a larger DEM or more tiles",
            field="terrain",
        )
    # Every DEM pixel quad (four neighbouring centres) that touches the area.
    c_lo = max(int(math.floor(cols.min() - 1.5)), 0)
    c_hi = min(int(math.ceil(cols.max() + 0.5)), n_cols - 1)
    r_lo = max(int(math.floor(rows.min() - 1.5)), 0)
    r_hi = min(int(math.ceil(rows.max() + 0.5)), n_rows - 1)
    sub = dem.elevation_m[r_lo : r_hi + 1, c_lo : c_hi + 1]
    cc, rr = np.meshgrid(np.arange(c_lo, c_hi + 1) + 0.5, np.arange(r_lo, r_hi + 1) + 0.5)
    xs, ys = _affine(dem.transform, cc.ravel(), rr.ravel())
    lat, lon = dem._from_crs(np.asarray(xs), np.asarray(ys))
    post_xy = geodetic_to_enu(np.column_stack([lat, lon, np.zeros(len(lat))]), origin)[:, :2].reshape(*sub.shape, 2)
    if sub.shape[0] == 1 or sub.shape[1] == 1:
        sub = np.pad(sub, ((0, sub.shape[0] == 1), (0, sub.shape[1] == 1)), mode="edge")
        post_xy = np.pad(post_xy, ((0, post_xy.shape[0] == 1), (0, post_xy.shape[1] == 1), (0, 0)), mode="edge")
    quad = [sub[:-1, :-1], sub[:-1, 1:], sub[1:, :-1], sub[1:, 1:]]
    quad_xy = [post_xy[:-1, :-1], post_xy[:-1, 1:], post_xy[1:, :-1], post_xy[1:, 1:]]
    with np.errstate(invalid="ignore"):
        quad_max = np.max(np.stack(quad), axis=0).ravel()
    qx = np.stack([q[..., 0] for q in quad_xy])
    qy = np.stack([q[..., 1] for q in quad_xy])
    i_lo = np.floor((qx.min(axis=0).ravel() - x0) / h).astype(np.int64)
    i_hi = np.floor((qx.max(axis=0).ravel() - x0) / h).astype(np.int64)
    j_lo = np.floor((qy.min(axis=0).ravel() - y0) / h).astype(np.int64)
    j_hi = np.floor((qy.max(axis=0).ravel() - y0) / h).astype(np.int64)
    touches = (i_hi >= 0) & (i_lo < nx) & (j_hi >= 0) & (j_lo < ny)
    if np.any(touches & ~np.isfinite(quad_max)):
        k = int(np.nonzero(touches & ~np.isfinite(quad_max))[0][0])
        point = np.array([[qx[:, k // qx.shape[2], k % qx.shape[2]].mean(), qy[:, k // qx.shape[2], k % qx.shape[2]].mean(), 0.0]])
        geo = enu_to_geodetic(point, origin)[0]
        raise InputError(
            f"the DEM {dem.source} has no data in the planning area near {geo[0]:.6f},{geo[1]:.6f}: "
            "use a DEM without holes under the flight", field="terrain"
        )
    top = np.full((nx, ny), -np.inf)
    # A quad spans a few cells per axis at most (cells are about a pixel or larger).
    span = int(max(np.max(i_hi - i_lo, initial=0), np.max(j_hi - j_lo, initial=0)))
    for di in range(span + 1):
        for dj in range(span + 1):
            i = np.clip(np.minimum(i_lo + di, i_hi), 0, nx - 1)
            j = np.clip(np.minimum(j_lo + dj, j_hi), 0, ny - 1)
            np.maximum.at(top, (i[touches], j[touches]), quad_max[touches])
    if not np.all(np.isfinite(top)):
        raise InputError(f"the DEM {dem.source} is too small for the planning area", field="terrain")
    gx = x0 + h * np.arange(nx + 1)
    gy = y0 + h * np.arange(ny + 1)
    corners = np.column_stack([np.repeat(gx, ny + 1), np.tile(gy, nx + 1)])
    corner_ground = dem.ground_amsl_m(corners, origin, "the planning area")
    rel = origin.alt_m
    return TerrainGrid(
        (float(x0), float(y0)), float(h), top - rel, corner_ground.reshape(nx + 1, ny + 1) - rel,
        float(floor_m), (float(takeoff_xy_m[0]), float(takeoff_xy_m[1])), float(rel), dem.source, dem.crs.to_string(),
    )


def _compass(dx: float, dy: float) -> str:
    names = ["east", "north-east", "north", "north-west", "west", "south-west", "south", "south-east"]
    return names[int(round(math.degrees(math.atan2(dy, dx)) / 45.0)) % 8] + " side"


def _affine(aff, x, y):
    """An affine transform applied to arrays ``x``, ``y`` (same shape)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return aff.a * x + aff.b * y + aff.c, aff.d * x + aff.e * y + aff.f
