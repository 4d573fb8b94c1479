"""The paper's scenes (sim/scenes/, Figs 7-13): each test runs the "small" size on the CPU (``icecarve_viz.run``)
and checks the mechanism the paper claims for its figure, printing what it measured (run with ``pytest -s``).

The simulator is deterministic; seeds vary the discretisation (placement and size jitter, sim/scenes/), and the
subtle effects (Figs 9-10) are averaged over SEEDS. Runs that two tests share are computed once (``_run``): the
scene viscosity_x1 is the scene convection_on under another name (checked), so Fig 9 reuses Fig 10's runs.
Numbers quoted in the docstrings were measured on a busy 2-core CPU.
"""

from __future__ import annotations

import functools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import icecarve_viz
from sim import scenes

SEEDS = (0, 1)  #: seeds averaged over for the subtle effects (Figs 9-10)
HOT_AIR_TIME = 0.5  #: simulated time [s] of the Fig 9-10 runs: the cold air needs ~0.3 s to start pooling
DX = scenes.SPACING["small"]


@functools.cache
def _run(name: str, seed: int, seconds: float, device: str) -> dict:
    """The scene's measured numbers after ``seconds`` (cached: several tests share a run)."""
    res = icecarve_viz.run(name, size="small", seed=seed, seconds=seconds, frames=1, render=False, progress=False,
                           device=device)
    return res["metrics"]


def _mean(name: str, key: str, device: str, seconds: float = HOT_AIR_TIME) -> tuple[float, list[float]]:
    """Mean over SEEDS of one measured number, and the per-seed values."""
    vals = [_run(name, s, seconds, device)[key] for s in SEEDS]
    return float(np.mean(vals)), vals


def test_registry_lists_every_figure():
    """Every scene is registered with a figure, a docstring that names it, and default durations for both sizes."""
    figs = {spec.figure for spec in scenes.SCENES.values()}
    assert {"Fig. 12", "Figs. 7-8", "Fig. 9", "Fig. 10", "Fig. 11", "Fig. 13"} <= figs
    for spec in scenes.SCENES.values():
        assert spec.figure.split()[-1].split("-")[0] in spec.build.__doc__, spec.name
        assert set(spec.seconds) == set(scenes.SIZES), spec.name
    with pytest.raises(ValueError, match="unknown scene"):
        scenes.build("dragon")
    with pytest.raises(ValueError, match="size"):
        scenes.build("half_submerged", size="huge")
    with pytest.raises(ValueError, match="unknown SimConfig field"):
        scenes.build("half_submerged", no_such_parameter=1)


def test_full_sizes_build(device):
    """Every scene builds at the "full" size (2.5 mm, twice the small size's resolution: ~8x its particles, ~10^5
    for the scenes with air; built, not run: that is a GPU job)."""
    for name in scenes.SCENES:
        sim, meta = scenes.build(name, size="full", device=device)
        small, _ = scenes.build(name, size="small", device=device)
        print(f"\nfull {name}: {sim.n_particles} particles ({small.n_particles} small), substep {sim.dt:.3g} s")
        assert sim.config.spacing == scenes.SPACING["full"] and sim.n_particles > 6 * small.n_particles, name
        assert all(len(g) for g in meta["groups"].values()), name


def test_fig10_cold_air_pools_low_with_convection(device):
    """Fig 10: with convection on, the coldest tenth of the air sits lower than with it off, by > 1 spacing.

    Measured (0.5 s, seeds 0-1): the coldest tenth's mean height relative to the ice's mid-height is -12.9 / -13.9 mm
    with convection, -1.6 / -1.1 mm without (a pillar of ice at 0 C in air at 120 C). The paper's second
    observation, that the lower part then keeps more of its volume, shows as well: upper-minus-lower melted share
    +1.2 / +1.4 percentage points with convection, +0.1 / +0.04 without; it is asserted only to be larger with
    convection.
    """
    on, on_v = _mean("convection_on", "coldest_tenth_z_mm", device)
    off, off_v = _mean("convection_off", "coldest_tenth_z_mm", device)
    runs = {c: [_run(c, s, HOT_AIR_TIME, device) for s in SEEDS] for c in ("convection_on", "convection_off")}
    gap = {c: [r["melted_upper"] - r["melted_lower"] for r in rs] for c, rs in runs.items()}
    print(f"\nFig 10: coldest tenth of the air, mean z - ice mid-height [mm]: convection on {on_v} (mean {on:.2f}), "
          f"off {off_v} (mean {off:.2f}); upper - lower melted share: on {gap['convection_on']}, "
          f"off {gap['convection_off']}")
    assert on < off - DX * 1e3, f"coldest tenth: on {on:.2f} mm, off {off:.2f} mm (need on < off - {DX * 1e3} mm)"
    assert np.mean(gap["convection_on"]) > np.mean(gap["convection_off"]), gap


def test_fig9_viscous_air_keeps_more_ice(device):
    """Fig 9: with 5x air viscosity, less of the ice has melted after the same time (mean over seeds, by > 0.5 %).

    The paper's explanation: more viscous air moves more slowly, so fewer warm air particles come close to the ice
    and to each other to exchange heat (slower mixing of the warm air). Here that mixing is natural convection
    around a pillar at 0 C in air at 120 C; conduction through the air carries most of the heat at this size, so
    the effect is small. Measured (0.5 s, seeds 0-1): melted share 15.85 / 16.30 % at 1x, 15.55 / 15.91 % at 5x
    (2.15 % less on average), and the air shows the slower mixing directly: its coldest tenth pools 12.9 / 13.9 mm
    below the ice's middle at 1x, 7.9 / 8.9 mm at 5x.
    """
    scenes_same = [scenes.build(n, seed=0, device=device) for n in ("viscosity_x1", "convection_on")]
    (s1, m1), (s2, m2) = scenes_same
    assert s1.config == s2.config and s1.model.materials == s2.model.materials
    assert np.array_equal(m1["x0"], m2["x0"]), "viscosity_x1 must be the scene convection_on (their runs are shared)"
    x1, x1_v = _mean("convection_on", "melted", device)
    x5, x5_v = _mean("viscosity_x5", "melted", device)
    z1, z1_v = _mean("convection_on", "coldest_tenth_z_mm", device)
    z5, z5_v = _mean("viscosity_x5", "coldest_tenth_z_mm", device)
    print(f"\nFig 9: melted share at 1x air viscosity {x1_v} (mean {x1:.4f}), at 5x {x5_v} (mean {x5:.4f}): "
          f"{100 * (1 - x5 / x1):.2f} % less; coldest tenth of the air [mm from the ice's middle]: "
          f"1x {z1_v}, 5x {z5_v}")
    assert x5 < 0.995 * x1, f"5x viscosity melted {x5:.4f}, 1x {x1:.4f}: expected at least 0.5 % less"


def test_fig7_thin_parts_melt_first(device):
    """Figs 7-8: the teapot's thin handle and spout lose a larger share of their ice than its thick body (> 2x).

    Measured (0.1 s): thin parts (11 particles) 8.4 %, body 2.3 %.
    """
    r = _run("teapot", 0, 0.1, device)
    print(f"\nFig 7-8: melted share of the thin parts {r['melted_thin']:.4f} ({r['n_thin']} particles), "
          f"of the body {r['melted_body']:.4f}")
    assert r["n_thin"] >= 5, r
    assert r["melted_thin"] > 2.0 * r["melted_body"] > 0.0, r


def test_fig11_submerged_half_melts_faster(device):
    """Fig 11: the half of the block under water (as warm as the air, 20 C) melts > 3x faster than the half in air.

    Measured (0.1 s): submerged 7.0 %, in air 0.76 % (9.2x).
    """
    r = _run("half_submerged", 0, 0.1, device)
    print(f"\nFig 11: melted share submerged {r['melted_submerged']:.4f}, in air {r['melted_in_air']:.4f}, "
          f"ratio {r['ratio']:.2f}")
    assert r["melted_submerged"] > 3.0 * r["melted_in_air"] > 0.0, r


def test_fig11_free_block_floats_and_melts_faster_below(device):
    """Fig 11 with a free rigid block (Sec 5.3): released at its floating depth it stays afloat (held by the water,
    not the floor) and nearly still, and the part below the water line melts faster than the part above.

    Measured (0.2 s): bottom 11 mm above the floor, speed 2 mm/s, submerged 14 % vs above the line 5 %.
    """
    r = _run("floating", 0, 0.2, device)
    print(f"\nFig 11 (free): bottom {r['bottom_above_floor_mm']:.1f} mm above the floor, speed {r['speed']:.4f} m/s, "
          f"melted share submerged {r['melted_submerged']:.4f}, above {r['melted_in_air']:.4f}")
    assert r["bottom_above_floor_mm"] > 5.0, r
    assert r["speed"] < 0.02, r
    assert r["melted_submerged"] > 1.5 * r["melted_in_air"] > 0.0, r


def test_fig12_emitters_carve_the_symbol(device):
    """Fig 12: three sweeping emitters carve the symbol: mean carved depth inside it > 3x the depth outside.

    Measured (0.5 s, "T"): 2.06 mm inside, 0.33 mm outside (6.2x).
    """
    r = _run("symbol", 0, 0.5, device)
    print(f"\nFig 12: carved depth inside the symbol {r['depth_inside_mm']:.3f} mm, "
          f"outside {r['depth_outside_mm']:.3f} mm, contrast {r['contrast']:.2f}")
    assert r["depth_inside_mm"] > 0.5, r
    assert r["depth_inside_mm"] > 3.0 * r["depth_outside_mm"], r


def test_fig13_icicles_melt_one_after_another_and_drops_are_blown_away(device):
    """Fig 13: the icicles melt in the order the stream meets them (each of the first three loses more than the
    next), and the stream blows the melt-water drops downstream, for every seed of three.

    The first icicle is as wide as the second (two particles across at the small size; twice as wide at the full
    size) and shorter, so its lead is not a matter of thinness. Measured (0.6 s):
    melted shares [0.733, 0.527, 0.045, 0.004] (seed 0); 17-18 drops carried 6.8, 6.4, 5.9 mm downstream
    (seeds 0-2), 1.8-2.7 mm sideways.
    """
    runs = [_run("icicles", s, 0.6, device) for s in (0, 1, 2)]
    for seed, r in enumerate(runs):
        m = r["melted"]
        print(f"\nFig 13 seed {seed}: melted share per icicle along the stream {np.round(m, 4).tolist()}; warm air "
              f"off axis {r['warm_spread_before_mm']:.1f} mm before / {r['warm_spread_after_mm']:.1f} mm after the "
              f"first icicle; {r['n_drops']} drops, {r['drop_dx_mm']:.2f} mm downstream, "
              f"{r['drop_dy_mm']:.2f} sideways")
        assert m[0] > 0.3, m
        assert m[0] > m[1] > m[2] >= m[3], m
        assert r["n_drops"] >= 5 and r["drop_dx_mm"] > 0.0, r
    assert np.mean([r["drop_dx_mm"] for r in runs]) > 2.0


def test_sec53_heat_source_cuts_a_free_bar_in_two(device):
    """Sec 5.3: a jet aimed at the middle of a free ice bar melts it through; the bar becomes two rigid bodies, one
    made of the particles that started left of the jet, the other of those right of it.

    Measured (0.6 s in one step, seed 0): pieces of 18 and 16 particles of the bar's 56.
    """
    r = _run("split", 0, 0.6, device)
    print(f"\nSec 5.3 split: {r['n_bodies']} bodies of {r['pieces']} particles, {r['melted_g']:.2f} g melted")
    assert r["n_bodies"] == 2, r
    assert r["started_left_of_jet"] == 1 and r["started_right_of_jet"] == 1, r
    assert min(r["pieces"]) >= 8, r


def test_frame_top_view_maps_the_carved_depth(device):
    """A frame's top view maps how far the ice's metaball surface (the one the mesh and the env's renderer show)
    has sunk since the build: 0 on the intact block, one spacing where the top layer is gone, nothing off the block.
    The frame itself is an RGB image of the requested size with both of the symbol scene's views."""
    sim, meta = scenes.build("symbol", device=device)
    assert meta["name"] == "symbol" and meta["figure"] == scenes.SCENES["symbol"].figure
    depth, (x0, x1, y0, y1) = icecarve_viz.frames.top_depth_map(sim, meta)
    ny, nx = depth.shape
    cx = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
    cy = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
    px, py = np.meshgrid(cx, cy)  # (ny, nx), as depth
    block = (np.abs(px - 0.03) < 0.015) & (np.abs(py - 0.03) < 0.015)
    np.testing.assert_allclose(depth[block], 0.0, atol=1e-6)
    assert np.isnan(depth[(px < 0.003) | (py > 0.057)]).all()
    x = sim.positions()
    # Drain the top layer of a strip x in [15, 35] mm: a groove one spacing deep, 1.5 spacings from the intact
    # part checked (x in [42.5, 47.5] mm), which the rounding of the groove's edges does not reach.
    strip = (np.abs(x[:, 0] - 0.025) < 0.01) & (x[:, 2] > 0.015 - DX) & (sim.media() == int(scenes.common.ICE))
    sim.state.particle_active.assign(np.where(strip, 0, 1).astype(np.int32))
    depth, _ = icecarve_viz.frames.top_depth_map(sim, meta)
    groove = (np.abs(px - 0.025) < 0.003) & (np.abs(py - 0.03) < 0.015)
    intact = (np.abs(px - 0.045) < 0.0025) & (np.abs(py - 0.03) < 0.015)
    print(f"\ngroove floor {depth[groove].min():.3f}-{depth[groove].max():.3f} mm, intact "
          f"{depth[intact].min():.3f}-{depth[intact].max():.3f} mm")
    np.testing.assert_allclose(depth[groove], 1e3 * DX, atol=0.05e3 * DX)
    np.testing.assert_allclose(depth[intact], 0.0, atol=0.02e3 * DX)
    img = icecarve_viz.render_frame(sim, meta, "text", size_px=(800, 400))
    assert img.shape == (400, 800, 3) and img.dtype == np.uint8 and img.std() > 5.0


def test_cli_writes_video_and_stills(tmp_path, device):
    """``python -m icecarve_viz <name>`` writes the video (mp4, or GIF without ffmpeg), three stills and a mesh."""
    out = tmp_path / "scenes"
    cmd = [sys.executable, "-m", "icecarve_viz", "half_submerged", "--seconds", "0.002", "--frames", "2",
           "--out", str(out), "--device", device, "--mesh"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=Path(__file__).parents[1])
    assert p.returncode == 0, p.stderr[-2000:]
    videos = list(out.glob("half_submerged.mp4")) + list(out.glob("half_submerged.gif"))
    assert videos and videos[0].stat().st_size > 1000, (list(out.iterdir()), p.stderr[-2000:])
    for tag in ("first", "middle", "last"):
        assert (out / f"half_submerged_{tag}.png").stat().st_size > 1000
    assert (out / "half_submerged_ice.obj").stat().st_size > 1000
    assert "melted_submerged" in p.stdout
