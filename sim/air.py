"""SPH air model (Sec 6): temperature-dependent rest density (Eq 7), artificial buoyancy (Eq 8), and how air
takes part in the density and pressure of Eq 2-3 next to heavier media.

Air next to ice or water (Sec 6.1, Fig 2-3). With the plain summation density rho_i = sum_j m_j W_ij, an air
particle one spacing above ice counts the 9x heavier ice particles and reads 2.2x its rest density, so it is
pushed off the surface; the ice's top particles in turn read a deficit and, under Eq 3, suck air in (the paper's
thin air layer stuck to the ice, with a void beyond it). Eq 6 removes the suction but not the over-density: with
it the air still settled 1.55 spacings off the ice (tests/test_air.py), which weakens the heat flow from the air
into the ice (the emitter scene there melted 5.7x less ice). So an air particle sums a *number* density,
counting every fluid or ice neighbour with its own mass, rho_i = m_i sum_j W_ij [Solenthaler & Pajarola 2008;
Hu & Adams 2006]: next to ice it reads what it reads in bulk air. Water and ice keep the paper's mass summation
among themselves (water and ice count each other by rest volume, sim/fluid.py pair_density_weight) and count air
by its mass, so droplets and their free surface are unchanged (the paper's reason not to use SP08 everywhere).

The pressure force of a pair that involves air, :func:`air_pair_pressure_acceleration`, is then the exact negative
gradient of the pressure energy sum_k m_k e(rho_k), de/drho = p / rho^2, for these mixed density sums, so pressure
forces can neither pump energy into the air nor break momentum conservation at the interface.
"""

from __future__ import annotations

import warp as wp

from .kernels import cubic_grad
from .types import AIR


@wp.func
def air_rest_density(rho0: float, t: float, theta: float):
    """Eq 7: rest density of an air particle at temperature T [C]: rho0 / (1 + T theta) [kg/m^3].

    rho0 is the rest density at 0 C and theta [1/K] steers the rate of change (paper: 0.005).
    """
    return rho0 / (1.0 + t * theta)


@wp.func
def buoyancy_acceleration(t: float, t_amb: float, t_max: float, sigma: float):
    """Eq 8, referenced to ambient: a_z = sigma [1/(T_max - T) - 1/(T_max - T_amb)] [m/s^2] along +z.

    As printed, sigma/(T_max - T) also lifts air at ambient temperature; subtracting the ambient value
    keeps still air still while warmer air rises and colder air sinks (docs/design.md, Buoyancy referenced to
    ambient). Configurations that reach T_max are refused when built; the denominator is only guarded against
    round-off here.
    """
    return sigma * (1.0 / wp.max(t_max - t, 1.0e-3) - 1.0 / (t_max - t_amb))


@wp.func
def density_weight(medium_i: int, m_i: float, m_j: float):
    """Mass [kg] that particle i counts for a fluid or ice neighbour j in its summation density.

    Air counts its own mass (a number density, so ice or water beside it do not inflate its density);
    every other medium counts the neighbour's mass, as in the paper.
    """
    if medium_i == AIR:
        return m_i
    return m_j


@wp.func
def air_pair_pressure_acceleration(d: wp.vec3, h: float, medium_i: int, medium_j: int, m_i: float, m_j: float,
                                   rho_i: float, rho_j: float, p_i: float, p_j: float):
    """Pressure acceleration of i from j [m/s^2] for a pair in which at least one particle is air.

    a_i = -(1/m_i) [m_i w_ij p_i / rho_i^2 + m_j w_ji p_j / rho_j^2] grad_i W, where w_ij is the mass i counts
    for j in its density (:func:`density_weight`). This is -(1/m_i) d/dx_i of sum_k m_k e(rho_k), so pressure
    forces conserve energy, and m_i a_i = -m_j a_j, so they conserve momentum. For two particles that both
    count neighbour masses it is Monaghan's symmetric form m_j (p_i/rho_i^2 + p_j/rho_j^2) grad W.
    """
    w_ij = density_weight(medium_i, m_i, m_j)
    w_ji = density_weight(medium_j, m_j, m_i)
    s = w_ij * p_i / (rho_i * rho_i) + (m_j / m_i) * w_ji * p_j / (rho_j * rho_j)
    return cubic_grad(d, h) * (-s)
