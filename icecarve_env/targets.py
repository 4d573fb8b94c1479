"""Target masks for the carving task: letters, digits and simple shapes drawn with Pillow, or a user mask / image.

``make_target(spec, (nx, ny))`` returns ``(mask, name)``: ``mask`` is a float32 array of shape ``(ny, nx)`` with
values in [0, 1] (1 = carve this cell fully, fractions at anti-aliased edges) and ``name`` a short description such
as ``"letter:A"``, ``"digit:7"``, ``"shape:ring"``, ``"mask:48x64"`` or ``"image:logo.png"``.

Orientation convention: row 0 of the mask is the low-y edge of the block and column 0 its low-x edge, the same
layout as the carved-depth map. Drawn glyphs and image files are flipped from Pillow's top-down rows so that they
read upright when the array is shown with ``matplotlib.pyplot.imshow(mask, origin="lower")``. A user numpy array is
taken to be in this convention already and is not flipped; an image file is (its top row becomes the high-y edge).

Glyphs are drawn with Pillow's scalable default font (``ImageFont.load_default(size=...)``, Pillow >= 10.1 with
FreeType; DejaVu Sans is the fallback) at ``SUPERSAMPLE`` times the map resolution, centred, scaled so that the
glyph's ink bounding box fits ``FILL`` (75 %) of the map in each direction, and box-filtered down, so edge cells hold
their coverage fraction. Shapes are drawn with ``ImageDraw`` the same way, inside a centred square of side
``FILL * min(nx, ny)`` (cells are taken to be square). Masks depend on the font, hence on the Pillow version.

``min_stroke`` (in map cells) thickens thin strokes: glyphs get Pillow's ``stroke_width`` outline (which grows each
side of a stroke by that many pixels), sized from the glyph's natural stroke width (2 * area / perimeter, measured at
a reference size) so that the total reaches ``min_stroke`` plus a quarter-cell margin, and the font is shrunk so
that the thickened glyph still fits the 75 % box; outline shapes (ring, frame, cross, plus, line) use bars at least
that wide. Filled shapes are wider than any sensible stroke and are unchanged. Above roughly ``0.15 * min(nx, ny)``
counters (the holes of B, 8, e) start to close. User masks and images are not altered; ``stroke_width_cells``
measures any mask's typical stroke. Rendered masks are cached per (target, resolution, min_stroke).
"""

from __future__ import annotations

import functools
import math
import os
import string
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont, UnidentifiedImageError

from sim.memory import check_memory

__all__ = [
    "FILL", "LETTERS", "DIGITS", "RANDOM_SPECS", "SHAPES", "SUPERSAMPLE", "TARGET_KINDS", "make_target",
    "stroke_width_cells", "valid_target_names",
]

TARGET_KINDS: tuple[str, ...] = ("letter", "digit", "shape", "random", "mask", "image")
LETTERS: tuple[str, ...] = tuple(string.ascii_uppercase + string.ascii_lowercase)
DIGITS: tuple[str, ...] = tuple(string.digits)
#: Filled shapes first, then outline / bar shapes (whose bar width follows ``min_stroke``).
SHAPES: tuple[str, ...] = ("circle", "square", "triangle", "diamond", "star", "ring", "frame", "cross", "plus", "line")
_OUTLINE_SHAPES = frozenset({"ring", "frame", "cross", "plus", "line"})
RANDOM_SPECS: tuple[str, ...] = ("random", "random_letter", "random_digit", "random_shape", "random_train")

SUPERSAMPLE = 8  #: internal drawing resolution per map cell along each axis
FILL = 0.75  #: fraction of the map (per axis) that a glyph's bounding box or a shape's square spans
_SHAPE_BAR = 0.16  #: default bar width of outline shapes, as a fraction of the shape's side
_MAX_STROKE = 0.25  #: largest min_stroke accepted, as a fraction of min(nx, ny)
_REF_FONT_SIZE = 256  #: font size [px] at which a glyph's proportions are measured
_IMAGE_SUFFIXES = frozenset({".png", ".jpg", ".jpeg", ".bmp", ".gif", ".tif", ".tiff", ".webp", ".pgm", ".ppm"})

# Pools for random targets: upper-case letters only (lower-case i/j have detached dots).
_RANDOM_POOLS = {
    "random_letter": tuple(f"letter:{c}" for c in string.ascii_uppercase),
    "random_digit": tuple(f"digit:{c}" for c in DIGITS),
    "random_shape": tuple(f"shape:{s}" for s in SHAPES),
}
_RANDOM_POOLS["random"] = _RANDOM_POOLS["random_letter"] + _RANDOM_POOLS["random_digit"] + _RANDOM_POOLS["random_shape"]


def valid_target_names() -> list[str]:
    """Every named target spec, in canonical form (each is accepted by ``make_target``).

    Returns:
        ``["letter:A", ..., "letter:z", "digit:0", ..., "shape:circle", ..., "random", "random_letter", ...]``.
        Bare forms (``"A"``, ``"7"``, ``"circle"``) are accepted too, as are 2-D arrays and image paths.
    """
    return ([f"letter:{c}" for c in LETTERS] + [f"digit:{c}" for c in DIGITS] + [f"shape:{s}" for s in SHAPES]
            + list(RANDOM_SPECS))


def _valid_summary() -> str:
    return ("valid targets: a letter 'A'-'Z' / 'a'-'z' or digit '0'-'9' (optionally as 'letter:A', 'digit:7'), "
            f"a shape {list(SHAPES)} (optionally as 'shape:circle'), one of {list(RANDOM_SPECS)}, "
            "a 2-D numpy mask, or the path of an image file")


def make_target(spec, resolution: tuple[int, int], rng: np.random.Generator | None = None,
                min_stroke: float = 0.0) -> tuple[np.ndarray, str]:
    """Render or load a target mask.

    Args:
        spec: what to carve. A single character ``"A"``-``"Z"``, ``"a"``-``"z"``, ``"0"``-``"9"`` (or
            ``"letter:A"``, ``"digit:7"``); a shape from ``SHAPES`` (``"circle"`` or ``"shape:circle"``);
            ``"random"`` (uniform over upper-case letters, digits and shapes), ``"random_letter"`` (upper-case),
            ``"random_digit"``, ``"random_shape"`` or ``"random_train"`` (uniform over
            ``icecarve_env.splits.TRAIN_TARGETS``, none of them or their look-alikes held out); a 2-D numeric or
            bool array (row 0 = low y; values outside
            [0, 1] are rescaled to it: divided by the maximum if none is negative, else min-max); or the path of an
            image file (``str`` or ``pathlib.Path``, also ``"image:<path>"``), read as grayscale with bright =
            carve, or as its alpha channel if it has a non-uniform one. Arrays and images are resized to
            ``resolution`` with Pillow's box filter (each cell gets the mean of the input over its area, so the
            carved area is kept), without keeping the aspect ratio.
            Keyword names are case-insensitive; single characters are not.
        resolution: ``(nx, ny)`` cells of the map. Note the order: the result has shape ``(ny, nx)``.
        rng: generator for the random specs (required for them, unused otherwise).
        min_stroke: least stroke width of drawn glyphs and outline shapes [cells], at most
            ``0.25 * min(nx, ny)``. Ignored for user masks and images.

    Returns:
        ``(mask, name)``: float32 ``(ny, nx)`` array in [0, 1], row 0 at the low-y edge (see the module docstring),
        and a short name: ``"letter:A"``, ``"digit:7"``, ``"shape:circle"`` (random specs give the drawn target's
        name), ``"mask:<rows>x<cols>"`` of the input array, or ``"image:<file name>"``.

    Raises:
        ValueError: unknown spec (the message lists the valid ones), random spec without ``rng``, empty / non-finite
            / non-2-D mask, missing or unreadable image file, bad ``resolution`` or ``min_stroke``.
    """
    nx, ny = _check_resolution(resolution)
    if isinstance(min_stroke, bool) or not isinstance(min_stroke, (int, float, np.integer, np.floating)) \
            or not math.isfinite(min_stroke) or min_stroke < 0:
        raise ValueError(f"min_stroke must be a finite number of cells >= 0, got {min_stroke!r}")
    min_stroke = float(min_stroke)
    limit = _MAX_STROKE * min(nx, ny)
    if min_stroke > limit:
        raise ValueError(f"min_stroke {min_stroke:g} cells is too wide for a {nx}x{ny} map: at most {limit:g} cells "
                         f"({_MAX_STROKE:g} of the shorter side)")

    if isinstance(spec, os.PathLike):
        return _load_image(Path(spec), nx, ny)
    if isinstance(spec, str):
        kind, item = _parse_name(spec, rng)
        if kind == "image":
            return _load_image(Path(item).expanduser(), nx, ny)
        mask = _glyph_mask(item, nx, ny, min_stroke) if kind in ("letter", "digit") else \
            _shape_mask(item, nx, ny, min_stroke)
        return mask.copy(), f"{kind}:{item}"
    if isinstance(spec, (np.ndarray, list, tuple)) or hasattr(spec, "__array__"):
        arr = _as_mask_array(spec)
        return _resize_mask(arr, nx, ny, "mask"), f"mask:{arr.shape[0]}x{arr.shape[1]}"
    raise ValueError(f"unsupported target spec of type {type(spec).__name__}: {spec!r}; {_valid_summary()}")


def _check_resolution(resolution) -> tuple[int, int]:
    try:
        nx, ny = resolution
    except (TypeError, ValueError):
        raise ValueError(f"resolution must be (nx, ny), got {resolution!r}") from None
    if not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 4 for v in (nx, ny)):
        raise ValueError(f"resolution must be two ints >= 4 (nx, ny), got {resolution!r}")
    return int(nx), int(ny)


def _parse_name(spec: str, rng) -> tuple[str, str]:
    """Resolve a string spec to ``(kind, item)``: kind in letter / digit / shape / image."""
    s = spec.strip()
    if len(s) == 1:
        if s in LETTERS:
            return "letter", s
        if s in DIGITS:
            return "digit", s
    low = s.lower()
    if low in RANDOM_SPECS:
        if rng is None:
            raise ValueError(f"target {spec!r} is random and needs an rng (a numpy Generator), got None")
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if low == "random_train":  # the training side of the held-out split (icecarve_env/splits.py)
            from .splits import TRAIN_TARGETS

            pool = TRAIN_TARGETS
        else:
            pool = _RANDOM_POOLS[low]
        return _parse_name(pool[int(rng.integers(len(pool)))], None)
    if low in SHAPES:
        return "shape", low
    prefix, sep, item = s.partition(":")
    prefix = prefix.strip().lower()
    if sep and prefix in ("letter", "digit", "shape"):
        item = item.strip()
        if prefix == "letter" and item in LETTERS:
            return "letter", item
        if prefix == "digit" and item in DIGITS:
            return "digit", item
        if prefix == "shape" and item.lower() in SHAPES:
            return "shape", item.lower()
        what = {"letter": "a single letter A-Z or a-z", "digit": "a single digit 0-9",
                "shape": f"one of {list(SHAPES)}"}[prefix]
        raise ValueError(f"unknown target {spec!r}: after '{prefix}:' expected {what}")
    if sep and prefix == "image":
        return "image", item.strip()
    # Not a name: an image path?
    path = Path(s).expanduser()
    if s and (path.exists() or "/" in s or os.sep in s or path.suffix.lower() in _IMAGE_SUFFIXES):
        return "image", s
    raise ValueError(f"unknown target {spec!r} (not a target name, and no file of that name); {_valid_summary()}")


# ----------------------------------------------------------------------------------------------------- drawing


@functools.lru_cache(maxsize=64)
def _font(size: int) -> ImageFont.FreeTypeFont:
    """A scalable font at ``size`` px: Pillow's default (Aileron) if FreeType is there, else DejaVu Sans."""
    try:
        font = ImageFont.load_default(size=size)
        if isinstance(font, ImageFont.FreeTypeFont):
            return font
    except (TypeError, OSError, ImportError):  # Pillow < 10.1 has no size argument; no FreeType
        pass
    for name in ("DejaVuSans.ttf", "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"):
        try:
            return ImageFont.truetype(name, size)
        except (OSError, ImportError):
            continue
    raise RuntimeError("no scalable font: need Pillow >= 10.1 built with FreeType, or the DejaVu Sans font")


def _draw_glyph(char: str, size: int, stroke: int) -> np.ndarray:
    """The glyph's ink, cropped to its bounding box, as a uint8 array (Pillow's top-down rows)."""
    font = _font(size)
    scratch = ImageDraw.Draw(Image.new("L", (1, 1)))
    left, top, right, bottom = scratch.textbbox((0, 0), char, font=font, stroke_width=stroke)
    pad = 4 + stroke
    img = Image.new("L", (right - left + 2 * pad, bottom - top + 2 * pad), 0)
    ImageDraw.Draw(img).text((pad - left, pad - top), char, fill=255, font=font, stroke_width=stroke)
    box = img.getbbox()
    if box is None:
        raise RuntimeError(f"font drew nothing for {char!r}")
    return np.asarray(img.crop(box))


def _area_stroke_px(ink: np.ndarray) -> float:
    """Stroke width of an anti-aliased uint8 drawing [px] as 2 * area / perimeter (numpy only).

    The perimeter is the summed gradient magnitude of the anti-aliased image (nearly isotropic). Exact for long
    bars and rings; stroke ends lower it and junctions raise it a little. Used only to size Pillow's
    ``stroke_width``, so that drawing needs no scipy.
    """
    m = np.pad(ink.astype(np.float64) / 255.0, 2)
    gy, gx = np.gradient(m)
    perimeter = float(np.hypot(gx, gy).sum())
    return 2.0 * float(m.sum()) / max(perimeter, 1e-9)


@functools.lru_cache(maxsize=1024)
def _glyph_mask(char: str, nx: int, ny: int, min_stroke: float) -> np.ndarray:
    s = SUPERSAMPLE
    big_w, big_h = nx * s, ny * s
    box_w, box_h = FILL * big_w, FILL * big_h
    ref = _draw_glyph(char, _REF_FONT_SIZE, 0)
    # Per font pixel: ink extent along each axis and natural stroke width.
    ext = (ref.shape[1] / _REF_FONT_SIZE, ref.shape[0] / _REF_FONT_SIZE)
    nat = _area_stroke_px(ref) / _REF_FONT_SIZE
    # A little extra over the target stroke: the estimate above runs low or high by a fraction of a cell.
    want = (min_stroke + 0.25) * s if min_stroke > 0 else 0.0

    def stroke_for(size: float) -> int:
        return max(0, math.ceil((want - nat * size) / 2.0))

    # Largest font size whose stroked bounding box (ink * size + 2 * stroke per axis) fits the box.
    size = min(box_w / ext[0], box_h / ext[1])
    if stroke_for(size) > 0:  # stroke = (want - nat * size) / 2 > 0, so extent = (e - nat) * size + want
        bounds = [(b - want) / (e - nat) for b, e in zip((box_w, box_h), ext, strict=True) if e - nat > 1e-6]
        size = min(bounds) if bounds else size
    size = int(size)
    while True:
        if size < 4:
            raise ValueError(f"min_stroke {min_stroke:g} cells is too wide to draw {char!r} on a {nx}x{ny} map")
        stroke = stroke_for(size)
        ink = _draw_glyph(char, size, stroke)
        if ink.shape[1] <= box_w + 0.5 and ink.shape[0] <= box_h + 0.5:
            break
        size = int(size * 0.97)
    canvas = Image.new("L", (big_w, big_h), 0)
    canvas.paste(Image.fromarray(ink), ((big_w - ink.shape[1]) // 2, (big_h - ink.shape[0]) // 2))
    return _downsample(canvas, nx, ny)


def _downsample(canvas: Image.Image, nx: int, ny: int) -> np.ndarray:
    """Box-filter a supersampled 0-255 drawing to coverage in [0, 1], flipped to row 0 = low y. Read-only."""
    small = canvas.convert("F").resize((nx, ny), Image.Resampling.BOX)
    mask = np.clip(np.flipud(np.asarray(small, dtype=np.float32)) / 255.0, 0.0, 1.0).astype(np.float32)
    mask.flags.writeable = False
    return mask


def _bar(p0, p1, half: float) -> list[tuple[float, float]]:
    """Corners of a rectangle of half-width ``half`` around the segment p0-p1."""
    (x0, y0), (x1, y1) = p0, p1
    length = math.hypot(x1 - x0, y1 - y0)
    nx_, ny_ = -(y1 - y0) / length * half, (x1 - x0) / length * half
    return [(x0 + nx_, y0 + ny_), (x1 + nx_, y1 + ny_), (x1 - nx_, y1 - ny_), (x0 - nx_, y0 - ny_)]


@functools.lru_cache(maxsize=256)
def _shape_mask(name: str, nx: int, ny: int, min_stroke: float) -> np.ndarray:
    s = SUPERSAMPLE
    big_w, big_h = nx * s, ny * s
    side = FILL * min(big_w, big_h)
    cx, cy, r = big_w / 2.0, big_h / 2.0, side / 2.0
    bar = max(_SHAPE_BAR * side, (min_stroke + 0.25) * s if min_stroke > 0 else 0.0)
    canvas = Image.new("L", (big_w, big_h), 0)
    d = ImageDraw.Draw(canvas)
    # Pillow coordinates: y grows downwards; the canvas is flipped afterwards so "up" here is high y.
    if name == "circle":
        d.ellipse((cx - r, cy - r, cx + r, cy + r), fill=255)
    elif name == "square":
        d.rectangle((cx - r, cy - r, cx + r, cy + r), fill=255)
    elif name == "triangle":  # equilateral, apex up (to high y), centred on its bounding box
        h = side * math.sqrt(3.0) / 2.0
        d.polygon([(cx, cy - h / 2), (cx + r, cy + h / 2), (cx - r, cy + h / 2)], fill=255)
    elif name == "diamond":
        d.polygon([(cx, cy - r), (cx + r, cy), (cx, cy + r), (cx - r, cy)], fill=255)
    elif name == "star":  # five-pointed, one point up; inner radius = 0.45 outer (chunky points)
        pts = []
        for k in range(10):
            rad = r if k % 2 == 0 else 0.45 * r
            ang = -math.pi / 2 + k * math.pi / 5
            pts.append((cx + rad * math.cos(ang), cy + rad * math.sin(ang)))
        d.polygon(pts, fill=255)
    elif name == "ring":
        d.ellipse((cx - r, cy - r, cx + r, cy + r), fill=255)
        ri = r - bar
        d.ellipse((cx - ri, cy - ri, cx + ri, cy + ri), fill=0)
    elif name == "frame":
        d.rectangle((cx - r, cy - r, cx + r, cy + r), fill=255)
        ri = r - bar
        d.rectangle((cx - ri, cy - ri, cx + ri, cy + ri), fill=0)
    elif name == "plus":
        d.rectangle((cx - r, cy - bar / 2, cx + r, cy + bar / 2), fill=255)
        d.rectangle((cx - bar / 2, cy - r, cx + bar / 2, cy + r), fill=255)
    elif name == "cross":  # an X whose bars' corners stay inside the square
        a = r - bar / (2.0 * math.sqrt(2.0))
        d.polygon(_bar((cx - a, cy - a), (cx + a, cy + a), bar / 2), fill=255)
        d.polygon(_bar((cx - a, cy + a), (cx + a, cy - a), bar / 2), fill=255)
    elif name == "line":  # horizontal bar
        d.rectangle((cx - r, cy - bar / 2, cx + r, cy + bar / 2), fill=255)
    else:  # pragma: no cover - guarded by _parse_name
        raise ValueError(f"unknown shape {name!r}; valid: {list(SHAPES)}")
    return _downsample(canvas, nx, ny)


# ------------------------------------------------------------------------------------------- masks and images


def _as_mask_array(spec) -> np.ndarray:
    try:
        arr = np.asarray(spec)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"target mask could not be read as an array: {exc}") from None
    if arr.ndim != 2:
        raise ValueError(f"target mask must be 2-D (ny, nx), got an array of shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"target mask is empty (shape {arr.shape})")
    # its float64 copy, the float32 image Pillow resizes and the result: checked before any of them is made
    check_memory(16.0 * arr.size, f"a target mask of shape {arr.shape}")
    if arr.dtype == bool:
        arr = arr.astype(np.float64)
    elif not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise ValueError(f"target mask must be numeric or bool, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if not np.isfinite(arr).all():
        raise ValueError("target mask contains non-finite values (NaN or inf)")
    lo, hi = float(arr.min()), float(arr.max())
    if hi <= 0.0 and lo >= 0.0:
        raise ValueError("target mask is empty (all zero): nothing to carve")
    if lo < 0.0:
        if hi == lo:
            raise ValueError("target mask is constant and negative: nothing to carve")
        arr = (arr - lo) / (hi - lo)
    elif hi > 1.0:
        arr = arr / hi
    return arr


def _resize_mask(arr: np.ndarray, nx: int, ny: int, what: str) -> np.ndarray:
    """Area-resize a [0, 1] float array (row 0 = low y) to (ny, nx) with Pillow's box filter; raise if empty."""
    if arr.shape != (ny, nx):
        img = Image.fromarray(arr.astype(np.float32))  # mode "F"
        arr = np.asarray(img.resize((nx, ny), Image.Resampling.BOX), dtype=np.float32)
    mask = np.clip(arr, 0.0, 1.0).astype(np.float32)
    if float(mask.max()) <= 1e-6:
        raise ValueError(f"target {what} is empty (all zero) at the {nx}x{ny} map resolution")
    return mask


def _load_image(path: Path, nx: int, ny: int) -> tuple[np.ndarray, str]:
    if not path.is_file():
        why = "is not a file" if path.exists() else "not found"
        raise ValueError(f"target image file {str(path)!r} {why}")
    bomb = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None  # the memory limit below decides, from the header, before anything is decoded
    try:
        with Image.open(path) as img:
            w, h = img.size
            # decoded (up to 4 bytes a pixel) and one 8-bit or 32-bit plane of it; the float copies come after
            # the plane is reduced toward the map's size
            check_memory(8.0 * w * h, f"target image {str(path)!r} of {w} x {h} pixels")
            img.load()
            if img.mode == "P" and "transparency" in img.info:
                img = img.convert("RGBA")
            alpha = img.getchannel("A") if img.mode in ("RGBA", "LA", "PA") else None
            user_range = False
            if alpha is not None and alpha.getextrema()[0] != alpha.getextrema()[1]:
                plane, scale = alpha, 255.0
            elif img.mode.startswith("I;16"):  # 16-bit grayscale: converting to "L" would clip it
                plane, scale = img.convert("I"), 65535.0
            elif img.mode in ("I", "F"):  # 32-bit: rescaled like a user array
                plane, scale, user_range = img.convert("F"), 1.0, True
            else:
                plane, scale = img.convert("L"), 255.0
            del img
            # A large image is box-resized while its plane is still 8 or 32 bits a pixel, to 8 x 8 pixels a map
            # cell (the float box resize below then averages whole blocks): a 144-megapixel photo becomes a few
            # megabytes before any float copy is made (8-bit planes round each block's mean to 1/255).
            if w > 8 * nx or h > 8 * ny:
                plane = plane.resize((8 * nx, 8 * ny), Image.Resampling.BOX)
            arr = np.asarray(plane, dtype=np.float64) / scale
            if user_range:
                arr = _as_mask_array(arr)
    except (UnidentifiedImageError, OSError) as exc:  # not an image, truncated, unreadable
        raise ValueError(f"target image file {str(path)!r} could not be read: {exc}") from None
    finally:
        Image.MAX_IMAGE_PIXELS = bomb
    if float(arr.max()) <= 0.0:
        raise ValueError(f"target image {str(path)!r} is empty (all black / transparent): nothing to carve")
    # Image rows run top-down; the mask's row 0 is the low-y edge.
    return _resize_mask(np.flipud(arr), nx, ny, f"image {str(path)!r}"), f"image:{path.name}"


# ----------------------------------------------------------------------------------------------- measurement


def stroke_width_cells(mask: np.ndarray, threshold: float = 0.5, upsample: int = 4) -> float:
    """Typical stroke width of a mask [cells]: the median local thickness over its inside cells.

    The local thickness of an inside point is the diameter of the largest disc that contains the point and fits
    inside the shape (Hildebrand & Ruegsegger 1997), so every point of a bar of width w has thickness w, whatever
    the bar's direction, and a filled disc has its diameter throughout; stroke ends, corners and junctions cover
    little area, so the median is robust to them. It is computed on the mask upsampled ``upsample`` times
    (bilinear) and binarised at ``threshold``, from scipy's Euclidean distance transform: discs of radius
    ``rho`` centred where the distance to the outside is at least ``rho`` (half-pixel steps), each pixel keeping
    the largest ``rho`` that covers it. Accurate to about 0.15 cell for straight bars and rings.

    Args:
        mask: 2-D array, values in [0, 1] (e.g. from ``make_target``).
        threshold: coverage at and above which a cell counts as inside.
        upsample: integer upsampling factor before binarising (sub-cell precision).

    Returns:
        The width in cells; 0.0 for a mask with nothing at or above ``threshold``.

    Raises:
        ValueError: if ``mask`` is not 2-D or not finite.
        ImportError: if scipy is missing.
    """
    from scipy.ndimage import distance_transform_edt

    m = np.asarray(mask, dtype=np.float32)
    if m.ndim != 2 or not np.isfinite(m).all():
        raise ValueError(f"mask must be a finite 2-D array, got shape {m.shape}")
    k = max(1, int(upsample))
    if k > 1:
        m = np.asarray(Image.fromarray(m).resize((m.shape[1] * k, m.shape[0] * k), Image.Resampling.BILINEAR))
    inside = np.pad(m >= threshold, 1)
    if not inside.any():
        return 0.0
    # Distance from each inside pixel centre to the nearest outside one; a disc of radius d - 0.5 around a pixel
    # centre stays inside the shape's boundary (which lies half a pixel from outside centres).
    radius = distance_transform_edt(inside) - 0.5
    thickness = np.where(inside, 2.0 * radius, 0.0)
    rho = 0.5
    while True:
        centres = radius >= rho
        if not centres.any():
            break
        covered = inside & (distance_transform_edt(~centres) <= rho)
        thickness[covered] = np.maximum(thickness[covered], 2.0 * rho)
        rho += 0.5
    # +0.5 px: a disc centred on a pixel misses half a pixel of an even-width bar (and none of an odd one).
    return float(np.median(thickness[inside]) + 0.5) / k
