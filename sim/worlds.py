"""Per-world bookkeeping for batched scenes: restoring worlds to their build state and packing the
per-step read-out into one buffer (one device->host copy per step).

A Simulation may hold N copies ("worlds") of one scene in the same arrays; particles carry their world
index, the neighbour search never pairs particles of different worlds, and every reduction (ledger,
depth maps, error flags) has one row per world.
"""

from __future__ import annotations

import warp as wp

from .kernels import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)  # no adjoints, lean launches (see sim.kernels)


@wp.kernel
def restore_worlds(
    mask: wp.array[wp.int32],
    world: wp.array[wp.int32],
    # Build-time copies:
    x0: wp.array[wp.vec3],
    v0: wp.array[wp.vec3],
    enthalpy0: wp.array[float],
    temperature0: wp.array[float],
    liquid0: wp.array[float],
    medium0: wp.array[wp.int32],
    active0: wp.array[wp.int32],
    volume0: wp.array[float],
    ice0: wp.array[float],
    drained0: wp.array[float],
    # State out (own slot):
    x: wp.array[wp.vec3],
    v: wp.array[wp.vec3],
    enthalpy: wp.array[float],
    temperature: wp.array[float],
    liquid: wp.array[float],
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    volume: wp.array[float],
    ice: wp.array[float],
    drained: wp.array[float],
):
    """Copy the build state back into every particle whose world has mask[w] = 1."""
    i = wp.tid()
    if mask[world[i]] == 0:
        return
    x[i] = x0[i]
    v[i] = v0[i]
    enthalpy[i] = enthalpy0[i]
    temperature[i] = temperature0[i]
    liquid[i] = liquid0[i]
    medium[i] = medium0[i]
    active[i] = active0[i]
    volume[i] = volume0[i]
    ice[i] = ice0[i]
    drained[i] = drained0[i]


@wp.kernel
def clear_world_rows(mask: wp.array[wp.int32], flags: wp.array2d[wp.int32], ledger: wp.array2d[wp.float64]):
    """Zero the error flags and ledger rows of the masked worlds (launched over (n_worlds,))."""
    w = wp.tid()
    if mask[w] == 0:
        return
    for k in range(flags.shape[1]):
        flags[w, k] = 0
    for k in range(ledger.shape[1]):
        ledger[w, k] = wp.float64(0.0)


@wp.kernel
def pack_flags_ledger(flags: wp.array2d[wp.int32], ledger: wp.array2d[wp.float64], out: wp.array2d[wp.float64]):
    """Read-out columns [0, F) = error flags, [F, F + L) = ledger, per world (launched over (n_worlds,))."""
    w = wp.tid()
    nf = flags.shape[1]
    for k in range(nf):
        out[w, k] = wp.float64(flags[w, k])
    for k in range(ledger.shape[1]):
        out[w, nf + k] = ledger[w, k]


@wp.kernel
def pack_map(top: wp.array3d[float], col0: int, out: wp.array2d[wp.float64]):
    """Read-out columns [col0, col0 + ny nx) = a depth block's column tops [m] (launched over (W, ny, nx))."""
    w, y, x = wp.tid()
    out[w, col0 + y * top.shape[2] + x] = wp.float64(top[w, y, x])


@wp.kernel
def pack_sums(sums: wp.array2d[wp.float64], col0: int, out: wp.array2d[wp.float64]):
    """Read-out columns [col0, col0 + S) = ledger sums (metrics.N_SUMS), per world (launched over (n_worlds,))."""
    w = wp.tid()
    for k in range(sums.shape[1]):
        out[w, col0 + k] = sums[w, k]


# Reordering particles by cell (Simulation.sort_interval): dst[i] = src[order[i]] for each per-particle array.
@wp.kernel
def gather_float(src: wp.array[float], order: wp.array[wp.int32], dst: wp.array[float]):
    i = wp.tid()
    dst[i] = src[order[i]]


@wp.kernel
def gather_int(src: wp.array[wp.int32], order: wp.array[wp.int32], dst: wp.array[wp.int32]):
    i = wp.tid()
    dst[i] = src[order[i]]


@wp.kernel
def gather_vec3(src: wp.array[wp.vec3], order: wp.array[wp.int32], dst: wp.array[wp.vec3]):
    i = wp.tid()
    dst[i] = src[order[i]]
