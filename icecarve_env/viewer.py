"""Live viewers for ``render_mode="human"``: a pygame window where there is a display, else a local web page.

Both take RGB frames (``show``) and report the keyboard (``held`` and ``pressed``) under the browser's
``KeyboardEvent.key`` names ("ArrowLeft", " ", "+", "r", "Escape", ...), so that :mod:`icecarve_env.play` drives
either the same way.

* :class:`PygameViewer`: a window (the Gymnasium convention for human rendering; ``pip install icecarve[viewer]``).
* :class:`WebViewer`: an HTTP server on localhost (standard library) serving one page that shows the latest frame
  live (the page long-polls ``/frame.png``, which answers as soon as a newer frame exists) and posts the keys held
  in it back (``/key``). It needs no display: open its ``url`` in any browser, on this machine or through an SSH
  tunnel (``ssh -L 8765:localhost:8765 host``).

:func:`make_viewer` picks one: ``"auto"`` is pygame when it imports and a display exists (``DISPLAY``,
``WAYLAND_DISPLAY`` or ``SDL_VIDEODRIVER`` set, or macOS / Windows), else the web page.
"""

from __future__ import annotations

import io
import json
import os
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlparse

import numpy as np
from PIL import Image

__all__ = ["PygameViewer", "VIEWERS", "WebViewer", "make_viewer"]

VIEWERS = ("auto", "pygame", "web")
#: Longest a page's request for a newer frame waits [s] before it is answered with the current one
LONG_POLL_S = 10.0

_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ background: #111318; color: #c8d0dc; font: 14px sans-serif; margin: 0; display: flex;
       flex-direction: column; align-items: center; }}
img {{ image-rendering: auto; margin-top: 12px; max-width: 98vw; }}
p {{ margin: 8px; }}
</style></head>
<body tabindex="0">
<img id="frame" src="/frame.png?after=-1" alt="IceCarve frame">
<p id="help">{help}</p>
<script>
const img = document.getElementById("frame");
let seq = {seq};
async function poll() {{
  for (;;) {{
    try {{
      const r = await fetch("/frame.png?after=" + seq, {{cache: "no-store"}});
      if (r.status === 410) return;  // the viewer was closed
      seq = parseInt(r.headers.get("X-Frame") || seq);
      const url = URL.createObjectURL(await r.blob());
      img.onload = () => URL.revokeObjectURL(url);
      img.src = url;
    }} catch (e) {{
      await new Promise(res => setTimeout(res, 500));
    }}
  }}
}}
function send(key, down) {{
  fetch("/key", {{method: "POST", headers: {{"Content-Type": "application/json"}},
                 body: JSON.stringify({{key: key, down: down}})}});
}}
document.addEventListener("keydown", e => {{ if (!e.repeat) send(e.key, true); e.preventDefault(); }});
document.addEventListener("keyup", e => send(e.key, false));
window.addEventListener("blur", () => send("", false));
window.addEventListener("load", poll);
</script></body></html>
"""


def display_available() -> bool:
    """Whether a window can open: an X11 or Wayland display, macOS or Windows, or SDL told a driver."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or os.environ.get("SDL_VIDEODRIVER")
                or sys.platform in ("darwin", "win32"))


def make_viewer(kind: str = "auto", *, title: str = "IceCarve", fps: float | None = None, port: int = 0,
                help_text: str = ""):
    """A viewer of ``kind`` (:data:`VIEWERS`); ``fps`` paces ``show`` to at most that many frames per second
    (None: as fast as frames come); ``port`` the web viewer's (0: any free one)."""
    if kind not in VIEWERS:
        raise ValueError(f"viewer must be one of {list(VIEWERS)}, got {kind!r}")
    if kind == "auto":
        try:
            import pygame  # noqa: F401
        except ImportError:
            kind = "web"
        else:
            kind = "pygame" if display_available() else "web"
    if kind == "pygame":
        return PygameViewer(title=title, fps=fps)
    return WebViewer(title=title, fps=fps, port=port, help_text=help_text)


class _Pacer:
    """Sleeps in ``wait`` so that calls come at most ``fps`` per second."""

    def __init__(self, fps: float | None):
        if fps is not None and not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number or None, got {fps!r}")
        self.period = 0.0 if fps is None else 1.0 / float(fps)
        self.last = None

    def wait(self) -> None:
        now = time.perf_counter()
        if self.last is not None and self.period > 0.0:
            delay = self.last + self.period - now
            if delay > 0:
                time.sleep(delay)
                now += delay
        self.last = now


def _check_frame(frame) -> np.ndarray:
    a = np.asarray(frame)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8 or min(a.shape[:2]) < 1:
        raise ValueError(f"frame must be an (height, width, 3) uint8 RGB image, got {a.dtype} {a.shape}")
    return a


class WebViewer:
    """A local web page that shows the frames live and reports the keys held in it (see the module docstring).

    Args:
        title: the page's title.
        fps: pace of :meth:`show` (None: unpaced).
        host, port: where the server listens (port 0: any free one; ``url`` says which).
        help_text: a line under the frame (the controls, for keyboard play).
        announce: print the page's address to stderr once.
    """

    def __init__(self, title: str = "IceCarve", fps: float | None = None, host: str = "127.0.0.1", port: int = 0,
                 help_text: str = "", announce: bool = True):
        self.title, self.help_text = str(title), str(help_text)
        self._pacer = _Pacer(fps)
        self._cond = threading.Condition()
        self._png = None
        self._seq = -1
        self._held: set[str] = set()
        self._pressed: list[str] = []
        self._closed = False
        viewer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # quiet: one line per frame would flood the terminal
                pass

            def _send(self, code: int, body: bytes, ctype: str, extra: dict | None = None) -> None:
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                for k, v in (extra or {}).items():
                    self.send_header(k, v)
                self.end_headers()
                try:
                    self.wfile.write(body)
                except (BrokenPipeError, ConnectionResetError):  # the page went away mid-answer
                    pass

            def do_GET(self):
                url = urlparse(self.path)
                if url.path == "/":
                    with viewer._cond:
                        seq = viewer._seq
                    page = _PAGE.format(title=viewer.title, help=viewer.help_text, seq=seq)
                    self._send(200, page.encode(), "text/html; charset=utf-8")
                elif url.path == "/frame.png":
                    try:
                        after = int(parse_qs(url.query).get("after", ["-1"])[0])
                    except ValueError:
                        after = -1
                    with viewer._cond:
                        viewer._cond.wait_for(lambda: viewer._closed or viewer._seq > after or
                                              (viewer._png is not None and after < 0), timeout=LONG_POLL_S)
                        png, seq, closed = viewer._png, viewer._seq, viewer._closed
                    if closed:
                        self._send(410, b"closed", "text/plain")
                    elif png is None:
                        self._send(204, b"", "image/png", {"X-Frame": str(seq)})
                    else:
                        self._send(200, png, "image/png", {"X-Frame": str(seq)})
                else:
                    self._send(404, b"not found", "text/plain")

            def do_POST(self):
                if urlparse(self.path).path != "/key":
                    self._send(404, b"not found", "text/plain")
                    return
                try:
                    msg = json.loads(self.rfile.read(int(self.headers.get("Content-Length", "0"))) or b"{}")
                    key, down = str(msg["key"]), bool(msg["down"])
                except (ValueError, KeyError, TypeError):
                    self._send(400, b"expected {\"key\": str, \"down\": bool}", "text/plain")
                    return
                viewer._key(key, down)
                self._send(204, b"", "text/plain")

        self._server = ThreadingHTTPServer((host, int(port)), Handler)
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, name="icecarve-web-viewer", daemon=True)
        self._thread.start()
        self.url = f"http://{host}:{self._server.server_port}/"
        if announce:
            print(f"IceCarve viewer: open {self.url} in a browser", file=sys.stderr)

    def _key(self, key: str, down: bool) -> None:
        with self._cond:
            if not key:  # the page lost focus: nothing is held any more
                self._held.clear()
            elif down:
                self._held.add(key)
                self._pressed.append(key)
            else:
                self._held.discard(key)

    def show(self, frame) -> None:
        """Show ``frame`` ((h, w, 3) uint8 RGB) on the page (encoded once, served to every open page)."""
        if self._closed:
            raise RuntimeError("the viewer is closed")
        a = _check_frame(frame)
        buf = io.BytesIO()
        Image.fromarray(a).save(buf, format="PNG", compress_level=1)
        self._pacer.wait()
        with self._cond:
            self._png = buf.getvalue()
            self._seq += 1
            self._cond.notify_all()

    def held(self) -> set[str]:
        """The keys held down in the page now."""
        with self._cond:
            return set(self._held)

    def pressed(self) -> list[str]:
        """The keys pressed in the page since the last call, in order."""
        with self._cond:
            out, self._pressed = self._pressed, []
            return out

    @property
    def frames(self) -> int:
        """Frames shown so far."""
        return self._seq + 1

    def close(self) -> None:
        if self._closed:
            return
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._server.shutdown()
        self._server.server_close()


class PygameViewer:
    """A pygame window showing the frames (sized to the first), with the keyboard read from its events."""

    _NAMES = {"K_LEFT": "ArrowLeft", "K_RIGHT": "ArrowRight", "K_UP": "ArrowUp", "K_DOWN": "ArrowDown",
              "K_ESCAPE": "Escape", "K_SPACE": " ", "K_RETURN": "Enter", "K_KP_PLUS": "+", "K_KP_MINUS": "-"}

    def __init__(self, title: str = "IceCarve", fps: float | None = None):
        try:
            import pygame
        except ImportError as exc:
            raise ImportError("the pygame viewer needs pygame: pip install icecarve[viewer]") from exc
        self._pg = pygame
        pygame.display.init()
        self.title = str(title)
        self._pacer = _Pacer(fps)
        self._window = None
        self._held: dict[int, str] = {}
        self._pressed: list[str] = []
        self._codes = {getattr(pygame, k): v for k, v in self._NAMES.items() if hasattr(pygame, k)}
        self.closed_by_user = False

    def _pump(self) -> None:
        pg = self._pg
        for event in pg.event.get():
            if event.type == pg.QUIT:
                self.closed_by_user = True
                self._pressed.append("Escape")
            elif event.type == pg.KEYDOWN:  # held keys by code: a character's text on release may differ
                name = self._codes.get(event.key) or event.unicode or pg.key.name(event.key)
                self._held[event.key] = name
                self._pressed.append(name)
            elif event.type == pg.KEYUP:
                self._held.pop(event.key, None)

    def show(self, frame) -> None:
        """Show ``frame`` ((h, w, 3) uint8 RGB) in the window (opened at the first frame's size)."""
        a = _check_frame(frame)
        pg = self._pg
        if self._window is None or self._window.get_size() != (a.shape[1], a.shape[0]):
            self._window = pg.display.set_mode((a.shape[1], a.shape[0]))
            pg.display.set_caption(self.title)
        pg.surfarray.blit_array(self._window, a.swapaxes(0, 1))
        pg.display.flip()
        self._pacer.wait()
        self._pump()

    def window_pixels(self) -> np.ndarray:
        """The window's pixels now, (h, w, 3) uint8 (for tests and screenshots)."""
        if self._window is None:
            raise RuntimeError("no frame shown yet")
        return self._pg.surfarray.array3d(self._window).swapaxes(0, 1).copy()

    def held(self) -> set[str]:
        self._pump()
        return set(self._held.values())

    def pressed(self) -> list[str]:
        self._pump()
        out, self._pressed = self._pressed, []
        return out

    def close(self) -> None:
        if self._window is not None:
            self._pg.display.quit()
            self._window = None

