"""A ray tracer of the ice and water surfaces in Warp (``wp.Mesh`` ray queries, CPU and CUDA).

The surfaces are the metaball iso-surfaces the project already extracts (``sim.particle_surface``: marching cubes
of the particles' smoothed field), one triangle mesh per medium; the scene adds a ground plane under them and a sky.
Per pixel (``samples`` x ``samples`` rays on a regular sub-grid, averaged):

* The camera ray meets the nearest surface or the ground. At a surface (vertex normals interpolated over the face,
  so the faceting of marching cubes does not show) the medium's Fresnel reflectance (Schlick's approximation,
  from its refractive index) splits the light: the reflected ray fetches the sky or the ground (a surface behind it
  counts as the medium's lit body colour), and the refracted ray (Snell's law) crosses the medium to where it leaves
  it (a second ray query from inside; total internal reflection keeps it inside, at most MAX_INSIDE times),
  attenuated by Beer-Lambert absorption per colour channel over the path length, and leaves refracted into the sky
  or onto the ground behind. That is refraction-like transmission: what lies behind the ice shows through it,
  displaced and tinted by its thickness.
* A frosty diffuse term (Lambert toward the light, a few percent) keeps the shape readable where the ice is clear.
* The ground is lit by the light with a shadow ray toward it: a surface in the way lets through its
  transmission (ice casts a soft blue shadow, not a black one); plus a sky ambient term. Rays that leave the scene
  see a vertical sky gradient.

Cost grows with pixels x samples x (a few ray queries each); :func:`raytrace` launches the image in bands of
rows, split over the CPU's cores, with a progress bar over the bands.
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

from sim.kernels import cpu_threads

__all__ = ["Camera", "MEDIA", "Medium", "raytrace", "surface_meshes", "vertex_normals"]

#: Most internal reflections a refracted ray takes before its leftover light is dropped
MAX_INSIDE = 3
#: Offset [m] along a ray when it starts again from a surface (above float32's rounding at scene scale)
EPS = 2.0e-5


@dataclasses.dataclass(frozen=True)
class Medium:
    """Optical constants of a medium: refractive index, Beer-Lambert absorption [1/m] per RGB channel (what it
    takes from red, green, blue per metre), and the lit body colour seen where a secondary ray meets it."""

    ior: float
    absorption: tuple[float, float, float]
    body: tuple[float, float, float]
    frost: float


#: Ice (n = 1.31, absorbing red most: blue in thick ice; exaggerated x 30 so that centimetres show it, and slightly
#: frosted) and melt water (n = 1.33, clearer)
MEDIA = {"ice": Medium(1.31, (28.0, 9.0, 4.0), (0.78, 0.90, 1.00), 0.25),
         "water": Medium(1.33, (20.0, 6.0, 2.5), (0.35, 0.60, 0.90), 0.02)}


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera at ``elevation`` and ``azimuth`` [deg] from the target point ``look_at`` [m], ``distance``
    [m] away, with a vertical field of view ``fov`` [deg]; None fields are fitted to the scene (its bounding
    box's centre and a distance that frames it)."""

    elevation: float = 35.0
    azimuth: float = -60.0
    fov: float = 35.0
    look_at: tuple[float, float, float] | None = None
    distance: float | None = None

    def frame(self, lo: np.ndarray, hi: np.ndarray, aspect: float) -> tuple[np.ndarray, ...]:
        """(eye, forward, right, up) [m] for a scene spanning lo..hi, the image's width / height ``aspect``."""
        target = 0.5 * (lo + hi) if self.look_at is None else np.asarray(self.look_at, np.float64)
        el, az = math.radians(self.elevation), math.radians(self.azimuth)
        back = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])  # target -> eye
        fwd = -back
        right = np.cross(fwd, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        dist = self.distance
        if dist is None:  # the nearest distance at which the box's 8 corners fit the frame, and 8 % to spare
            tan_half = math.tan(math.radians(self.fov) / 2.0)
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
            rel = corners - target
            depth = rel @ fwd  # along the view, from the target
            need = np.maximum(np.abs(rel @ right) / (tan_half * aspect), np.abs(rel @ up) / tan_half) - depth
            dist = 1.08 * float(need.max())
        eye = target + dist * back
        return eye, fwd, right, up


@wp.struct
class Scene:
    mesh: wp.uint64
    normals: wp.array[wp.vec3]
    indices: wp.array[int]
    face_medium: wp.array[int]
    ior: wp.array[float]
    absorption: wp.array[wp.vec3]
    body: wp.array[wp.vec3]
    frost: wp.array[float]
    ground_z: float
    ground_rgb: wp.vec3
    checker: float
    light: wp.vec3
    light_rgb: wp.vec3
    sky_top: wp.vec3
    sky_horizon: wp.vec3
    far: float


@wp.func
def sky(s: Scene, d: wp.vec3):
    """The sky's colour in direction d (a vertical gradient, the horizon's below it)."""
    u = wp.clamp(d[2], 0.0, 1.0)
    return s.sky_horizon * (1.0 - u) + s.sky_top * u


@wp.func
def surface_normal(s: Scene, face: int, u: float, v: float):
    """The vertex normals of ``face`` interpolated at barycentric (u, v) (Warp's convention: u p0 + v p1 + (1 - u
    - v) p2), unit length."""
    n = (u * s.normals[s.indices[3 * face]] + v * s.normals[s.indices[3 * face + 1]]
         + (1.0 - u - v) * s.normals[s.indices[3 * face + 2]])
    return wp.normalize(n)


@wp.func
def light_through(s: Scene, p: wp.vec3):
    """The share of the light that reaches p (RGB): 1 in the open; through a medium in the way, its
    transmission by its absorption over a nominal 5 mm, halved (ice casts a soft tinted shadow, not a black one)."""
    shade = wp.vec3(1.0, 1.0, 1.0)
    q = wp.mesh_query_ray(s.mesh, p, s.light, s.far)
    if q.result:
        m = s.face_medium[q.face]
        a = s.absorption[m] * 0.005
        shade = wp.vec3(wp.exp(-a[0]), wp.exp(-a[1]), wp.exp(-a[2])) * 0.5
    return shade


@wp.func
def ground_colour(s: Scene, p: wp.vec3):
    """The lit ground at p (a faint checker of ``s.checker`` squares, which shows what refraction displaces): the
    light through whatever lies toward it, plus the sky's ambient light."""
    shade = light_through(s, p + wp.vec3(0.0, 0.0, EPS))
    lam = wp.max(s.light[2], 0.0)
    ix = int(wp.floor(p[0] / s.checker))
    iy = int(wp.floor(p[1] / s.checker))
    tone = float(1.0)
    if (ix + iy) % 2 != 0:
        tone = 0.86
    return wp.cw_mul(s.ground_rgb * tone, wp.cw_mul(s.light_rgb, shade) * lam + s.sky_horizon * 0.35)


@wp.func
def environment(s: Scene, o: wp.vec3, d: wp.vec3):
    """What a ray from o along d sees, secondary rays' level: a surface as its medium's body colour lit by the
    light, else the ground below the horizon, else the sky."""
    q = wp.mesh_query_ray(s.mesh, o, d, s.far)
    t_ground = float(1.0e30)
    if d[2] < 0.0:
        t_ground = (s.ground_z - o[2]) / d[2]
    if q.result and q.t < t_ground:
        m = s.face_medium[q.face]
        n = surface_normal(s, q.face, q.u, q.v)
        lam = wp.abs(wp.dot(n, s.light))
        return wp.cw_mul(s.body[m], s.light_rgb * (0.35 + 0.5 * lam) + s.sky_top * 0.25)
    if t_ground < 1.0e29 and t_ground > 0.0:
        return ground_colour(s, o + d * t_ground)
    return sky(s, d)


@wp.func
def refract(d: wp.vec3, n: wp.vec3, eta: float):
    """Snell's law for unit d onto unit n facing it (dot(d, n) < 0), eta = n_from / n_to: (direction, 1), or
    (zero, 0) at total internal reflection."""
    c = -wp.dot(d, n)
    k = 1.0 - eta * eta * (1.0 - c * c)
    if k < 0.0:
        return wp.vec3(0.0, 0.0, 0.0), 0.0
    return wp.normalize(d * eta + n * (eta * c - wp.sqrt(k))), 1.0


@wp.func
def schlick(cos_i: float, ior: float):
    f0 = (ior - 1.0) / (ior + 1.0)
    f0 = f0 * f0
    x = 1.0 - wp.clamp(cos_i, 0.0, 1.0)
    return f0 + (1.0 - f0) * x * x * x * x * x


@wp.func
def shade_ray(s: Scene, o: wp.vec3, d: wp.vec3):
    """The colour a camera ray from o along unit d sees (module docstring)."""
    q = wp.mesh_query_ray(s.mesh, o, d, s.far)
    t_ground = float(1.0e30)
    if d[2] < 0.0:
        t_ground = (s.ground_z - o[2]) / d[2]
    if not (q.result and q.t < t_ground):
        if t_ground < 1.0e29 and t_ground > 0.0:
            return ground_colour(s, o + d * t_ground)
        return sky(s, d)
    m = s.face_medium[q.face]
    ior = s.ior[m]
    p = o + d * q.t
    n = surface_normal(s, q.face, q.u, q.v)
    if wp.dot(n, d) > 0.0:  # seen from inside an open mesh: take the face as facing the ray
        n = -n
    cos_i = -wp.dot(d, n)
    fr = schlick(cos_i, ior)
    r = d + n * (2.0 * cos_i)
    colour = environment(s, p + n * EPS, r) * fr
    # frosty diffuse light on the face and the light's highlight, both through whatever lies toward the light
    lam = wp.max(wp.dot(n, s.light), 0.0)
    lit = wp.cw_mul(s.light_rgb, light_through(s, p + n * EPS))
    hv = wp.normalize(s.light - d)
    spec = wp.pow(wp.max(wp.dot(n, hv), 0.0), 180.0) * 1.5 * fr / schlick(1.0, ior)
    colour += wp.cw_mul(s.body[m], lit) * (s.frost[m] * lam) + lit * spec
    # transmission: into the medium, across it, out
    t_dir, ok = refract(d, n, 1.0 / ior)
    weight = wp.vec3(1.0 - fr, 1.0 - fr, 1.0 - fr)
    if ok > 0.5:
        pos = p - n * EPS
        dir = t_dir
        out = int(0)
        for _bounce in range(MAX_INSIDE):
            if out == 0:
                qi = wp.mesh_query_ray(s.mesh, pos, dir, s.far)
                if not qi.result:  # an open mesh: leave here
                    out = 2
                else:
                    a = s.absorption[m] * qi.t
                    weight = wp.cw_mul(weight, wp.vec3(wp.exp(-a[0]), wp.exp(-a[1]), wp.exp(-a[2])))
                    ni = surface_normal(s, qi.face, qi.u, qi.v)
                    if wp.dot(ni, dir) < 0.0:
                        ni = -ni  # the outward normal, along the ray
                    ep = pos + dir * qi.t
                    e_dir, e_ok = refract(dir, -ni, ior)
                    if e_ok > 0.5:
                        fe = schlick(wp.dot(e_dir, ni), ior)
                        weight = weight * (1.0 - fe)
                        pos = ep + ni * EPS
                        dir = e_dir
                        out = 1
                    else:  # total internal reflection
                        dir = dir - ni * (2.0 * wp.dot(dir, ni))
                        pos = ep - ni * EPS
        if out > 0:
            colour += wp.cw_mul(weight, environment(s, pos, dir))
    return colour


@wp.kernel
def trace_pixels(s: Scene, row0: int, eye: wp.vec3, fwd: wp.vec3, right: wp.vec3, up: wp.vec3, tan_half: float,
                 samples: int,
                 # Out:
                 image: wp.array3d[float]):
    """Pixel (row0 + r, c) of the image: ``samples`` x ``samples`` camera rays on a regular sub-grid, averaged."""
    r0, c = wp.tid()
    r = r0 + row0
    h = image.shape[0]
    w = image.shape[1]
    aspect = float(w) / float(h)
    acc = wp.vec3(0.0, 0.0, 0.0)
    for sy in range(samples):
        for sx in range(samples):
            px = (float(c) + (float(sx) + 0.5) / float(samples)) / float(w) * 2.0 - 1.0
            py = 1.0 - (float(r) + (float(sy) + 0.5) / float(samples)) / float(h) * 2.0
            d = wp.normalize(fwd + right * (px * tan_half * aspect) + up * (py * tan_half))
            acc += shade_ray(s, eye, d)
    acc = acc / float(samples * samples)
    for ch in range(3):
        image[r, c, ch] = acc[ch]


def surface_meshes(sim, world: int = 0) -> dict:
    """Medium name -> (vertices, faces) of each MEDIA medium's surface in one world of a simulation
    (``sim.particle_surface``, marching cubes of the particles' field), the empty ones left out: what
    :func:`raytrace` takes."""
    from sim.surface import particle_surface

    out = {}
    for medium in MEDIA:
        v, f = particle_surface(sim, media=(medium,), world=world)
        if len(f):
            out[medium] = (v, f)
    return out


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V, 3), unit length (faces counter-clockwise seen from outside)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # twice the area, outward
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)


def raytrace(meshes: dict, size: tuple[int, int] = (640, 480), *, camera: Camera | None = None,
             samples: int = 2, ground_z: float | None = None, light=(-0.45, -0.35, 0.82), device: str | None = None,
             progress: bool = True, band_rows: int = 16, checker: float = 0.01) -> np.ndarray:
    """Ray-traced image of surface meshes (module docstring).

    Args:
        meshes: medium name (a key of :data:`MEDIA`) -> (vertices (V, 3) [m], faces (F, 3)), e.g. from
            ``sim.particle_surface(sim, media=("ice",))``; empty meshes are left out.
        size: (width, height) [px].
        camera: the view (default :class:`Camera`, fitted to the meshes).
        samples: rays per pixel along each axis (samples^2 per pixel).
        ground_z: height of the ground plane [m] (default: the meshes' lowest point).
        light: direction toward the light (normalised here).
        device: Warp device (default: Warp's).
        progress: a tqdm bar over the bands of rows.
        band_rows: rows per launch (the progress bar's step).
        checker: side [m] of the ground's checker squares.

    Returns:
        (height, width, 3) uint8 RGB.
    """
    width, height = (int(v) for v in size)
    if width < 8 or height < 8:
        raise ValueError(f"size must be at least 8 x 8 pixels, got {size!r}")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or not 1 <= samples <= 8:
        raise ValueError(f"samples must be an int in [1, 8] (rays per pixel per axis), got {samples!r}")
    unknown = set(meshes) - set(MEDIA)
    if unknown:
        raise ValueError(f"unknown medium {sorted(unknown)}; valid: {sorted(MEDIA)}")
    names = [k for k in MEDIA if k in meshes and len(np.asarray(meshes[k][1]))]
    if not names:
        raise ValueError("raytrace needs at least one non-empty mesh")
    verts, faces, medium = [], [], []
    base = 0
    for name in names:
        v = np.asarray(meshes[name][0], np.float64).reshape(-1, 3)
        f = np.asarray(meshes[name][1], np.int64).reshape(-1, 3)
        if f.min() < 0 or f.max() >= len(v):
            raise ValueError(f"{name} mesh: face indices must lie in [0, {len(v)})")
        verts.append(v)
        faces.append(f + base)
        medium.append(np.full(len(f), list(MEDIA).index(name)))
        base += len(v)
    v = np.concatenate(verts)
    f = np.concatenate(faces)
    lo, hi = v.min(axis=0), v.max(axis=0)
    gz = float(lo[2]) if ground_z is None else float(ground_z)
    dev = wp.get_device(device)
    points = wp.array(v.astype(np.float32), dtype=wp.vec3, device=dev)
    indices = wp.array(f.reshape(-1).astype(np.int32), dtype=int, device=dev)
    mesh = wp.Mesh(points=points, indices=indices)
    ld = np.asarray(light, np.float64)
    ld = ld / np.linalg.norm(ld)
    s = Scene()
    s.mesh = mesh.id
    s.normals = wp.array(vertex_normals(v, f).astype(np.float32), dtype=wp.vec3, device=dev)
    s.indices = indices
    s.face_medium = wp.array(np.concatenate(medium).astype(np.int32), dtype=int, device=dev)
    table = list(MEDIA.values())
    s.ior = wp.array([m.ior for m in table], dtype=float, device=dev)
    s.absorption = wp.array([m.absorption for m in table], dtype=wp.vec3, device=dev)
    s.body = wp.array([m.body for m in table], dtype=wp.vec3, device=dev)
    s.frost = wp.array([m.frost for m in table], dtype=float, device=dev)
    s.ground_z = gz
    s.ground_rgb = wp.vec3(0.62, 0.60, 0.57)
    s.checker = float(checker)
    s.light = wp.vec3(*ld)
    s.light_rgb = wp.vec3(1.0, 0.97, 0.92)
    s.sky_top = wp.vec3(0.38, 0.55, 0.82)
    s.sky_horizon = wp.vec3(0.86, 0.90, 0.96)
    s.far = float(10.0 * np.linalg.norm(hi - lo) + 1.0)
    eye, fwd, right, up = (camera or Camera()).frame(lo, hi, width / height)
    tan_half = math.tan(math.radians((camera or Camera()).fov) / 2.0)
    image = wp.zeros((height, width, 3), dtype=float, device=dev)
    args = [wp.vec3(*eye), wp.vec3(*fwd), wp.vec3(*right), wp.vec3(*up), float(tan_half), int(samples)]

    def band(r0: int, r1: int) -> None:
        wp.launch(trace_pixels, (r1 - r0, width), inputs=[s, r0, *args], outputs=[image], device=dev)

    bands = [(r, min(r + band_rows, height)) for r in range(0, height, band_rows)]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(bands), desc="ray tracing", unit="band", leave=False)
    band(*bands[0])  # on this thread first: loads the kernel's module once
    if bar is not None:
        bar.update(1)
    n_threads = cpu_threads() if dev.is_cpu else 1
    if n_threads > 1 and len(bands) > 1:  # Warp runs a CPU launch on one thread and releases the GIL
        with ThreadPoolExecutor(n_threads) as pool:
            for fut in [pool.submit(band, *b) for b in bands[1:]]:
                fut.result()
                if bar is not None:
                    bar.update(1)
    else:
        for b in bands[1:]:
            band(*b)
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    rgb = image.numpy()
    # a gentle tone curve: gamma 2.2 on linear light
    return (np.clip(rgb, 0.0, 1.0) ** (1.0 / 2.2) * 255.0 + 0.5).astype(np.uint8)
