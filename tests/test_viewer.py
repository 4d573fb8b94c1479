"""render_mode="human": the local web viewer in headless Chromium, the pygame window under SDL's dummy driver,
keyboard play, and the vector env's grid of worlds."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import urllib.request

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import icecarve_env  # noqa: F401
from icecarve_env.play import KeyboardPilot, play
from icecarve_env.vector import IceCarveVectorEnv
from icecarve_env.viewer import WebViewer

#: The renderer's target outline colour (icecarve_env/render.py _TARGET_RGB) and a frosty-ice test
ORANGE = np.array([255, 140, 20])


def _orange(img: np.ndarray) -> np.ndarray:
    return (np.abs(img[..., :3].astype(int) - ORANGE) < 40).all(axis=-1)


def _ice(img: np.ndarray) -> np.ndarray:
    rgb = img[..., :3].astype(int)
    return (rgb[..., 2] > 190) & (rgb[..., 1] > 170) & (rgb[..., 2] >= rgb[..., 0])


def _browser() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    if os.environ.get("ICECARVE_REQUIRE_BROWSER"):
        pytest.fail("ICECARVE_REQUIRE_BROWSER is set but no chromium is installed (apt-get install chromium)")
    pytest.skip("no chromium on this machine (Debian: apt-get install chromium); .ci/run installs it")


def _env(**kw):
    return gym.make("IceCarve-v2", preset="column", target="A", device="cpu", horizon=40, **kw)


def test_web_viewer_shows_the_ice_and_the_target_outline_in_chromium(tmp_path):
    """The env in human mode serves its frames on localhost; headless Chromium loads the page, and its screenshot
    shows the frame: frosty ice over a large area and the orange target outline, about as many outline pixels as
    the frame itself has (pixels of the page, not just a 200 status)."""
    browser = _browser()
    env = _env(render_mode="human", viewer="web")
    u = env.unwrapped
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([0.5, 0.0, 1.0], dtype=np.float32))
    assert u.viewer.frames == 4  # reset and every step
    frame = u._frame()
    shot = tmp_path / "shot.png"
    r = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                        f"--screenshot={shot}", "--window-size=480,480", u.viewer.url],
                       capture_output=True, text=True, timeout=120)
    env.close()
    assert r.returncode == 0 and shot.exists(), r.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("RGB"))
    n_orange, n_frame = int(_orange(img).sum()), int(_orange(frame).sum())
    print(f"\nscreenshot {img.shape}: ice {_ice(img).mean():.2f} of the pixels, outline {n_orange} px (frame "
          f"{n_frame})")
    assert _ice(img).mean() > 0.2
    assert n_frame > 500 and 0.8 * n_frame <= n_orange <= 1.2 * n_frame


def test_web_viewer_reports_the_keys_held_in_the_page_and_keyboard_play_carves():
    """Keys posted by the page (as its script does) reach ``held`` and ``pressed``; keyboard play with the right
    arrow held and the jet switched on moves the emitter right and heats the ice."""
    viewer = WebViewer(announce=False)
    try:
        def post(key, down):
            req = urllib.request.Request(viewer.url + "key", data=json.dumps({"key": key, "down": down}).encode(),
                                         headers={"Content-Type": "application/json"}, method="POST")
            assert urllib.request.urlopen(req, timeout=10).status == 204

        post("ArrowRight", True)
        post(" ", True)
        post(" ", False)
        assert viewer.held() == {"ArrowRight"} and viewer.pressed() == ["ArrowRight", " "]
        bad = urllib.request.Request(viewer.url + "key", data=b"[1]", method="POST")
        with pytest.raises(urllib.error.HTTPError) as exc:
            urllib.request.urlopen(bad, timeout=10)
        assert exc.value.code == 400
        post(" ", True)
        env = _env(render_mode="human", viewer="web")
        env.reset(seed=0)
        x0 = env.unwrapped.emitter_positions[0, 0]
        env.unwrapped.close()  # play installs the viewer given
        info = play(env, viewer, steps=5, seed=0, echo=False)
        assert info["steps"] == 5
        assert env.unwrapped.emitter_positions[0, 0] > x0 and info["heat_injected"] > 0.0
        assert viewer.frames == 6
    finally:
        viewer.close()


def test_keyboard_pilot_maps_keys_to_actions():
    p = KeyboardPilot()
    a = p.action({"ArrowLeft", "ArrowUp"}, [])
    assert a.tolist() == [-1.0, 1.0, -1.0]  # moving, jet off
    a = p.action(set(), [" ", "-"])
    assert a[2] == pytest.approx(2 * 0.75 - 1) and not p.quit_asked
    p.action(set(), ["r", "Escape"])
    assert p.reset_asked and p.quit_asked


def test_pygame_window_shows_the_frame_and_reads_the_keyboard(monkeypatch):
    """Under SDL's dummy video driver: the window holds exactly the env's frame after each step, and a key event
    reaches ``held``."""
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = _env(render_mode="human", viewer="pygame")
    try:
        env.reset(seed=0)
        env.step(np.array([0.0, 0.5, 1.0], dtype=np.float32))
        viewer = env.unwrapped.viewer
        np.testing.assert_array_equal(viewer.window_pixels(), env.unwrapped._frame())
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_LEFT, unicode="", mod=0, scancode=0))
        assert "ArrowLeft" in viewer.held()
        pygame.event.post(pygame.event.Event(pygame.KEYUP, key=pygame.K_LEFT, unicode="", mod=0, scancode=0))
        assert "ArrowLeft" not in viewer.held()
    finally:
        env.close()


def test_vector_env_renders_a_grid_of_its_worlds():
    env = IceCarveVectorEnv(3, preset="column", target=["A", "O", "X"], device="cpu", render_mode="rgb_array",
                            render_worlds=2)
    env.reset(seed=0)
    env.step(np.tile([0.5, 0.0, 1.0], (3, 1)).astype(np.float32))
    grid = env.render()
    T = IceCarveVectorEnv.TILE
    assert grid.shape == (T, 2 * T, 3) and grid.dtype == np.uint8
    left, right = grid[:, :T], grid[:, T:]
    assert _orange(left).sum() > 100 and _orange(right).sum() > 100 and not np.array_equal(left, right)
    human = IceCarveVectorEnv(2, preset="column", target="A", device="cpu", render_mode="human", viewer="web")
    try:
        human.reset(seed=0)
        human.step(np.zeros((2, 3), dtype=np.float32))
        assert human.viewer.frames == 2
    finally:
        human.close()


def test_bad_viewer_arguments_name_the_parameter():
    with pytest.raises(ValueError, match="viewer must be one of"):
        _env(render_mode="human", viewer="x11")
    with pytest.raises(ValueError, match="render_worlds"):
        IceCarveVectorEnv(2, preset="column", render_mode="rgb_array", render_worlds=0)
    with pytest.raises(ValueError, match="render_mode"):
        IceCarveVectorEnv(2, preset="column", render_mode="window")
    with pytest.raises(ValueError, match="frame must be"):
        v = WebViewer(announce=False)
        try:
            v.show(np.zeros((4, 4), dtype=np.uint8))
        finally:
            v.close()
