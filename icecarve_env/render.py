"""Headless top-down renderer of the carved ice surface (numpy + scipy + Pillow, no OpenGL).

The surface is the iso-surface of the metaball field of the ice particles, :mod:`sim.surface`'s field: the one
marching cubes meshes (``sim.particle_surface``) and the top views of the scene frames (``icecarve_viz``) show.
For a camera looking straight down only the top sheet of that surface is visible, so instead of a triangle mesh
it is taken as a height field (:func:`sim.surface.height_map`): per (x, y) column, the highest z at which the
field crosses the iso-level, interpolated linearly between grid nodes, where a marching-cubes vertex on that
column's edge would lie.

Pipeline of one frame (all vectorised, no Python loop over particles):

1. Field. Each particle weighs its share of ice (:func:`sim.surface.particle_weights`: 1 - liquid fraction, 0
   when drained); the field phi = sum_j w_j dx^3 W(|x - x_j|, 2 dx) is sampled by a Warp kernel on a grid of
   ``spacing / pixels_per_particle`` over the block. The interior of an intact lattice reads ~1 and a flat face
   ~0.5 on the face itself, so iso-level 0.5 puts the surface of an intact block on the block's faces.
2. Height field of the iso-surface per column (see above); columns with no crossing are holes (melted through).
3. Shading on the grid: slopes from ``np.gradient``, soft cast shadows by marching the height field toward the
   light, and an ambient-occlusion term (how far a point lies below its blurred neighbourhood). Normals, depth and
   light factors are resampled to the image bilinearly (Phong-style smooth shading) and lit there with a Lambert +
   Blinn-Phong specular model. Colour follows the carved depth: frosty white on the intact top, blue at the target
   depth, deep blue below it.
4. Overlays with Pillow's ImageDraw: melt water as a translucent blue tint (water particles per column, blurred by
   the kernel's spread), the target outline (contour of the target mask at 0.5, orange with a dark halo), the
   emitters (discs grey -> red with power, a glow when on), a depth legend and optional text.

Cost: the field dominates on a CPU, where Warp runs one thread: it grows with the grid's nodes (the block's volume
over cell**3) times the ~200 particles each node looks at. Two grid cells per spacing (the default) resolve the
field, whose per-axis spread is 0.55 spacing; four cost eight times as much for a slightly crisper shading. On a
GPU the field takes well under a millisecond and the shading (image area) dominates.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp
from PIL import Image, ImageDraw, ImageFont
from scipy import ndimage
from skimage import measure

from sim import Material
from sim.surface import ISO, KERNEL_SPREAD, SMOOTHING, height_map, particle_weights

__all__ = ["SurfaceRenderer"]

_WATER = int(Material.WATER)

_KEY_RGB = np.array([1.00, 0.98, 0.95], np.float32)  # colour of the key light (slightly warm)
_SKY_RGB = np.array([0.80, 0.92, 1.10], np.float32)  # colour of the ambient light (cool)
_ICE_TOP = np.array([0.90, 0.96, 1.00], np.float32)  # albedo of the intact top face (frosty white)
_ICE_TARGET = np.array([0.50, 0.76, 0.96], np.float32)  # at the target depth
_ICE_DEEP = np.array([0.13, 0.38, 0.78], np.float32)  # at twice the target depth and below
_FLOOR = np.array([0.16, 0.19, 0.24], np.float32)  # seen through a hole melted through the block
_BACKGROUND_TOP = np.array([0.10, 0.12, 0.16], np.float32)
_BACKGROUND_BOTTOM = np.array([0.05, 0.06, 0.08], np.float32)
_WATER_RGB = np.array([0.10, 0.40, 0.85], np.float32)
_TARGET_RGB = (255, 140, 20)
#: Planes of the map stack the pixel kernel samples: slopes d/dx, d/dy, carved depth [m], light factor, ice
#: cover, water alpha
_GX, _GY, _DEPTH, _LIGHT, _COVER, _WATER_ALPHA = range(6)
_HALO_RGB = (25, 25, 30)


@wp.func
def _bilinear(maps: wp.array3d[float], plane: int, x: float, y: float):
    """Bilinear sample of a map plane at continuous node indices (x, y), clamped to the map."""
    nx = maps.shape[1]
    ny = maps.shape[2]
    xc = wp.clamp(x, 0.0, float(nx - 1))
    yc = wp.clamp(y, 0.0, float(ny - 1))
    i0 = wp.min(int(wp.floor(xc)), nx - 2)
    j0 = wp.min(int(wp.floor(yc)), ny - 2)
    fx = xc - float(i0)
    fy = yc - float(j0)
    a = maps[plane, i0, j0] * (1.0 - fx) + maps[plane, i0 + 1, j0] * fx
    b = maps[plane, i0, j0 + 1] * (1.0 - fx) + maps[plane, i0 + 1, j0 + 1] * fx
    return a * (1.0 - fy) + b * fy


@wp.kernel
def shade_pixels(
    maps: wp.array3d[float],
    box: wp.vec4,
    light: wp.vec3,
    half_vec: wp.vec3,
    lut_scale: float,
    lut: wp.array[wp.vec3],
    frost: wp.array2d[float],
    under: wp.array2d[wp.vec3],
    key_rgb: wp.vec3,
    sky_rgb: wp.vec3,
    water_rgb: wp.vec3,
    # Out:
    out: wp.array3d[wp.uint8],
):
    """One pixel (row r, column c) of the lit ice over the background (SurfaceRenderer, pipeline step 3): the map
    planes (_GX.._WATER_ALPHA, (6, mx, my)) sampled bilinearly at the pixel's centre (``box``: the view's left,
    top, right and bottom edges in map cells), a Lambert + Blinn-Phong model with the light
    factor (cast shadow, occlusion), the depth's albedo from ``lut`` (index depth x lut_scale), the frost texture,
    coverage over the floor and background (``under``) and the melt water's tint; written as uint8 RGB."""
    r, c = wp.tid()
    h = out.shape[0]
    w = out.shape[1]
    x = box[0] + (float(c) + 0.5) * (box[2] - box[0]) / float(w) - 0.5
    y = box[1] - (float(r) + 0.5) * (box[1] - box[3]) / float(h) - 0.5
    gx = _bilinear(maps, 0, x, y)
    gy = _bilinear(maps, 1, x, y)
    depth = _bilinear(maps, 2, x, y)
    lit = _bilinear(maps, 3, x, y)
    cover = wp.clamp(_bilinear(maps, 4, x, y), 0.0, 1.0)
    water = _bilinear(maps, 5, x, y)
    inv = 1.0 / wp.sqrt(gx * gx + gy * gy + 1.0)
    lam = wp.max((light[2] - light[0] * gx - light[1] * gy) * inv, 0.0)
    ndh = wp.max((half_vec[2] - half_vec[0] * gx - half_vec[1] * gy) * inv, 0.0)
    n2 = ndh * ndh
    n4 = n2 * n2
    n8 = n4 * n4
    n16 = n8 * n8
    n32 = n16 * n16
    n64 = n32 * n32
    spec = (0.40 * n64 + 0.08 * n8) * lit
    n_lut = lut.shape[0]
    k = int(wp.clamp(depth * lut_scale, 0.0, float(n_lut - 1)))
    albedo = lut[k]
    f = frost[r, c]
    key = 0.66 * lam * lit * f
    amb = (0.30 + 0.16 * lit) * f
    ice = wp.cw_mul(albedo, key * key_rgb + amb * sky_rgb) + wp.vec3(spec, spec, spec)
    bg = under[r, c]
    rgb = bg + (ice - bg) * cover
    if water > 0.0:
        alpha = 0.6 * (1.0 - wp.exp(-0.9 * water))
        rgb = rgb * (1.0 - alpha) + water_rgb * alpha
    for ch in range(3):
        out[r, c, ch] = wp.uint8(int(wp.clamp(rgb[ch] * 255.0 + 0.5, 0.0, 255.0)))


class SurfaceRenderer:
    """Top-down image of an ice block's carved top face, shaded from the simulated particles.

    The view is orthographic, looking down -z at the block's (x, y) face, +x to the right and +y up.

    Args:
        block_lo: lower corner (x, y, z) of the ice block [m].
        block_hi: upper corner (x, y, z) [m]; the carved face is z = block_hi[2].
        spacing: particle spacing dx [m].
        image_size: (height, width) of the returned image [px].
        pixels_per_particle: field grid cells per particle spacing (higher: crisper shading, slower).
        iso_level: iso-level of the metaball field (interior of an intact lattice ~1, flat face ~0.5).
        smoothing: kernel support of the metaball field [spacings], as in :func:`sim.surface.metaball_surface`.
        show_legend: draw the depth colour legend in the lower margin.
        device: Warp device that evaluates the field (default: Warp's).
    """

    def __init__(self, block_lo: tuple[float, float, float], block_hi: tuple[float, float, float], spacing: float,
                 image_size: tuple[int, int] = (384, 384), pixels_per_particle: int = 2, *, iso_level: float = ISO,
                 smoothing: float = SMOOTHING, show_legend: bool = True, device: str | None = None):
        self.lo = np.asarray(block_lo, np.float64)
        self.hi = np.asarray(block_hi, np.float64)
        if self.lo.shape != (3,) or self.hi.shape != (3,) or np.any(self.hi <= self.lo):
            raise ValueError(f"block_hi must exceed block_lo on every axis, got {block_lo!r}, {block_hi!r}")
        if not spacing > 0.0:
            raise ValueError(f"spacing must be > 0 [m], got {spacing!r}")
        if int(pixels_per_particle) < 1:
            raise ValueError(f"pixels_per_particle must be >= 1, got {pixels_per_particle!r}")
        self.height, self.width = (int(image_size[0]), int(image_size[1]))
        if self.height < 16 or self.width < 16:
            raise ValueError(f"image_size must be at least 16 x 16, got {image_size!r}")
        self.spacing = float(spacing)
        self.ppp = int(pixels_per_particle)
        self.iso = float(iso_level)
        self.smoothing = float(smoothing)
        self.device = device
        self.show_legend = bool(show_legend)
        self.cell = self.spacing / self.ppp
        self.sigma = KERNEL_SPREAD * self.smoothing * self.ppp  # the field's spread in grid cells

        # Field grid: the block plus a rim in which the field falls to 0 beyond its faces (the outer particles sit
        # half a spacing inside, and a particle's kernel ends at `smoothing` spacings).
        c = self.cell
        rim = int(math.ceil((self.smoothing - 0.5) * self.ppp)) + 1
        n_xy = np.ceil((self.hi[:2] - self.lo[:2]) / c - 1e-9).astype(int) + 2 * rim
        n_z = int(math.ceil((self.hi[2] - self.lo[2]) / c - 1e-9)) + rim
        self.f0 = np.array([self.lo[0] - rim * c, self.lo[1] - rim * c, self.lo[2]])
        self.fshape = (int(n_xy[0]), int(n_xy[1]), n_z)  # (x, y, z), z fastest

        # View: the block's top face centred with a margin, scale equal on both axes.
        ext = self.hi[:2] - self.lo[:2]
        margin = 0.09 * float(ext.max())
        self.scale = min(self.width / (ext[0] + 2 * margin), self.height / (ext[1] + 2 * margin))  # [px/m]
        centre = 0.5 * (self.lo[:2] + self.hi[:2])
        half = 0.5 * np.array([self.width, self.height]) / self.scale
        self.view_lo, self.view_hi = centre - half, centre + half

        # 2-D map grid: the field grid's columns, padded (aligned, same cell) to cover the whole view.
        pad_lo = np.maximum(np.ceil((self.f0[:2] - self.view_lo) / c).astype(int) + 1, 0)
        f_hi = self.f0[:2] + n_xy * c
        pad_hi = np.maximum(np.ceil((self.view_hi - f_hi) / c).astype(int) + 1, 0)
        self.map_pad = ((int(pad_lo[0]), int(pad_hi[0])), (int(pad_lo[1]), int(pad_hi[1])))
        self.m0 = self.f0[:2] - pad_lo * c
        self.mshape = (int(n_xy[0] + pad_lo[0] + pad_hi[0]), int(n_xy[1] + pad_lo[1] + pad_hi[1]))
        # the view's left, top, right and bottom edges in map cells (from m0, the map's lower corner)
        lo_c, hi_c = (self.view_lo - self.m0) / c, (self.view_hi - self.m0) / c
        self._map_box = (float(lo_c[0]), float(hi_c[1]), float(hi_c[0]), float(lo_c[1]))

        # Light from the upper left (-x, +y), 40 degrees above the horizon; the camera looks straight down.
        az, el = math.radians(135.0), math.radians(40.0)
        self.light = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)], np.float32)
        half_vec = self.light + np.array([0.0, 0.0, 1.0], np.float32)
        self.half_vec = half_vec / np.linalg.norm(half_vec)
        self._tan_el = math.tan(el)

        # Static layers: background gradient with the floor under the block's footprint, a faint frost texture,
        # and the albedo look-up table over carved depth u = depth / target depth in [0, 2].
        rows = np.linspace(0.0, 1.0, self.height, dtype=np.float32)[:, None, None]
        background = _BACKGROUND_TOP * (1 - rows) + _BACKGROUND_BOTTOM * rows
        foot = self._footprint()[..., None]
        self._under = np.ascontiguousarray(background * (1.0 - foot) + _FLOOR * foot, dtype=np.float32)
        rng = np.random.default_rng(12345)
        noise = rng.standard_normal((2, self.height, self.width)).astype(np.float32)
        fine = ndimage.gaussian_filter(noise[0], 1.0)
        coarse = ndimage.gaussian_filter(noise[1], 0.06 * min(self.height, self.width), mode="wrap")
        self._frost = (1.0 + 0.012 * fine / max(float(fine.std()), 1e-6)
                       + 0.035 * coarse / max(float(coarse.std()), 1e-6)).astype(np.float32)
        self._lut = _albedo_ramp(np.linspace(0.0, 2.0, 256, dtype=np.float32))
        dev = wp.get_device(device)
        self._statics = {"lut": wp.array(self._lut, dtype=wp.vec3, device=dev),
                         "frost": wp.array(self._frost, dtype=float, device=dev),
                         "under": wp.array(self._under, dtype=wp.vec3, device=dev)}
        self._font = _load_font(max(10, round(min(self.height, self.width) / 30)))
        self._contour_cache: tuple[tuple, bytes, list[np.ndarray]] | None = None
        self._legend = None  # ((depth scale, name), (RGBA crop, its corner) or None)

    # ------------------------------------------------------------------------------------------------ public
    def world_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Image coordinates (column, row) [px, continuous, pixel centres at +0.5] of world points (..., 2) [m]."""
        xy = np.asarray(xy, np.float64)
        col = (xy[..., 0] - self.view_lo[0]) * self.scale
        row = (self.view_hi[1] - xy[..., 1]) * self.scale
        return np.stack([col, row], axis=-1)

    def height_field(self, positions: np.ndarray, media: np.ndarray, active: np.ndarray,
                     liquid_fraction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Top of the ice iso-surface per field-grid column.

        Args:
            positions: (n, 3) particle positions [m].
            media: (n,) ints of sim.Material; ice and water particles count by their share of ice.
            active: (n,) bool; inactive (drained) particles are skipped.
            liquid_fraction: (n,) in [0, 1]; a particle's metaball weight is its ice share 1 - f.

        Returns:
            heights (nx, ny) [m], z of the iso-surface's top sheet (NaN where the column holds no ice), and
            the (x, y) centres of the columns, shape (nx, ny, 2) [m].
        """
        heights = self._heights(positions, media, active, liquid_fraction)
        ix = self.f0[0] + (np.arange(self.fshape[0]) + 0.5) * self.cell
        iy = self.f0[1] + (np.arange(self.fshape[1]) + 0.5) * self.cell
        centres = np.stack(np.meshgrid(ix, iy, indexing="ij"), axis=-1)
        return heights, centres

    def render(self, positions: np.ndarray, media: np.ndarray, active: np.ndarray, liquid_fraction: np.ndarray,
               target_mask: np.ndarray, emitter_xy: np.ndarray, emitter_power: np.ndarray,
               target_depth: float, text: str | None = None) -> np.ndarray:
        """Render one frame.

        Args:
            positions: (n, 3) particle positions [m].
            media: (n,) ints of sim.Material: the ice share of ICE and WATER particles is drawn as the shaded
                surface, WATER particles as a blue tint, others are ignored.
            active: (n,) bool; False (melted and drained) particles are skipped.
            liquid_fraction: (n,) in [0, 1]; a partly melted ice particle weighs 1 - f in the metaball field.
            target_mask: (ny, nx) in [0, 1] over the block's top face, row 0 at low y; outlined at 0.5.
            emitter_xy: (k, 2) emitter positions [m] (world x, y).
            emitter_power: (k,) emitter power in [0, 1].
            target_depth: carving depth the target asks for [m]; sets the depth colour scale.
            text: optional text (may be multi-line) drawn in the upper-left corner.

        Returns:
            (H, W, 3) uint8 RGB image.
        """
        positions = np.asarray(positions, np.float64).reshape(-1, 3)
        media = np.asarray(media).reshape(-1)
        active = np.asarray(active).reshape(-1).astype(bool)
        lf = np.asarray(liquid_fraction, np.float64).reshape(-1)
        n = positions.shape[0]
        if media.shape[0] != n or active.shape[0] != n or lf.shape[0] != n:
            raise ValueError(f"positions, media, active, liquid_fraction must have the same length, got "
                             f"{n}, {media.shape[0]}, {active.shape[0]}, {lf.shape[0]}")
        exy = np.asarray(emitter_xy, np.float64)
        exy = exy.reshape(-1, exy.shape[-1])[:, :2] if exy.size else np.zeros((0, 2))
        power = np.clip(np.nan_to_num(np.asarray(emitter_power, np.float64).reshape(-1)), 0.0, 1.0)
        if power.shape[0] != exy.shape[0]:
            raise ValueError(f"emitter_power must have one value per emitter, got {power.shape[0]} for "
                             f"{exy.shape[0]} emitters")
        depth_scale = float(target_depth) if np.isfinite(target_depth) and target_depth > 0 else \
            0.5 * float(self.hi[2] - self.lo[2])

        # 1-2. Metaball field of the ice and the top sheet of its iso-surface.
        heights = self._heights(positions, media, active, lf)
        has_ice = np.isfinite(heights)

        # 3. Shading terms on the map grid, resampled to the image.
        # 4a. Melt water: translucent blue tint where water particles are (shaded with the ice).
        water = active & (media == _WATER)
        rgb8 = self._shade(heights, has_ice, depth_scale, self._water_layers(positions[water]) if np.any(water)
                           else None)
        img = Image.fromarray(rgb8)
        # 4b. Overlays.
        self._draw_block_frame(img)
        self._draw_target(img, np.asarray(target_mask, np.float64))
        img = self._draw_emitters(img, exy, power)
        if self.show_legend:
            self._draw_legend(img, depth_scale, "target depth" if depth_scale == target_depth else "depth scale")
        if text:
            self._draw_text(img, text)
        return np.asarray(img, dtype=np.uint8)

    # ------------------------------------------------------------------------------------------------ surface
    def _heights(self, positions, media, active, liquid_fraction) -> np.ndarray:
        """Top of the ice iso-surface per field-grid column [m], NaN where none (:func:`sim.surface.height_map`)."""
        w = particle_weights(media, active, liquid_fraction, "ice")
        return height_map(positions, w, self.spacing, self.f0 + 0.5 * self.cell, self.fshape, self.cell,
                          iso=self.iso, smoothing=self.smoothing, device=self.device)

    # ------------------------------------------------------------------------------------------------ shading
    def _to_map(self, a: np.ndarray, value: float | str) -> np.ndarray:
        """Pad a field-grid column array (nx, ny) to the map grid that covers the view."""
        if value == "edge":
            return np.pad(a, self.map_pad, mode="edge")
        return np.pad(a, self.map_pad, mode="constant", constant_values=value)

    def _shade(self, heights: np.ndarray, has_ice: np.ndarray, depth_scale: float,
               water: np.ndarray | None) -> np.ndarray:
        """Lit RGB image (H, W, 3) uint8 of the height field over the background, with the melt water's tint
        (``water``: its alpha source on the map grid, or None): the map planes here, the pixels in
        :func:`shade_pixels`."""
        c = self.cell
        floor_z = float(self.lo[2]) - 0.5 * self.spacing
        top_z = float(self.hi[2])
        maps = np.zeros((6,) + self.mshape, dtype=np.float32)
        if np.any(has_ice):
            # Heights for normals: holes take their nearest ice column's height so walls don't tilt the normals
            # at the coverage edge (the edge itself is drawn by the coverage); heights for shadows: holes at the
            # floor.
            _, (ix, iy) = ndimage.distance_transform_edt(~has_ice, return_indices=True)
            h_fill = self._to_map(heights[ix, iy], "edge").astype(np.float32)
            h_cast = self._to_map(np.where(has_ice, heights, floor_z), floor_z).astype(np.float32)
            maps[_GX], maps[_GY] = np.gradient(h_fill, c)
            maps[_DEPTH] = np.clip(top_z - h_fill, 0.0, None)
            maps[_LIGHT] = self._shadow(h_cast) * self._occlusion(h_fill)
            maps[_COVER] = self._to_map(has_ice.astype(np.float32), 0.0)
        if water is not None:
            maps[_WATER_ALPHA] = np.maximum(water, 0.0)
        dev = self._statics["lut"].device
        out = wp.empty((self.height, self.width, 3), dtype=wp.uint8, device=dev)
        st = self._statics
        wp.launch(shade_pixels, (self.height, self.width),
                  inputs=[wp.array(maps, dtype=float, device=dev), wp.vec4(*self._map_box), wp.vec3(*self.light),
                          wp.vec3(*self.half_vec), float((self._lut.shape[0] - 1) / (2.0 * depth_scale)), st["lut"],
                          st["frost"], st["under"], wp.vec3(*_KEY_RGB), wp.vec3(*_SKY_RGB), wp.vec3(*_WATER_RGB)],
                  outputs=[out], device=dev)
        return out.numpy()

    def _footprint(self) -> np.ndarray:
        """Antialiased image mask (H, W) of the block's (x, y) footprint."""
        lo = self.world_to_pixel(self.lo[:2])
        hi = self.world_to_pixel(self.hi[:2])
        cols = np.arange(self.width) + 0.5
        rows = np.arange(self.height) + 0.5
        fx = np.clip(np.minimum(cols - lo[0], hi[0] - cols) + 0.5, 0, 1)
        fy = np.clip(np.minimum(rows - hi[1], lo[1] - rows) + 0.5, 0, 1)
        return (fy[:, None] * fx[None, :]).astype(np.float32)

    def _shadow(self, h: np.ndarray) -> np.ndarray:
        """Soft cast-shadow light factor (mx, my) in [0.3, 1], marching the height field toward the light."""
        c = self.cell
        lx, ly = float(self.light[0]), float(self.light[1])
        lxy = math.hypot(lx, ly)
        dx, dy = lx / lxy, ly / lxy
        relief = float(np.max(h) - np.min(h))
        if relief <= 0.0:
            return np.ones_like(h)
        reach = relief / self._tan_el / c  # cells
        n_steps = min(48, max(1, int(math.ceil(reach))))
        stride = max(1.0, reach / n_steps)
        soft = 0.4 * self.spacing
        occ = np.zeros_like(h)
        mx, my = h.shape
        for s in range(1, n_steps + 1):
            dist = s * stride
            sx, sy = int(round(dist * dx)), int(round(dist * dy))
            if abs(sx) >= mx or abs(sy) >= my:
                break
            shifted = np.full_like(h, -np.inf)
            xs_dst = slice(max(0, -sx), mx - max(0, sx))
            xs_src = slice(max(0, sx), mx - max(0, -sx))
            ys_dst = slice(max(0, -sy), my - max(0, sy))
            ys_src = slice(max(0, sy), my - max(0, -sy))
            shifted[xs_dst, ys_dst] = h[xs_src, ys_src]
            rise = math.hypot(sx, sy) * c * self._tan_el
            np.maximum(occ, shifted - h - rise, out=occ)
        shadow = np.clip(occ / soft, 0.0, 1.0)
        shadow = ndimage.gaussian_filter(shadow, 0.5 * self.ppp)
        return (1.0 - 0.7 * shadow).astype(np.float32)

    def _occlusion(self, h: np.ndarray) -> np.ndarray:
        """Ambient-occlusion factor (mx, my) in [0.6, 1]: darker where a point lies below its neighbourhood."""
        blur = ndimage.gaussian_filter(h, 1.5 * self.ppp, mode="nearest")
        occ = np.clip((blur - h) / self.spacing, 0.0, 1.0)
        return (1.0 - 0.4 * occ).astype(np.float32)

    def _water_layers(self, x: np.ndarray) -> np.ndarray:
        """Water column thickness (map grid) in particle layers, smoothed."""
        mx, my = self.mshape
        g = np.floor((x[:, :2] - self.m0) / self.cell).astype(np.int64)
        ok = (g[:, 0] >= 0) & (g[:, 0] < mx) & (g[:, 1] >= 0) & (g[:, 1] < my)
        cnt = np.bincount(g[ok, 0] * my + g[ok, 1], minlength=mx * my).reshape(mx, my).astype(np.float32)
        return ndimage.gaussian_filter(cnt * float(self.ppp) ** 2, self.sigma)

    # ------------------------------------------------------------------------------------------------ overlays
    def _line_width(self) -> int:
        return max(1, round(min(self.width, self.height) / 190))

    def _draw_block_frame(self, img: Image.Image) -> None:
        lo = self.world_to_pixel(self.lo[:2])
        hi = self.world_to_pixel(self.hi[:2])
        ImageDraw.Draw(img).rectangle([lo[0] - 1, hi[1] - 1, hi[0], lo[1]], outline=(70, 80, 95), width=1)

    def _contours(self, mask: np.ndarray) -> list[np.ndarray]:
        """Target contours at 0.5 as image-space polylines [(m, 2) (col, row)], cached per mask."""
        if mask.ndim != 2 or mask.size == 0:
            return []
        key = (mask.shape, mask.dtype.str)
        raw = mask.tobytes()
        if self._contour_cache is not None and self._contour_cache[0] == key and self._contour_cache[1] == raw:
            return self._contour_cache[2]
        ny, nx = mask.shape
        padded = np.pad(np.nan_to_num(mask, nan=0.0), 1, mode="constant")
        lines = []
        ext = self.hi[:2] - self.lo[:2]
        for cnt in measure.find_contours(padded, 0.5):
            # (row, col) in the padded mask -> world (x, y): cell (r, c) centre at lo + (c + 0.5, r + 0.5) * size.
            x = self.lo[0] + (cnt[:, 1] - 1 + 0.5) * ext[0] / nx
            y = self.lo[1] + (cnt[:, 0] - 1 + 0.5) * ext[1] / ny
            lines.append(self.world_to_pixel(np.stack([x, y], axis=-1)))
        self._contour_cache = (key, raw, lines)
        return lines

    def _draw_target(self, img: Image.Image, mask: np.ndarray) -> None:
        draw = ImageDraw.Draw(img)
        lw = self._line_width()
        lines = self._contours(mask)
        for width, colour in ((lw + 2, _HALO_RGB), (lw, _TARGET_RGB)):
            for pts in lines:
                if len(pts) > 1:
                    draw.line([tuple(p) for p in pts.tolist()], fill=colour, width=width, joint="curve")

    def _draw_emitters(self, img: Image.Image, xy: np.ndarray, power: np.ndarray) -> Image.Image:
        if xy.shape[0] == 0:
            return img
        pix = self.world_to_pixel(xy)
        r = max(4.0, min(self.width, self.height) / 38.0)
        lw = self._line_width()
        overlay = Image.new("RGBA", img.size, (0, 0, 0, 0))
        glow = ImageDraw.Draw(overlay)
        for (cx, cy), p in zip(pix.tolist(), power.tolist(), strict=True):
            cx = min(max(cx, 0.0), self.width - 1.0)
            cy = min(max(cy, 0.0), self.height - 1.0)
            if p > 0.0:
                for k, a in ((2.4, 40), (1.7, 70)):
                    glow.ellipse([cx - k * r, cy - k * r, cx + k * r, cy + k * r], fill=(255, 90, 30, int(a * p)))
        img = Image.alpha_composite(img.convert("RGBA"), overlay).convert("RGB")
        draw = ImageDraw.Draw(img)
        for (cx, cy), p in zip(pix.tolist(), power.tolist(), strict=True):
            outside = not (0.0 <= cx < self.width and 0.0 <= cy < self.height)
            cx = min(max(cx, 0.0), self.width - 1.0)
            cy = min(max(cy, 0.0), self.height - 1.0)
            fill = tuple(int(round(v)) for v in (np.array([140, 140, 145]) * (1 - p) + np.array([235, 40, 20]) * p))
            box = [cx - r, cy - r, cx + r, cy + r]
            if outside:
                draw.ellipse(box, outline=fill, width=lw + 1)
            else:
                draw.ellipse(box, fill=fill, outline=(20, 20, 25), width=lw)
                rr = 0.35 * r
                draw.ellipse([cx - rr, cy - rr, cx + rr, cy + rr], fill=(40, 40, 45))  # nozzle
        return img

    def _draw_legend(self, img: Image.Image, depth_scale: float, name: str) -> None:
        """Depth colour bar (0 .. 2x target depth) with the target depth marked, in the lower margin (drawn once
        per depth scale into a transparent layer, then pasted)."""
        key = (float(depth_scale), name)
        if self._legend is None or self._legend[0] != key:
            layer = Image.new("RGBA", img.size, (0, 0, 0, 0))
            self._legend_into(layer, depth_scale, name)
            box = layer.getbbox()
            self._legend = (key, None if box is None else (layer.crop(box), box[:2]))
        if self._legend[1] is not None:
            crop, at = self._legend[1]
            img.paste(crop, at, mask=crop)

    def _legend_into(self, img: Image.Image, depth_scale: float, name: str) -> None:
        lo = self.world_to_pixel(self.lo[:2])
        hi = self.world_to_pixel(self.hi[:2])
        margin_px = self.height - lo[1]
        bar_h = max(4, round(self.height / 70))
        if margin_px < bar_h + 6:
            return
        x0, x1 = int(round(hi[0] - 0.4 * (hi[0] - lo[0]))), int(round(hi[0]))
        y0 = int(round(lo[1] + 0.5 * (margin_px - bar_h) - 0.2 * margin_px))
        y0 = max(y0, int(lo[1]) + 3)
        ramp = _albedo_ramp(np.linspace(0.0, 2.0, max(x1 - x0, 2), dtype=np.float32))
        bar = np.broadcast_to((ramp * 255).astype(np.uint8)[None], (bar_h, ramp.shape[0], 3))
        img.paste(Image.fromarray(np.ascontiguousarray(bar)).convert(img.mode), (x0, y0))
        draw = ImageDraw.Draw(img)
        xm = 0.5 * (x0 + x1)
        draw.line([(xm, y0 - 2), (xm, y0 + bar_h + 1)], fill=_TARGET_RGB, width=2)
        label = f"{name} {depth_scale * 1000:.1f} mm"
        draw.text((x0 - 4, y0 + 0.5 * bar_h), label, fill=(200, 205, 215), font=self._font, anchor="rm")

    def _draw_text(self, img: Image.Image, text: str) -> None:
        draw = ImageDraw.Draw(img, "RGBA")
        pos = (6, 5)
        box = draw.multiline_textbbox(pos, text, font=self._font, spacing=2)
        draw.rectangle([box[0] - 3, box[1] - 2, box[2] + 3, box[3] + 3], fill=(0, 0, 0, 140))
        draw.multiline_text(pos, text, fill=(235, 238, 245), font=self._font, spacing=2)


def _albedo_ramp(u: np.ndarray) -> np.ndarray:
    """Ice colour (..., 3) at carved depth u = depth / target depth: top at 0, target colour at 1, deep at >= 2."""
    u = np.asarray(u, np.float32)[..., None]
    a, b = np.clip(u, 0.0, 1.0), np.clip(u - 1.0, 0.0, 1.0)
    return ((_ICE_TOP * (1 - a) + _ICE_TARGET * a) * (1 - b) + _ICE_DEEP * b).astype(np.float32)


def _load_font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    """Pillow's bundled font at ``size`` px (needs FreeType), else its fixed bitmap font."""
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError, ImportError):  # old Pillow or no FreeType
        return ImageFont.load_default()
