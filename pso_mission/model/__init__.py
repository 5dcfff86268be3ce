"""The model the plan is made in and judged by: the frame, the obstacles, the link, the
requirement's serving region and the energy (docs/model.md).

- :mod:`.geodesy`: Local ENU metres <-> WGS84, through pymap3d (a well-tested geodesy
  library).
- :mod:`.world`: The obstacle world: vertical cylinders and prisms standing on the
  ground, and the terrain.
- :mod:`.spatial`: A uniform-grid spatial index over axis-aligned boxes, for segment/box
  candidate pairs.
- :mod:`.citygen`: Seeded random city maps: cylinders and prisms mixed, for benchmarks
  and fuzzing.
- :mod:`.channel`: Air-to-ground channel of docs/model.md §2: LoS probability, gain, SNR
  and Shannon rate.
- :mod:`.endpoint`: The serving region (docs/model.md §3): where the link meets the
  user's requirement.
- :mod:`.energy`: Energy and travel time of a path (docs/model.md §4, paper eqs. 7–9,
  14, 15).
- :mod:`.geojson`: Obstacles from GeoJSON, in the local ENU frame of a given origin,
  checked against the flight.
- :mod:`.terrain`: Terrain: a DEM (GeoTIFF or SRTM ``.hgt``) read with rasterio, sampled
  at local ENU points.
"""
