"""Target masks: glyph and shape rendering, orientation, stroke width, random draws, user masks and images."""

import itertools
import string
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from icecarve_env.targets import (
    SHAPES,
    TARGET_KINDS,
    make_target,
    stroke_width_cells,
    valid_target_names,
)

NAMED = [n for n in valid_target_names() if not n.startswith("random")]
MAIN = [f"letter:{c}" for c in string.ascii_uppercase] + [f"digit:{c}" for c in string.digits] + \
    [f"shape:{s}" for s in SHAPES]


@pytest.mark.parametrize("resolution", [(24, 24), (32, 32), (40, 24), (20, 36)])
def test_every_named_target_renders_inside_a_margin(resolution):
    """Each letter, digit and shape is a non-empty float32 (ny, nx) map in [0, 1] that keeps off the border."""
    nx, ny = resolution
    for spec in NAMED:
        mask, name = make_target(spec, resolution)
        assert name == spec
        assert mask.dtype == np.float32 and mask.shape == (ny, nx), spec
        assert mask.min() >= 0.0 and mask.max() <= 1.0, spec
        assert mask.max() > 0.99 and mask.sum() >= 0.03 * nx * ny, spec
        margin = 2
        border = np.ones_like(mask, dtype=bool)
        border[margin:-margin, margin:-margin] = False
        assert not mask[border].any(), f"{spec} touches the {margin}-cell margin at {resolution}"
        assert mask.flags.writeable


@pytest.mark.parametrize("resolution", [(32, 32), (40, 24)])
def test_glyph_bounding_box_fills_about_three_quarters(resolution):
    """A glyph's ink spans ~75 % of the map along its limiting axis, a shape ~75 % of the short side; centred."""
    nx, ny = resolution
    for spec in MAIN:
        mask, _ = make_target(spec, resolution)
        rows = np.flatnonzero(mask.max(axis=1) > 0)
        cols = np.flatnonzero(mask.max(axis=0) > 0)
        wx, wy = cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1
        if spec.startswith("shape:"):
            side = 0.75 * min(nx, ny)
            assert side - 4 <= max(wx, wy) <= side + 1, (spec, wx, wy)
        else:
            assert 0.7 <= max(wx / nx, wy / ny) <= 0.81, (spec, wx, wy)
            assert wx / nx <= 0.81 and wy / ny <= 0.81, (spec, wx, wy)
        # Centred to within a cell on each axis.
        assert abs((cols[0] + cols[-1] + 1) / 2 - nx / 2) <= 1.0, spec
        assert abs((rows[0] + rows[-1] + 1) / 2 - ny / 2) <= 1.0, spec


def test_distinct_glyphs_differ():
    """No two of the letters A-Z, digits and shapes render alike (O vs 0, I vs 1, circle vs ring included)."""
    masks = {spec: make_target(spec, (32, 32))[0] for spec in MAIN}
    worst = min(((float(np.abs(masks[a] - masks[b]).mean()), a, b) for a, b in itertools.combinations(MAIN, 2)))
    assert worst[0] > 0.015, f"{worst[1]} and {worst[2]} look alike: mean |diff| {worst[0]:.4f}"


def test_bare_prefixed_and_case_forms_agree():
    """'A' == 'letter:A', '7' == 'digit:7', 'circle' == 'Shape:Circle'; 'a' is its own lower-case glyph."""
    res = (24, 24)
    assert np.array_equal(make_target("A", res)[0], make_target("letter:A", res)[0])
    assert make_target(" 7 ", res)[1] == "digit:7"
    assert np.array_equal(make_target("7", res)[0], make_target("digit:7", res)[0])
    circle, name = make_target("Shape:Circle", res)
    assert name == "shape:circle" and np.array_equal(circle, make_target("circle", res)[0])
    lower, name = make_target("a", res)
    assert name == "letter:a" and np.abs(lower - make_target("A", res)[0]).mean() > 0.02
    assert set(TARGET_KINDS) >= {"letter", "digit", "shape", "random", "mask", "image"}


def test_orientation_row_zero_is_low_y():
    """Glyphs read upright with origin='lower': L's foot is in the low rows, on the left; the triangle points up."""
    mask, _ = make_target("L", (32, 32))
    ny, nx = mask.shape
    low, high = mask[: ny // 3], mask[-ny // 3:]
    assert low.sum() > 1.5 * high.sum()  # the foot is at low y
    assert mask[:, : nx // 2].sum() > 1.5 * mask[:, nx // 2:].sum()  # the stem is at low x
    # The foot reaches right at low y but nothing does at high y.
    right = mask[:, nx // 2: 3 * nx // 4]
    assert right[: ny // 3].sum() > 5.0 and right[-ny // 3:].sum() < 0.5

    tri, _ = make_target("triangle", (32, 32))
    rows = tri.sum(axis=1)
    filled = rows[rows > 0]
    assert filled[0] > 3 * filled[-1]  # wide base at low y, apex at high y

    seven, _ = make_target("7", (32, 32))
    assert seven[-ny // 4:].sum() > seven[: ny // 4].sum()  # the 7's bar is at the top (high y)


def test_min_stroke_honoured_for_letters():
    """With min_stroke=4 at 32x32 every letter's measured stroke is >= 3.5 cells, and thicker than unstroked."""
    for c in string.ascii_uppercase:
        plain, _ = make_target(c, (32, 32))
        thick, _ = make_target(c, (32, 32), min_stroke=4)
        width = stroke_width_cells(thick)
        assert width >= 3.5, f"{c}: stroke {width:.2f} cells < 3.5"
        assert width > stroke_width_cells(plain) + 0.5, c
        assert thick.sum() > plain.sum(), c
        assert not thick[:2].any() and not thick[-2:].any() and not thick[:, :2].any() and not thick[:, -2:].any()


@pytest.mark.parametrize("spec", ["7", "digit:2", "ring", "frame", "cross", "plus", "line"])
def test_min_stroke_honoured_for_digits_and_outline_shapes(spec):
    """Digits and bar-like shapes are also drawn at least min_stroke wide."""
    mask, _ = make_target(spec, (32, 32), min_stroke=5)
    assert stroke_width_cells(mask) >= 4.5


@pytest.mark.parametrize("angle", [0.0, 0.5, np.pi / 4])
@pytest.mark.parametrize("width", [2.0, 3.5, 5.0])
def test_stroke_width_cells_measures_known_bars(width, angle):
    """stroke_width_cells of an anti-aliased bar of known width and direction is within 0.25 cell of it."""
    n = 48
    yy, xx = np.mgrid[0:n, 0:n] + 0.5
    u = (xx - n / 2) * np.cos(angle) + (yy - n / 2) * np.sin(angle)  # along the bar
    v = -(xx - n / 2) * np.sin(angle) + (yy - n / 2) * np.cos(angle)  # across it
    bar = np.clip(width / 2 - np.abs(v) + 0.5, 0, 1) * (np.abs(u) < 18)
    assert stroke_width_cells(bar) == pytest.approx(width, abs=0.25)
    assert stroke_width_cells(np.zeros((8, 8))) == 0.0


def test_random_targets_reproducible_and_varied():
    """Same seed, same sequence of targets; different seeds, different targets; kinds follow the spec."""
    def draw(seed, spec="random", k=6):
        rng = np.random.default_rng(seed)
        return [make_target(spec, (24, 24), rng) for _ in range(k)]

    a, b = draw(0), draw(0)
    assert [n for _, n in a] == [n for _, n in b]
    assert all(np.array_equal(x, y) for (x, _), (y, _) in zip(a, b, strict=True))
    first = {draw(seed, k=1)[0][1] for seed in range(20)}
    assert len(first) >= 8, first
    assert all(n.split(":")[0] in ("letter", "digit", "shape") for n in first)
    assert all(n.startswith("letter:") and n[-1].isupper() for _, n in draw(1, "random_letter"))
    assert all(n.startswith("digit:") for _, n in draw(1, "random_digit"))
    assert all(n.startswith("shape:") for _, n in draw(1, "random_shape"))
    with pytest.raises(ValueError, match="rng"):
        make_target("random", (24, 24))
    with pytest.raises(ValueError, match="rng"):
        make_target("random_letter", (24, 24), rng=None)


def test_user_mask_round_trip():
    """A mask at the map resolution comes back unchanged (not flipped); others are normalised and resized."""
    rng = np.random.default_rng(3)
    m = (rng.random((24, 32)) > 0.7).astype(np.float64)
    m[0, :] = 1.0  # a marked low-y row must stay row 0
    out, name = make_target(m, (32, 24))
    assert out.dtype == np.float32 and out.shape == (24, 32) and name == "mask:24x32"
    assert np.array_equal(out, m.astype(np.float32))

    assert np.array_equal(make_target(m > 0.5, (32, 24))[0], out)  # bool
    graded = m * 0.5
    graded[0, :3] = 1.0
    u8, _ = make_target((graded * 200).astype(np.uint8), (32, 24))  # 0..200 divided by its maximum
    assert np.allclose(u8, graded) and u8.max() == 1.0
    neg, _ = make_target(m * 2 - 1, (32, 24))  # -1..1 min-max scaled
    assert np.allclose(neg, out)

    big = np.zeros((96, 128))
    big[:48, :64] = 1.0  # the low-y, low-x quadrant
    small, name = make_target(big, (32, 24))
    assert small.shape == (24, 32) and name == "mask:96x128"
    assert small[:12, :16].mean() > 0.95 and small[12:, :].max() < 0.05 and small[:, 16:].max() < 0.05
    assert small.sum() == pytest.approx(0.25 * 24 * 32, rel=0.05)


def test_image_file_round_trip(tmp_path):
    """A PNG (grayscale, or RGBA by its alpha) loads upright: its top rows become the high-y rows."""
    ny, nx = 24, 32
    top_half = np.zeros((ny, nx), np.uint8)
    top_half[: ny // 2, 4:20] = 255  # top rows of the picture
    path = tmp_path / "top.png"
    Image.fromarray(top_half).save(path)
    for spec in (path, str(path), f"image:{path}"):
        mask, name = make_target(spec, (nx, ny))
        assert name == "image:top.png" and mask.dtype == np.float32 and mask.shape == (ny, nx)
        assert np.array_equal(mask, np.flipud(top_half).astype(np.float32) / 255.0)

    rgba = np.zeros((ny * 2, nx * 2, 4), np.uint8)
    rgba[..., :3] = 255  # all white; the shape is in the alpha channel
    rgba[: ny, :, 3] = 255
    apath = tmp_path / "alpha.png"
    Image.fromarray(rgba).save(apath)
    mask, name = make_target(apath, (nx, ny))
    assert name == "image:alpha.png"
    assert mask[ny // 2 + 1:].min() > 0.95 and mask[: ny // 2 - 1].max() < 0.05


@pytest.mark.parametrize("spec, match", [
    ("blob", "unknown target 'blob'.*circle"),
    ("letter:7", "letter"),
    ("digit:x", "digit"),
    ("shape:blob", "shape.*circle"),
    ("", "unknown target"),
    (np.zeros((24, 24)), "empty"),
    (np.full((24, 24), np.nan), "non-finite"),
    (np.array([[0.0, np.inf], [1.0, 0.0]]), "non-finite"),
    (np.ones((8, 8, 3)), "2-D"),
    (np.ones(10), "2-D"),
    (np.array([["a", "b"]]), "numeric"),
    (42, "unsupported"),
])
def test_bad_specs_raise_value_error(spec, match):
    """Unknown names, empty / non-finite / mis-shaped masks and odd types raise ValueError naming the problem."""
    with pytest.raises(ValueError, match=match):
        make_target(spec, (24, 24), np.random.default_rng(0))


def test_missing_or_unreadable_image_raises_naming_the_path(tmp_path):
    """A missing file, a directory or a non-image file raises ValueError whose message names the path."""
    missing = tmp_path / "nope.png"
    for spec in (missing, str(missing)):
        with pytest.raises(ValueError, match="nope.png.*not found"):
            make_target(spec, (24, 24))
    with pytest.raises(ValueError, match="not a file"):
        make_target(Path(tmp_path), (24, 24))
    junk = tmp_path / "junk.png"
    junk.write_text("not an image")
    with pytest.raises(ValueError, match="junk.png.*could not be read"):
        make_target(junk, (24, 24))
    black = tmp_path / "black.png"
    Image.new("L", (10, 10), 0).save(black)
    with pytest.raises(ValueError, match="black.png.*empty"):
        make_target(black, (24, 24))


def test_bad_resolution_and_min_stroke_raise():
    """Resolution must be (nx, ny) ints >= 4; min_stroke finite, >= 0 and at most a quarter of the map."""
    for res in [(24,), (3, 24), (24.0, 24), "24x24", None]:
        with pytest.raises(ValueError, match="resolution"):
            make_target("A", res)
    for ms in [-1.0, float("nan"), 7.0]:
        with pytest.raises(ValueError, match="min_stroke"):
            make_target("A", (24, 24), min_stroke=ms)
    assert make_target("A", (24, 24), min_stroke=6.0)[0].max() > 0.99


def test_valid_target_names_cover_kinds():
    """valid_target_names lists every letter, digit, shape and random spec, each accepted by make_target."""
    names = valid_target_names()
    assert len(names) == 52 + 10 + len(SHAPES) + 5 and len(set(names)) == len(names)
    assert {"letter:A", "letter:z", "digit:0", "shape:circle", "random", "random_shape", "random_train"} <= set(names)
    assert {"circle", "square", "triangle", "ring", "cross", "line", "plus"} <= set(SHAPES)
    rng = np.random.default_rng(0)
    for n in names:
        make_target(n, (16, 16), rng)


def test_the_train_and_held_out_split_keeps_look_alikes_apart():
    """Held-out targets: at least 9, letters, digits and shapes; a look-alike group is on one side whole; every
    target is on exactly one side."""
    from icecarve_env.splits import HELD_OUT_TARGETS, LOOK_ALIKES, TRAIN_TARGETS, _all_targets

    assert len(HELD_OUT_TARGETS) >= 9
    assert {t.split(":")[0] for t in HELD_OUT_TARGETS} == {"letter", "digit", "shape"}
    train = set(TRAIN_TARGETS)
    assert not train.intersection(HELD_OUT_TARGETS)
    for group in LOOK_ALIKES:
        sides = {t in train for t in group}
        assert len(sides) == 1, f"look-alikes {group} on both sides"
    assert train | set(HELD_OUT_TARGETS) <= set(_all_targets())
    held_side = set(_all_targets()) - train  # the held-out targets and their look-alikes
    for name in held_side - set(HELD_OUT_TARGETS):
        assert any(name in g and set(g) & set(HELD_OUT_TARGETS) for g in LOOK_ALIKES), name


def test_the_committed_held_out_masks_load_and_are_targets_the_env_takes():
    """The committed masks (python -m icecarve_env.splits) are the held-out targets at 32 x 32; the env takes one
    as ``target=`` and starts at score 0; how this installation draws them now is printed beside (Pillow and the
    font may change it: the committed ones are the reference)."""
    import gymnasium as gym

    import icecarve_env  # noqa: F401
    from icecarve_env.splits import HELD_OUT_TARGETS, held_out_masks, render_held_out

    masks = held_out_masks()
    assert sorted(masks) == sorted(HELD_OUT_TARGETS)
    now = render_held_out()
    for name, m in masks.items():
        assert m.shape == (32, 32) and m.max() == 1.0 and m.sum() > 50
        a, b = m >= 0.5, now[name] >= 0.5
        iou = np.logical_and(a, b).sum() / np.logical_or(a, b).sum()
        print(f"{name}: IoU with this installation's drawing {iou:.3f}")
    env = gym.make("IceCarve-v2", preset="column", target=masks["letter:G"], device="cpu")
    _, info = env.reset(seed=0)
    assert info["score"] == 0.0
    np.testing.assert_array_equal(env.unwrapped._target_mask >= 0.5, masks["letter:G"] >= 0.5)
