"""CPU and CUDA agree: a small all-media scene substep by substep, and whole carving episodes.

The CPU results are stored in ``tests/data/agreement_cpu.npz`` (regenerate after a physics change with
``python tests/test_agreement.py --write`` on a CPU machine). On the CPU the tests check that the file is
still reproduced (so it cannot go stale silently); on a CUDA device (``ICECARVE_TEST_DEVICE=cuda:0``) they
check the GPU against it:

- per-substep states of the first 10 substeps: positions, velocities, enthalpies within 1e-4 relative
  (of each field's scale) -- float32 arithmetic differs only in rounding (FMA contraction, libm ulps);
- episode level (``EPISODE_TOL``): melted mass and mean carved-depth error (the unclipped part of the match
  score) after a 40-step surface-flux episode within 2 %; after a 20-step SPH-air episode, where rounding
  differences grow in the flow (the air is chaotic: single particles' paths part within a few hundred
  substeps), the emitter's heat and the heat the ice took up within 2 % and 5 %, melted mass and depth
  error within 10 %. A 3-step SPH-air episode melted too little (0.4 mg) for its melted mass to be a
  stable statistic: the H100 gave 0.68 mg against the CPU's 0.39 mg.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data" / "agreement_cpu.npz"
SUBSTEPS = (1, 2, 5, 10)
FIELDS = ("particle_x", "particle_v", "particle_enthalpy")
EPISODE_TOL = {  # relative tolerance of each episode quantity on CUDA against the CPU
    "surface_flux": dict(melted_mass=0.02, depth_error=0.02),
    "sph_air": dict(heat_emitter=0.02, ice_heat=0.05, melted_mass=0.10, depth_error=0.10),
}


def substep_states(device: str) -> dict[str, np.ndarray]:
    """The paper preset (SPH air, melt water, convection) on a small block under a full-power emitter."""
    import sim

    cfg = sim.SimConfig.preset("paper")
    b = sim.SceneBuilder(cfg, ((0, 0, 0), (0.035, 0.035, 0.035)))
    b.add_box("ice", (0.01, 0.01, 0.0), (0.025, 0.025, 0.015), temperature=-0.2)
    b.add_box("water", (0.0, 0.0, 0.0), (0.035, 0.01, 0.005), temperature=1.0)
    b.add_air()
    b.add_emitter((0.0175, 0.0175, 0.028), power=1.0)
    s = b.build(device, use_graph=False)
    out = {}
    for k in range(1, max(SUBSTEPS) + 1):
        s.step(s.dt)
        if k in SUBSTEPS:
            for f in FIELDS:
                out[f"{f}_{k}"] = getattr(s.state, f).numpy().copy()
    return out


def episode(device: str, preset: str, steps: int) -> dict[str, float]:
    """A scripted episode: the emitter sweeps +x at full power over a small block."""
    import gymnasium as gym

    import icecarve_env  # noqa: F401

    env = gym.make("IceCarve-v2", preset=preset, device=device, target="line", block_size=(0.04, 0.04, 0.01),
                   target_min_stroke=0.008)
    env.reset(seed=0)
    info = {}
    for _ in range(steps):
        _, _, term, trunc, info = env.step(np.array([0.3, 0.0, 1.0], dtype=np.float32))
        assert not (term or trunc) or not info["unstable"]
    s = env.unwrapped.sim
    ledger = s.energy_ledger()
    ice = s._as_built(s.model.particle_latent) > 0  # the water substance: ice and its melt
    ice_heat = float(s._as_built(s.state.particle_enthalpy)[ice].astype(np.float64).sum()
                     - s._as_built(s._initial_state["particle_enthalpy"])[ice].astype(np.float64).sum())
    return dict(melted_mass=info["melted_mass"], depth_error=info["depth_error"], heat_emitter=ledger["heat_emitter"],
                ice_heat=ice_heat)


EPISODES = {"surface_flux": 40, "sph_air": 20}


def _reference() -> dict:
    if not DATA.exists():
        pytest.fail(f"{DATA} is missing: run `python tests/test_agreement.py --write` on a CPU machine")
    return dict(np.load(DATA))


def _is_cuda(device: str) -> bool:
    return device.startswith("cuda")


def test_substep_states_agree_with_the_cpu_reference(device):
    ref = _reference()
    got = substep_states(device)
    tol = 1e-4 if _is_cuda(device) else 1e-6
    for key, r in ref.items():
        if not key.startswith("particle_"):
            continue
        g = got[key]
        scale = max(float(np.abs(r).max()), 1e-12)
        err = float(np.abs(g - r).max()) / scale
        assert err <= tol, f"{key}: max |{device} - cpu| / max|cpu| = {err:.2e} > {tol:.0e}"


@pytest.mark.parametrize("preset", ["surface_flux", "sph_air"])
def test_episode_quantities_agree_with_the_cpu_reference(device, preset):
    if preset != "surface_flux" and not _is_cuda(device):
        pytest.skip("SPH-air episodes are compared on CUDA only (~30 s on the CPU; the stored value came from it)")
    ref = _reference()
    got = episode(device, preset, EPISODES[preset])
    assert float(ref[f"{preset}_melted_mass"]) > 0
    rel = {k: abs(got[k] - float(ref[f"{preset}_{k}"])) / abs(float(ref[f"{preset}_{k}"]))
           for k in EPISODE_TOL[preset]}
    diffs = ", ".join(f"{k} {v:.2e}" for k, v in rel.items())
    print(f"{preset} on {device}: relative difference from the CPU {diffs}")
    for k, tol in EPISODE_TOL[preset].items():
        r = float(ref[f"{preset}_{k}"])
        assert rel[k] <= (tol if _is_cuda(device) else 1e-6), f"{preset} {k}: {got[k]} vs cpu {r}"


if __name__ == "__main__":
    if "--write" not in sys.argv:
        sys.exit("usage: python tests/test_agreement.py --write   (on a CPU machine)")
    import warp as wp

    wp.config.quiet = True
    data = substep_states("cpu")
    for preset, steps in EPISODES.items():
        for k, v in episode("cpu", preset, steps).items():
            data[f"{preset}_{k}"] = np.array(v)
    DATA.parent.mkdir(exist_ok=True)
    np.savez_compressed(DATA, **data)
    print(f"wrote {DATA} ({DATA.stat().st_size / 1024:.0f} KiB): " +
          ", ".join(f"{k}={float(v):.6g}" for k, v in data.items() if v.ndim == 0))
