"""A uniform-grid spatial index over axis-aligned boxes, for segment/box candidate pairs.

The world's exact segment tests are vectorised over (segment, obstacle) pairs; with
many obstacles, testing every pair's bounding boxes costs O(n_segments x n_obstacles).
This index registers each box in the grid cells it covers and, for a segment, visits
only the cells the segment passes through, so the work grows with the number of
obstacles *near* each segment, not with the total.

The query is conservative (it may return pairs whose boxes do not overlap, which the
caller filters), never lossy: boxes are registered grown by ``cell_m / 4`` and a
segment is sampled at most ``cell_m / 2`` apart, so every point of the segment lies
within ``cell_m / 4`` of a sample, and a sample near a box falls in a cell that lists
the box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GridIndex"]


@dataclass(frozen=True)
class GridIndex:
    """Boxes ``(n, 4)`` (xmin, ymin, xmax, ymax) registered in a grid of ``cell_m`` cells.

    origin_m: (2,) lower-left corner of cell (0, 0)
    shape: (nx, ny) number of cells
    cell_start: (nx * ny + 1,) CSR offsets into ``cell_items`` per flat cell index
    cell_items: box indices, grouped by cell
    """

    boxes: np.ndarray
    cell_m: float
    origin_m: np.ndarray
    shape: tuple[int, int]
    cell_start: np.ndarray
    cell_items: np.ndarray

    @staticmethod
    def build(boxes: np.ndarray, cell_m: float | None = None) -> "GridIndex":
        """Index ``boxes (n, 4)``; ``cell_m`` defaults to twice the median box size.

        >>> idx = GridIndex.build(np.array([[0, 0, 1, 1], [5, 5, 6, 6.0]]))
        >>> idx.query_segments(np.array([[0.5, -1.0]]), np.array([[0.5, 2.0]]))
        (array([0]), array([0]))
        """
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        if cell_m is None:
            size = np.maximum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]) if len(boxes) else np.ones(1)
            cell_m = float(max(2.0 * np.median(size), 1e-3))
        if len(boxes) == 0:
            return GridIndex(boxes, cell_m, np.zeros(2), (1, 1), np.zeros(2, dtype=np.int64), np.zeros(0, dtype=np.int64))
        while True:
            margin = cell_m / 4.0
            origin = boxes[:, :2].min(axis=0) - margin
            extent = boxes[:, 2:].max(axis=0) + margin - origin
            nx, ny = (np.floor(extent / cell_m).astype(np.int64) + 1).tolist()
            # Cap the grid at ~4 cells per box so memory stays linear in the box count.
            if nx * ny <= 4 * len(boxes) + 16:
                break
            cell_m *= 1.5
        lo = np.floor((boxes[:, :2] - margin - origin) / cell_m).astype(np.int64)
        hi = np.minimum(np.floor((boxes[:, 2:] + margin - origin) / cell_m).astype(np.int64), [nx - 1, ny - 1])
        counts = (hi[:, 0] - lo[:, 0] + 1) * (hi[:, 1] - lo[:, 1] + 1)
        item = np.repeat(np.arange(len(boxes)), counts)
        # Offset of each registration within its box's cell rectangle.
        local = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        width = np.repeat(hi[:, 0] - lo[:, 0] + 1, counts)
        cx = np.repeat(lo[:, 0], counts) + local % width
        cy = np.repeat(lo[:, 1], counts) + local // width
        flat = cx * ny + cy
        order = np.argsort(flat, kind="stable")
        start = np.zeros(nx * ny + 1, dtype=np.int64)
        np.add.at(start, flat + 1, 1)
        return GridIndex(boxes, cell_m, origin, (nx, ny), np.cumsum(start), item[order])

    def query_segments(
        self, start_xy: np.ndarray, end_xy: np.ndarray, unique: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """Candidate (segment index, box index) pairs, each pair once, sorted by segment.

        start_xy, end_xy: (m, 2). Returns two (k,) int arrays. A superset of the
        pairs whose segment meets the box; the caller does the exact test. With
        ``unique=False`` a pair may repeat (cheaper, for callers that only OR the tests).
        """
        a = np.asarray(start_xy, dtype=float).reshape(-1, 2)
        b = np.asarray(end_xy, dtype=float).reshape(-1, 2)
        if len(a) == 0 or len(self.cell_items) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        length = np.hypot(*(b - a).T)
        n_samples = np.floor(length / (0.5 * self.cell_m)).astype(np.int64) + 2
        seg = np.repeat(np.arange(len(a)), n_samples)
        k = np.arange(int(n_samples.sum())) - np.repeat(np.cumsum(n_samples) - n_samples, n_samples)
        t = k / np.repeat(n_samples - 1, n_samples)
        points = a[seg] + t[:, None] * (b - a)[seg]
        cell = np.floor((points - self.origin_m) / self.cell_m).astype(np.int64)
        nx, ny = self.shape
        inside = (cell[:, 0] >= 0) & (cell[:, 0] < nx) & (cell[:, 1] >= 0) & (cell[:, 1] < ny)
        seg_cells = seg[inside] * (nx * ny) + cell[inside, 0] * ny + cell[inside, 1]
        # Samples are in order along each segment: drop runs in the same cell.
        fresh = np.concatenate([[True], seg_cells[1:] != seg_cells[:-1]]) if len(seg_cells) else seg_cells.astype(bool)
        seg_cells = seg_cells[fresh]
        seg_of, cell_of = seg_cells // (nx * ny), seg_cells % (nx * ny)
        counts = self.cell_start[cell_of + 1] - self.cell_start[cell_of]
        pair_seg = np.repeat(seg_of, counts)
        offset = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        pair_box = self.cell_items[np.repeat(self.cell_start[cell_of], counts) + offset]
        if not unique:
            return pair_seg, pair_box
        pairs = np.unique(pair_seg * len(self.boxes) + pair_box)
        return pairs // len(self.boxes), pairs % len(self.boxes)
