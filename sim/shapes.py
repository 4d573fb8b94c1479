"""User meshes -> particles: robust voxelisation by the generalised winding number, and the shipped mesh assets.

Inside-ness is the generalised winding number [Jacobson, Kavan & Sorkine-Hornung 2013, "Robust inside-outside
segmentation using generalized winding numbers"]: for a point p and a triangle mesh,

    w(p) = 1 / (4 pi) sum_f Omega_f(p)

where Omega_f is the signed solid angle [sr] that triangle f subtends at p, by the formula of Van Oosterom &
Strackee (1983) with a, b, c the triangle's corners relative to p:

    tan(Omega / 2) = a . (b x c) / (|a||b||c| + (a . b)|c| + (b . c)|a| + (c . a)|b|)

For a closed, outward-oriented mesh w is 1 inside and 0 outside; for a mesh with holes, gaps, duplicated or a few
flipped faces it stays a smooth, nearly-right field (a hole only blurs w near the hole), where the parity of ray
crossings would flip whole columns of points. A point counts as inside where |w| > 1/2 (Jacobson et al. use
w > 1/2; taking |w| also accepts a mesh whose faces are all inverted, as some exporters write them).

Cost: one Warp thread per lattice point sums over every triangle, O(points x triangles) with no acceleration
structure -- fine for small meshes (a few thousand triangles over ~10^5 lattice sites takes seconds on one CPU
core); for large meshes decimate them first, or use a hierarchical "fast winding number" [Barill et al. 2018].

Reading mesh files needs trimesh (the optional ``mesh`` extra: ``pip install icecarve[mesh]``); a
``(vertices, faces)`` pair of arrays needs nothing beyond NumPy and Warp.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import warp as wp

from .kernels import MODULE_OPTIONS, PI

wp.set_module_options(MODULE_OPTIONS)  # no adjoints, lean launches (see sim.kernels)

__all__ = ["ASSETS", "DEFAULT_MAX_PARTICLES", "MESH_FILE_SUFFIXES", "asset_path", "load_mesh", "voxelize_mesh",
           "winding_numbers"]

#: Directory of the mesh assets shipped with the package.
ASSETS = Path(__file__).parent / "assets"

#: Default cap on the particles one mesh may become (a guard against a mesh in millimetres read as metres).
DEFAULT_MAX_PARTICLES = 500_000

#: Mesh file suffixes :func:`load_mesh` reads (through trimesh).
MESH_FILE_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")
_FORMATS = ", ".join(MESH_FILE_SUFFIXES)


@wp.kernel
def winding_number_kernel(
    points: wp.array[wp.vec3],
    vertices: wp.array[wp.vec3],
    faces: wp.array2d[wp.int32],
    # Out:
    winding: wp.array[float],
):
    """Generalised winding number w(p) = sum_f Omega_f(p) / (4 pi) of each point (module docstring).

    One thread per point loops over all triangles and writes only its own slot (no atomics: repeatable).
    atan2 keeps the full (-pi, pi] range of Omega / 2, so triangles seen from behind or edge-on are exact.
    """
    i = wp.tid()
    p = points[i]
    total = float(0.0)
    for t in range(faces.shape[0]):
        a = vertices[faces[t, 0]] - p
        b = vertices[faces[t, 1]] - p
        c = vertices[faces[t, 2]] - p
        la = wp.length(a)
        lb = wp.length(b)
        lc = wp.length(c)
        num = wp.dot(a, wp.cross(b, c))
        den = la * lb * lc + wp.dot(a, b) * lc + wp.dot(b, c) * la + wp.dot(c, a) * lb
        total += 2.0 * wp.atan2(num, den)
    winding[i] = total / (4.0 * PI)


def asset_path(name: str) -> Path:
    """Path of a mesh shipped in ``sim/assets`` by its name (``"teapot"``) or file name (``"teapot.obj"``)."""
    available = sorted(p.name for p in ASSETS.glob("*.obj"))
    for cand in (str(name), f"{name}.obj"):
        if cand in available:
            return ASSETS / cand
    raise FileNotFoundError(f"no mesh asset {name!r} in {ASSETS}; available: {', '.join(available) or 'none'}")


def load_mesh(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float64 and triangles (F, 3) int64 of a mesh file, a trimesh object or a (V, F) pair.

    Files are read with trimesh (``force="mesh"``: a file of several objects becomes one mesh; ``process=False``:
    vertices are not merged or reordered, which the winding number does not need). The mesh is checked, not
    repaired: it may have holes, duplicated or flipped faces.

    Raises:
        FileNotFoundError: the path does not exist or is not a file.
        ValueError: the file cannot be read, or the mesh has no faces, non-finite vertices or bad face indices.
        ImportError: reading a file without trimesh installed.
    """
    where = "the mesh"
    if isinstance(mesh, (str, Path)):
        path = Path(mesh).expanduser()
        where = f"the mesh in {path}"
        if not path.exists():
            raise FileNotFoundError(f"mesh file not found: {path} (give a path to a mesh file: {_FORMATS})")
        if not path.is_file():
            raise FileNotFoundError(f"mesh path is not a file: {path} (give a path to a mesh file: {_FORMATS})")
        if path.suffix.lower() not in MESH_FILE_SUFFIXES:
            raise ValueError(f"cannot read {path}: unknown mesh format {path.suffix or '(no suffix)'!r}; "
                             f"valid: {_FORMATS}")
        try:
            import trimesh
        except ImportError as exc:
            raise ImportError("reading mesh files needs trimesh: pip install trimesh (or pip install icecarve[mesh])"
                              ) from exc
        try:
            mesh = trimesh.load(str(path), force="mesh", process=False)
        except Exception as exc:  # trimesh raises many types for corrupt files; report them all the same way
            raise ValueError(f"cannot read mesh file {path}: {type(exc).__name__}: {exc} (valid: {_FORMATS})"
                             ) from exc
    if hasattr(mesh, "to_mesh") and not hasattr(mesh, "faces"):  # a trimesh.Scene: all its geometry in one mesh
        mesh = mesh.to_mesh()
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    else:
        try:
            v, f = mesh
        except (TypeError, ValueError) as exc:
            raise ValueError(f"mesh must be a file path, a trimesh.Trimesh or a (vertices, faces) pair, got "
                             f"{type(mesh).__name__}") from exc
        v, f = np.asarray(v), np.asarray(f)
    if f.size == 0:
        raise ValueError(f"{where} has no faces (an empty file, a point cloud or only lines?): nothing to fill")
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"{where}: vertices must have shape (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"{where}: faces must be integer triangles of shape (F, 3), got {f.dtype} {f.shape}")
    v = v.astype(np.float64)
    if not np.isfinite(v).all():
        bad = int((~np.isfinite(v).all(axis=1)).sum())
        raise ValueError(f"{where} has {bad} non-finite (NaN or inf) vertices")
    if f.min() < 0 or f.max() >= v.shape[0]:
        raise ValueError(f"{where}: face indices must be in [0, {v.shape[0]}), got [{f.min()}, {f.max()}]")
    return v, f.astype(np.int64)


def winding_numbers(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                    device: str | None = None) -> np.ndarray:
    """Generalised winding number (n,) of each point (n, 3) w.r.t. a triangle mesh (module docstring)."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    v = np.asarray(vertices, np.float64)
    if pts.shape[0] == 0:
        return np.zeros(0)
    # float32 on the device: centre everything on the mesh first, so that a mesh far from the origin loses no
    # precision (w depends only on differences).
    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
    dev = wp.get_device(device)
    p_d = wp.array((pts - centre).astype(np.float32), dtype=wp.vec3, device=dev)
    v_d = wp.array((v - centre).astype(np.float32), dtype=wp.vec3, device=dev)
    f_d = wp.array(np.asarray(faces, np.int32).reshape(-1, 3), dtype=wp.int32, device=dev)
    out = wp.empty(pts.shape[0], dtype=wp.float32, device=dev)
    wp.launch(winding_number_kernel, pts.shape[0], inputs=[p_d, v_d, f_d], outputs=[out], device=dev)
    return out.numpy().astype(np.float64)


def _scale3(scale) -> np.ndarray:
    if scale is None:
        return np.ones(3)
    s = np.asarray(scale, np.float64).reshape(-1)
    if s.size == 1:
        s = np.repeat(s, 3)
    if s.size != 3 or not np.isfinite(s).all() or (s <= 0).any():
        raise ValueError(f"scale must be a positive number or 3 positive numbers (mesh units -> m), got {scale!r}")
    return s


def voxelize_mesh(mesh, spacing: float, origin=None, scale=None, max_particles: int = DEFAULT_MAX_PARTICLES,
                  device: str | None = None) -> np.ndarray:
    """Lattice points [m] inside a triangle mesh, by the generalised winding number (module docstring).

    The lattice is simple cubic with sites at origin + (i + 1/2) spacing for integer i (the convention of
    :class:`sim.SceneBuilder`, whose lattice is anchored at the tank's lower corner), restricted to the mesh's
    bounding box. The mesh is used in its own coordinates times ``scale``; place it by moving the origin, or
    use :meth:`sim.SceneBuilder.add_mesh`, which positions it in the tank.

    Args:
        mesh: a file path (anything trimesh reads: .obj, .stl, .ply, .off, .glb), a ``trimesh.Trimesh``, or a
            ``(vertices (V, 3), faces (F, 3))`` pair. Need not be watertight.
        spacing: lattice spacing dx [m].
        origin: (3,) lattice anchor [m]; default: the lower corner of the scaled mesh's bounding box.
        scale: mesh units -> metres, a number or (sx, sy, sz); default 1 (the mesh is in metres).
        max_particles: refuse meshes that would give more points than this.
        device: Warp device for the winding-number kernel (default: Warp's).

    Returns:
        (n, 3) float64 lattice points inside the mesh, in lattice order (x slowest, z fastest).

    Raises:
        FileNotFoundError, ValueError, ImportError: see :func:`load_mesh`; ValueError also when the mesh gives
        no points at this spacing (too small) or more than ``max_particles`` (too large); both say the mesh's
        size and the spacing.
    """
    v, f = load_mesh(mesh)
    if not (isinstance(spacing, (int, float)) and math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a positive length [m], got {spacing!r}")
    if isinstance(max_particles, bool) or not isinstance(max_particles, (int, np.integer)) or max_particles < 1:
        raise ValueError(f"max_particles must be a positive integer, got {max_particles!r}")
    v = v * _scale3(scale)
    lo, hi = v.min(axis=0), v.max(axis=0)
    size = hi - lo
    o = lo if origin is None else np.asarray(origin, np.float64).reshape(-1)
    if o.shape != (3,) or not np.isfinite(o).all():
        raise ValueError(f"origin must be 3 finite numbers [m], got {origin!r}")
    dims = "x".join(f"{s:.4g}" for s in size)
    first = np.ceil((lo - o) / spacing - 0.5 - 1e-6).astype(np.int64)
    last = np.floor((hi - o) / spacing - 0.5 + 1e-6).astype(np.int64)
    counts = np.maximum(last - first + 1, 0)
    n_sites = int(np.prod(counts))
    fix = (f"use a larger spacing or a smaller scale (it grows as (size / spacing)^3), or raise max_particles "
           f"(now {max_particles:,})")
    # Early out before the O(sites x triangles) kernel: a mesh that would clearly be too large, estimated from
    # its enclosed volume (divergence theorem) or from a bounding box far larger than the cap.
    a, b, c = v[f[:, 0]] - lo, v[f[:, 1]] - lo, v[f[:, 2]] - lo
    est = abs(float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0) / spacing**3
    if est > 2 * max_particles or n_sites > 64 * max_particles:
        raise ValueError(f"mesh too large: {dims} m at spacing {spacing} m would give about "
                         f"{max(est, n_sites / 64):,.0f} particles, more than max_particles={max_particles:,}; {fix}")
    if n_sites == 0:
        raise ValueError(f"mesh too small: {dims} m at spacing {spacing} m holds no lattice site; use a larger "
                         f"scale or a smaller spacing")
    axes = [o[k] + (np.arange(first[k], last[k] + 1) + 0.5) * spacing for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.abs(winding_numbers(grid, v, f, device)) > 0.5
    pts = grid[inside]
    if pts.shape[0] == 0:
        raise ValueError(f"mesh too small: {dims} m at spacing {spacing} m gives no particle (no lattice site "
                         f"lies inside it); use a larger scale or a smaller spacing")
    if pts.shape[0] > max_particles:
        raise ValueError(f"mesh too large: {dims} m at spacing {spacing} m gives {pts.shape[0]:,} particles, more "
                         f"than max_particles={max_particles:,}; {fix}")
    return pts
