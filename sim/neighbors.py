"""Uniform-grid neighbour search (Sec 4), rebuilt every substep.

Particles are sorted by (world, cell) with a radix sort; each active particle then gathers the
indices of all particles of its world within the support radius into a fixed-capacity list that
every later pass of the substep reads. Periodic axes use the minimum-image convention.
"""

from __future__ import annotations

import numpy as np
import warp as wp


@wp.func
def min_image(d: wp.vec3, length: wp.vec3, periodic: wp.vec3):
    """Shortest periodic image of a separation d [m]; periodic[k] is 1.0 on wrapping axes."""
    out = d
    for k in range(3):
        if periodic[k] > 0.0:
            out[k] = d[k] - length[k] * wp.round(d[k] / length[k])
    return out


@wp.func
def cell_coord(x: wp.vec3, origin: wp.vec3, cell: wp.vec3, dims: wp.vec3i):
    c = wp.vec3i(0, 0, 0)
    for k in range(3):
        ck = int(wp.floor((x[k] - origin[k]) / cell[k]))
        c[k] = wp.clamp(ck, 0, dims[k] - 1)
    return c


@wp.kernel
def compute_cell_keys(
    # Model:
    world: wp.array[wp.int32],
    origin: wp.vec3,
    cell: wp.vec3,
    dims: wp.vec3i,
    # State in:
    x: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    # Out:
    keys: wp.array[wp.int32],
    values: wp.array[wp.int32],
):
    i = wp.tid()
    n_cells = dims[0] * dims[1] * dims[2]
    if active[i] == 0:
        keys[i] = 2147483647  # sorted past every real cell
    else:
        c = cell_coord(x[i], origin, cell, dims)
        keys[i] = world[i] * n_cells + (c[2] * dims[1] + c[1]) * dims[0] + c[0]
    values[i] = i


@wp.kernel
def find_cell_ranges(
    keys: wp.array[wp.int32],
    n: int,
    n_total_cells: int,
    # Out:
    cell_start: wp.array[wp.int32],
    cell_end: wp.array[wp.int32],
):
    s = wp.tid()
    k = keys[s]
    if k >= n_total_cells:
        return
    if s == 0 or keys[s - 1] != k:
        cell_start[k] = s
    if s == n - 1 or keys[s + 1] != k:
        cell_end[k] = s + 1


@wp.kernel
def build_neighbor_list(
    # Model:
    world: wp.array[wp.int32],
    origin: wp.vec3,
    cell: wp.vec3,
    dims: wp.vec3i,
    length: wp.vec3,
    periodic: wp.vec3,
    radius: float,
    max_neighbors: int,
    # State in:
    x: wp.array[wp.vec3],
    active: wp.array[wp.int32],
    sorted_index: wp.array[wp.int32],
    cell_start: wp.array[wp.int32],
    cell_end: wp.array[wp.int32],
    # Out:
    nbr_count: wp.array[wp.int32],
    nbr_index: wp.array2d[wp.int32],
    error_flags: wp.array2d[wp.int32],
    overflow_flag: int,
):
    i = wp.tid()
    nbr_count[i] = 0
    if active[i] == 0:
        return
    xi = x[i]
    c = cell_coord(xi, origin, cell, dims)
    base = world[i] * dims[0] * dims[1] * dims[2]
    r2 = radius * radius
    count = int(0)
    for dz in range(-1, 2):
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                o = wp.vec3i(dx, dy, dz)
                nc = wp.vec3i(0, 0, 0)
                skip = False
                for k in range(3):
                    ck = c[k] + o[k]
                    if periodic[k] > 0.0:
                        ck = (ck + dims[k]) % dims[k]
                    elif ck < 0 or ck >= dims[k]:
                        skip = True
                    nc[k] = ck
                if not skip:
                    key = base + (nc[2] * dims[1] + nc[1]) * dims[0] + nc[0]
                    for s in range(cell_start[key], cell_end[key]):
                        j = sorted_index[s]
                        if j != i:
                            d = min_image(xi - x[j], length, periodic)
                            if wp.dot(d, d) < r2:
                                if count < max_neighbors:
                                    nbr_index[i, count] = j
                                count += 1
    if count > max_neighbors:
        error_flags[world[i], overflow_flag] = 1
        count = max_neighbors
    nbr_count[i] = count


class NeighborGrid:
    """Owns the sort buffers and the neighbour list of one Model (allocated once)."""

    def __init__(self, n: int, n_worlds: int, origin, cell, dims, length, periodic, radius: float,
                 max_neighbors: int, device):
        self.n = n
        self.origin = wp.vec3(*origin)
        self.cell = wp.vec3(*cell)
        self.dims = wp.vec3i(*dims)
        self.length = wp.vec3(*length)
        self.periodic = wp.vec3(*[1.0 if p else 0.0 for p in periodic])
        self.radius = float(radius)
        self.max_neighbors = int(max_neighbors)
        self.n_total_cells = int(n_worlds * dims[0] * dims[1] * dims[2])
        if self.n_total_cells >= 2**31 - 1:
            raise ValueError("tank too large for the neighbour grid; increase spacing or shrink the tank")
        self.keys = wp.zeros(2 * max(n, 1), dtype=wp.int32, device=device)
        self.values = wp.zeros(2 * max(n, 1), dtype=wp.int32, device=device)
        self.cell_start = wp.zeros(self.n_total_cells, dtype=wp.int32, device=device)
        self.cell_end = wp.zeros(self.n_total_cells, dtype=wp.int32, device=device)
        self.count = wp.zeros(n, dtype=wp.int32, device=device)
        self.index = wp.zeros((n, self.max_neighbors), dtype=wp.int32, device=device)
        self.device = device

    def build(self, world, x, active, error_flags, overflow_flag: int) -> None:
        """Rebuild the neighbour list from current positions (no host synchronisation)."""
        n = self.n
        wp.launch(compute_cell_keys, n, inputs=[world, self.origin, self.cell, self.dims, x, active],
                  outputs=[self.keys, self.values], device=self.device)
        wp.utils.radix_sort_pairs(self.keys, self.values, n)
        self.cell_start.zero_()
        self.cell_end.zero_()
        wp.launch(find_cell_ranges, n, inputs=[self.keys, n, self.n_total_cells],
                  outputs=[self.cell_start, self.cell_end], device=self.device)
        wp.launch(build_neighbor_list, n,
                  inputs=[world, self.origin, self.cell, self.dims, self.length, self.periodic, self.radius,
                          self.max_neighbors, x, active, self.values, self.cell_start, self.cell_end],
                  outputs=[self.count, self.index, error_flags, overflow_flag], device=self.device)

    def to_sets(self) -> list[set[int]]:
        """Host copy of the list as sets (tests and debugging only)."""
        cnt = self.count.numpy()
        idx = self.index.numpy()
        return [set(idx[i, : cnt[i]].tolist()) for i in range(self.n)]


def brute_force_neighbors(x: np.ndarray, radius: float, world: np.ndarray | None = None,
                          length=None, periodic=(False, False, False)) -> list[set[int]]:
    """O(n^2) reference neighbour sets (tests)."""
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    out = []
    for i in range(n):
        d = x[i] - x
        if length is not None:
            for k in range(3):
                if periodic[k]:
                    d[:, k] -= length[k] * np.round(d[:, k] / length[k])
        ok = (d**2).sum(1) < radius * radius
        ok[i] = False
        if world is not None:
            ok &= world == world[i]
        out.append(set(np.nonzero(ok)[0].tolist()))
    return out
