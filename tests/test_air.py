"""SPH air (Sec 6) and emitters (Sec 7): natural convection (Eq 7-8), the hair-dryer emitter and the surface-flux
model that stands in for it, and the interface pressure of Eq 6. On the CPU, in tanks of a few cm.

Every measured number is printed (run with ``pytest -s``) and repeated in the assertion message; the values
measured when the tests were written are quoted in each docstring. Lengths are in particle spacings DX.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

import sim
from sim import Material, UnstableSimulationError

DX = 0.005  #: particle spacing [m] of every scene here

# ------------------------------------------------------------------------------------------------------
# 1. Natural convection (Eq 7-8)
# ------------------------------------------------------------------------------------------------------
# A closed 4 x 4 x 6 cm tank of air at ambient 20 C with a warm (60 C) and a cold (-10 C) box of air side by
# side at mid-height, so both start with the same centroid height; F = 1 (physical heat capacities).
CONV_TANK = ((0.0, 0.0, 0.0), (0.04, 0.04, 0.06))
T_AMB, T_WARM, T_COLD = 20.0, 60.0, -10.0
CONV_TIME = 0.4  #: simulated time [s]; the warm box reaches the tank top at ~0.5 s
SETTLE_TIME = 0.8  #: still air: the start-up transient of the lattice under gravity has decayed by then [s]
STILL_SPEED = 0.03  #: still air: bound on the largest air speed after settling [m/s] (2 % of the emitter outlet)


def _convection_scene(device, convection: bool, warm_and_cold: bool = True):
    cfg = sim.SimConfig.preset("sph_air_convection", spacing=DX, thermal_factor=1.0, convection=convection,
                               ambient_temperature=T_AMB)
    b = sim.SceneBuilder(cfg, tank=CONV_TANK)
    if warm_and_cold:
        # Boxes are placed in order and never overwritten, so the ambient fill comes last.
        b.add_box("air", (0.0, 0.0, 0.015), (0.02, 0.04, 0.045), temperature=T_WARM)
        b.add_box("air", (0.02, 0.0, 0.015), (0.04, 0.04, 0.045), temperature=T_COLD)
    b.add_air()
    return b.build(device)


def _convection_run(device, convection: bool) -> dict:
    """Centroid heights [DX] of the initially warm and cold air, before and after CONV_TIME, and of the
    currently warmest and coldest tenth of the air at the end."""
    s = _convection_scene(device, convection)
    air = s.media() == Material.AIR
    t0, z0 = s.temperatures(), s.positions()[:, 2]
    warm, cold = air & np.isclose(t0, T_WARM, atol=0.1), air & np.isclose(t0, T_COLD, atol=0.1)
    s.step(CONV_TIME)
    t, z = s.temperatures(), s.positions()[:, 2]
    order = np.argsort(t[air])
    tenth = max(1, air.sum() // 10)
    z_air = z[air]
    return {
        "warm_rise": float(z[warm].mean() - z0[warm].mean()) / DX,
        "cold_rise": float(z[cold].mean() - z0[cold].mean()) / DX,
        "warmest_minus_coldest": float(z_air[order[-tenth:]].mean() - z_air[order[:tenth]].mean()) / DX,
        "max_speed": float(np.linalg.norm(s.velocities()[air], axis=1).max()),
    }


def test_convection_lifts_warm_air_and_sinks_cold_air(device):
    """With convection on (Eq 7-8), the initially warm air rises and the cold air sinks, by a spacing in 0.4 s.

    Measured: warm +1.60 DX, cold -1.52 DX; the warmest tenth ends 4.25 DX above the coldest tenth.
    """
    r = _convection_run(device, convection=True)
    print(f"\nconvection on: {r}")
    msg = f"convection on, after {CONV_TIME} s: {r}"
    assert r["warm_rise"] > 1.0, msg
    assert r["cold_rise"] < -0.5, msg
    assert r["warmest_minus_coldest"] > 2.0, msg


def test_no_convection_leaves_warm_and_cold_air_in_place(device):
    """With convection=False the same warm and cold air neither rise nor sink (< 0.3 DX, together to 0.2 DX).

    The whole column settles a little under gravity (uniform air at mid-height sinks 0.13-0.24 DX in 0.4 s as the
    lattice compacts), hence the 0.3 DX bound. Measured: warm -0.15 DX, cold -0.18 DX; warmest tenth 0.09 DX
    above the coldest.
    """
    r = _convection_run(device, convection=False)
    print(f"\nconvection off: {r}")
    msg = f"convection off, after {CONV_TIME} s: {r}"
    assert abs(r["warm_rise"]) < 0.3, msg
    assert abs(r["cold_rise"]) < 0.3, msg
    assert abs(r["warm_rise"] - r["cold_rise"]) < 0.2, msg
    assert abs(r["warmest_minus_coldest"]) < 1.0, msg


def test_still_ambient_air_stays_still(device):
    """Air at uniform ambient temperature, convection on, comes to rest: max speed < 0.03 m/s after 0.8 s.

    Eq 8 is referenced to ambient, so ambient air feels no buoyancy; what moves it at first is the lattice
    settling under gravity. Measured: 0.13 m/s at 0.1 s, 0.006-0.013 m/s max and 0.001-0.002 m/s mean at 0.8 s.
    (At 0.5 s the fastest single particle is a noisy statistic: 0.016-0.041 m/s depending on the substep length
    and the order of the neighbour sums, so the bound is checked once the transient has decayed.)
    """
    s = _convection_scene(device, convection=True, warm_and_cold=False)
    air = s.media() == Material.AIR
    s.step(SETTLE_TIME)
    speed = np.linalg.norm(s.velocities()[air], axis=1)
    print(f"\nstill air at {SETTLE_TIME} s: max {speed.max():.4f} m/s, mean {speed.mean():.4f} m/s")
    assert speed.max() < STILL_SPEED, f"still air: max speed {speed.max():.4f} m/s >= {STILL_SPEED} m/s"
    assert speed.mean() < 0.2 * STILL_SPEED, f"still air: mean speed {speed.mean():.4f} m/s"


# ------------------------------------------------------------------------------------------------------
# 2. Emitter (Sec 7) and the surface-flux model
# ------------------------------------------------------------------------------------------------------
# A 4 x 4 x 6 cm tank; one 3 x 3 x 1.5 cm ice block on the floor (in front of the emitter) and one 3 x 3 x 1 cm
# block hanging from the ceiling (behind it); the emitter sits 2 cm above the lower block, 1.5 cm below the
# upper one, off-centre in x and y, pointing down. Ambient air and ice are at 0 C, so every joule that melts
# ice came from the emitter; the ice sped up 100 times (ice_thermal_factor; the air keeps its heat capacity) makes
# the melting visible within 0.5 s. These scenes check the paper's emitters, whose heat reaches the ice through the
# SPH air alone (jet_wall_heat = "sph"); tests/test_jet.py checks the ladder's presets against the correlations.
EMIT_TANK = ((0.0, 0.0, 0.0), (0.04, 0.04, 0.06))
FRONT_BOX = ((0.005, 0.005, 0.0), (0.035, 0.035, 0.015))
BACK_BOX = ((0.005, 0.005, 0.05), (0.035, 0.035, 0.06))
NOZZLE = (0.012, 0.015, 0.035)
EMIT_TIME = 0.5  #: simulated time [s]
EMIT_F = 100.0  #: the ice's speed-up G of the emitter scenes


def _emitter_scene(device, preset: str, **overrides):
    emitter = sim.EmitterConfig(standoff=NOZZLE[2] - FRONT_BOX[1][2])
    overrides = {"jet_wall_heat": "sph", **overrides}
    cfg = sim.SimConfig.preset(preset, spacing=DX, thermal_factor=1.0, ice_thermal_factor=EMIT_F,
                               ambient_temperature=0.0, emitter=emitter, **overrides)
    b = sim.SceneBuilder(cfg, tank=EMIT_TANK)
    front = b.add_box("ice", *FRONT_BOX, temperature=0.0)
    back = b.add_box("ice", *BACK_BOX, temperature=0.0)
    if cfg.air_model == "sph":
        b.add_air()
    b.add_emitter(NOZZLE, direction=(0.0, 0.0, -1.0), power=1.0)
    return b.build(device), front, back


def _melted(s, body: int) -> float:
    """Melted ice of one block, in particles: drained particles count 1, the others their liquid fraction."""
    sel = s.bodies() == body
    act = s.active()[sel]
    return float(np.where(act, s.liquid_fraction()[sel], 1.0).sum())


def _depth_centroid(depth: np.ndarray) -> np.ndarray:
    """(x, y) [m] of the depth-weighted centroid of the front block's carved-depth map (ny, nx)."""
    ny, nx = depth.shape
    (x0, y0, _), (x1, y1, _) = FRONT_BOX
    xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
    ys = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
    w = depth / depth.sum()
    return np.array([(w.sum(0) * xs).sum(), (w.sum(1) * ys).sum()])


@pytest.fixture(scope="module")
def sph_emitter_run(device) -> dict:
    """The SPH-air emitter scene after EMIT_TIME: air state in front of and behind the nozzle, melted ice."""
    s, front, back = _emitter_scene(device, "sph_air")
    s.step(EMIT_TIME)
    x, v, t, m = s.positions(), s.velocities(), s.temperatures(), s.media()
    cfg = s.config.emitter
    air = m == Material.AIR
    r_axis = np.hypot(x[:, 0] - NOZZLE[0], x[:, 1] - NOZZLE[1])
    # Cylinders of the nozzle's radius: 1.5 cm of air ahead of the nozzle (stopping 0.5 cm above the ice), and
    # the air between the nozzle and the upper block.
    ahead = air & (r_axis < cfg.nozzle_radius) & (x[:, 2] < NOZZLE[2]) & (x[:, 2] > FRONT_BOX[1][2] + DX)
    behind = air & (r_axis < cfg.nozzle_radius) & (x[:, 2] > NOZZLE[2] + 0.5 * DX) & (x[:, 2] < BACK_BOX[0][2])
    return {
        "t_ahead": float(t[ahead].mean()), "t_behind": float(t[behind].mean()),
        "axial_ahead": float(-v[ahead, 2].mean()), "axial_behind": float(-v[behind, 2].mean()),
        "n_ahead": int(ahead.sum()), "n_behind": int(behind.sum()),
        "melted_front": _melted(s, front), "melted_back": _melted(s, back),
        "centroid": _depth_centroid(s.depth_map(0)), "outlet_speed": cfg.outlet_speed,
        "emitter_w": s.energy_ledger()["heat_emitter"] / s.time,
        "t_outlet": cfg.max_temperature_rise,
    }


def test_emitter_heats_and_pushes_air_along_its_axis(sph_emitter_run):
    """The emitter heats the air ahead of its nozzle and drives it along its axis; air behind it stays cool.

    Bounds: ahead, the temperature rise exceeds 25 % of the outlet rise and the axial speed 30 % of the outlet
    speed; behind, the rise is below half the rise ahead. Measured: ahead 46 C and 0.84 m/s along the axis (outlet
    80 C, 1.5 m/s); behind 19 C, and 0.15 m/s toward the nozzle (it draws air in from behind, as a hair dryer does).
    Behind warms because the closed tank does: its 0.1 J/K of air (the physical heat capacity) takes ~12 W.
    """
    r = sph_emitter_run
    print(f"\nemitter air: ahead {r['t_ahead']:.1f} C, {r['axial_ahead']:.3f} m/s along the axis (n={r['n_ahead']}); "
          f"behind {r['t_behind']:.1f} C, {r['axial_behind']:.3f} m/s (n={r['n_behind']})")
    msg = f"emitter air after {EMIT_TIME} s: {r}"
    assert r["n_ahead"] >= 5 and r["n_behind"] >= 5, msg
    assert r["t_ahead"] > 0.25 * r["t_outlet"], msg
    assert r["axial_ahead"] > 0.3 * r["outlet_speed"], msg
    assert r["t_behind"] < 0.5 * r["t_ahead"], msg


def test_emitter_melts_ice_in_front_not_behind(sph_emitter_run):
    """The ice in front of the emitter melts; the block behind it, though nearer the nozzle, melts < 5 % as much.

    Measured: 1.68 particles' worth of ice melted in front, 0.023 behind (the closed tank's air warms).
    """
    r = sph_emitter_run
    print(f"\nmelted ice: front {r['melted_front']:.4f}, behind {r['melted_back']:.4f} particles")
    msg = f"melted ice (particles) after {EMIT_TIME} s: front {r['melted_front']:.4f}, behind {r['melted_back']:.4f}"
    assert r["melted_front"] > 0.1, msg
    assert r["melted_back"] < 0.05 * r["melted_front"], msg


def test_convection_lowers_the_jets_melt_through_eq7_not_buoyancy(device, sph_emitter_run):
    """Under the jet, natural convection's buoyancy (Eq 8) barely matters (Richardson number g beta dT L / u^2 ~ 0.02):
    Eq 8 alone (theta = 0) melts within 10 % of SPH air without convection. With the air alone carrying the jet what
    lowers the convection levels' melt is Eq 7, the hot air's lower rest density: the same nozzle puts less heat into
    its cone's expanded air (whose particles reach the outlet's temperature sooner) and the ice takes up less of it
    across the under-resolved boundary layer. Measured at 5 mm: melted 1.68 particles without convection, 1.67 with
    Eq 8 alone, 0.76 with Eq 7-8; emitter heat 12.4 / 12.3 / 8.9 W. The correlated wall heat of the ladder's
    presets (jet_wall_heat = "correlation") takes the resolution out of it: there the two levels agree within 10 %
    (tests/test_jet.py)."""
    melted, heat = {}, {}
    for name, extra in (("eq8", dict(convection_theta=0.0)), ("eq7-8", {})):
        s, front, _ = _emitter_scene(device, "sph_air_convection", **extra)
        s.step(EMIT_TIME)
        melted[name], heat[name] = _melted(s, front), s.energy_ledger()["heat_emitter"] / s.time
    ref = sph_emitter_run
    print(f"\nmelted front: no convection {ref['melted_front']:.3f}, Eq 8 alone {melted['eq8']:.3f}, Eq 7-8 "
          f"{melted['eq7-8']:.3f} particles; emitter heat {ref['emitter_w']:.2f} / {heat['eq8']:.2f} / "
          f"{heat['eq7-8']:.2f} W")
    assert melted["eq8"] == pytest.approx(ref["melted_front"], rel=0.1)
    assert melted["eq7-8"] < 0.6 * ref["melted_front"]
    assert heat["eq7-8"] < 0.85 * ref["emitter_w"]  # the emitter's own heat falls with the expansion


def test_surface_flux_melts_the_same_spot_as_sph_air(device, sph_emitter_run):
    """The surface-flux model (no air particles) carves the same spot as SPH air does, and about as much ice.

    The carved-depth-map centroids of the two runs lie within half a spacing of each other, both displaced from the
    block centre toward the nozzle axis. Measured: centroids (17.7, 18.6) mm with SPH air and (18.0, 18.7) mm with
    the surface flux, 0.4 mm apart; nozzle axis at (12, 15) mm, block centre (20, 20) mm (the 12 mm nozzle's jet
    heats the whole 3 cm block). The melted amounts agree within a factor 2 with nothing fitted: the surface flux
    takes the jet's heat from the correlations (sim/jet.py), SPH air from its own flow at physical heat capacity;
    measured 2.59 vs 1.68 particles (here the SPH air alone carries the jet, jet_wall_heat = "sph").
    """
    s, front, back = _emitter_scene(device, "surface_flux")
    s.step(EMIT_TIME)
    c_sf, c_sph = _depth_centroid(s.depth_map(0)), sph_emitter_run["centroid"]
    axis = np.array(NOZZLE[:2])
    centre = 0.5 * (np.array(FRONT_BOX[0][:2]) + np.array(FRONT_BOX[1][:2]))
    melted_sf, melted_sph = _melted(s, front), sph_emitter_run["melted_front"]
    print(f"\ncarved-depth centroid [mm]: sph air {np.round(c_sph * 1e3, 2)}, surface flux {np.round(c_sf * 1e3, 2)}, "
          f"nozzle axis {np.round(axis * 1e3, 2)}, block centre {np.round(centre * 1e3, 2)}; melted front: "
          f"sph {melted_sph:.3f}, surface flux {melted_sf:.3f} particles (ratio {melted_sf / melted_sph:.1f})")
    msg = f"centroids sph {c_sph}, surface flux {c_sf}, axis {axis}, centre {centre}"
    assert np.linalg.norm(c_sf - c_sph) < 0.5 * DX, msg
    for c in (c_sph, c_sf):
        assert np.dot(c - centre, axis - centre) > 0.0, msg
    assert _melted(s, back) == 0.0, "surface flux heated the block behind the emitter"
    assert 0.5 < melted_sf / melted_sph < 2.0, f"melted front: sph {melted_sph:.3f}, surface flux {melted_sf:.3f}"


# ------------------------------------------------------------------------------------------------------
# 3. Eq 6: the interface pressure keeps the air on the ice surface
# ------------------------------------------------------------------------------------------------------
# A 3 x 3 x 5 cm tank: a 1.5 cm thick slab of ice across the whole floor, air above; everything at 0 C and F = 1,
# so nothing melts and only the pressure model differs between runs.
#
# Gap measure: for every ice particle of the slab's top layer, the distance to the nearest air particle, in
# spacings, averaged over the layer. On the initial lattice it is 1.0; air resting on the ice keeps it near 1.
#
# Why the air's density matters here (sim/air.py). With the paper's mass summation for air as well, an air
# particle one spacing above the ice counts the 9x heavier ice particles and reads 2.2x its rest density. Measured
# in this scene with that density: Eq 6 on, the air is pushed off to a mean gap of 1.55 DX (the void of Fig 2);
# Eq 3, a first air layer sticks at 1.18 DX, held by the ice's suction, with an empty band up to 2.5 DX above it
# (the thin layer and void of Fig 2). With the air's number density the over-density and the void are gone, and
# what is left of Fig 2 is the suction, which Eq 6 removes.
EQ6_TANK = ((0.0, 0.0, 0.0), (0.03, 0.03, 0.05))
EQ6_SLAB_TOP = 0.015
EQ6_SETTLE = 0.3  #: simulated time [s]


def _eq6_scene(device, interface_pressure: bool):
    cfg = sim.SimConfig.preset("sph_air", spacing=DX, thermal_factor=1.0, interface_pressure=interface_pressure)
    b = sim.SceneBuilder(cfg, tank=EQ6_TANK)
    b.add_box("ice", EQ6_TANK[0], (EQ6_TANK[1][0], EQ6_TANK[1][1], EQ6_SLAB_TOP), temperature=0.0)
    b.add_air(temperature=0.0)
    s = b.build(device)
    m, x = s.media(), s.positions()
    ice, air = m == Material.ICE, m == Material.AIR
    top = ice & (x[:, 2] > x[ice, 2].max() - 0.5 * DX)
    return s, top, air


def _mean_gap(s, top, air) -> float:
    x = s.positions()
    d, _ = cKDTree(x[air]).query(x[top])
    return float(d.mean() / DX)


def test_eq6_air_rests_on_the_ice_surface(device):
    """With Eq 6 the air comes to rest on the ice: mean ice-to-nearest-air gap <= 1.5 DX after 0.3 s.

    Measured: gap 0.85 DX (the first air layer sits in the hollows of the ice lattice), air speed < 0.01 m/s.
    With the standard pressure there is no settled gap to compare: the air is sucked into the ice and the run
    blows up (gap 0.57 DX after one substep; see the next test).
    """
    s, top, air = _eq6_scene(device, interface_pressure=True)
    s.step(EQ6_SETTLE)
    gap = _mean_gap(s, top, air)
    speed = np.linalg.norm(s.velocities()[air], axis=1)
    print(f"\nEq 6 on: mean gap {gap:.3f} DX after {EQ6_SETTLE} s; air speed max {speed.max():.4f} m/s")
    assert gap <= 1.5, f"Eq 6 on: mean gap {gap:.3f} DX > 1.5 DX"
    assert speed.max() < 0.05, f"Eq 6 on: air beside the ice still moves at {speed.max():.3f} m/s"


def test_standard_pressure_draws_air_into_the_ice(device):
    """With the standard pressure (Eq 3 at the interface) the ice sucks the air in and the run blows up; Eq 6 does not.

    The ice's top layer has a density deficit (few heavy neighbours), so Eq 3 gives it a large negative pressure:
    after one substep the mean gap has shrunk below the lattice spacing (< 0.9 DX) and the air within 1.5 DX of
    the ice falls onto it at > 1 m/s, and within 0.05 s the step raises UnstableSimulationError. Measured after
    one substep: gap 0.57 DX, air within 1.5 DX of the ice falling at 2.8 m/s (6.9 m/s the fastest); with Eq 6
    1.00 DX and 0.004 m/s. The ice's top layer reads p ~ -1.1e5 Pa under Eq 3.
    """
    results = {}
    for eq6 in (True, False):
        s, top, air = _eq6_scene(device, interface_pressure=eq6)
        s.step(s.dt)
        x, v = s.positions(), s.velocities()
        near = air & (x[:, 2] < EQ6_SLAB_TOP + 1.5 * DX)
        results[eq6] = {"gap": _mean_gap(s, top, air), "fall_speed": float(-v[near, 2].mean())}
        if not eq6:
            with pytest.raises(UnstableSimulationError):
                s.step(0.05)
    print(f"\nafter one substep: Eq 6 on {results[True]}, Eq 3 (standard) {results[False]}")
    msg = f"after one substep: Eq 6 on {results[True]}, standard pressure {results[False]}"
    assert results[False]["gap"] < 0.9, msg
    assert results[False]["fall_speed"] > 1.0, msg
    assert results[True]["gap"] > 0.95 and results[True]["fall_speed"] < 0.2, msg
