"""Fluid mechanics of the weakly compressible SPH water (Eq 2-6, cohesion) against analytic answers, on the CPU.

Every scene is small (at most ~2,600 particles including walls) so that the file runs in well under two
minutes on two shared cores. All scenes use the default spacing dx = 0.005 m and support h = 2 dx.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import sim
from sim import Material

DX = 0.005
G = 9.81


def _fibonacci_directions(n: int = 400) -> np.ndarray:
    """Nearly uniform unit vectors on the sphere, (n, 3)."""
    k = np.arange(n) + 0.5
    polar = np.arccos(1.0 - 2.0 * k / n)
    azimuth = math.pi * (1.0 + math.sqrt(5.0)) * k
    return np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], 1)


_DIRECTIONS = _fibonacci_directions()


def _caliper_ratio(x: np.ndarray) -> float:
    """Largest over smallest extent of a particle cloud from its centre, max_n / min_n of max_i (x_i - c) . n.

    The support function of the cloud over ~400 directions: sqrt(3) for a cube (corner vs face), ~1.14 for
    the lattice ball of a few hundred particles; rotation invariant and blind to the radial distribution.
    """
    extent = ((x - x.mean(0)) @ _DIRECTIONS.T).max(0)
    return float(extent.max() / extent.min())


def _layer_means(z: np.ndarray, u: np.ndarray, n_layers: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean height [m] and mean u of the particles in each dx-thick layer 0..n_layers-1 above z = 0."""
    layer = np.clip(np.floor(z / DX).astype(int), 0, n_layers - 1)
    zl = np.array([z[layer == k].mean() for k in range(n_layers)])
    ul = np.array([u[layer == k].mean() for k in range(n_layers)])
    return zl, ul


# 1. Hydrostatics ---------------------------------------------------------------------------------------

#: Speed bounds of the settled column, as fractions of sqrt(g H) (0.77 m/s for H = 6 cm). Its residual
#: motion is slow rearrangement of the initial cubic lattice against the particle walls, damped only by
#: the artificial viscosity; before the fixes in sim/fluid.py vmax was 0.26 sqrt(g H) at t = 0.2 s.
#: The single fastest particle is chaotic (an occasional surface particle pops to ~0.1 sqrt(g H) and
#: round-off changes when), so the bulk is bounded by the 99th percentile and the maximum more loosely.
HYDRO_VMAX_FRACTION = 0.12
HYDRO_P99_FRACTION = 0.035
HYDRO_RMS_FRACTION = 0.015
#: Kinetic energy must decay: the final rms speed below this fraction of its peak.
HYDRO_RMS_DECAY = 0.25


def test_hydrostatic_column_comes_to_rest(device):
    """A 6 cm water column settles: hydrostatic, <=1% deep density error, in the tank, speeds decay (bounds above)."""
    lx, height, tank_h = 0.04, 0.06, 0.08
    cfg = sim.SimConfig.preset("paper", spacing=DX, convection=False, wall_heat_transfer=0.0)
    b = sim.SceneBuilder(cfg, tank=((0.0, 0.0, 0.0), (lx, lx, tank_h)))
    b.add_box("water", (0.0, 0.0, 0.0), (lx, lx, height), temperature=20.0)
    s = b.build(device)
    water = s.media() == Material.WATER
    assert (s.bodies() == -1).sum() > 0, "the tank walls must be boundary particles"
    rho0 = b.materials[Material.WATER].rest_density
    k = b.materials[Material.WATER].stiffness
    h = cfg.support_radius
    v_ref = math.sqrt(G * height)
    lo, hi = np.array(b.tank_lo), np.array(b.tank_hi)

    times, vmax, vp99, vrms = [], [], [], []
    while s.time < 0.4 - 1e-9:
        s.step(0.025)
        x, v = s.positions()[water], s.velocities()[water]
        assert ((x > lo) & (x < hi)).all(), f"a water particle left the tank by t={s.time:.3f} s"
        speed = np.linalg.norm(v, axis=1)
        times.append(s.time)
        vmax.append(speed.max())
        vp99.append(np.percentile(speed, 99))
        vrms.append(math.sqrt((speed**2).mean()))
    times, vmax, vp99, vrms = np.array(times), np.array(vmax), np.array(vp99), np.array(vrms)

    x, rho = s.positions()[water], s.densities()[water]
    z_top = x[:, 2].max() + 0.5 * DX
    # Volume is conserved: the free surface stays within one spacing of where it started.
    assert abs(z_top - height) <= DX, f"free surface at {z_top:.4f} m, started at {height} m"
    deep = x[:, 2] < z_top - h
    err = np.abs(rho[deep] / rho0 - 1.0)
    assert err.max() <= 0.01, f"deep density error {err.max():.4f} > 1%"

    # The column's weight is carried by pressure: layer-mean p = rho0 g depth, between h off the floor and
    # h below the surface (the density bound above alone would allow 17x the hydrostatic compression).
    # Columns within h of a side wall are left out: the layer on a wall rests at up to ~2x the hydrostatic
    # pressure, since the Akinci boundary force acts with p_i alone (sim/fluid.py).
    p = np.maximum(k * (rho - rho0), 0.0)
    inner = ((x[:, :2] > lo[:2] + h) & (x[:, :2] < hi[:2] - h)).all(1)
    z_edges = np.arange(h, z_top - h, DX)
    for z0 in z_edges:
        sel = inner & (x[:, 2] >= z0) & (x[:, 2] < z0 + DX)
        if sel.sum() < 10:
            continue
        expected = rho0 * G * (z_top - x[sel, 2].mean())
        assert abs(p[sel].mean() - expected) <= 0.1 * rho0 * G * height, (
            f"layer at z={z0:.4f} m: mean pressure {p[sel].mean():.1f} Pa, hydrostatic {expected:.1f} Pa")

    late = times > 0.3 + 1e-9
    assert vmax[late].max() <= HYDRO_VMAX_FRACTION * v_ref, (
        f"max speed {vmax[late].max():.4f} m/s after 0.3 s exceeds {HYDRO_VMAX_FRACTION} sqrt(gH) "
        f"= {HYDRO_VMAX_FRACTION * v_ref:.4f} m/s")
    assert vp99[late].max() <= HYDRO_P99_FRACTION * v_ref, (
        f"99th-percentile speed {vp99[late].max():.4f} m/s after 0.3 s exceeds {HYDRO_P99_FRACTION} sqrt(gH)")
    assert vrms[-1] <= HYDRO_RMS_FRACTION * v_ref, f"rms speed {vrms[-1]:.4f} m/s at rest"
    assert vrms[-1] <= HYDRO_RMS_DECAY * vrms.max(), (
        f"rms speed did not decay: {vrms[-1]:.4f} m/s at the end vs peak {vrms.max():.4f} m/s")


#: Still water with the default cohesion: from these times on [s] (the release from the unloaded lattice rings for
#: ~0.1 s, longer in a shallow column, where more of the water lies under the surface's cohesive stress) the
#: mechanical pressure must be hydrostatic at every read-out, every 5 ms.
STILL_SETTLED = {0.03: 0.25, 0.06: 0.15}
#: Water's real surface tension at the default spacing (module docstring of sim/fluid.py): sigma 0.072 N/m.
GAMMA_WATER = 0.24
STILL_TOLERANCE = 0.05  #: of rho0 g H


def _still_column(device, height: float, t_end: float, gamma: float | None = None) -> np.ndarray:
    """(time, mechanical, equation-of-state) deviations of a still water column with the default cohesion in a
    4 x 4 cm tank: the mean pressure of the water more than h from the side walls, the floor and the top particle,
    minus the weight of the water above each particle per tank area (exact hydrostatics, free of any choice of
    surface height), over rho0 g H."""
    lx = 0.04
    extra = {} if gamma is None else dict(surface_tension=gamma)
    cfg = sim.SimConfig.preset("paper", spacing=DX, convection=False, wall_heat_transfer=0.0,
                               air_model="surface_flux", **extra)
    assert cfg.surface_tension > 0.0
    b = sim.SceneBuilder(cfg, tank=((0.0, 0.0, 0.0), (lx, lx, height + 4 * DX)))
    b.add_box("water", (0.0, 0.0, 0.0), (lx, lx, height), temperature=20.0)
    s = b.build(device)
    water = s.media() == Material.WATER
    rho0, h = b.materials[Material.WATER].rest_density, cfg.support_radius
    weight = rho0 * DX**3 * G / lx**2  # [Pa] per particle above
    out = []
    while s.time < t_end - 1e-9:
        s.step(0.005)
        x = s.positions()[water]
        z = np.sort(x[:, 2])
        hydro = weight * (len(z) - np.searchsorted(z, x[:, 2], side="right"))
        inner = ((x[:, :2] > h) & (x[:, :2] < lx - h)).all(1) & (x[:, 2] > h) & (x[:, 2] < z[-1] - h)
        row = [s.time]
        for p in (s.pressures(mechanical=True)[water], s.pressures()[water]):
            row.append((p[inner].mean() - hydro[inner].mean()) / (rho0 * G * height))
        out.append(row)
    return np.array(out)


@pytest.mark.parametrize("height,gamma", [(0.03, None), (0.06, None), (0.06, GAMMA_WATER)])
def test_still_water_with_cohesion_stays_hydrostatic(device, height, gamma):
    """Still columns of 6 and 12 layers with the default cohesion, and of 12 with water's real one: the mechanical
    pressure (equation of state plus cohesion's virial, ``pressures(mechanical=True)``) is within 5 % of rho0 g H of
    hydrostatic at every read-out after settling. The equation-of-state pressure alone reads higher by cohesion's
    intrinsic pressure, a larger share of the shallow column (measured: +6.2..+8.5 % at 3 cm, +0.4..+3.1 % at 6 cm
    after settling; the mechanical one +1.4..+3.7 % and -2.0..+0.8 %; at gamma = 0.24: +11..+12 % and
    +0.05..+0.9 %)."""
    settled = STILL_SETTLED[height]
    dev = _still_column(device, height, settled + 0.15, gamma)
    late = dev[dev[:, 0] > settled + 1e-9]
    print(f"\n{height * 100:.0f} cm column after {settled} s: mechanical {late[:, 1].min():+.4f}.."
          f"{late[:, 1].max():+.4f}, "
          f"equation of state {late[:, 2].min():+.4f}..{late[:, 2].max():+.4f} rho0 g H off hydrostatic")
    worst = late[np.argmax(np.abs(late[:, 1]))]
    assert abs(worst[1]) <= STILL_TOLERANCE, f"t={worst[0]:.3f} s: mean pressure {worst[1]:+.4f} rho0 g H off"
    # The intrinsic pressure the mechanical read-out takes off: cohesion pulls, so the EOS pressure reads higher.
    assert (late[:, 2] > late[:, 1]).all()


def test_mechanical_pressure_is_the_eos_pressure_without_cohesion(device):
    """With surface_tension = 0 there is no pair virial to add: both read-outs are the same array; with cohesion,
    only water (and ice) change, by a negative virial."""
    for gamma in (0.0, 0.05):
        cfg = sim.SimConfig.preset("paper", spacing=DX, surface_tension=gamma)
        b = sim.SceneBuilder(cfg, tank=((0.0, 0.0, 0.0), (0.03, 0.03, 0.03)))
        b.add_box("water", (0.0, 0.0, 0.0), (0.03, 0.03, 0.01), temperature=20.0)
        b.add_air()
        s = b.build(device)
        s.step(0.002)
        p, pm, water = s.pressures(), s.pressures(mechanical=True), s.media() == Material.WATER
        if gamma == 0.0:
            np.testing.assert_array_equal(pm, p)
        else:
            np.testing.assert_array_equal(pm[~water], p[~water])
            assert (pm[water] <= p[water]).all() and (pm[water] < p[water]).mean() > 0.9
    with pytest.raises(TypeError, match="mechanical"):
        s.pressures(mechanical="yes")


# 2. Viscosity ------------------------------------------------------------------------------------------

#: Kinematic viscosity of the shear-flow tests [m^2/s]: raised so that steady state comes in ~0.1 s
#: (the viscous time H^2 / (pi^2 nu) is 16-25 ms); the CFL limit, not viscosity, sets dt.
SHEAR_NU = 0.01


def _shear_scene(device, n_layers: int, tank_top: float, gravity, plate_velocity=None):
    """Water filling n_layers spacings above the tank floor z = 0, under the tank lid or a moving solid plate.

    Cohesion is switched off: these tests isolate viscosity, and without an adhesion term cohesion pulls the
    water slab off the walls (see the module docstring of sim/fluid.py).
    """
    lx = 6 * DX  # periodic length: a multiple of dx and >= 3 support radii
    height = n_layers * DX
    cfg = sim.SimConfig.preset("paper", spacing=DX, convection=False, wall_heat_transfer=0.0, gravity=gravity,
                               periodic=(True, True, False), surface_tension=0.0)
    rho0 = sim.DEFAULT_MATERIALS[Material.WATER].rest_density
    b = sim.SceneBuilder(cfg, tank=((0.0, 0.0, 0.0), (lx, lx, tank_top)),
                         materials={"water": {"viscosity": SHEAR_NU * rho0}})
    b.add_box("water", (0.0, 0.0, 0.0), (lx, lx, height), temperature=20.0)
    if plate_velocity is not None:
        b.add_box("solid", (0.0, 0.0, height), (lx, lx, height + 2 * DX), temperature=20.0,
                  velocity=(plate_velocity, 0.0, 0.0))
    return b.build(device), height


def test_couette_flow_matches_linear_profile(device):
    """A plate moving over still water gives the linear Couette profile within 5% of U, no-slip on the solids."""
    n_layers, plate_u = 8, 0.1
    s, height = _shear_scene(device, n_layers, (n_layers + 2) * DX, (0.0, 0.0, 0.0), plate_velocity=plate_u)
    solid0 = s.positions()[s.media() == Material.SOLID]
    s.step(0.2)  # > 12 viscous times H^2 / (pi^2 nu)
    solid = s.positions()[s.media() == Material.SOLID]
    assert np.array_equal(solid, solid0), "boundary particles must stay in place"
    water = s.media() == Material.WATER
    x, v = s.positions()[water], s.velocities()[water]
    zl, ul = _layer_means(x[:, 2], v[:, 0], n_layers)
    # Effective walls at the solid surfaces: the tank floor z = 0 and the plate's lower face z = H.
    analytic = plate_u * zl / height
    err = np.abs(ul - analytic).max() / plate_u
    assert err <= 0.05, f"Couette profile off by {err:.3f} U; layers u/U={np.round(ul / plate_u, 3)}"
    slope, intercept = np.polyfit(zl, ul, 1)
    z_still, z_moving = -intercept / slope, (plate_u - intercept) / slope
    # With the raw wall velocity in the viscous term these would sit half a spacing inside each solid.
    assert abs(z_still) <= 0.2 * DX and abs(z_moving - height) <= 0.2 * DX, (
        f"no-slip planes at {z_still / DX:.3f} dx and {z_moving / DX:.3f} dx, solid surfaces at 0 and {n_layers}")


def test_poiseuille_flow_matches_parabolic_profile(device):
    """A body force between still walls gives the Poiseuille parabola within 5% of its peak: nu's magnitude."""
    n_layers = 10
    u_max = 0.01  # m/s; slow, so the layers slide past each other by < 1 dx (see the note below)
    height = n_layers * DX
    g_x = 8.0 * SHEAR_NU * u_max / height**2
    s, height = _shear_scene(device, n_layers, height, (g_x, 0.0, 0.0))
    s.step(0.25)  # ~10 viscous times
    water = s.media() == Material.WATER
    x, v = s.positions()[water], s.velocities()[water]
    zl, ul = _layer_means(x[:, 2], v[:, 0], n_layers)
    analytic = g_x / (2.0 * SHEAR_NU) * zl * (height - zl)
    err = np.abs(ul - analytic).max() / u_max
    # Note: a wall plane off by dx/2 on each side would make u_max (H + dx)^2 / H^2 = 1.21 times too large.
    # Faster flows (u_max = 5 cm/s here) let the still-ordered lattice layers slide by several spacings; the
    # discrete Laplacian of Eq 4 then varies with how the layers line up (0.93-0.99 of nu), giving 2-4 %.
    assert err <= 0.05, f"Poiseuille profile off by {err:.3f} u_max; layers u/u_max={np.round(ul / u_max, 3)}"


# 3. Surface tension ------------------------------------------------------------------------------------


def _cube_drop(device, surface_tension: float | None, n: int = 8):
    """A cube of n^3 water particles at rest in zero gravity, in a fully periodic box (no walls) twice its size."""
    box = 2 * n * DX
    extra = {} if surface_tension is None else {"surface_tension": surface_tension}
    cfg = sim.SimConfig.preset("paper", spacing=DX, convection=False, wall_heat_transfer=0.0,
                               gravity=(0.0, 0.0, 0.0), periodic=(True, True, True), **extra)
    b = sim.SceneBuilder(cfg, tank=((0.0, 0.0, 0.0), (box, box, box)))
    lo = 0.5 * (box - n * DX)
    b.add_box("water", (lo,) * 3, (lo + n * DX,) * 3, temperature=20.0)
    return b.build(device), cfg


def _lattice_ball_ratio(count: int) -> float:
    """Caliper ratio of the `count` lattice sites nearest a cell centre: the roundest shape the lattice allows."""
    g = np.arange(-12, 12) + 0.5
    sites = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    ball = sites[np.argsort(np.linalg.norm(sites, axis=1), kind="stable")[:count]]
    return _caliper_ratio(ball)


def _cohesion_sigma(gamma: float, rho0: float, h: float) -> float:
    """Surface tension [N/m] of the Akinci cohesion between two half-spaces, sigma = 4 rho0^2 gamma h^2 J."""
    q = np.linspace(0.0, 1.0, 20001)
    c = np.where(q > 0.5, (1 - q) ** 3 * q**3, 2 * (1 - q) ** 3 * q**3 - 1.0 / 64.0)
    f = q**4 * c
    j = float(((f[1:] + f[:-1]) * 0.5 * np.diff(q)).sum())
    return 4.0 * rho0**2 * gamma * h**2 * j


def test_cube_of_water_relaxes_toward_a_sphere(device):
    """Default cohesion rounds a zero-g water cube toward a sphere, half-way on the capillary time of its sigma."""
    n = 8
    s, cfg = _cube_drop(device, None, n)
    x = s.positions()
    cube = _caliper_ratio(x)
    ball = _lattice_ball_ratio(len(x))
    times, progress = [0.0], [0.0]
    while s.time < 0.3 - 1e-9:
        s.step(0.01)
        times.append(s.time)
        progress.append((cube - _caliper_ratio(s.positions())) / (cube - ball))
    times, progress = np.array(times), np.array(progress)
    assert progress.max() >= 0.6, f"caliper ratio only {progress.max():.2f} of the way from cube to ball"
    # Inviscid drop: omega_l^2 = l (l-1) (l+2) sigma / (rho R^3); the cube is mostly the l = 4 mode. Released
    # from rest, its deformation goes as cos(omega t), so it is half-way round at t = (pi/3) / omega_4.
    rho0 = sim.DEFAULT_MATERIALS[Material.WATER].rest_density
    sigma = _cohesion_sigma(cfg.surface_tension, rho0, cfg.support_radius)
    radius = (3.0 * n**3 * DX**3 / (4.0 * math.pi)) ** (1.0 / 3.0)
    t_expected = (math.pi / 3.0) / math.sqrt(4 * 3 * 6 * sigma / (rho0 * radius**3))
    k = int(np.argmax(progress >= 0.5))
    t_half = times[k - 1] + (0.5 - progress[k - 1]) / (progress[k] - progress[k - 1]) * (times[k] - times[k - 1])
    assert t_expected / 1.5 <= t_half <= 1.5 * t_expected, (
        f"half-way round at t={t_half:.3f} s; capillary estimate {t_expected:.3f} s for sigma={sigma:.4f} N/m")


def test_cube_without_cohesion_keeps_its_shape(device):
    """Without cohesion the cube keeps its shape and stays at rest: the free surface has no spurious tension."""
    s, _ = _cube_drop(device, 0.0)
    before = _caliper_ratio(s.positions())
    s.step(0.1)
    after = _caliper_ratio(s.positions())
    assert abs(after - before) <= 0.01 * before, f"caliper ratio {before:.3f} -> {after:.3f} without cohesion"
    assert np.linalg.norm(s.velocities(), axis=1).max() <= 1e-3, "a cube without cohesion must stay at rest"
