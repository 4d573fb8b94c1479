"""Sec 5.3: a free ice bar cut in two by a heat source (one rigid body becomes two)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .. import EmitterConfig, SceneBuilder
from .common import check_size, ice_materials, scene, scene_config, scene_meta, split_overrides

if TYPE_CHECKING:
    from sim import Simulation

#: the bar melts through within ~0.2 s (small) at G = 1,000 under a 200 K jet with h = 300 W/(m^2 K)
SPLIT_ICE_SPEEDUP = 1000.0


def _measure_split(sim: Simulation, meta: dict) -> dict:
    st = sim.rigid_body_states()
    xe = meta["emitter_x"]
    slot = sim.rigid_bodies_of_particles()
    x0 = meta["x0"][:, 0]
    # where each piece's particles started: a cut under the jet leaves one piece wholly on each side of it
    sides = [(bool((x0[slot == s] < xe).all()), bool((x0[slot == s] > xe).all())) for s in st["slot"]]
    return dict(n_bodies=int(len(st["slot"])), pieces=sorted(st["n_particles"].tolist(), reverse=True),
                started_left_of_jet=sum(a for a, _ in sides), started_right_of_jet=sum(b for _, b in sides),
                melted_g=1e3 * sim.energy_ledger()["melted_mass"])


@scene("split", "Sec. 5.3", "a free ice bar cut in two by a heat source: one rigid body becomes two",
       seconds={"small": 1.0, "full": 2.0}, measure=_measure_split)
def split(size: str = "small", seed: int = 0, device: str | None = None, **overrides):
    """Sec. 5.3: "the paper divides an ice object into two pieces with a heat source".

    A free ice bar (a rigid body, sim/rigid.py) lies on the floor under an emitter aimed at its middle. The jet
    (surface-flux model: no air particles; melt water kept as SPH particles) melts a slice across the bar; when the
    slice is gone the bar's ice falls into two lattice-connected components and the simulator makes them two
    bodies, one on each side of the jet. Splitting is checked after every ``step``, so a long step keeps the cut
    bar one body until it ends. Measured (small, 56 particles, seed 0, one 0.6 s step): pieces of 18 and 16, each
    made of particles that started on its side of the jet.
    Scene parameters: ``ice_speedup``, ``rise`` [K]. Small: a 7 x 1 x 1 cm bar at 5 mm; full: 14 x 2 x 2 cm at
    2.5 mm. ``seed`` moves the emitter along the bar by up to a quarter spacing.
    """
    dx = check_size(size)
    p, cfg_o = split_overrides(overrides, dict(ice_speedup=SPLIT_ICE_SPEEDUP, rise=200.0))
    rng = np.random.default_rng(seed)
    k = 1.0 if size == "small" else 2.0
    tank = ((0.0, 0.0, 0.0), (0.09 * k, 0.04 * k, 0.05 * k))
    lo, hi = (0.01 * k, 0.015 * k, 0.0), (0.08 * k, 0.025 * k, 0.01 * k)
    # A heat gun's jet (10 m/s from a 3 mm nozzle, 1 cm above the bar; h0 ~ 160 W/(m^2 K) by sim/jet.py).
    emitter = EmitterConfig(max_temperature_rise=float(p["rise"]), nozzle_radius=max(0.003, 0.6 * dx),
                            cone_angle=10.0, reach=0.03 * k, outlet_speed=10.0, standoff=0.01 * k)
    cfg = scene_config("surface_flux", dx, cfg_o, fluid_dynamics=True, melt_water="particles",
                       ambient_heat_transfer=0.0, wall_heat_transfer=0.0, ambient_temperature=0.0, emitter=emitter)
    b = SceneBuilder(cfg, tank=tank, materials=ice_materials(p["ice_speedup"]))
    b.add_box("ice", lo, hi, temperature=-1.0, anchored=False)
    xe = 0.5 * (lo[0] + hi[0]) + rng.uniform(-0.25, 0.25) * dx
    b.add_emitter((xe, 0.5 * (lo[1] + hi[1]), hi[2] + 0.01 * k), power=1.0)
    sim = b.build(device)
    ice = np.nonzero(sim.bodies() == 0)[0]
    meta = scene_meta(size, seed, sim, tank, groups=dict(ice=ice), emitter_x=float(xe),
                      slice_y=0.5 * (lo[1] + hi[1]), t_range=(-1.0, 30.0), ice_speedup=p["ice_speedup"])
    return sim, meta


