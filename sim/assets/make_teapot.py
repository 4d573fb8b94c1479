"""Write ``teapot.obj``: a small procedural teapot with thin parts, for the paper's Fig 7 scene (an ice teapot melting
in hot air, its "ear" -- the handle -- and spout going first).

Not the Utah teapot (no copy of its patch data was at hand offline): this one is built from NumPy alone, in
metres, +z up, the spout toward +x, standing on z = 0 (about 103 x 64 x 58 mm, 930 vertices, 1,848 triangles):

* body + lid + knob: one closed surface of revolution of a profile;
* spout: a tapering tube (radius 7 -> 3 mm) swept along a cubic Bezier curve, closed at both ends;
* handle: a flat elliptical tube (2.5 x 4 mm semi-axes) swept along a C-shaped Bezier curve.

Each part is closed and outward-oriented, but the parts are only overlapped, not fused: the file is a deliberately
non-manifold union, the kind of mesh a modelling tool exports, which the winding-number voxeliser fills correctly
(overlaps have winding number 2, still > 1/2). Run ``python sim/assets/make_teapot.py`` to regenerate it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MM = 1e-3

# Profile (radius, height) [mm] from the bottom centre up to the knob's top: base, belly, shoulder, lid, knob.
PROFILE = [(0, 0), (22, 0), (26, 1.5), (29.5, 6), (31.5, 13), (32, 20), (31, 27), (28.5, 33), (24.5, 38),
           (20, 41.5), (19, 43), (16, 46), (11, 48.3), (5, 49.5), (3, 50.3), (4.5, 51.5), (5.5, 53.5),
           (5, 55.5), (3.5, 57), (0, 57.8)]


def revolve(profile, n: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """Closed surface of revolution about z of a profile that starts and ends on the axis (r = 0)."""
    rz = np.asarray(profile, np.float64) * MM
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    inner = rz[1:-1]
    rings = np.stack([inner[:, :1] * np.cos(t), inner[:, :1] * np.sin(t), np.repeat(inner[:, 1:], n, axis=1)], -1)
    v = np.concatenate([[[0, 0, rz[0, 1]]], rings.reshape(-1, 3), [[0, 0, rz[-1, 1]]]])
    return v, _tube_faces(len(inner), n, 0, len(v) - 1, offset=1)


def sweep(ctrl, radius_a, radius_b, n_rings: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Closed tube along a cubic Bezier curve in the xz-plane; elliptical cross-section with semi-axes
    radius_a(s) in the curve's plane and radius_b(s) along y [mm], s in [0, 1] along the curve."""
    p = np.asarray(ctrl, np.float64) * MM
    s = np.linspace(0.0, 1.0, n_rings)[:, None]
    c = ((1 - s) ** 3) * p[0] + 3 * ((1 - s) ** 2) * s * p[1] + 3 * (1 - s) * s**2 * p[2] + s**3 * p[3]
    d = 3 * ((1 - s) ** 2) * (p[1] - p[0]) + 6 * (1 - s) * s * (p[2] - p[1]) + 3 * s**2 * (p[3] - p[2])
    tangent = d / np.linalg.norm(d, axis=1, keepdims=True)
    y = np.array([0.0, 1.0, 0.0])
    normal = np.cross(tangent, y)
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ra, rb = radius_a(s) * MM, radius_b(s) * MM  # (n_rings, 1)
    rings = (c[:, None, :] + (ra * np.cos(t))[..., None] * normal[:, None, :]
             + (rb * np.sin(t))[..., None] * y[None, None, :])
    v = np.concatenate([c[:1], rings.reshape(-1, 3), c[-1:]])
    return v, _tube_faces(n_rings, n, 0, len(v) - 1, offset=1)


def _tube_faces(n_rings: int, n: int, start: int, end: int, offset: int) -> np.ndarray:
    """Triangles of rings of n vertices (from index ``offset``) closed by fans to the ``start`` and ``end`` poles."""
    f = []
    for k in range(n):
        f.append((start, offset + (k + 1) % n, offset + k))
        last = offset + (n_rings - 1) * n
        f.append((end, last + k, last + (k + 1) % n))
    for r in range(n_rings - 1):
        a, b = offset + r * n, offset + (r + 1) * n
        for k in range(n):
            k1 = (k + 1) % n
            f.append((a + k, a + k1, b + k1))
            f.append((a + k, b + k1, b + k))
    return np.asarray(f, np.int64)


def _outward(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Flip a closed part's faces if its signed volume is negative (normals pointing in)."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return f if np.einsum("ij,ij->i", a, np.cross(b, c)).sum() > 0 else f[:, ::-1].copy()


def teapot() -> tuple[np.ndarray, np.ndarray]:
    """Vertices [m] and triangles of the procedural teapot (module docstring)."""
    parts = [
        revolve(PROFILE, 32),
        sweep([(20, 0, 12), (40, 0, 13), (41, 0, 34), (54, 0, 44)], lambda s: 7.0 - 4.0 * s,
              lambda s: 7.0 - 4.0 * s, 14, 12),
        sweep([(-24, 0, 36), (-53, 0, 42), (-51, 0, 5), (-24, 0, 10)], lambda s: 2.5 + 0 * s,
              lambda s: 4.0 + 0 * s, 18, 10),
    ]
    vs, fs, base = [], [], 0
    for v, f in parts:
        vs.append(v)
        fs.append(_outward(v, f) + base)
        base += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def write_obj(path: Path, v: np.ndarray, f: np.ndarray) -> None:
    lines = ["# Procedural teapot for icecarve (sim/assets/make_teapot.py); units: metres, +z up; public domain (CC0)"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    out = Path(__file__).with_name("teapot.obj")
    write_obj(out, *teapot())
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KB)")
