"""SPH air model (Sec 6): temperature-dependent rest density (Eq 7) and artificial buoyancy (Eq 8)."""

from __future__ import annotations

import warp as wp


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
    keeps still air still while warmer air rises and colder air sinks (DESIGN.md). Configurations that
    reach T_max are refused when built; the denominator is only guarded against round-off here.
    """
    return sigma * (1.0 / wp.max(t_max - t, 1.0e-3) - 1.0 / (t_max - t_amb))
