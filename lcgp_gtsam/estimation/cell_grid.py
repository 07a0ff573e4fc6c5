"""A uniform grid of square cells over the robots' first two coordinates, for range queries.

A robot measures only the robots within the sensing radius, yet a plain loop over a pair's
second end visits every robot of the network: in a large team almost all of them are far
away. With cells at least one sensing radius wide, every robot within the radius of a point
lies in the 3 x 3 cells around the point's cell (the third coordinate, if any, is not
gridded). The grid keeps, for every cell, the list of the robots of its 3 x 3 block in
increasing index order (each robot is appended to the 9 blocks around its own cell, robots
in index order), so a query is one contiguous slice, and a loop over it visits the robots
within range in the same order as the loop over all robots: sums over them give the same
bits.

The cells are a little wider than the radius (a relative 1e-6), so that the rounding of the
cell coordinates can never put a robot within range outside the block; when the team spreads
over many cells per robot the cells are widened further (any width above the radius is
correct), which bounds the grid's size by the number of robots. A ring of empty cells around
the robots gives every point within one cell of them a block; a point farther out has none.
"""

from __future__ import annotations

import math

import numpy as np

from lcgp_gtsam._jit import jit

#: The cells are this much wider than the radius, relatively.
CELL_RTOL = 1e-6


@jit
def build_grid(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(geometry, block_start, block_items) of the grid over ``points`` (n, d >= 2).

    ``geometry`` is (origin x, origin y, cell width, cells along x, cells along y); the robots
    of the 3 x 3 block around cell ``c = cy * nx + cx`` are
    ``block_items[block_start[c]:block_start[c + 1]]``, in increasing order.
    """
    n = points.shape[0]
    geometry = np.zeros(5)
    if n == 0:
        return geometry, np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    lx, ly = points[0, 0], points[0, 1]
    hx, hy = lx, ly
    for i in range(1, n):
        lx = min(lx, points[i, 0])
        ly = min(ly, points[i, 1])
        hx = max(hx, points[i, 0])
        hy = max(hy, points[i, 1])
    cell = radius * (1.0 + CELL_RTOL)
    # at most about 4 cells per robot: wider cells are as correct and keep the grid small
    cell = max(cell, math.sqrt((hx - lx) * (hy - ly) / (4.0 * n + 16.0)))
    cell = max(cell, max(hx - lx, hy - ly) / (4.0 * n + 16.0))
    ox, oy = lx - cell, ly - cell  # one empty ring of cells on every side
    nx = int((hx - lx) / cell) + 3
    ny = int((hy - ly) / cell) + 3
    geometry[0], geometry[1], geometry[2], geometry[3], geometry[4] = ox, oy, cell, nx, ny
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    block_start = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        cx[i] = min(int((points[i, 0] - lx) / cell), nx - 3) + 1
        cy[i] = min(int((points[i, 1] - ly) / cell), ny - 3) + 1
        for gy in range(cy[i] - 1, cy[i] + 2):
            for gx in range(cx[i] - 1, cx[i] + 2):
                block_start[gy * nx + gx + 1] += 1
    for c in range(nx * ny):
        block_start[c + 1] += block_start[c]
    fill = block_start[:-1].copy()
    block_items = np.empty(9 * n, dtype=np.int64)
    for i in range(n):  # in index order: every block's list stays sorted
        for gy in range(cy[i] - 1, cy[i] + 2):
            for gx in range(cx[i] - 1, cx[i] + 2):
                c = gy * nx + gx
                block_items[fill[c]] = i
                fill[c] += 1
    return geometry, block_start, block_items


@jit
def block_of(x: float, y: float, geometry: np.ndarray, block_start: np.ndarray) -> tuple[int, int]:
    """(start, end) of the block list of the point (x, y): every robot within the grid's
    radius of the point is in ``block_items[start:end]`` (empty for a point far outside)."""
    ox, oy, cell = geometry[0], geometry[1], geometry[2]
    nx, ny = int(geometry[3]), int(geometry[4])
    fx = (x - ox) / cell
    fy = (y - oy) / cell
    if not (fx >= 0.0 and fx < nx and fy >= 0.0 and fy < ny):
        return 0, 0
    c = min(int(fy), ny - 1) * nx + min(int(fx), nx - 1)
    return block_start[c], block_start[c + 1]
