"""Golden state hashes: a refactor that moves code must leave every level's results bit for bit the same.

Each case builds a small CPU scene (every preset, free ice in water, a batch of worlds with different emitters,
a reordered fluid scene, the env), steps it, and hashes what a user reads back (positions, velocities,
temperatures, enthalpies, media, liquid fractions, the ledger, the depth maps) in build order. The hashes were
recorded before the code was reorganised; they change only with a deliberate change of the physics or of its
floating-point order, and the commit that changes them says why. Regenerate with
``ICECARVE_GOLDEN_PRINT=1 python -m pytest -q -s tests/test_golden.py`` and paste the printed table.

The hashes are of float32 bytes, so they hold for one Warp version (the CPU backend's code generation); under
another version the test is skipped with that reason rather than compared against numbers it never produced.
"""

from __future__ import annotations

import hashlib
import os

import numpy as np
import pytest
import warp as wp

import sim

#: Warp version the hashes below were produced with.
GOLDEN_WARP = "1.20.1"

GOLDEN = {
    "batched_paper": "7e872e0c68ac0a2f",
    "batched_surface_flux": "98b9af99fc06cb9a",
    "env_sph_air": "3c0ca0945c6befe5",
    "env_surface_flux": "1dd0c5f862329a42",
    "free_ice": "68970f48cc279705",
    "held_solid": "21c4c2c690aabdb1",
    "paper": "3db4b2b6f0087b26",
    "reference": "b990d7158a414c2f",
    "reordered_paper": "790795e8701eceec",
    "sph_air": "730abe79586e91ae",
    "sph_air_convection": "ce469abf68a76896",
    "surface_flux": "d0397e7fbb2a04b5",
}


def _digest(s: sim.Simulation) -> str:
    """sha256 over the build-order read-backs, ledger and depth maps of every world."""
    h = hashlib.sha256()
    parts = [s.positions(), s.velocities(), s.temperatures(), s._as_built(s.state.particle_enthalpy), s.media(),
             s.active(), s.liquid_fraction()]
    led = s.ledger_arrays()
    parts += [np.asarray(led[k], dtype=np.float64) for k in sorted(led)]
    parts += [s.depth_maps(b) for b in range(len(s.depth_blocks))]
    for k in ("com", "velocity", "angular_velocity", "orientation"):
        for w in range(s.n_worlds):
            parts.append(s.rigid_body_states(w)[k])
    for p in parts:
        h.update(np.ascontiguousarray(p).tobytes())
    return h.hexdigest()[:16]


def _carve_block(preset: str, device, n_worlds: int = 1, **cfg):
    """The ice block with one emitter that the batched tests use; SPH presets fill the tank with air."""
    c = sim.SimConfig.preset(preset, **cfg)
    b = sim.SceneBuilder(c, ((0, 0, 0), (0.04, 0.04, 0.04)))
    b.add_box("ice", (0.01, 0.01, 0.0), (0.03, 0.03, 0.015), temperature=-0.5)
    if c.air_model == "sph":
        b.add_air()
    b.add_emitter((0.02, 0.02, 0.03), power=1.0)
    return b.build(device, n_worlds=n_worlds)


def _steps(s: sim.Simulation, n: int) -> sim.Simulation:
    for _ in range(n):
        s.step(4 * s.dt)
    return s


def case_surface_flux(device):
    return _steps(_carve_block("surface_flux", device), 3)


def case_sph_air(device):
    return _steps(_carve_block("sph_air", device), 2)


def case_sph_air_convection(device):
    return _steps(_carve_block("sph_air_convection", device), 2)


def case_paper(device):
    return _steps(_carve_block("paper", device), 2)


def case_reference(device):
    c = sim.SimConfig.preset("reference")
    b = sim.SceneBuilder(c, ((0, 0, 0), (0.02, 0.02, 0.02)))
    b.add_box("ice", (0.005, 0.005, 0.0), (0.015, 0.015, 0.008), temperature=-0.5)
    b.add_air()
    b.add_emitter((0.01, 0.01, 0.016), power=1.0)
    return _steps(b.build(device), 1)


def case_free_ice(device):
    """A free ice block dropped into warm water (rigid body, Sec 5.3) next to a heated glass plate."""
    c = sim.SimConfig.preset("paper", thermal_factor=200.0)
    b = sim.SceneBuilder(c, ((0, 0, 0), (0.048, 0.048, 0.04)))
    b.add_box("water", (0, 0, 0), (0.048, 0.048, 0.016), temperature=2.0)
    b.add_box("ice", (0.016, 0.016, 0.02), (0.032, 0.032, 0.032), temperature=-2.0, anchored=False)
    return _steps(b.build(device), 3)


def case_held_solid(device):
    """Heat only: an ice block on a glass plate held at 20 C (fixed temperature), no emitter."""
    c = sim.SimConfig.preset("surface_flux")
    b = sim.SceneBuilder(c, ((0, 0, 0), (0.04, 0.04, 0.04)))
    b.add_box("solid", (0.0, 0.0, 0.0), (0.04, 0.04, 0.01), temperature=20.0, fixed_temperature=True)
    b.add_box("ice", (0.01, 0.01, 0.01), (0.03, 0.03, 0.025), temperature=-1.0)
    return _steps(b.build(device), 3)


def _batched(preset, device):
    s = _carve_block(preset, device, n_worlds=3)
    for w in range(3):
        s.set_emitter(0, position=(0.015 + 0.005 * w, 0.02, 0.03 - 0.002 * w), power=1.0 - 0.3 * w, world=w)
    return _steps(s, 2)


def case_batched_surface_flux(device):
    return _batched("surface_flux", device)


def case_batched_paper(device):
    return _batched("paper", device)


def case_reordered_paper(device):
    s = _carve_block("paper", device, n_worlds=2)
    s.sort_interval = 2
    return _steps(s, 2)


CASES = {k[5:]: v for k, v in dict(globals()).items() if k.startswith("case_")}


def _env_digest(device, preset: str) -> str:
    """sha256 of an env episode's observations and rewards under a fixed seed and action sequence."""
    import gymnasium as gym

    import icecarve_env  # noqa: F401 - registers IceCarve-v2

    env = gym.make("IceCarve-v2", preset=preset, device=device, horizon=4, block_size=(0.04, 0.04, 0.01),
                   target="random_letter", target_min_stroke=0.008)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(7)
    h = hashlib.sha256()
    for _ in range(3):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        for k in sorted(obs):
            h.update(np.ascontiguousarray(obs[k]).tobytes())
        h.update(np.float64(r).tobytes())
        h.update(np.float64(info["score"]).tobytes())
    env.close()
    return h.hexdigest()[:16]


ENV_CASES = ("surface_flux", "sph_air")


def _check(name: str, got: str) -> None:
    if os.environ.get("ICECARVE_GOLDEN_PRINT"):
        print(f'    "{name}": "{got}",')
        return
    if wp.config.version != GOLDEN_WARP:
        pytest.skip(f"golden hashes are for Warp {GOLDEN_WARP}, this is {wp.config.version}")
    assert name in GOLDEN, f"no golden hash recorded for {name!r}"
    assert got == GOLDEN[name], f"{name}: state hash {got} differs from the recorded {GOLDEN[name]}"


@pytest.mark.parametrize("name", sorted(CASES))
def test_scene_state_matches_its_golden_hash(device, name):
    """A scene's read-backs after a few steps hash to the value recorded before the reorganisation."""
    if device != "cpu":
        pytest.skip("golden hashes are CPU results")
    _check(name, _digest(CASES[name](device)))


@pytest.mark.parametrize("preset", ENV_CASES)
def test_env_episode_matches_its_golden_hash(device, preset):
    """An env episode's observations, rewards and scores hash to the recorded value."""
    if device != "cpu":
        pytest.skip("golden hashes are CPU results")
    _check(f"env_{preset}", _env_digest(device, preset))
