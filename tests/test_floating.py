"""Free ice floating in water (Sec 5.3) against Archimedes, at two spacings, on the CPU.

A cube of ice is released at its Archimedes depth in a tank that is periodic across (no side walls whose boundary
layers would shape the water line) and left to float. Its draft is measured from its centre of mass (a block that
rocks a little keeps its displaced volume) to the water's surface far from the block, the 0.5 iso-level of the
colour field that sim/surface.py draws (the top particle layer sits ~0.15 spacings below it, the water's volume
~0.1 spacings above it: a per-layer choice of water line moves a 4-layer block's draft by several per cent).
"""

from __future__ import annotations

import numpy as np
import pytest

import sim
from sim import Material
from sim.kernels import cubic_w_np

RATIO = 917.0 / 1000.0  #: rho_ice / rho_water of the default materials: Archimedes' submerged fraction
N_ICE, N_XY, N_WATER = 4, 12, 8  #: block edge, periodic tank width and water depth, in spacings


def _cohesion_sigma(gamma: float, rho0: float, h: float) -> float:
    """Surface tension [N/m] of the cohesion between two half-spaces, sigma = 4 rho0^2 gamma h^2 J (sim/fluid.py)."""
    q = np.linspace(0.0, 1.0, 20001)
    c = np.where(q > 0.5, (1 - q) ** 3 * q**3, 2 * (1 - q) ** 3 * q**3 - 1.0 / 64.0)
    f = q**4 * c
    return 4.0 * rho0**2 * gamma * h**2 * float(((f[1:] + f[:-1]) * 0.5 * np.diff(q)).sum())


def _water_line(x: np.ndarray, centre: np.ndarray, keep_out: float) -> float:
    """Height [spacings] of the colour field's 0.5 level (sim/surface.py) averaged over columns at least
    ``keep_out`` from ``centre`` in x or y; x in spacings, periodic over N_XY."""
    g = np.arange(N_XY) + 0.5
    cols = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    off = cols - centre
    off -= N_XY * np.round(off / N_XY)
    cols = cols[(np.abs(off) >= keep_out).any(1)]
    zs = np.linspace(N_WATER - 2.0, N_WATER + 1.0, 61)
    c = np.zeros_like(zs)
    for col in cols:
        d = x[:, :2] - col
        d -= N_XY * np.round(d / N_XY)
        rr = np.sqrt((d**2).sum(1)[None, :] + (x[None, :, 2] - zs[:, None]) ** 2)
        c += cubic_w_np(rr, 2.0).sum(1)  # support h = 2 dx, lattice volume dx^3 = 1 in these units
    c /= len(cols)
    k = int(np.argmax(c < 0.5))
    return float(zs[k - 1] + (0.5 - c[k - 1]) / (c[k] - c[k - 1]) * (zs[k] - zs[k - 1]))


def _float_block(device, dx: float, gamma: float, t_end: float, t_avg: float) -> float:
    """Submerged fraction of a free N_ICE^3 ice cube, time-averaged over the last ``t_avg`` seconds."""
    cfg = sim.SimConfig(spacing=dx, air_model="surface_flux", melt_water="particles", wall_heat_transfer=0.0,
                        ambient_heat_transfer=0.0, ambient_temperature=0.0, periodic=(True, True, False),
                        surface_tension=gamma)
    # Release on the lattice site nearest the Archimedes depth of the water level the volumes give.
    def misfit(k: int) -> float:  # block bottom on layer k: its distance from the Archimedes depth [spacings]
        water = N_XY * N_XY * N_WATER - max(0, min(N_WATER, k + N_ICE) - k) * N_ICE * N_ICE
        return abs((water + RATIO * N_ICE**3) / N_XY**2 - RATIO * N_ICE - k)

    lift = min(range(N_WATER + 1), key=misfit)
    L, c0 = N_XY * dx, 0.5 * (N_XY - N_ICE) * dx
    b = sim.SceneBuilder(cfg, ((0.0, 0.0, 0.0), (L, L, (max(N_WATER, lift + N_ICE) + 2) * dx)))
    b.add_box("ice", (c0, c0, lift * dx), (c0 + N_ICE * dx, c0 + N_ICE * dx, (lift + N_ICE) * dx), temperature=0.0,
              anchored=False)
    b.add_box("water", (0.0, 0.0, 0.0), (L, L, N_WATER * dx), temperature=0.0)  # 0 C both: nothing melts
    s = b.build(device)
    media = s.media()
    ice, wet = media == Material.ICE, (media == Material.WATER) | (media == Material.ICE)
    fracs = []
    while s.time < t_end - 1e-9:
        s.step(0.02)
        if s.time < t_end - t_avg - 1e-9:
            continue
        x = s.positions() / dx
        com = x[ice].mean(0)
        line = _water_line(x[wet], com[:2], 0.5 * N_ICE + 2.0)  # ice counts in the field: its top rises above
        fracs.append((line - (com[2] - 0.5 * N_ICE)) / N_ICE)
    assert np.linalg.norm(s.rigid_body_states()["velocity"][0]) < 0.01, "the block has not settled"
    return float(np.mean(fracs))


@pytest.mark.parametrize("dx", [0.005, 0.003])
def test_free_block_floats_at_archimedes_depth(device, dx):
    """Without cohesion a free ice cube floats with 917/1000 of its height under the water line, within 2 %."""
    frac = _float_block(device, dx, 0.0, 0.4, 0.16)
    print(f"dx={dx} without cohesion: submerged {frac:.4f}, Archimedes {RATIO:.4f} ({frac / RATIO - 1:+.4f})")
    assert abs(frac / RATIO - 1.0) <= 0.02, f"submerged fraction {frac:.4f}, Archimedes {RATIO:.4f}"


def test_wetted_block_floats_at_archimedes_depth_plus_its_meniscus(device):
    """With the default cohesion (water wets ice) the block floats within 2 % of Archimedes plus its meniscus pull."""
    # The meniscus of a wetted block pulls it down by sigma P (P its perimeter), sigma P / (rho_w g A H) = 1.5 % of
    # its height at any spacing for the default cohesion (sigma ~ h^2). Before water's cohesion acted on ice, the
    # block rode high instead (0.890 here, 0.902 at 3 mm) and tilted. The meniscus still forms at 0.4 s: the block
    # sinks on to about 0.950 by 1 s (0.940 at 3 mm), 1.9 % (0.8 %) beyond Archimedes plus the pull.
    dx, gamma = 0.005, sim.SimConfig().surface_tension
    frac = _float_block(device, dx, gamma, 0.4, 0.16)
    expected = RATIO + _cohesion_sigma(gamma, 1000.0, 2.0 * dx) * 4.0 / (1000.0 * 9.81 * N_ICE * dx * N_ICE * dx)
    print(f"dx={dx} gamma={gamma}: submerged {frac:.4f}, Archimedes plus meniscus {expected:.4f} "
          f"({frac / expected - 1:+.4f})")
    assert abs(frac / expected - 1.0) <= 0.02, f"submerged fraction {frac:.4f}, expected {expected:.4f}"
