"""Small DEMs written with rasterio for the terrain tests, and an independent ground sampler.

The sampler does not use :mod:`pso_mission.model.terrain`: it maps a local point to latitude
and longitude with pymap3d, to the raster's CRS with rasterio.warp, to pixel
coordinates with the file's own affine transform, and interpolates the raw array
bilinearly between pixel centres with scipy's RegularGridInterpolator.
"""

from __future__ import annotations

import numpy as np
import pymap3d
import rasterio
from rasterio.crs import CRS
from affine import Affine
from rasterio.warp import transform as warp_transform
from scipy.interpolate import RegularGridInterpolator

from pso_mission.model.geodesy import GeoPoint


def write_dem(path, home: GeoPoint, ground, *, half_size_m=(900.0, 600.0), pixel_m: float = 10.0,
              crs: str = "EPSG:4326", nodata_box=None, declare_crs: bool = True) -> None:
    """A GeoTIFF of ``ground(east_m, north_m) -> metres AMSL`` around ``home`` in ``crs``.

    nodata_box: (xmin, ymin, xmax, ymax) local metres where the file says "no data".
    """
    hx, hy = half_size_m
    corners_lat, corners_lon, _ = pymap3d.enu2geodetic(np.array([-hx, hx, hx, -hx]), np.array([-hy, -hy, hy, hy]),
                                                        0.0, home.lat_deg, home.lon_deg, 0.0)
    if crs == "EPSG:4326":
        step_x = pixel_m / (111_320.0 * np.cos(np.radians(home.lat_deg)))
        step_y = pixel_m / 111_320.0
        xs, ys = np.asarray(corners_lon), np.asarray(corners_lat)
    else:
        step_x = step_y = pixel_m
        xs, ys = (np.asarray(v) for v in warp_transform(CRS.from_epsg(4326), CRS.from_string(crs),
                                                         list(corners_lon), list(corners_lat)))
    west, north = xs.min() - 2 * step_x, ys.max() + 2 * step_y
    cols = int(np.ceil((xs.max() - west) / step_x)) + 2
    rows = int(np.ceil((north - ys.min()) / step_y)) + 2
    transform = Affine(step_x, 0.0, west, 0.0, -step_y, north)  # from_origin warns with affine 3.x
    cc, rr = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    px, py = _affine(transform, cc.ravel(), rr.ravel())
    if crs == "EPSG:4326":
        lon, lat = np.asarray(px), np.asarray(py)
    else:
        lon, lat = (np.asarray(v) for v in warp_transform(CRS.from_string(crs), CRS.from_epsg(4326), list(px), list(py)))
    e, n, _ = pymap3d.geodetic2enu(lat, lon, 0.0, home.lat_deg, home.lon_deg, 0.0)
    z = np.asarray(ground(np.asarray(e), np.asarray(n)), dtype=np.float32).reshape(rows, cols)
    if nodata_box is not None:
        x0, y0, x1, y1 = nodata_box
        hole = ((np.asarray(e) > x0) & (np.asarray(e) < x1) & (np.asarray(n) > y0) & (np.asarray(n) < y1)).reshape(rows, cols)
        z[hole] = -9999.0
    profile = dict(driver="GTiff", width=cols, height=rows, count=1, dtype="float32", transform=transform, nodata=-9999.0)
    if declare_crs:
        profile["crs"] = crs
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(z, 1)


class IndependentGround:
    """Ground AMSL under local ENU points of ``origin``, from the file, without pso_mission.model.terrain."""

    def __init__(self, path, origin: GeoPoint) -> None:
        with rasterio.open(path) as ds:
            self.z = ds.read(1).astype(float)
            self.transform, self.crs = ds.transform, ds.crs
        rows, cols = self.z.shape
        self.interp = RegularGridInterpolator((np.arange(rows) + 0.5, np.arange(cols) + 0.5), self.z,
                                              method="linear", bounds_error=False, fill_value=None)
        self.origin = origin

    def __call__(self, points_enu) -> np.ndarray:
        pts = np.asarray(points_enu, dtype=float).reshape(-1, np.shape(points_enu)[-1])
        lat, lon, _ = pymap3d.enu2geodetic(pts[:, 0], pts[:, 1], 0.0, self.origin.lat_deg, self.origin.lon_deg, 0.0)
        lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
        if self.crs.to_epsg() == 4326:
            x, y = lon, lat
        else:
            x, y = (np.asarray(v) for v in warp_transform(CRS.from_epsg(4326), self.crs, list(lon), list(lat)))
        col, row = _affine(~self.transform, np.asarray(x), np.asarray(y))
        rows, cols = self.z.shape
        row = np.clip(row, 0.5, rows - 0.5)
        col = np.clip(col, 0.5, cols - 0.5)
        return self.interp(np.column_stack([row, col]))


def dense(path_enu, spacing_m: float = 0.5) -> np.ndarray:
    """Points every ``spacing_m`` along a polyline ``(k, 3)``, ends included, ``(n, 3)``."""
    path = np.asarray(path_enu, dtype=float)
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(int(np.ceil(np.linalg.norm(b - a) / spacing_m)), 1)
        out.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.vstack(out)


def clearance_violation_m(path_enu, ground: IndependentGround, horizontal_m: float, vertical_m: float,
                          spacing_m: float = 0.5) -> float:
    """How far the path (after its vertical take-off) comes below ground + vertical clearance
    anywhere within ``horizontal_m`` sideways: 0 when it keeps the clearance."""
    path = np.asarray(path_enu, dtype=float)
    flown = path[1:] if np.allclose(path[0, :2], path[1, :2]) else path
    pts = dense(flown, spacing_m)
    rings = [np.zeros((1, 2))]
    for r in np.linspace(0.0, horizontal_m, 4)[1:]:
        a = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
        rings.append(r * np.column_stack([np.cos(a), np.sin(a)]))
    offsets = np.vstack(rings)
    xy = (pts[:, None, :2] + offsets[None, :, :]).reshape(-1, 2)
    highest = ground(xy).reshape(len(pts), len(offsets)).max(axis=1)
    return float(np.max(np.maximum(highest + vertical_m - ground.origin.alt_m - pts[:, 2], 0.0)))


def _affine(aff, x, y):
    """An affine transform applied to arrays ``x``, ``y`` (same shape)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return aff.a * x + aff.b * y + aff.c, aff.d * x + aff.e * y + aff.f
