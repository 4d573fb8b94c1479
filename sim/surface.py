"""Surfaces of the particles (Sec 4): a metaball field, marching cubes, and mesh export (OBJ/PLY/STL/GLB/USD).

The surface of a medium is the iso-surface of a smoothed colour field [Mueller et al. 2003, "colour field";
Blinn 1982, metaballs] of its particles,

    phi(x) = sum_j w_j V0 W(|x - x_j|, h_s)                                                    [-]

with V0 = dx^3 the lattice volume of a particle [m^3], W the cubic spline of :mod:`sim.kernels` [1/m^3] with
support h_s = ``smoothing`` * dx [m], and w_j in [0, 1] the particle's share of the selected media. Inside an
intact lattice phi ~= 1 (the kernel is normalised: sum_j V0 W ~= 1); across a flat face it falls to ~1/2 on the
face itself (half a spacing outside the outer particle layer, where the lattice's cells end), so the default
iso-level 0.5 puts the surface of a block on the block's faces. Edges and corners come out rounded by ~h_s / 2.

Ice and melt water are one substance (Sec 5): a particle with liquid fraction f counts (1 - f) toward "ice" and
f toward "water", whatever its medium flag says, so a melting surface recedes continuously rather than a
particle at a time. With melt water drained the liquid has left the scene: it counts toward neither.

This one field is every picture of the particles' surface: :func:`metaball_grid` samples it on a regular grid
(the env's top-down renderer, ``icecarve_env.render``, and the top views of the scene frames, ``icecarve_viz``,
take the top sheet of its iso-surface per column with :func:`height_map`), and :func:`metaball_surface` extracts
its iso-surface as a mesh. The support h_s = 2 dx gives each particle a per-axis spread of 0.55 dx.

Extraction: ``warp.geometry.IsoSurfaceMarchingCubes`` on the simulation's device (it runs on the CPU too);
its mesh is welded (vertices shared between faces), so a field that falls below the iso-level at the grid's
border gives a closed, consistently oriented (counter-clockwise seen from outside) triangle mesh.

Export needs the optional ``mesh`` extra (``pip install icecarve[mesh]``: trimesh, usd-core); the rest of this
module needs only Warp and NumPy.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import warp as wp

from .kernels import MODULE_OPTIONS, cpu_threads, cubic_w
from .materials import Material, parse_material

wp.set_module_options(MODULE_OPTIONS)  # no adjoints, lean launches (see sim.kernels)

__all__ = ["MESH_SUFFIXES", "export_mesh", "height_map", "mesh_volume", "metaball_grid", "metaball_surface",
           "particle_surface", "particle_weights", "sim_particle_weights", "top_sheet", "check_mesh_arrays"]

#: File suffixes :func:`export_mesh` writes through trimesh, and through usd-core.
TRIMESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb")
USD_SUFFIXES = (".usd", ".usda", ".usdc")
MESH_SUFFIXES = TRIMESH_SUFFIXES + USD_SUFFIXES

#: Refuse field grids larger than this many nodes (float32: 4 bytes each); a coarser ``cell`` fixes it.
MAX_GRID_NODES = 2**27

#: Defaults of the field: kernel support h_s in spacings, and the iso-level that puts a block's faces on its faces.
SMOOTHING = 2.0
ISO = 0.5
#: Per-axis standard deviation of the cubic spline over its support, sqrt(3/40): a particle's spread in the field
#: is KERNEL_SPREAD * h_s (0.55 dx at the default support), what a Gaussian stand-in for it would use.
KERNEL_SPREAD = math.sqrt(3.0 / 40.0)

ICE = int(Material.ICE)
WATER = int(Material.WATER)


@wp.func
def metaball_phi(grid: wp.uint64, p: wp.vec3, h: float, x: wp.array[wp.vec3], weight: wp.array[float]):
    """sum_j w_j W(|p - x_j|, h) over the particles in the hash-grid cells around p (phi / V0): one gather, one
    order, for every kernel that samples the field (so theirs agree bit for bit)."""
    phi = float(0.0)
    for idx in wp.hash_grid_query(grid, p, h):
        r = wp.length(p - x[idx])
        if r < h:
            phi += weight[idx] * cubic_w(r, h)
    return phi


@wp.kernel
def metaball_field(
    grid: wp.uint64,
    lower: wp.vec3,
    cell: float,
    h: float,
    iso: float,
    volume: float,
    # Particles:
    x: wp.array[wp.vec3],
    weight: wp.array[float],
    # Out:
    field: wp.array3d[float],
):
    """field[i, j, k] = iso - phi(node) with phi = sum_j w_j V0 W(|node - x_j|, h) (module docstring).

    One thread per grid node gathers from the particles in the hash-grid cells around it and writes only its
    own node: no atomics, so the field is the same bit for bit on every run (a scatter from the particles would
    need atomic adds, whose order and hence rounding varies on GPUs). Stored as iso - phi, negative inside,
    which is the sign convention under which marching cubes winds faces counter-clockwise seen from outside.
    """
    i, j, k = wp.tid()
    p = lower + wp.vec3(float(i), float(j), float(k)) * cell
    field[i, j, k] = iso - volume * metaball_phi(grid, p, h, x, weight)


@wp.kernel
def metaball_top(
    grid: wp.uint64,
    lower: wp.vec3,
    cell: float,
    h: float,
    iso: float,
    volume: float,
    i0: int,
    k_top: int,
    # Particles:
    x: wp.array[wp.vec3],
    weight: wp.array[float],
    # Out:
    top: wp.array2d[int],
    phi_in: wp.array2d[float],
    phi_out: wp.array2d[float],
):
    """The highest node of column (i, j) whose phi reaches ``iso`` (top[i, j]; -1: none), its phi and the phi of
    the node above it (0 above the grid): what :func:`top_sheet` reads of the whole grid, found walking down from
    the top and stopping at the first node inside, so an intact block costs a few nodes per column. The walk starts
    at node k_top, above which no particle lies within h (phi is 0 there). phi is summed as :func:`metaball_field`
    sums it (:func:`metaball_phi`): the same values bit for bit. Threads cover the columns from row i0 on (the
    CPU splits the grid between threads)."""
    ii, j = wp.tid()
    i = ii + i0
    found = int(-1)
    f_in = float(0.0)
    f_out = float(0.0)
    prev = float(0.0)
    for s in range(k_top + 1):
        k = k_top - s
        p = lower + wp.vec3(float(i), float(j), float(k)) * cell
        phi = metaball_phi(grid, p, h, x, weight)
        v = float(0.0) - (float(0.0) - volume * phi)  # as metaball_field stores it and _phi negates it back
        if v >= iso:
            found = k
            f_in = v
            f_out = prev
            break
        prev = v
    top[i, j] = found
    phi_in[i, j] = f_in
    phi_out[i, j] = f_out


def particle_weights(media: np.ndarray, active: np.ndarray, liquid_fraction: np.ndarray, select=("ice",),
                     drained: bool = False) -> np.ndarray:
    """Share w_j in [0, 1] of each particle in the selected media, (n,) float32.

    Ice and water particles count (1 - f) toward ice and f toward water (f: liquid fraction); with ``drained``
    (melt water leaves the scene) their liquid part counts toward nothing. Air and solid particles count 1
    toward their own medium. Inactive (drained) particles count 0.

    Args:
        media: (n,) ints of :class:`sim.Material`.
        active: (n,) bool.
        liquid_fraction: (n,) in [0, 1].
        select: media names or :class:`sim.Material` values to include.
        drained: the scene drains its melt water (``SimConfig.melt_water == "drained"``).
    """
    if isinstance(select, (str, Material)):
        select = (select,)
    chosen = {parse_material(m) for m in select}
    if not chosen:
        raise ValueError("media must name at least one medium: 'ice', 'water', 'air' or 'solid'")
    media = np.asarray(media).reshape(-1)
    f = np.clip(np.asarray(liquid_fraction, np.float64).reshape(-1), 0.0, 1.0)
    substance = (media == ICE) | (media == WATER)
    w = np.zeros(media.shape[0])
    if Material.ICE in chosen:
        w += np.where(substance, 1.0 - f, 0.0)
    if Material.WATER in chosen and not drained:
        w += np.where(substance, f, 0.0)
    for m in chosen - {Material.ICE, Material.WATER}:
        w += (media == int(m)).astype(np.float64)
    w *= np.asarray(active).reshape(-1).astype(bool)
    return w.astype(np.float32)


def _check_spacing(spacing) -> None:
    if not (isinstance(spacing, (int, float)) and math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a positive length [m], got {spacing!r}")


def _check_field_args(spacing, cell, iso, smoothing) -> None:
    _check_spacing(spacing)
    if not (isinstance(cell, (int, float)) and math.isfinite(cell) and cell > 0):
        raise ValueError(f"cell must be a positive length [m], got {cell!r}")
    if not (isinstance(iso, (int, float)) and 0.0 < iso < 1.0):
        raise ValueError(f"iso must be in (0, 1) (the field inside an intact lattice is ~1), got {iso!r}")
    if not (isinstance(smoothing, (int, float)) and 1.0 <= smoothing <= 8.0):
        raise ValueError(f"smoothing must be in [1, 8] spacings (kernel support), got {smoothing!r}")


def _weighted(positions, weights) -> tuple[np.ndarray, np.ndarray]:
    """Positions (m, 3) float64 and weights (m,) float32 of the particles that count (w > 0, finite position)."""
    x = np.asarray(positions, np.float64).reshape(-1, 3)
    w = np.asarray(weights, np.float32).reshape(-1)
    if w.shape[0] != x.shape[0]:
        raise ValueError(f"positions and weights must have the same length, got {x.shape[0]} and {w.shape[0]}")
    keep = (w > 0.0) & np.isfinite(x).all(axis=1)  # NaN positions of an unstable run are left out, not fatal
    return x[keep], w[keep]


_POOLS: dict[int, ThreadPoolExecutor] = {}


def _pool(n: int) -> ThreadPoolExecutor:
    """A thread pool of n workers, kept for the process."""
    if n not in _POOLS:
        _POOLS[n] = ThreadPoolExecutor(n, thread_name_prefix="icecarve-surface")
    return _POOLS[n]


def _particle_grid(x: np.ndarray, w: np.ndarray, h: float, dev):
    """The particles (positions, weights) on ``dev`` and their hash grid of cells of width h: a query of radius h
    visits the 27 cells around a node. One slot per cell of the particles' box (at most 128 per axis; beyond that
    cells share slots, which costs time, not correctness)."""
    xs = wp.array(x.astype(np.float32), dtype=wp.vec3, device=dev)
    ws = wp.array(w, dtype=wp.float32, device=dev)
    hdims = np.clip(np.ceil((x.max(axis=0) - x.min(axis=0)) / h).astype(int) + 2, 1, 128)
    grid = wp.HashGrid(int(hdims[0]), int(hdims[1]), int(hdims[2]), device=dev)
    grid.build(xs, h)
    return xs, ws, grid


def _field(x: np.ndarray, w: np.ndarray, spacing: float, lower: np.ndarray, dims, cell: float, smoothing: float,
           iso: float, device) -> wp.array3d:
    """iso - phi at the nodes lower + (i, j, k) * cell of a ``dims`` grid, on ``device`` (kernel metaball_field)."""
    dims = tuple(int(d) for d in dims)
    if int(np.prod(dims, dtype=np.int64)) > MAX_GRID_NODES:
        raise ValueError(f"the surface grid would have {int(np.prod(dims, dtype=np.int64)):,} nodes ({dims}), more "
                         f"than {MAX_GRID_NODES:,}: use a larger cell than {cell} m or a lower resolution")
    dev = wp.get_device(device)
    field = wp.empty(dims, dtype=wp.float32, device=dev)
    if x.shape[0] == 0:
        field.fill_(float(iso))  # phi = 0 everywhere
        return field
    h = float(smoothing) * spacing
    xs, ws, grid = _particle_grid(x, w, h, dev)
    wp.launch(metaball_field, dims, inputs=[grid.id, wp.vec3(*np.asarray(lower, np.float32)), float(cell), h,
                                            float(iso), float(spacing) ** 3, xs, ws],
              outputs=[field], device=dev)
    return field


def metaball_grid(positions: np.ndarray, weights: np.ndarray, spacing: float, lower, shape, cell: float, *,
                  smoothing: float = SMOOTHING, device: str | None = None) -> np.ndarray:
    """The metaball field phi (module docstring) sampled at the nodes ``lower + (i, j, k) * cell``.

    Args:
        positions: (n, 3) particle positions [m].
        weights: (n,) share w_j in [0, 1] of each particle (:func:`particle_weights`; 0: left out).
        spacing: particle spacing dx [m]; sets V0 = dx^3 and the kernel support.
        lower: (x, y, z) of node (0, 0, 0) [m].
        shape: (nx, ny, nz) nodes.
        cell: node spacing [m].
        smoothing: kernel support h_s in spacings.
        device: Warp device of the evaluation (default: Warp's).

    Returns:
        phi, (nx, ny, nz) float32 host array: ~1 inside an intact lattice, 0 farther than h_s from every particle.
    """
    _check_field_args(spacing, cell, ISO, smoothing)
    return _phi(positions, weights, spacing, lower, shape, cell, smoothing, device)


def _phi(positions, weights, spacing: float, lower, shape, cell: float, smoothing: float, device) -> np.ndarray:
    lower = np.asarray(lower, np.float64).reshape(3)
    shape = tuple(int(d) for d in shape)
    if len(shape) != 3 or min(shape) < 1:
        raise ValueError(f"shape must be 3 positive node counts, got {shape!r}")
    x, w = _weighted(positions, weights)
    # iso = 0 stores -phi
    return np.subtract(0.0, _field(x, w, spacing, lower, shape, cell, smoothing, 0.0, device).numpy())


def top_sheet(phi: np.ndarray, z0: float, cell: float, iso: float = ISO) -> np.ndarray:
    """Height [m] of the highest iso-crossing of each (i, j) column of a field grid (:func:`metaball_grid`).

    The crossing is interpolated linearly between the nodes around it, where a marching-cubes vertex on that
    column's edge would lie, so it is the top of the iso-surface a camera looking straight down sees. Node k of a
    column sits at z0 + k * cell; a crossing above the last node is not seen (the grid must reach above the
    surface). Returns (nx, ny) float64, NaN where the column never reaches ``iso`` (a hole, or no particles).
    """
    phi = np.asarray(phi)
    nz = phi.shape[2]
    above = phi >= iso
    has = above.any(axis=2)
    k = nz - 1 - np.argmax(above[:, :, ::-1], axis=2)
    f_in = np.take_along_axis(phi, k[..., None], axis=2)[..., 0].astype(np.float64)
    f_out = np.take_along_axis(phi, np.minimum(k + 1, nz - 1)[..., None], axis=2)[..., 0].astype(np.float64)
    f_out = np.where(k + 1 < nz, f_out, 0.0)
    frac = np.clip((f_in - iso) / np.maximum(f_in - f_out, 1e-12), 0.0, 1.0)
    return np.where(has, z0 + (k + frac) * cell, np.nan)


def height_map(positions: np.ndarray, weights: np.ndarray, spacing: float, lower, shape, cell: float, *,
               iso: float = ISO, smoothing: float = SMOOTHING, device: str | None = None) -> np.ndarray:
    """The top of the metaball iso-surface seen from above: :func:`top_sheet` of :func:`metaball_grid`, the same
    values, computed by walking down each column from the top (:func:`metaball_top`) instead of on the whole grid.

    Same arguments as :func:`metaball_grid`; returns heights (nx, ny) [m] of the columns at x = lower[0] + i * cell,
    y = lower[1] + j * cell, NaN where a column holds none of the weighted particles' surface.
    """
    _check_field_args(spacing, cell, iso, smoothing)
    lower = np.asarray(lower, np.float64).reshape(3)
    shape = tuple(int(d) for d in shape)
    if len(shape) != 3 or min(shape) < 1:
        raise ValueError(f"shape must be 3 positive node counts, got {shape!r}")
    x, w = _weighted(positions, weights)
    if x.shape[0] == 0:
        return np.full(shape[:2], np.nan)
    dev = wp.get_device(device)
    h = float(smoothing) * spacing
    xs, ws, grid = _particle_grid(x, w, h, dev)
    # nodes above the highest particle by more than h have phi = 0: the walks start below them
    k_top = int(min(shape[2] - 1, np.floor((float(x[:, 2].max()) + h - lower[2]) / cell)))
    top = wp.empty(shape[:2], dtype=int, device=dev)
    f_in, f_out = (wp.empty(shape[:2], dtype=wp.float32, device=dev) for _ in range(2))

    def rows(a: int, b: int) -> None:
        wp.launch(metaball_top, (b - a, shape[1]), inputs=[grid.id, wp.vec3(*lower.astype(np.float32)), float(cell),
                                                          h, float(iso), float(spacing) ** 3, a, k_top, xs, ws],
                  outputs=[top, f_in, f_out], device=dev)

    n_threads = min(cpu_threads(), shape[0] - 1) if dev.is_cpu else 1
    if n_threads > 1:  # Warp runs a CPU launch on one thread and releases the GIL: one share of the rows per core
        rows(0, 1)  # first on this thread, which loads the kernel's module once
        bounds = np.linspace(1, shape[0], n_threads + 1).round().astype(int)
        futures = [_pool(n_threads - 1).submit(rows, int(a), int(b))
                   for a, b in zip(bounds[:-2], bounds[1:-1], strict=True)]
        rows(int(bounds[-2]), int(bounds[-1]))  # the last share on this thread
        for f in futures:
            f.result()
    else:
        rows(0, shape[0])
    k = top.numpy()
    # as top_sheet interpolates (in float64, from the float32 field)
    f_in, f_out = f_in.numpy().astype(np.float64), f_out.numpy().astype(np.float64)
    frac = np.clip((f_in - iso) / np.maximum(f_in - f_out, 1e-12), 0.0, 1.0)
    return np.where(k >= 0, lower[2] + (k + frac) * cell, np.nan)


def metaball_surface(positions: np.ndarray, weights: np.ndarray, spacing: float, *, resolution: int = 2,
                     cell: float | None = None, iso: float = ISO, smoothing: float = SMOOTHING,
                     device: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of the metaball iso-surface phi = iso of weighted particles (module docstring).

    Args:
        positions: (n, 3) particle positions [m].
        weights: (n,) share w_j in [0, 1] of each particle (0: left out).
        spacing: particle spacing dx [m]; sets V0 = dx^3 and the kernel support.
        resolution: grid cells per particle spacing (ignored when ``cell`` is given); 2 resolves the rounded
            edges, 3-4 gives smoother meshes for rendering.
        cell: grid cell [m], overriding ``resolution``.
        iso: iso-level of phi (interior of an intact lattice ~1); 0.5 puts a block's faces on its faces.
        smoothing: kernel support h_s in spacings (>= 1.5: below it the lattice shows through as bumps).
        device: Warp device of the field and marching cubes (default: Warp's).

    Returns:
        vertices (V, 3) float64 [m] and faces (F, 3) int64, counter-clockwise seen from outside; both empty
        (shape (0, 3)) when no particle has a positive weight.

    Raises:
        ValueError: for bad arguments, or a grid of more than MAX_GRID_NODES nodes (use a larger ``cell``).
    """
    _check_spacing(spacing)
    if cell is None:
        if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or resolution < 1:
            raise ValueError(f"resolution must be an integer >= 1 (grid cells per spacing), got {resolution!r}")
        cell = spacing / int(resolution)
    _check_field_args(spacing, cell, iso, smoothing)
    x, w = _weighted(positions, weights)
    empty = (np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    if x.shape[0] == 0:
        return empty
    # The field must fall below iso on the grid's border for the mesh to close: a particle's kernel ends at h.
    margin = float(smoothing) * spacing + 2.0 * cell
    lower = x.min(axis=0) - margin
    dims = np.ceil((x.max(axis=0) + margin - lower) / cell).astype(np.int64) + 1
    field = _field(x, w, spacing, lower, dims, cell, smoothing, iso, device)
    from warp.geometry import IsoSurfaceMarchingCubes

    upper = lower + (dims - 1) * cell
    verts, indices = IsoSurfaceMarchingCubes.extract(field, 0.0, lower=tuple(float(c) for c in lower),
                                                     upper=tuple(float(c) for c in upper))
    v = verts.numpy().astype(np.float64)
    f = indices.numpy().astype(np.int64).reshape(-1, 3)
    if f.shape[0] == 0:
        return empty
    return v, f


def particle_surface(sim, media=("ice",), *, resolution: int = 2, cell: float | None = None, iso: float = ISO,
                     smoothing: float = SMOOTHING, world: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of one world's ice (or water, or any media) surface, from a :class:`sim.Simulation`.

    Example::

        v, f = particle_surface(s, media=("ice",))       # the ice, melting particles shrunk by 1 - f
        export_mesh(v, f, "ice.usd")                      # or .obj, .ply, .stl, .glb

    Args:
        sim: a built :class:`sim.Simulation`.
        media: names (or :class:`sim.Material`) of the media whose particles make the surface; ("ice", "water")
            gives the whole water substance in one surface.
        resolution, cell, iso, smoothing: see :func:`metaball_surface`.
        world: which world of a batched simulation.

    Returns:
        vertices (V, 3) float64 [m], faces (F, 3) int64; empty (0, 3) arrays when no such particle is left.
    """
    x, w = sim_particle_weights(sim, media, world)
    return metaball_surface(x, w, sim.config.spacing, resolution=resolution, cell=cell, iso=iso,
                            smoothing=smoothing, device=sim.device)


def sim_particle_weights(sim, media=("ice",), world: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 3) [m] and :func:`particle_weights` (n,) of one world's particles of a :class:`sim.Simulation`,
    with its melt-water setting (drained melt water counts toward nothing)."""
    if isinstance(world, bool) or not isinstance(world, (int, np.integer)) or not 0 <= world < sim.n_worlds:
        raise ValueError(f"world must be an integer in [0, {sim.n_worlds}), got {world!r}")
    n = sim.particles_per_world
    part = slice(int(world) * n, (int(world) + 1) * n)  # the arrays are world-major
    w = particle_weights(sim.media()[part], sim.active()[part], sim.liquid_fraction()[part], media,
                         drained=sim.config.melt_water == "drained")
    return sim.positions()[part], w


def mesh_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Enclosed volume [m^3] of a closed, outward-oriented triangle mesh: sum over faces of a . (b x c) / 6.

    (Divergence theorem; for a mesh with holes the result depends on the origin and is only approximate.)
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    if f.shape[0] == 0:
        return 0.0
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def check_mesh_arrays(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces must be integers of shape (F, 3), got {f.dtype} {f.shape}")
    if f.shape[0] == 0:
        raise ValueError("the mesh has no faces: nothing to export (did every particle melt?)")
    if not np.isfinite(v).all():
        raise ValueError("vertices must be finite")
    if f.min() < 0 or f.max() >= v.shape[0]:
        raise ValueError(f"face indices must be in [0, {v.shape[0]}), got [{f.min()}, {f.max()}]")
    return v, f.astype(np.int64)


def export_mesh(vertices: np.ndarray, faces: np.ndarray, path, name: str = "ice") -> Path:
    """Write a triangle mesh [m] to a file chosen by suffix, for Blender, Omniverse or any mesh tool.

    ``.obj``, ``.ply``, ``.stl``, ``.glb`` go through trimesh; ``.usd`` (binary crate), ``.usdc`` and ``.usda``
    (text) through usd-core: a ``UsdGeom.Mesh`` at ``/World/<name>`` (``/World`` the default prim) on a stage
    with metersPerUnit = 1 and up axis Z, as the simulator's coordinates are (SI, +z up). Faces stay
    triangles; the USD mesh is marked ``subdivisionScheme = none`` so that renderers do not smooth it away.

    Args:
        vertices: (V, 3) positions [m].
        faces: (F, 3) vertex indices, counter-clockwise seen from outside.
        path: output file; its suffix picks the format (one of MESH_SUFFIXES).
        name: USD prim name of the mesh (a valid USD identifier).

    Returns:
        The path written.

    Raises:
        ValueError: unknown suffix (lists the valid ones), an empty or malformed mesh.
        ImportError: trimesh / usd-core missing (names the pip package).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise ValueError(f"cannot export a mesh to {path.name!r}: unknown suffix {suffix or '(none)'!r}; "
                         f"valid suffixes: {', '.join(MESH_SUFFIXES)}")
    v, f = check_mesh_arrays(vertices, faces)
    if suffix in TRIMESH_SUFFIXES:
        try:
            import trimesh
        except ImportError as exc:
            raise ImportError(f"exporting {suffix} needs trimesh: pip install trimesh "
                              f"(or pip install icecarve[mesh])") from exc
        # process=False: write the mesh as given (trimesh would otherwise merge and reorder vertices).
        trimesh.Trimesh(vertices=v, faces=f, process=False).export(str(path))
    else:
        _export_usd(v, f, path, name)
    return path


def _export_usd(v: np.ndarray, f: np.ndarray, path: Path, name: str) -> None:
    try:
        from pxr import Gf, Sdf, Usd, UsdGeom, Vt
    except ImportError as exc:
        raise ImportError("exporting USD needs usd-core: pip install usd-core (or pip install icecarve[mesh])") from exc
    if not Sdf.Path.IsValidIdentifier(name):
        raise ValueError(f"name must be a valid USD identifier (letters, digits, _; not starting with a digit), "
                         f"got {name!r}")
    # Built in memory and exported in one go: Usd.Stage.CreateNew refuses a layer that is already open.
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    root = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(root.GetPrim())
    mesh = UsdGeom.Mesh.Define(stage, f"/World/{name}")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(v.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(f.shape[0], 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(f.astype(np.int32).ravel()))
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*v.min(axis=0).tolist()), Gf.Vec3f(*v.max(axis=0).tolist())]))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)  # counter-clockwise seen from outside
    if not stage.GetRootLayer().Export(str(path)):
        raise OSError(f"usd-core could not write {path}")
