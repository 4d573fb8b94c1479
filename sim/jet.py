"""The heat a hot impinging air jet gives a flat surface, from published correlations (host side, numpy).

The surface-flux model (sim/emitters.py) heats exposed ice with h (T_jet - T). Here h and the jet's temperature at
the wall come from the physics of a round jet of outlet speed u, nozzle radius R (D = 2R), at height H above the
surface, with outlet temperature T_out into still air at T_amb. Every equation is one function below; each
docstring gives the formula, units, source and range. Temperatures are in C (the project's convention), converted
to K where a property law needs it.

The chain, evaluated at the film temperature T_f = (T_s + T_aw(0)) / 2:

1. Physical air (not the SPH air, whose viscosity is raised for stability): rho = p / (R_air T), Sutherland's
   mu(T) and k(T), tabulated c_p(T), Pr = mu c_p / k.
2. Re_D = u D / nu. At the env's emitter (R = 3 mm, u = 1.5 m/s, H = 12 mm) it is 300-700: a laminar jet.
3. Axis: the laminar axisymmetric stagnation-point solution, h0 = 0.763 Pr^0.4 k sqrt(a / nu) [Sibulkin 1952],
   with the velocity gradient a = beta u / D of a uniform round jet.
4. Farther out: Martin's (1977) single-round-nozzle average Nu_avg(r) and the local value it implies,
   h_loc = d(r^2 h_avg) / d(r^2), used from r_m = 2.5 D (the lower end of its range) outward. Inside r_m the
   profile falls from h0 to h_loc(r_m) as (1 - r^2/r_m^2)^p, p chosen so that the disc r <= r_m receives exactly
   Martin's average: the profile integrates back to Martin at every r >= r_m.
5. The jet's temperature at the wall: the adiabatic-wall temperature T_aw = T_amb + eta (T_out - T_amb), eta = 1
   while the plate is inside the jet's core, falling as the wall jet entrains ambient air. With T_aw as the
   reference temperature h is that of an unheated jet [Goldstein, Sobolewski & Behbahani 1990; Hollworth &
   Wilson 1984], so q = h (T_aw - T_s).
6. Depletion: the wall jet pays for the heat it gives the wall out of the excess enthalpy it carries,
   m_dot c_p (T_out - T_amb), so beyond the axis its temperature at the wall falls faster than entrainment alone
   would make it: eta D(r) with D(r) = exp(-G(r) / (m_dot c_p)), G(r) the disc integral of h eta out to r
   (:meth:`JetConstants.depletion`). The jet's excess heat over any disc is then m_dot c_p (T_out - T_amb)
   (1 - exp(-G / m_dot c_p)): never more than it carries, the correlations' values near the axis where G is
   small, whatever disc the surface covers.

The Warp kernel should evaluate h(r) and eta(r) per particle from host constants (:class:`JetConstants`); the
closed form it needs is in :meth:`JetConstants.kernel_parameters` and :func:`reference_heat_flux` is its
pure-python reference.

At the env's emitter at full power (T_out = 298 C into a -2 C room, ice at 0 C; tests/test_jet.py prints these):
Re_D = 317, h0 = 63 W/(m^2 K), h_avg = 50 over r <= 2.5 D and 32 over r <= 5 D; the jet carries 8.0 W above
ambient while the undepleted correlations would give 9.9 W over r <= 20 mm; depleted they give 5.7 W there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

# ------------------------------------------------------------------------------------------------------
# Constants
# ------------------------------------------------------------------------------------------------------

KELVIN = 273.15  #: 0 C in K
P_ATM = 101325.0  #: pressure of the air [Pa] (one standard atmosphere)
R_AIR = 287.05  #: specific gas constant of dry air [J/(kg K)]
#: Temperatures accepted by every function [K]: the range over which the property laws below hold to ~2 %.
T_RANGE_K = (150.0, 1000.0)
T_RANGE_C = (T_RANGE_K[0] - KELVIN, T_RANGE_K[1] - KELVIN)

#: Sutherland's law for air as the U.S. Standard Atmosphere (1976) writes it: mu = beta T^1.5 / (T + S).
SUTHERLAND_BETA = 1.458e-6  # [kg/(m s K^0.5)]
SUTHERLAND_S = 110.4  # [K]
#: Sutherland's form for the conductivity of air [White, Viscous Fluid Flow, 3rd ed. 2006, Table 1-3].
CONDUCTIVITY_REF = 0.0241  # k at CONDUCTIVITY_T_REF [W/(m K)]
CONDUCTIVITY_T_REF = 273.15  # [K]
CONDUCTIVITY_S = 194.0  # [K]
#: c_p of air at 1 atm [J/(kg K)] against T [K]: Incropera, DeWitt, Bergman & Lavine, Fundamentals of Heat and
#: Mass Transfer, Table A.4.
CP_TABLE_K = (150.0, 200.0, 250.0, 300.0, 350.0, 400.0, 450.0, 500.0, 550.0, 600.0, 650.0, 700.0, 750.0, 800.0,
              850.0, 900.0, 950.0, 1000.0)
CP_TABLE = (1012.0, 1007.0, 1006.0, 1007.0, 1009.0, 1014.0, 1021.0, 1030.0, 1040.0, 1051.0, 1063.0, 1075.0,
            1087.0, 1099.0, 1110.0, 1121.0, 1131.0, 1141.0)

#: Sibulkin's (1952) laminar axisymmetric stagnation-point coefficient: Nu = 0.763 Pr^0.4 sqrt(a x^2 / nu).
SIBULKIN_COEFFICIENT = 0.763
#: beta = a D / u of a uniform (top-hat) round jet with the plate inside its core (see stagnation_velocity_gradient):
#: the value at which the Homann solution gives Liu, Lienhard & Lombara's (1991) uniform-jet stagnation correlation
#: Nu_D = 0.745 Re_D^0.5 Pr^(1/3), beta = (0.745 Pr^(1/3) / theta'(0; Pr))^2 = 0.88 / 0.86 / 0.85 / 0.84 at
#: Pr = 3 / 5 / 7 / 10 (their water data), mean 0.86 (tests/test_jet.py recomputes it).
BETA_UNIFORM = 0.86

#: Martin (1977), single round nozzle: the ranges of the data behind the correlation.
MARTIN_RE_RANGE = (2.0e3, 4.0e5)
MARTIN_H_OVER_D_RANGE = (2.0, 12.0)
MARTIN_R_OVER_D_RANGE = (2.5, 7.5)
#: r_m / D: radius from which the profile follows Martin's local value (the lower end of Martin's r/D range).
MATCH_R_OVER_D = MARTIN_R_OVER_D_RANGE[0]
#: Smallest exponent p of the inner profile (1 - r^2/r_m^2)^p: p = 1 (linear in r^2) is the smallest p whose
#: slope stays finite at r_m; below it the axis value is raised (see local_profile_parameters).
MIN_BLEND_EXPONENT = 1.0

#: Round free jet, far field [Chen & Rodi 1980, Vertical Turbulent Buoyant Jets, Pergamon]: centreline velocity
#: u_c / u = 6.2 (D_e / x), centreline temperature excess dT_c / dT_out = 5.0 (D_e / x), with the effective
#: diameter D_e = D sqrt(rho_out / rho_amb) of a jet lighter than its surroundings. Where these reach 1 the core
#: ends: 6.2 D_e for the velocity, 5.0 D_e for the temperature. Laminar jets keep their core longer, so for
#: them these lengths are lower bounds.
VELOCITY_CORE_OVER_DE = 6.2
THERMAL_CORE_OVER_DE = 5.0
#: Below this Re_D the jet and its wall jet are laminar (the lower end of Martin's data; free round jets
#: become turbulent at Re_D ~ 1e3-3e3).
RE_LAMINAR = 2.0e3
#: Decay exponent n of the wall-jet effectiveness eta ~ r^-n: the excess enthalpy of the wall jet is conserved
#: along an adiabatic wall, so its wall value falls as 1 / (mass flow), and the mass flow grows as r^(3/4) in a
#: laminar radial wall jet [Glauert 1956: u_max ~ r^(-3/2), thickness ~ r^(5/4)] and as r^0.8 in a turbulent one
#: [Poreh, Tsuei & Cermak 1967: u_max ~ r^(-1.1), thickness ~ r^0.9].
ETA_EXPONENT_LAMINAR = 0.75
ETA_EXPONENT_TURBULENT = 0.8
#: Entries of the depletion table the kernel interpolates linearly over 0 <= r <= r_max.
DEPLETION_TABLE_SIZE = 64
#: Exponent m of the smooth corner (1 + (r/r_e)^m)^(-n/m) between the core (eta = eta0) and the wall jet.
ETA_CORNER = 4.0


# ------------------------------------------------------------------------------------------------------
# Input checks: every error names the parameter and its valid range
# ------------------------------------------------------------------------------------------------------


def _check_positive(name: str, value, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a finite number > 0 {unit} (valid range (0, inf)), got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0 {unit} (valid range (0, inf)), got {value!r}")
    return v


def _check_temperature(name: str, value) -> np.ndarray | float:
    """A temperature [C] inside T_RANGE_C; arrays are checked element by element."""
    lo, hi = T_RANGE_C
    msg = (f"{name} must be a temperature in [{lo:.2f}, {hi:.2f}] C ({T_RANGE_K[0]:.0f}-{T_RANGE_K[1]:.0f} K, the "
           f"range of the air-property laws; -273.15 C is absolute zero)")
    if isinstance(value, bool):
        raise ValueError(f"{msg}, got {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{msg}, got {value!r}") from None
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr < lo) or np.any(arr > hi):
        raise ValueError(f"{msg}, got {value!r}")
    return float(arr) if arr.ndim == 0 else arr


def _check_radius_array(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ValueError(f"{name} must be finite distances >= 0 m (valid range [0, inf)), got {value!r}")
    return arr


def _kelvin(name: str, t_c) -> np.ndarray | float:
    return _check_temperature(name, t_c) + KELVIN


# ------------------------------------------------------------------------------------------------------
# 1. Physical air
# ------------------------------------------------------------------------------------------------------


def air_density(t):
    """Density of dry air at one atmosphere, rho = p / (R_air T) [kg/m^3].

    Ideal gas with p = 101325 Pa, R_air = 287.05 J/(kg K), T in K (``t`` in C). Valid 150-1000 K at 1 atm, where
    air is an ideal gas to well under 1 % (Incropera's Table A.4 lists ~1.3 % less at 300 K). The SPH air of the
    simulator has another (mechanical) density; this is the physical one.
    """
    return P_ATM / (R_AIR * _kelvin("t", t))


def air_viscosity(t):
    """Dynamic viscosity of air by Sutherland's law, mu = beta T^1.5 / (T + S) [Pa s].

    beta = 1.458e-6 kg/(m s K^0.5), S = 110.4 K, T in K (``t`` in C) [Sutherland 1893, Phil. Mag. 36:507; the
    constants of the U.S. Standard Atmosphere 1976]. mu(0 C) = 1.716e-5 Pa s. Within ~2 % of data over 170-1900 K
    [White, Viscous Fluid Flow, 2006, Table 1-2]. Physical air: the simulator's SPH air has a raised viscosity.
    """
    tk = _kelvin("t", t)
    return SUTHERLAND_BETA * tk**1.5 / (tk + SUTHERLAND_S)


def air_kinematic_viscosity(t):
    """Kinematic viscosity nu = mu(T) / rho(T) [m^2/s] of physical air at 1 atm (``t`` in C).

    Sutherland's mu over the ideal-gas rho (see :func:`air_viscosity`, :func:`air_density`); 1.57e-5 m^2/s at
    300 K, 2.61e-5 at 400 K (Incropera Table A.4: 1.589e-5, 2.641e-5). Valid 150-1000 K.
    """
    return air_viscosity(t) / air_density(t)


def air_conductivity(t):
    """Thermal conductivity of air, Sutherland's form k = k0 (T/T0)^1.5 (T0 + S) / (T + S) [W/(m K)].

    k0 = 0.0241 W/(m K) at T0 = 273.15 K, S = 194 K, T in K (``t`` in C) [White, Viscous Fluid Flow, 3rd ed.
    2006, Table 1-3; within ~2 % of data over 160-2000 K]. 0.0262 W/(m K) at 300 K, 0.0336 at 400 K (Incropera
    Table A.4: 0.0263, 0.0338).
    """
    tk = _kelvin("t", t)
    return CONDUCTIVITY_REF * (tk / CONDUCTIVITY_T_REF) ** 1.5 * (CONDUCTIVITY_T_REF + CONDUCTIVITY_S) / (
        tk + CONDUCTIVITY_S)


def air_heat_capacity(t):
    """Specific heat of air at constant pressure c_p(T) [J/(kg K)], linear in T between tabulated values.

    Incropera, DeWitt, Bergman & Lavine, Fundamentals of Heat and Mass Transfer, Table A.4 (air at 1 atm),
    150-1000 K (``t`` in C): 1006-1007 J/(kg K) from 200 to 300 K, 1030 at 500 K, 1141 at 1000 K.
    """
    tk = _kelvin("t", t)
    return np.interp(tk, CP_TABLE_K, CP_TABLE) if np.ndim(tk) else float(np.interp(tk, CP_TABLE_K, CP_TABLE))


def air_prandtl(t):
    """Prandtl number Pr = mu c_p / k of air [-] from the three laws above (``t`` in C).

    0.709 at 300 K, 0.690 at 400 K (Incropera Table A.4: 0.707, 0.690); ~0.7 over 250-1000 K. Valid 150-1000 K.
    """
    return air_viscosity(t) * air_heat_capacity(t) / air_conductivity(t)


def film_temperature(t_surface, t_fluid):
    """Film temperature T_f = (T_s + T_fluid) / 2 [C], at which the air properties of a correlation are taken.

    The usual convention for forced convection with moderate temperature differences [Incropera Sec. 7.1]. For the
    jet, T_fluid is the adiabatic-wall temperature on the axis (the outlet temperature while the plate is inside
    the core). Both inputs in C, each in T_RANGE_C.
    """
    return 0.5 * (_check_temperature("t_surface", t_surface) + _check_temperature("t_fluid", t_fluid))


# ------------------------------------------------------------------------------------------------------
# 2-3. Reynolds number and the stagnation point
# ------------------------------------------------------------------------------------------------------


def reynolds_number(u, d, t):
    """Nozzle Reynolds number Re_D = u D / nu(T) [-].

    u: outlet speed [m/s] (> 0); d: nozzle diameter D = 2R [m] (> 0); t: temperature of the air properties [C]
    (the film temperature in this module). Physical nu (:func:`air_kinematic_viscosity`), not the SPH air's.
    Round free jets are laminar below Re_D ~ 1e3-3e3.
    """
    u = _check_positive("u (outlet speed)", u, "m/s")
    d = _check_positive("d (nozzle diameter)", d, "m")
    return u * d / air_kinematic_viscosity(t)


def stagnation_velocity_gradient(u, d, h_over_d: float = 2.0, beta: float = BETA_UNIFORM, density_ratio: float = 1.0):
    """Radial velocity gradient a = du_r/dr at the stagnation point of a round jet [1/s].

        a = beta u / D                            for H <= L_u (the plate inside the jet's velocity core)
        a = beta u / D (L_u / H)^2                 beyond it,   L_u = 6.2 D sqrt(rho_out / rho_amb)

    beta = a D / u depends on the nozzle's exit profile and on H/D. For a uniform (top-hat) exit with the plate
    inside the core (0.5 <~ H/D <~ L_u/D) the flow near the axis is inviscid and beta is a constant near 0.9:
    BETA_UNIFORM = 0.86 is the value behind the laminar stagnation-zone correlation of uniform round jets,
    Nu_D = 0.745 Re_D^0.5 Pr^(1/3) for r < 0.79 D [Liu, Lienhard & Lombara 1991, J. Heat Transfer 113:571],
    inverted through the Homann similarity solution over their Pr = 3-10 (0.84-0.88; tests/test_jet.py solves
    it). The same inviscid core holds for a submerged air jet at small H/D (still air around the jet sets the
    pressure on its boundary, as the gas around a free liquid jet does). A fully developed (parabolic) pipe exit
    has twice the
    centreline speed and a larger beta; at H/D < ~0.5 the nozzle's confinement raises it too. Beyond the core
    the gradient follows the free jet's centreline speed u_c ~ 1/H over its width b ~ H, so a ~ 1/H^2
    [Donaldson & Snedeker 1971, J. Fluid Mech. 45:281: a correlates with u_c / b at the impingement height];
    L_u from the round jet's centreline decay u_c / u = 6.2 D_e / x [Chen & Rodi 1980].
    """
    u = _check_positive("u (outlet speed)", u, "m/s")
    d = _check_positive("d (nozzle diameter)", d, "m")
    h_over_d = _check_positive("h_over_d (nozzle height / diameter)", h_over_d, "")
    beta = _check_positive("beta (a D / u)", beta, "")
    core = VELOCITY_CORE_OVER_DE * math.sqrt(_check_positive("density_ratio (rho_out / rho_amb)", density_ratio, ""))
    return beta * u / d * min(1.0, (core / h_over_d) ** 2)


def stagnation_heat_transfer(u, d, t_film, h_over_d: float = 2.0, beta: float = BETA_UNIFORM,
                             density_ratio: float = 1.0) -> float:
    """Heat-transfer coefficient at the stagnation point, h0 = 0.763 Pr^0.4 k sqrt(a / nu) [W/(m^2 K)].

    The laminar boundary layer at the forward stagnation point of an axisymmetric flow (Homann's flow) [Sibulkin
    1952, J. Aeronaut. Sci. 19:570]; a from :func:`stagnation_velocity_gradient`; k, nu, Pr of physical air at
    ``t_film`` [C]. The coefficient 0.763 Pr^0.4 fits the similarity solution to < 1 % for Pr 0.6-1 (0.662 against
    Homann's 0.665 at Pr = 0.7; tests/test_jet.py solves it). Valid for a laminar stagnation flow (here
    Re_D <~ 2e3; turbulence in the jet raises the real value above it) and a surface that is flat over the
    stagnation zone (r <~ D).
    At the env's emitter (D = 6 mm, u = 1.5 m/s, H/D = 2, T_f ~ 150 C) h0 = 63 W/(m^2 K).
    """
    a = stagnation_velocity_gradient(u, d, h_over_d, beta, density_ratio)
    return SIBULKIN_COEFFICIENT * air_prandtl(t_film) ** 0.4 * air_conductivity(t_film) * math.sqrt(
        a / air_kinematic_viscosity(t_film))


# ------------------------------------------------------------------------------------------------------
# 4. Martin (1977): the average over a disc and the local value it implies
# ------------------------------------------------------------------------------------------------------


def martin_geometry_factor(r_over_d, h_over_d):
    """Martin's geometry function for a single round nozzle [-]:

        G = (D/r) (1 - 1.1 D/r) / (1 + 0.1 (H/D - 6) D/r)

    [Martin 1977, Heat and mass transfer between impinging gas jets and solid surfaces, Adv. Heat Transfer 13:1-60;
    Incropera Eq. 7.71 writes it with A_r = D^2 / (4 r^2), 2 A_r^0.5 = D/r]. Valid 2.5 <= r/D <= 7.5,
    2 <= H/D <= 12; it turns negative below r = 1.1 D.
    """
    x = 1.0 / np.asarray(r_over_d, dtype=float)
    return x * (1.0 - 1.1 * x) / (1.0 + 0.1 * (np.asarray(h_over_d, dtype=float) - 6.0) * x)


def martin_reynolds_factor(re):
    """Martin's Reynolds function F1 = 2 Re^0.5 (1 + 0.005 Re^0.55)^0.5 [-] (single round nozzle).

    [Martin 1977; Incropera Eq. 7.70.] Re = u D / nu with the nozzle's outlet speed; data 2e3 <= Re <= 4e5.
    """
    re = np.asarray(re, dtype=float)
    return 2.0 * np.sqrt(re) * np.sqrt(1.0 + 0.005 * re**0.55)


def martin_average_nusselt(r_over_d, h_over_d, re, pr):
    """Martin's average Nusselt number over the disc of radius r under a single round nozzle [-]:

        Nu_avg = h_avg D / k = Pr^0.42 G(r/D, H/D) F1(Re)

    with G from :func:`martin_geometry_factor` and F1 from :func:`martin_reynolds_factor` [Martin 1977, Adv. Heat
    Transfer 13:1; Incropera Eq. 7.70]. Valid 2e3 <= Re <= 4e5, 2 <= H/D <= 12, 2.5 <= r/D <= 7.5 (stated ~±15 %);
    below Re = 2e3 (the env's jet: 300-700) it is an extrapolation. Properties at the film temperature.
    """
    return np.asarray(pr, dtype=float) ** 0.42 * martin_geometry_factor(r_over_d, h_over_d) * martin_reynolds_factor(re)


def martin_local_shape(r_over_d, h_over_d):
    """The local counterpart of G, g = d((r/D)^2 G) / d((r/D)^2) [-], in closed form with x = D/r, b = 0.1 (H/D - 6):

        g = x (1 + 2 b x - 1.1 b x^2) / (2 (1 + b x)^2)

    Derived from :func:`martin_geometry_factor`: (r/D)^2 G = (1 - 1.1 x) / (x (1 + b x)) and d(x) / d(r^2/D^2) =
    -x^3 / 2. Positive and decreasing in r for r/D >= 2.5, 0 <= H/D <= 12. Same validity as Martin's G.
    """
    x = 1.0 / np.asarray(r_over_d, dtype=float)
    b = 0.1 * (np.asarray(h_over_d, dtype=float) - 6.0)
    return x * (1.0 + 2.0 * b * x - 1.1 * b * x * x) / (2.0 * (1.0 + b * x) ** 2)


def martin_local_nusselt(r_over_d, h_over_d, re, pr):
    """The local Nusselt number Martin's average implies, Nu_loc = d(r^2 Nu_avg) / d(r^2) = Pr^0.42 g F1 [-].

    A disc of radius r receives pi r^2 h_avg(r) per kelvin, so the ring at r receives h_loc(r) = d(r^2 h_avg) /
    d(r^2); g from :func:`martin_local_shape`. Same ranges as :func:`martin_average_nusselt`.
    """
    return np.asarray(pr, dtype=float) ** 0.42 * martin_local_shape(r_over_d, h_over_d) * martin_reynolds_factor(re)


# ------------------------------------------------------------------------------------------------------
# 5. Effectiveness: the jet's temperature at the wall
# ------------------------------------------------------------------------------------------------------


def effectiveness(r_over_d, h_over_d, re, density_ratio: float = 1.0):
    """Effectiveness eta = (T_aw - T_amb) / (T_out - T_amb) of a heated round jet on an adiabatic plate, in [0, 1]:

        eta   = eta0 (1 + (r / r_e)^4)^(-n/4)
        eta0  = min(1, L_T / H),            L_T = 5.0 D sqrt(rho_out / rho_amb)   (thermal core of the free jet)
        r_e   = D max(1, H / L_T)                                              (edge of the impingement zone)
        n     = 3/4 for Re_D < 2e3 (laminar wall jet), 0.8 above (turbulent)

    Model (ours) built from cited limits. On the axis T_aw equals the outlet temperature while the plate is inside
    the jet's core and falls with entrainment beyond it [Hollworth & Wilson 1984, J. Heat Transfer 106:797;
    Goldstein, Sobolewski & Behbahani 1990, J. Heat Transfer 112:608], here as the free jet's centreline
    temperature excess 5.0 D_e / H [Chen & Rodi 1980]. Along the wall the wall jet's excess enthalpy is conserved
    (adiabatic wall) while its mass flow grows by entrainment, as r^(3/4) laminar [Glauert 1956] or r^0.8 turbulent
    [Poreh, Tsuei & Cermak 1967], so eta ~ r^-n beyond the impingement zone r ~ D (~ the jet's width, which grows
    ~ H beyond the core). The smooth corner (exponent 4) keeps the core flat. Valid for a jet into still air at
    T_amb with 0 < H/D <~ 12 and r/D <~ 10; a turbulent core is shorter than a laminar one, so for laminar jets
    eta0 = 1 holds farther than L_T.
    """
    r_over_d = _check_radius_array("r_over_d", r_over_d)
    h_over_d = _check_positive("h_over_d (nozzle height / diameter)", h_over_d, "")
    re = _check_positive("re (Reynolds number)", re, "")
    core = THERMAL_CORE_OVER_DE * math.sqrt(_check_positive("density_ratio (rho_out / rho_amb)", density_ratio, ""))
    eta0, r_e, n = _effectiveness_parameters(h_over_d, re, core)
    eta = eta0 * (1.0 + (r_over_d / r_e) ** ETA_CORNER) ** (-n / ETA_CORNER)
    return float(eta) if eta.ndim == 0 else eta


def _effectiveness_parameters(h_over_d: float, re: float, core_over_d: float) -> tuple[float, float, float]:
    """(eta0, r_e / D, n) of :func:`effectiveness`."""
    eta0 = min(1.0, core_over_d / h_over_d)
    r_e = max(1.0, h_over_d / core_over_d)
    n = ETA_EXPONENT_LAMINAR if re < RE_LAMINAR else ETA_EXPONENT_TURBULENT
    return eta0, r_e, n


def enthalpy_rate(u, radius, t_out, t_amb) -> float:
    """m_dot c_p [W/K] of the jet: m_dot = rho(T_out) u pi R^2 [kg/s] (the outlet's density, :func:`air_density`),
    c_p at the mean temperature (T_out + T_amb) / 2 (:func:`air_heat_capacity`; the mean of the tabulated c_p over
    the interval differs by < 0.3 % for 0-300 C). u > 0 m/s, radius R > 0 m, temperatures in C."""
    u = _check_positive("u (outlet speed)", u, "m/s")
    radius = _check_positive("radius (nozzle radius)", radius, "m")
    t_out = _check_temperature("t_out", t_out)
    t_amb = _check_temperature("t_amb", t_amb)
    return float(air_density(t_out) * u * math.pi * radius**2 * air_heat_capacity(0.5 * (t_out + t_amb)))


def enthalpy_flux(u, radius, t_out, t_amb) -> float:
    """Excess enthalpy flux of the jet over ambient, Q_jet = m_dot c_p (T_out - T_amb) [W] (:func:`enthalpy_rate`).

    This is all the heat the jet can give above ambient: the upper bound of :func:`jet_heat_rate`'s jet part.
    """
    return enthalpy_rate(u, radius, t_out, t_amb) * (_check_temperature("t_out", t_out) - t_amb)


# ------------------------------------------------------------------------------------------------------
# 6. The profile, its constants for the kernel, the total heat and the depletion
# ------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JetConstants:
    """Everything the surface-flux kernel needs, computed once on the host (:func:`jet_constants`).

    Lengths [m], coefficients [W/(m^2 K)], temperatures [C]. The kernel evaluates, per exposed particle at
    distance r from the emitter axis (the closed form of :func:`reference_heat_flux`):

        h(r)   = h_match + (h0 - h_match) (1 - r^2/r_match^2)^p          r < r_match
               = martin_coefficient x (1 + 2 b x - 1.1 b x^2) / (2 (1 + b x)^2),  x = D / r,   r >= r_match
        eta(r) = eta0 (1 + (r/r_e)^4)^(-n/4)
        D(r)   = exp(-G(r) / (m_dot c_p)),  G(r) = integral_0^r h eta 2 pi r' dr'   (a table, :meth:`depletion_table`)
        q(r)   = h(r) [T_amb - T + eta(r) D(r) (T_out - T_amb)]  [W/m^2]    r <= r_max (0 beyond)

    Attributes (the kernel's inputs first):
        diameter: D = 2R [m].
        r_match: r_m = 2.5 D [m], where the profile meets Martin's local value.
        h0: the profile's value on the axis [W/(m^2 K)] (Sibulkin's, unless raised; see local_profile_parameters).
        h_match: Martin's local value at r_m [W/(m^2 K)].
        blend_exponent: p >= 1 of the inner profile [-].
        martin_coefficient: (k / D) Pr^0.42 F1(Re) [W/(m^2 K)]: h_avg = this G, h_loc = this g.
        martin_b: b = 0.1 (H/D - 6) with H/D clipped to Martin's [2, 12] [-].
        eta0, eta_radius, eta_exponent: eta on the axis [-], r_e [m], n [-] of :func:`effectiveness`.
        r_max: radius of the surface the jet heats [m].
        outlet_speed, height, t_out, t_amb, t_surface, t_film: the inputs (t_out at full power) and the film
            temperature [C] of the properties.
        reynolds, prandtl, conductivity: Re_D, Pr, k [W/(m K)] at t_film.
        h_stagnation: Sibulkin's h0 before any raise [W/(m^2 K)].
        h_avg_match: Martin's average over the disc r <= r_m [W/(m^2 K)].
        enthalpy_rate_per_kelvin: m_dot c_p [W/K]: the enthalpy flux per kelvin of T_out - T_amb.
    """

    diameter: float
    r_match: float
    h0: float
    h_match: float
    blend_exponent: float
    martin_coefficient: float
    martin_b: float
    eta0: float
    eta_radius: float
    eta_exponent: float
    r_max: float
    outlet_speed: float
    height: float
    t_out: float
    t_amb: float
    t_surface: float
    t_film: float
    reynolds: float
    prandtl: float
    conductivity: float
    h_stagnation: float
    h_avg_match: float
    enthalpy_rate_per_kelvin: float

    # Vectorised evaluation (numpy) ----------------------------------------------------------------------
    def heat_transfer(self, r):
        """h(r) [W/(m^2 K)] of the closed form above, for r [m] >= 0 (array or scalar)."""
        r = _check_radius_array("r", r)
        inner = self.h_match + (self.h0 - self.h_match) * np.clip(1.0 - (r / self.r_match) ** 2, 0.0, 1.0) ** (
            self.blend_exponent)
        x = self.diameter / np.maximum(r, self.r_match)
        b = self.martin_b
        outer = self.martin_coefficient * x * (1.0 + 2.0 * b * x - 1.1 * b * x * x) / (2.0 * (1.0 + b * x) ** 2)
        h = np.where(r < self.r_match, inner, outer)
        return float(h) if h.ndim == 0 else h

    def effectiveness(self, r, depleted: bool = False):
        """eta(r) [-] of :func:`effectiveness` for r [m] >= 0; ``depleted`` multiplies it by :meth:`depletion`."""
        r = _check_radius_array("r", r)
        eta = self.eta0 * (1.0 + (r / self.eta_radius) ** ETA_CORNER) ** (-self.eta_exponent / ETA_CORNER)
        if depleted:
            eta = eta * self.depletion(r)
        return float(eta) if np.ndim(eta) == 0 else eta

    def adiabatic_wall_temperature(self, r, t_out: float | None = None, depleted: bool = False):
        """T_aw(r) = T_amb + eta(r) (T_out - T_amb) [C]; t_out defaults to the full-power outlet temperature."""
        t_out = self.t_out if t_out is None else _check_temperature("t_out", t_out)
        return self.t_amb + self.effectiveness(r, depleted) * (t_out - self.t_amb)

    def heat_flux(self, r, t, t_out: float | None = None, depleted: bool = True):
        """q(r) = h(r) (T_aw(r) - T) [W/m^2] into a surface at temperature t [C] (the depleted T_aw by default)."""
        t = _check_temperature("t (surface temperature)", t)
        return self.heat_transfer(r) * (self.adiabatic_wall_temperature(r, t_out, depleted) - t)

    def depletion(self, r):
        """D(r) = exp(-G(r) / (m_dot c_p)) [-] in (0, 1], G(r) the disc integral of h eta out to r [W/K].

        Model (ours, from the energy balance of the wall jet over a surface at T_amb): the jet's excess enthalpy
        flux E(r) still in the flow at radius r pays for the wall's heat, dE/dr = -2 pi r h (T_aw - T_amb), and
        T_aw - T_amb is proportional to E at a given mass flow (the profile of the wall jet's temperature is
        unchanged by a weak wall flux), T_aw - T_amb = eta (T_out - T_amb) E / E_0 with E_0 = m_dot c_p (T_out -
        T_amb). So E = E_0 exp(-G / m_dot c_p): the correlations hold on the axis (D(0) = 1), and the heat the
        wall takes over any disc, E_0 - E, stays below what the jet carries. T_out - T_amb cancels: D depends on
        the flow alone and holds at every power.
        """
        r = _check_radius_array("r", r)
        flat = np.atleast_1d(r).astype(float).ravel()
        if flat.size <= 64:
            g = np.array([self.conductance(v, with_eta=True) if v > 0.0 else 0.0 for v in flat])
        else:  # many radii: exact G on 1,025 nodes, linear between them (D off by < 1e-5)
            nodes = np.linspace(0.0, float(flat.max()), 1025)
            g = np.interp(flat, nodes, [self.conductance(v, with_eta=True) if v > 0.0 else 0.0 for v in nodes])
        out = np.exp(-g / self.enthalpy_rate_per_kelvin)
        return float(out[0]) if np.ndim(r) == 0 else out.reshape(np.shape(r))

    def depletion_table(self, n: int = 0) -> np.ndarray:
        """D(r) at n equally spaced radii 0, r_max / (n - 1), ..., r_max (float32, for the kernel's linear
        interpolation); n = DEPLETION_TABLE_SIZE by default. D is smooth and monotone: at 64 entries the
        interpolation error is < 1e-3 (tests/test_jet.py)."""
        n = DEPLETION_TABLE_SIZE if n == 0 else int(n)
        if n < 2:
            raise ValueError(f"n (table size) must be >= 2, got {n!r}")
        return np.asarray(self.depletion(np.linspace(0.0, self.r_max, n)), dtype=np.float32)

    # Integrals over the disc -----------------------------------------------------------------------------
    def disc_integral(self, f, r_max: float) -> float:
        """Integral of f(r) 2 pi r dr over 0 <= r <= r_max [f's unit m^2] by Gauss-Legendre quadrature.

        Inner part in s = r^2 (the profile is smooth in s), outer part in ln r on segments of ratio <= 1.5, 48
        nodes each: the relative error on h and h eta is ~1e-10 (the tests compare with scipy's quad).
        """
        r_max = _check_positive("r_max", r_max, "m")
        nodes, weights = np.polynomial.legendre.leggauss(48)
        r_in = min(r_max, self.r_match)
        s = 0.5 * r_in**2 * (nodes + 1.0)
        total = float(np.sum(weights * f(np.sqrt(s)))) * 0.5 * r_in**2 * math.pi  # 2 pi r dr = pi ds
        if r_max > self.r_match:
            n_seg = max(1, math.ceil(math.log(r_max / self.r_match) / math.log(1.5)))
            edges = np.geomspace(self.r_match, r_max, n_seg + 1)
            for lo, hi in zip(edges[:-1], edges[1:], strict=True):
                ln_r = 0.5 * (math.log(hi) - math.log(lo)) * (nodes + 1.0) + math.log(lo)
                r = np.exp(ln_r)
                total += float(np.sum(weights * f(r) * 2.0 * math.pi * r * r)) * 0.5 * math.log(hi / lo)
        return total

    def conductance(self, r_max: float, with_eta: bool = False) -> float:
        """Integral of h (or h eta) over the disc r <= r_max [W/K]."""
        if with_eta:
            return self.disc_integral(lambda r: self.heat_transfer(r) * self.effectiveness(r), r_max)
        return self.disc_integral(self.heat_transfer, r_max)

    def average_heat_transfer(self, r_max: float) -> float:
        """The profile's mean h over the disc r <= r_max [W/(m^2 K)] (equals Martin's h_avg for r_max >= r_m)."""
        return self.conductance(r_max) / (math.pi * r_max**2)

    # The kernel's view ----------------------------------------------------------------------------------
    def kernel_parameters(self) -> dict[str, float]:
        """The host constants a Warp @wp.func needs for h(r), eta(r) and q(r) (closed form in the class docstring)."""
        return dict(diameter=self.diameter, r_match=self.r_match, h0=self.h0, h_match=self.h_match,
                    blend_exponent=self.blend_exponent, martin_coefficient=self.martin_coefficient,
                    martin_b=self.martin_b, eta0=self.eta0, eta_radius=self.eta_radius,
                    eta_exponent=self.eta_exponent, r_max=self.r_max)


def local_profile_parameters(h0: float, martin_coefficient: float,
                             h_over_d: float) -> tuple[float, float, float, float]:
    """The inner blend of the profile: (h0_used, h_match, h_avg_match, p), all h in W/(m^2 K).

    h(r) = h_m + (h0 - h_m) (1 - r^2/r_m^2)^p for r < r_m = 2.5 D; Martin's local value beyond. Its mean over the
    disc r <= r_m is h_m + (h0 - h_m) / (p + 1), which equals Martin's h_avg(r_m) for

        p = (h0 - h_avg) / (h_avg - h_m)

    so the disc r <= r_m gets Martin's heat and, since h = d(r^2 h_avg)/d(r^2) beyond, so does every disc r >= r_m.
    Why this blend: Martin's G turns negative below r = 1.1 D and its local value diverges toward the axis, so it
    cannot be used inside its range (r >= 2.5 D); the laminar stagnation solution holds only near the axis.
    (1 - r^2/r_m^2)^p takes the axis value with zero slope (a stagnation plateau), reaches h_m at r_m, decreases
    monotonically for p > 0, and has one free parameter that the heat balance fixes. Should Sibulkin's h0 give
    p < 1 (h0 only a little above h_avg: Re_D >~ 1.5e3 at H/D = 2, turbulent jets whose real stagnation value
    exceeds the laminar one), p = 1 is used and the axis value raised to h_avg + (h_avg - h_m). H/D is clipped to
    Martin's [2, 12]: beyond 12.8 his local value at r_m exceeds his average and no decreasing profile matches it.
    """
    hd = min(max(h_over_d, MARTIN_H_OVER_D_RANGE[0]), MARTIN_H_OVER_D_RANGE[1])
    h_avg = martin_coefficient * float(martin_geometry_factor(MATCH_R_OVER_D, hd))
    h_m = martin_coefficient * float(martin_local_shape(MATCH_R_OVER_D, hd))
    p = (h0 - h_avg) / (h_avg - h_m)
    if p < MIN_BLEND_EXPONENT:
        p = MIN_BLEND_EXPONENT
        h0 = h_avg + p * (h_avg - h_m)
    return h0, h_m, h_avg, p


def jet_constants(u, radius, height, t_out, t_amb, r_max, t_surface: float = 0.0, beta: float = BETA_UNIFORM
                  ) -> JetConstants:
    """All host constants of the jet model for one emitter at full power over a flat surface (:class:`JetConstants`).

    u: outlet speed [m/s] > 0; radius: nozzle radius R [m] > 0 (D = 2R); height: nozzle height H above the surface
    [m] > 0; t_out, t_amb: outlet (full power) and ambient temperatures [C]; r_max: radius of the heated surface
    [m] > 0; t_surface: surface temperature of the film temperature [C] (0 C:
    melting ice); beta: a D / u (:func:`stagnation_velocity_gradient`).

    The properties are taken at T_f = (T_s + T_aw(0)) / 2 for the full-power outlet temperature. At lower power h
    changes little: k / sqrt(nu) ~ T^-0.05, so over film temperatures 0-150 C h0 moves by ~2 % (the tests
    check < 5 %); the kernel may keep these constants for every power and scale only T_out - T_amb.
    """
    u = _check_positive("u (outlet speed)", u, "m/s")
    radius = _check_positive("radius (nozzle radius)", radius, "m")
    height = _check_positive("height (nozzle height above the surface)", height, "m")
    r_max = _check_positive("r_max (radius of the heated surface)", r_max, "m")
    beta = _check_positive("beta (a D / u)", beta, "")
    t_out = _check_temperature("t_out", t_out)
    t_amb = _check_temperature("t_amb", t_amb)
    t_surface = _check_temperature("t_surface", t_surface)
    d = 2.0 * radius
    hd = height / d
    density_ratio = float(air_density(t_out) / air_density(t_amb))
    # The film temperature needs T_aw(0), which needs eta0: eta0 depends only on H/D and the density ratio.
    eta0 = min(1.0, THERMAL_CORE_OVER_DE * math.sqrt(density_ratio) / hd)
    t_film = film_temperature(t_surface, t_amb + eta0 * (t_out - t_amb))
    re = float(reynolds_number(u, d, t_film))
    pr = float(air_prandtl(t_film))
    k = float(air_conductivity(t_film))
    h_sib = stagnation_heat_transfer(u, d, t_film, hd, beta, density_ratio)
    c_m = k / d * pr**0.42 * float(martin_reynolds_factor(re))
    h0, h_m, h_avg, p = local_profile_parameters(h_sib, c_m, hd)
    eta0, r_e, n = _effectiveness_parameters(hd, re, THERMAL_CORE_OVER_DE * math.sqrt(density_ratio))
    hd_martin = min(max(hd, MARTIN_H_OVER_D_RANGE[0]), MARTIN_H_OVER_D_RANGE[1])
    m_cp = enthalpy_rate(u, radius, t_out, t_amb)
    consts = JetConstants(
        diameter=d, r_match=MATCH_R_OVER_D * d, h0=h0, h_match=h_m, blend_exponent=p, martin_coefficient=c_m,
        martin_b=0.1 * (hd_martin - 6.0), eta0=eta0, eta_radius=r_e * d, eta_exponent=n, r_max=r_max,
        outlet_speed=u, height=height, t_out=t_out, t_amb=t_amb, t_surface=t_surface, t_film=float(t_film),
        reynolds=re, prandtl=pr, conductivity=k, h_stagnation=h_sib, h_avg_match=h_avg,
        enthalpy_rate_per_kelvin=m_cp)
    return consts


def jet_excess_heat(consts: JetConstants, r_max: float | None = None, depleted: bool = True) -> float:
    """The jet's heat into a surface at T_amb over the disc r <= r_max [W per K of T_out - T_amb]:

        depleted:    m_dot c_p (1 - exp(-G(r_max) / m_dot c_p))        (:meth:`JetConstants.depletion`)
        undepleted:  G(r_max) = integral_0^r_max h eta 2 pi r dr

    Why the depleted value is the physical one: split q = h (T_aw - T_s) = h (T_aw - T_amb) + h (T_amb - T_s). The
    second part is the convection an unheated jet would drive; the first is the heat the surface gets because the
    jet is hot. The temperature excess over ambient obeys a linear equation whose only source is the outlet (the
    surface at T_amb, the surroundings at T_amb), so the outlet's excess enthalpy flux m_dot c_p (T_out - T_amb)
    pays for the heat it gives the wall plus what still leaves with the flow: the wall cannot get more. The
    correlations know nothing of this balance (Martin's h ~ 1/r and eta ~ r^-n make G grow without bound with
    r_max); the depleted form never exceeds m_dot c_p.
    """
    r_max = consts.r_max if r_max is None else r_max
    g = consts.conductance(r_max, with_eta=True)
    if not depleted:
        return g
    return consts.enthalpy_rate_per_kelvin * (1.0 - math.exp(-g / consts.enthalpy_rate_per_kelvin))


def local_heat_transfer(r, u, radius, height, t_out, t_amb, t_surface: float = 0.0, beta: float = BETA_UNIFORM):
    """The radial profile h(r) [W/(m^2 K)] of a round jet on a flat surface, at radii r [m] >= 0:

        h(r) = h_m + (h0 - h_m) (1 - r^2 / r_m^2)^p         r < r_m = 2.5 D
        h(r) = Martin's local value h_loc(r)                r >= r_m

    h0: Sibulkin's stagnation value (:func:`stagnation_heat_transfer`), h_m = h_loc(r_m), p from the heat balance
    (:func:`local_profile_parameters`), so the profile's mean over any disc r >= r_m is Martin's h_avg. Finite,
    positive and non-increasing in r; h ~ 1/r far out. Inputs as :func:`jet_constants`; valid for a flat surface,
    0 < H/D <= 12 (Martin's H/D range is 2-12; outside it his G is held at the nearest end), Re_D up to ~1e4 (the
    stagnation value is laminar); below Re_D = 2e3 Martin's part is an extrapolation of his data.
    """
    return jet_constants(u, radius, height, t_out, t_amb, r_max=1.0, t_surface=t_surface,
                         beta=beta).heat_transfer(r)


def adiabatic_wall_temperature(r, u, radius, height, t_out, t_amb, t_surface: float = 0.0):
    """T_aw(r) = T_amb + eta(r, H/D) (T_out - T_amb) [C] over an adiabatic plate (no depletion), at radii r [m] >= 0.

    eta from :func:`effectiveness` (Re and the density ratio from the inputs as in :func:`jet_constants`); the
    temperature an adiabatic plate would take, and the reference temperature with which h is that of an unheated
    jet [Goldstein, Sobolewski & Behbahani 1990]. Same ranges as :func:`effectiveness`.
    """
    return jet_constants(u, radius, height, t_out, t_amb, r_max=1.0,
                         t_surface=t_surface).adiabatic_wall_temperature(r)


def jet_heat_rate(u, radius, height, t_out, t_amb, r_max, t_surface: float = 0.0, depleted: bool = True,
                  beta: float = BETA_UNIFORM) -> float:
    """Total heat into a flat surface at T_s from the jet over the disc r <= r_max [W]:

        Q = integral_0^r_max h(r) (T_amb + eta(r) D(r) (T_out - T_amb) - T_s) 2 pi r dr
          = G_h (T_amb - T_s) + :func:`jet_excess_heat` (T_out - T_amb)

    with the depletion D (:meth:`JetConstants.depletion`; D = 1 when not ``depleted``). Its jet part is below the
    enthalpy flux m_dot c_p (T_out - T_amb) when depleted, so Q stays below that flux whenever T_s >= T_amb (a
    surface colder than the room also gains h (T_amb - T_s) from ambient air that the jet drives over it, which the
    jet's enthalpy does not bound). Inputs as :func:`jet_constants`.
    """
    c = jet_constants(u, radius, height, t_out, t_amb, r_max, t_surface, beta)
    return c.conductance(r_max) * (c.t_amb - c.t_surface) + jet_excess_heat(c, r_max, depleted) * (c.t_out - c.t_amb)


# ------------------------------------------------------------------------------------------------------
# The kernel's closed form, in plain python (the reference a Warp @wp.func must reproduce)
# ------------------------------------------------------------------------------------------------------


def reference_heat_flux(r: float, t: float, t_out: float, t_amb: float, diameter: float, r_match: float, h0: float,
                        h_match: float, blend_exponent: float, martin_coefficient: float, martin_b: float, eta0: float,
                        eta_radius: float, eta_exponent: float, r_max: float, depletion: float) -> float:
    """Jet heat flux q [W/m^2] into a surface element at distance r [m] from the axis and temperature t [C]:

        h   = h_match + (h0 - h_match) (1 - (r/r_match)^2)^p                        r < r_match
            = C x (1 + 2 b x - 1.1 b x^2) / (2 (1 + b x)^2),   x = diameter / r    r >= r_match
        eta = eta0 (1 + (r/eta_radius)^4)^(-n/4)
        q   = h (T_amb - t + eta D (t_out - T_amb)),  0 beyond r_max

    Scalar math only (pow, a branch, no loops), so a Warp @wp.func can mirror it line for line; the parameters are
    :meth:`JetConstants.kernel_parameters`, t_out the emitter's outlet at its power (T_amb + power dT_max),
    ``depletion`` D(r) (:meth:`JetConstants.depletion`; the kernel interpolates it from :meth:`depletion_table`).
    """
    if r > r_max:
        return 0.0
    if r < r_match:
        xi2 = (r / r_match) * (r / r_match)
        h = h_match + (h0 - h_match) * math.pow(max(1.0 - xi2, 0.0), blend_exponent)
    else:
        x = diameter / r
        h = martin_coefficient * x * (1.0 + 2.0 * martin_b * x - 1.1 * martin_b * x * x) / (
            2.0 * (1.0 + martin_b * x) * (1.0 + martin_b * x))
    q4 = (r / eta_radius) ** 4
    eta = eta0 * math.pow(1.0 + q4, -eta_exponent / 4.0)
    return h * (t_amb - t + depletion * eta * (t_out - t_amb))


def surface_jet_constants(emitter, t_amb: float, scale: float = 1.0, t_surface: float = 0.0) -> JetConstants | None:
    """The jet constants of the surface-flux model for an ``EmitterConfig`` in a room at ``t_amb`` [C], or None when
    the emitter blows nothing (outlet_speed or nozzle_radius 0).

    The jet is the emitter's: outlet speed, nozzle radius R, standoff H, outlet at full power T_amb +
    max_temperature_rise, over ice at ``t_surface`` (0 C, melting). It heats the surface out to r_max = 7.5 D, the
    upper end of Martin's r/D range (beyond it the correlation says nothing; the ambient coefficient remains), with
    its depletion (:meth:`JetConstants.depletion`). ``scale`` (SimConfig.jet_heat_scale, >= 0) multiplies h(r)
    everywhere, and the depletion follows the scaled profile, so the jet never gives more than it carries.
    """
    if emitter.outlet_speed <= 0.0 or emitter.nozzle_radius <= 0.0:
        return None
    scale = float(scale)
    if not math.isfinite(scale) or scale < 0.0:
        raise ValueError(f"scale (jet_heat_scale) must be a finite number >= 0, got {scale!r}")
    t_out = t_amb + emitter.max_temperature_rise
    r_max = MARTIN_R_OVER_D_RANGE[1] * 2.0 * emitter.nozzle_radius
    c = jet_constants(emitter.outlet_speed, emitter.nozzle_radius, emitter.standoff, t_out, t_amb, r_max, t_surface)
    if scale != 1.0:
        c = replace(c, h0=c.h0 * scale, h_match=c.h_match * scale, martin_coefficient=c.martin_coefficient * scale)
    return c
