"""Running a scene: step it, render frames into a video and stills, export the final ice surface, measure."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from sim import scenes
from sim.surface import export_mesh, particle_surface

from .frames import render_frame
from .video import open_video

if TYPE_CHECKING:
    from sim import Simulation
    from sim.scenes import SceneSpec


def summary_text(spec: SceneSpec, meta: dict, sim: Simulation, metrics: dict) -> str:
    """The frame's caption: scene, time, particle count and the first measured numbers."""
    nums = []
    for k, v in metrics.items():
        if isinstance(v, float):
            nums.append(f"{k}={v:.3g}")
        elif isinstance(v, list):
            nums.append(f"{k}=[{', '.join(f'{u:.2f}' for u in v)}]")
    head = f"{spec.name} ({spec.figure}, {meta['size']})  t = {sim.time:.3f} s  n = {sim.n_particles}"
    line, lines = "", []
    for item in nums[:6]:
        if len(line) + len(item) > 110:
            lines.append(line)
            line = ""
        line += item + "  "
    lines.append(line)
    return head + "\n" + "\n".join(lines)


#: Frame styles of :func:`run`: the particles (side and top views, air by temperature), or the ice and water
#: surfaces ray-traced (icecarve_viz/raytrace.py)
STYLES = ("particles", "raytrace")
#: Image size (width, height) [px, multiples of 16 for the video codec] and rays per pixel per axis of the
#: ray-traced frames
RAYTRACE_SIZE = (768, 576)
RAYTRACE_SAMPLES = 2


def raytraced_frame(sim, size: tuple[int, int] = RAYTRACE_SIZE, samples: int = RAYTRACE_SAMPLES, camera=None,
                    progress: bool = False):
    """The ice and water surfaces of world 0 (``sim.particle_surface``), ray-traced (:func:`raytrace`); None
    when neither is left."""
    from .raytrace import raytrace, surface_meshes

    meshes = surface_meshes(sim)
    if not meshes:
        return None
    return raytrace(meshes, size, camera=camera, samples=samples, device=sim.device, progress=progress)


def run(name: str, size: str = "small", seed: int = 0, seconds: float | None = None, frames: int = 30,
        out: str | Path | None = "out/scenes", device: str | None = None, mesh: bool = False, render: bool = True,
        progress: bool = True, style: str = "particles", **overrides) -> dict:
    """Build a scene (:func:`sim.scenes.build`), run it for ``seconds`` in ``frames`` steps and measure its mechanism.

    The scene's ``drive`` (moving emitters) is called before every step of at most ``meta["control_interval"]``.
    With ``render`` it writes ``out/<name>.mp4`` (or .gif), ``out/<name>_first.png``, ``_middle.png`` and
    ``_last.png``, in ``style`` (:data:`STYLES`: the particles' views, or the surfaces ray-traced, RAYTRACE_SIZE);
    with ``mesh`` also the final ice surface ``out/<name>_ice.obj`` (marching cubes, needs trimesh) and a
    ray-traced still of it, ``out/<name>_ice.png``.

    Returns:
        dict with ``sim``, ``meta``, ``metrics`` (the scene's measure at the end), ``files`` (paths written) and
        ``wall_s``.
    """
    spec = scenes.get(name)
    if style not in STYLES:
        raise ValueError(f"style must be one of {list(STYLES)}, got {style!r}")
    if not (isinstance(frames, int) and frames >= 1):
        raise ValueError(f"frames must be a positive integer, got {frames!r}")
    sim, meta = spec.build(size=size, seed=seed, device=device, **overrides)
    seconds = float(spec.seconds[size] if seconds is None else seconds)
    if not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be a positive number, got {seconds!r}")
    out = Path(out) if out is not None else None
    files = []
    writer = None
    stills = {0: "first", frames: "last"}
    if 0 < frames // 2 < frames:  # one frame: no middle (it would overwrite the first)
        stills[frames // 2] = "middle"
    if render:
        if out is None:
            raise ValueError("render=True needs an output directory (out)")
        out.mkdir(parents=True, exist_ok=True)
        writer, video = open_video(out / f"{name}.mp4", fps=max(2.0, min(30.0, frames / 5.0)))  # ~5 s of video

    def snapshot(k: int) -> None:
        if writer is None:
            return
        img = None
        if style == "raytrace":
            img = raytraced_frame(sim)
        if img is None:  # the particles' views (or nothing left to ray-trace)
            img = render_frame(sim, meta, summary_text(spec, meta, sim, spec.measure(sim, meta)))
        writer.append_data(img)
        if k in stills:
            import imageio.v2 as iio

            p = out / f"{name}_{stills[k]}.png"
            iio.imwrite(str(p), img)
            files.append(p)

    t0 = time.perf_counter()
    frame_dt = seconds / frames
    chunk = meta["control_interval"] if spec.drive is not None and meta["control_interval"] else frame_dt
    n_chunks = max(1, int(math.ceil(frame_dt / chunk - 1e-9)))
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=frames, desc=f"{name} ({size})", unit="frame")
        except ImportError:
            bar = None
    snapshot(0)
    for k in range(1, frames + 1):
        for _ in range(n_chunks):
            if spec.drive is not None:
                spec.drive(sim, meta, sim.time)
            sim.step(frame_dt / n_chunks)
        snapshot(k)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    if writer is not None:
        writer.close()
        files.insert(0, video)
    metrics = spec.measure(sim, meta)
    if mesh:
        v, f = particle_surface(sim, media=("ice",))
        if len(f):
            out.mkdir(parents=True, exist_ok=True)
            files.append(export_mesh(v, f, out / f"{name}_ice.obj"))
            still = out / f"{name}_ice.png"
            from PIL import Image

            from .raytrace import raytrace

            Image.fromarray(raytrace({"ice": (v, f)}, RAYTRACE_SIZE, samples=RAYTRACE_SAMPLES, device=sim.device,
                                     progress=progress)).save(still)
            files.append(still)
        else:
            print("no ice left: no mesh written", file=sys.stderr)
    return dict(sim=sim, meta=meta, metrics=metrics, files=files, wall_s=time.perf_counter() - t0)
