"""Ice <-> water phase change by enthalpy (Sec 5): latent heat is taken up at 0 C before a particle melts.

Every particle carries an enthalpy E [J] with one origin for all media: E = 0 is ice (or any medium)
at 0 C before any melting. A particle with heat capacities C_lo below and C_hi above the melting
band and latent heat L (all per particle, already divided by the thermal factor F):

    E < 0          : T = E / C_lo,             liquid fraction f = 0
    0 <= E <= L    : T = 0,                    f = E / L
    E > L          : T = (E - L) / C_hi,       f = 1

Media without latent heat (air, solids) have L = 0 and C_lo = C_hi, so T = E / C everywhere.
The medium flips ICE -> WATER only when f reaches 1 and WATER -> ICE only when f returns to 0: the
whole latent band lies between the two switches, so a particle cannot chatter between phases.
"""

from __future__ import annotations

import warp as wp

from .materials import Material

ICE = wp.constant(int(Material.ICE))
WATER = wp.constant(int(Material.WATER))


@wp.func
def enthalpy_to_temperature(e: float, c_lo: float, c_hi: float, latent: float):
    """Temperature [C] from enthalpy [J] (Sec 5 latent heat model; formula in the module docstring)."""
    if e < 0.0:
        return e / c_lo
    if e <= latent:
        return 0.0
    return (e - latent) / c_hi


@wp.func
def enthalpy_to_liquid_fraction(e: float, latent: float):
    """Liquid fraction in [0, 1] from enthalpy [J]; 0 for media without latent heat."""
    if latent <= 0.0:
        return 0.0
    return wp.clamp(e / latent, 0.0, 1.0)


@wp.func
def temperature_to_enthalpy(t: float, c_lo: float, c_hi: float, latent: float, liquid: int):
    """Inverse of :func:`enthalpy_to_temperature`; at exactly 0 C `liquid` picks the end of the band."""
    if t < 0.0:
        return t * c_lo
    if t > 0.0:
        return latent + t * c_hi
    if liquid != 0:
        return latent
    return 0.0


@wp.kernel
def update_phase(
    # Model:
    c_lo: wp.array[float],
    c_hi: wp.array[float],
    latent: wp.array[float],
    mass: wp.array[float],
    mat_rest_density: wp.array[float],
    drain: int,
    # State in:
    enthalpy: wp.array[float],
    # State in/out (own slot only):
    medium: wp.array[wp.int32],
    active: wp.array[wp.int32],
    volume: wp.array[float],
    # State out:
    temperature: wp.array[float],
    liquid_fraction: wp.array[float],
):
    """Temperature and liquid fraction from enthalpy; ICE -> WATER (or drained) at f = 1, WATER -> ICE at f = 0."""
    i = wp.tid()
    e = enthalpy[i]
    lat = latent[i]
    temperature[i] = enthalpy_to_temperature(e, c_lo[i], c_hi[i], lat)
    f = enthalpy_to_liquid_fraction(e, lat)
    liquid_fraction[i] = f
    if active[i] == 0 or lat <= 0.0:
        return
    m = medium[i]
    if m == ICE and e >= lat:
        if drain != 0:
            active[i] = 0
        else:
            medium[i] = WATER
            volume[i] = mass[i] / mat_rest_density[WATER]
    elif m == WATER and e <= 0.0:
        medium[i] = ICE
        volume[i] = mass[i] / mat_rest_density[ICE]
