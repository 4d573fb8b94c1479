"""The ray tracer of the ice and water surfaces (icecarve_viz/raytrace.py): its camera, Fresnel and absorption,
and where it is used (the scene command line's raytrace style, the env's render style)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import trimesh

import icecarve_env  # noqa: F401
from icecarve_viz.raytrace import MEDIA, Camera, raytrace, schlick, vertex_normals


def _sphere(radius: float, centre) -> tuple[np.ndarray, np.ndarray]:
    s = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    return s.vertices + np.asarray(centre), s.faces


def test_a_sphere_covers_the_disc_the_pinhole_camera_projects():
    """Looking straight down at an ice sphere with the light behind the camera (its shadow hidden under it), the
    pixels the sphere changes are its silhouette: a disc of radius tan(asin(R / d)) / tan(fov / 2) x H / 2, within
    4 % in area."""
    R, d, fov, H = 0.01, 0.2, 30.0, 240
    cam = Camera(elevation=89.9, azimuth=0.0, fov=fov, look_at=(0.0, 0.0, 0.02), distance=d)
    kw = dict(size=(H, H), camera=cam, samples=2, ground_z=0.0, light=(0.0, 0.0, 1.0), device="cpu", progress=False)
    img = raytrace({"ice": _sphere(R, (0.0, 0.0, 0.02))}, **kw).astype(int)
    empty = raytrace({"ice": _sphere(R, (5.0, 5.0, 0.02))}, **kw).astype(int)  # far outside the view
    changed = (np.abs(img - empty).max(axis=-1) > 6).sum()
    r_px = math.tan(math.asin(R / d)) / math.tan(math.radians(fov) / 2) * H / 2
    print(f"\nsilhouette {changed} px, disc {math.pi * r_px ** 2:.0f} px")
    assert changed == pytest.approx(math.pi * r_px ** 2, rel=0.04)


def test_fresnel_and_absorption_follow_their_laws():
    """Schlick's reflectance is ((n - 1) / (n + 1))^2 head-on and 1 at grazing incidence; through thicker ice the
    light behind it comes out bluer (Beer-Lambert, red absorbed most)."""
    n = MEDIA["ice"].ior
    assert schlick(1.0, n) == pytest.approx(((n - 1) / (n + 1)) ** 2, rel=1e-6)
    assert schlick(0.0, n) == pytest.approx(1.0)
    cam = Camera(elevation=89.9, azimuth=0.0, fov=20.0, look_at=(0.0, 0.0, 0.0), distance=0.3)
    ratios = []
    for thickness in (0.005, 0.03):
        box = trimesh.creation.box(extents=(0.2, 0.2, thickness))
        box.apply_translation((0.0, 0.0, thickness / 2))
        img = raytrace({"ice": (box.vertices, box.faces)}, size=(64, 64), camera=cam, samples=1, ground_z=0.0,
                       light=(0.3, 0.2, 0.93), device="cpu", progress=False).astype(float)
        c = img[24:40, 24:40].reshape(-1, 3).mean(axis=0)
        ratios.append(c[2] / c[0])
    assert ratios[1] > 1.1 * ratios[0]


def test_vertex_normals_of_a_sphere_point_outward():
    v, f = _sphere(0.02, (0.0, 0.0, 0.0))
    n = vertex_normals(v, f)
    np.testing.assert_allclose(np.einsum("ij,ij->i", n, v / np.linalg.norm(v, axis=1, keepdims=True)), 1.0,
                               atol=2e-3)


def test_bad_input_names_the_parameter():
    v, f = _sphere(0.01, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="unknown medium"):
        raytrace({"lava": (v, f)}, device="cpu")
    with pytest.raises(ValueError, match="non-empty mesh"):
        raytrace({"ice": (np.zeros((0, 3)), np.zeros((0, 3), dtype=int))}, device="cpu")
    with pytest.raises(ValueError, match="samples"):
        raytrace({"ice": (v, f)}, samples=0, device="cpu")
    with pytest.raises(ValueError, match="face indices"):
        raytrace({"ice": (v, f + len(v))}, device="cpu")


def test_scene_command_line_writes_raytraced_frames(tmp_path):
    from PIL import Image

    from icecarve_viz.runner import RAYTRACE_SIZE, run

    res = run("split", size="small", seconds=0.005, frames=2, out=tmp_path, device="cpu", style="raytrace",
              progress=False)
    last = tmp_path / "split_last.png"
    assert {last, tmp_path / "split_first.png", tmp_path / "split_middle.png"} <= set(res["files"])
    img = np.asarray(Image.open(last))
    assert img.shape == (RAYTRACE_SIZE[1], RAYTRACE_SIZE[0], 3) and img.std() > 10
    with pytest.raises(ValueError, match="style"):
        run("split", frames=1, out=tmp_path, style="povray")


def test_env_renders_the_raytraced_block():
    env = gym.make("IceCarve-v2", preset="column", target="A", render_mode="rgb_array", render_style="raytrace",
                   device="cpu")
    env.reset(seed=0)
    env.step(np.array([0.3, 0.0, 1.0], dtype=np.float32))
    img = env.render()
    assert img.shape == (384, 384, 3) and img.dtype == np.uint8 and img.std() > 10
    with pytest.raises(ValueError, match="render_style"):
        gym.make("IceCarve-v2", preset="column", render_style="cartoon", device="cpu")
