"""A uniform grid of square cells over the robots' first two coordinates, for range queries.

A robot measures only the robots within the sensing radius, yet a plain loop over a pair's
second end visits every robot of the network: in a large team almost all of them are far
away. With cells at least one sensing radius wide, every robot within the radius of a point
lies in the 3 x 3 cells around the point's cell (the third coordinate, if any, is not
gridded). :func:`near` lists the robots of those cells in increasing index order, so a loop
over them visits the robots within range in the same order as the loop over all robots, and
sums over them give the same bits.

The cells are a little wider than the radius (a relative 1e-6), so that the rounding of the
cell coordinates can never put a robot within range outside the 3 x 3 block; when the team
spreads over many cells per robot the cells are widened further (any width above the radius
is correct), which bounds the grid's size by the number of robots.
"""

from __future__ import annotations

import math

import numpy as np

from lcgp_gtsam._jit import jit

#: The cells are this much wider than the radius, relatively.
CELL_RTOL = 1e-6


@jit
def build_grid(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(geometry, start, items) of the grid over ``points`` (n, d >= 2) for ``radius``.

    ``geometry`` is (origin x, origin y, cell width, cells along x, cells along y); the robots
    of cell ``c = cy * nx + cx`` are ``items[start[c]:start[c + 1]]``, in increasing order.
    """
    n = points.shape[0]
    geometry = np.zeros(5)
    if n == 0:
        return geometry, np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    ox, oy = points[0, 0], points[0, 1]
    hx, hy = ox, oy
    for i in range(1, n):
        ox = min(ox, points[i, 0])
        oy = min(oy, points[i, 1])
        hx = max(hx, points[i, 0])
        hy = max(hy, points[i, 1])
    cell = radius * (1.0 + CELL_RTOL)
    # at most about 4 cells per robot: wider cells are as correct and keep the grid small
    cell = max(cell, math.sqrt((hx - ox) * (hy - oy) / (4.0 * n + 16.0)))
    cell = max(cell, max(hx - ox, hy - oy) / (4.0 * n + 16.0))
    nx = int((hx - ox) / cell) + 1
    ny = int((hy - oy) / cell) + 1
    geometry[0], geometry[1], geometry[2], geometry[3], geometry[4] = ox, oy, cell, nx, ny
    which = np.empty(n, dtype=np.int64)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        cx = min(int((points[i, 0] - ox) / cell), nx - 1)
        cy = min(int((points[i, 1] - oy) / cell), ny - 1)
        which[i] = cy * nx + cx
        start[which[i] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(n, dtype=np.int64)
    for i in range(n):  # in index order: each cell's robots stay sorted
        items[fill[which[i]]] = i
        fill[which[i]] += 1
    return geometry, start, items


@jit
def near(
    x: float,
    y: float,
    geometry: np.ndarray,
    start: np.ndarray,
    items: np.ndarray,
    out: np.ndarray,
) -> int:
    """Write into ``out`` the robots of the 3 x 3 cells around (x, y), increasing; their count.

    Every robot within the grid's radius of the point is among them. ``out`` must have room
    for every robot of the grid.
    """
    ox, oy, cell = geometry[0], geometry[1], geometry[2]
    nx, ny = int(geometry[3]), int(geometry[4])
    if nx == 0:
        return 0
    # cell coordinates, clipped first so that a far point cannot overflow the conversion
    fx = min(max((x - ox) / cell, -2.0), nx + 1.0)
    fy = min(max((y - oy) / cell, -2.0), ny + 1.0)
    cx, cy = math.floor(fx), math.floor(fy)
    x0, x1 = max(cx - 1, 0), min(cx + 1, nx - 1)
    y0, y1 = max(cy - 1, 0), min(cy + 1, ny - 1)
    count = 0
    for gy in range(y0, y1 + 1):
        for gx in range(x0, x1 + 1):
            c = gy * nx + gx
            for k in range(start[c], start[c + 1]):
                # insertion into the sorted prefix (the cells' lists are short)
                v = items[k]
                p = count
                while p > 0 and out[p - 1] > v:
                    out[p] = out[p - 1]
                    p -= 1
                out[p] = v
                count += 1
    return count
