"""The impinging-jet heat model of sim/jet.py: correlations, the radial profile, effectiveness and the depletion,
their Warp twins in sim/emitters.py, and the surface-flux level's heat into a flat block against them.

Numbers at the env's emitter (R = 1.5 mm, u = 1.5 m/s, H = 12 mm, outlet 298 C into a -2 C room over melting ice)
are printed; run with ``pytest -s`` to see them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid, quad, solve_bvp

from sim import jet

# The env's emitter (icecarve_env/config.py: nozzle_radius, emitter_height, max_temperature_rise, ambient) and
# EmitterConfig's outlet speed.
U, R, H = 1.5, 0.0015, 0.012
T_AMB, T_OUT, T_S = -2.0, 298.0, 0.0
R_BLOCK = 0.02  #: radius of the heated area the issue quotes [m]


@pytest.fixture(scope="module")
def env_jet() -> jet.JetConstants:
    return jet.jet_constants(U, R, H, T_OUT, T_AMB, r_max=R_BLOCK, t_surface=T_S)


# A spread of jets for the shape checks: (u [m/s], R [m], H [m], T_out [C], T_amb [C]).
JETS = [
    (U, R, H, T_OUT, T_AMB),
    (U, R, H, T_AMB, T_AMB),  # power 0: a jet at room temperature
    (1.5, 0.003, 0.003, 150.0, 20.0),  # H/D = 0.5
    (1.5, 0.003, 0.072, 300.0, 20.0),  # H/D = 12
    (0.3, 0.003, 0.012, 100.0, 20.0),  # Re ~ 90
    (20.0, 0.005, 0.03, 80.0, 20.0),  # Re ~ 1.3e4: a turbulent jet
    (5.0, 0.01, 0.2, 400.0, 0.0),  # H/D = 10
]


def test_martin_average_nusselt_reproduces_hand_computed_values():
    """Martin's Nu_avg = Pr^0.42 G F1 matches two values computed by hand (b = 0 and b = -0.4)."""
    # H/D = 6 (b = 0), r/D = 5: G = 0.2 (1 - 0.22) = 0.156; Re = 1e4: F1 = 200 sqrt(1 + 0.005 10^2.2) = 267.765;
    # Pr = 0.7: Pr^0.42 = 0.86088. Nu = 0.156 * 267.765 * 0.86088 = 35.96.
    assert jet.martin_average_nusselt(5.0, 6.0, 1.0e4, 0.7) == pytest.approx(35.96, rel=2e-4)
    # H/D = 2, r/D = 2.5: G = 0.4 (1 - 0.44) / (1 - 0.16) = 0.26667; Re = 2000: F1 = 103.034. Nu = 23.653.
    assert jet.martin_average_nusselt(2.5, 2.0, 2.0e3, 0.7) == pytest.approx(23.653, rel=2e-4)


def test_martin_local_value_is_the_derivative_of_the_disc_average():
    """Martin's local Nu equals d(r^2 Nu_avg)/d(r^2) by finite differences over his r/D range."""
    for hd in (2.0, 6.0, 12.0):
        for rd in (2.5, 4.0, 7.5):
            s, ds = rd**2, 1e-4
            avg = [x * jet.martin_average_nusselt(math.sqrt(x), hd, 5.0e3, 0.7) for x in (s + ds, s - ds)]
            fd = (avg[0] - avg[1]) / (2 * ds)
            assert jet.martin_local_nusselt(rd, hd, 5.0e3, 0.7) == pytest.approx(fd, rel=1e-6)


@pytest.mark.parametrize("jet_args", JETS)
def test_profile_integrates_back_to_martin_average(jet_args):
    """The local profile's mean over the discs r <= 2.5 D and r <= 5 D is Martin's h_avg within 1 % (scipy quad)."""
    c = jet.jet_constants(*jet_args, r_max=R_BLOCK)
    d = c.diameter
    hd = min(max(c.height / d, 2.0), 12.0)  # the profile holds Martin's G at the nearest end of H/D 2-12
    for rd in (2.5, 5.0):
        r_max = rd * d
        total, _ = quad(lambda r: c.heat_transfer(r) * 2 * math.pi * r, 0.0, r_max, points=[c.r_match],
                        limit=200, epsabs=0.0, epsrel=1e-10)
        h_avg_profile = total / (math.pi * r_max**2)
        h_avg_martin = float(jet.martin_average_nusselt(rd, hd, c.reynolds, c.prandtl)) * c.conductivity / d
        print(f"{jet_args}: h_avg({rd} D) profile {h_avg_profile:.3f}, Martin {h_avg_martin:.3f} W/(m^2 K)")
        assert h_avg_profile == pytest.approx(h_avg_martin, rel=0.01)
        # The module's own quadrature agrees with scipy's.
        assert c.average_heat_transfer(r_max) == pytest.approx(h_avg_profile, rel=1e-6)


def test_stagnation_value_at_env_emitter_is_in_the_expected_band(env_jet):
    """h0 of a 3 mm nozzle (the issue's estimate: ~70 W/(m^2 K) at Re 200-700) lies in 60-85 W/(m^2 K), and the env's
    1.5 mm nozzle has sqrt(2) times that (laminar stagnation: h0 ~ sqrt(u / (D nu))), within 2 %."""
    c = env_jet
    print(f"env emitter: Re_D {c.reynolds:.0f} (film {c.t_film:.1f} C), Pr {c.prandtl:.3f}, h0 {c.h0:.1f} "
          f"W/(m^2 K) (Sibulkin {c.h_stagnation:.1f}), h_avg(2.5 D) {c.average_heat_transfer(2.5 * c.diameter):.1f}, "
          f"h_avg(5 D) {c.average_heat_transfer(5 * c.diameter):.1f}, blend p {c.blend_exponent:.3f}")
    wide = jet.jet_constants(U, 2 * R, H, T_OUT, T_AMB, r_max=R_BLOCK, t_surface=T_S)
    assert 200.0 <= wide.reynolds <= 700.0
    assert 60.0 <= wide.h0 <= 85.0, wide.h0
    assert c.h0 == c.h_stagnation  # laminar: the axis value is Sibulkin's, not raised
    assert c.h0 / wide.h0 == pytest.approx(math.sqrt(2.0), rel=0.02)


@pytest.fixture(scope="module")
def homann():
    """Homann's stagnation flow: (eta, f) with f'(eta) the radial velocity over a r (similarity variables)."""
    # f''' + 2 f f'' - f'^2 + 1 = 0, f(0) = f'(0) = 0, f'(inf) = 1.
    eta = np.linspace(0.0, 12.0, 3001)
    y0 = np.vstack([eta - 1 + np.exp(-eta), 1 - np.exp(-eta), np.exp(-eta)])
    sol = solve_bvp(lambda x, y: np.vstack([y[1], y[2], -2 * y[0] * y[2] + y[1] ** 2 - 1]),
                    lambda a, b: np.array([a[0], a[1], b[1] - 1]), eta, y0, tol=1e-9, max_nodes=100000)
    assert sol.success
    assert sol.sol(0.0)[2] == pytest.approx(1.3119, abs=2e-4)  # Homann's wall shear f''(0)
    return eta, sol.sol(eta)[0]


def _theta_wall(homann, pr: float) -> float:
    """theta'(0) of theta'' + 2 Pr f theta' = 0, theta(0) = 0, theta(inf) = 1: h = k sqrt(a / nu) theta'(0)."""
    eta, f = homann
    return 1.0 / np.trapezoid(np.exp(-2 * pr * cumulative_trapezoid(f, eta, initial=0.0)), eta)


def test_sibulkin_coefficient_matches_the_homann_similarity_solution(homann):
    """0.763 Pr^0.4 is within 1 % of theta'(0) of the axisymmetric stagnation (Homann) layer at Pr 0.7 and 1."""
    for pr in (0.7, 1.0):
        theta_wall = _theta_wall(homann, pr)
        print(f"Pr {pr}: theta'(0) {theta_wall:.4f}, Sibulkin {jet.SIBULKIN_COEFFICIENT * pr**0.4:.4f}")
        assert jet.SIBULKIN_COEFFICIENT * pr**0.4 == pytest.approx(theta_wall, rel=0.01)


def test_beta_is_the_one_behind_the_uniform_jet_stagnation_correlation(homann):
    """BETA_UNIFORM is the mean over Pr 3-10 of (0.745 Pr^(1/3) / theta'(0))^2 (Liu, Lienhard & Lombara 1991)."""
    betas = [(0.745 * pr ** (1 / 3) / _theta_wall(homann, pr)) ** 2 for pr in (3.0, 5.0, 7.0, 10.0)]
    print("beta implied at Pr 3, 5, 7, 10:", np.round(betas, 3))
    assert jet.BETA_UNIFORM == pytest.approx(float(np.mean(betas)), abs=0.005)
    assert 0.8 < min(betas) and max(betas) < 0.9


@pytest.mark.parametrize("jet_args", JETS)
def test_profile_is_positive_finite_and_non_increasing(jet_args):
    """h(r) is finite, positive, continuous at r_m and non-increasing from the axis to 50 D."""
    c = jet.jet_constants(*jet_args, r_max=R_BLOCK)
    r = np.concatenate([np.linspace(0.0, 3 * c.r_match, 4001), np.geomspace(3 * c.r_match, 50 * c.diameter, 2000)])
    h = c.heat_transfer(np.sort(r))
    assert np.all(np.isfinite(h)) and np.all(h > 0.0)
    assert np.all(np.diff(h) <= 1e-12 * h[:-1]), "h(r) increases somewhere"
    assert c.heat_transfer(0.0) == pytest.approx(c.h0)
    assert c.heat_transfer(c.r_match * (1 - 1e-9)) == pytest.approx(c.heat_transfer(c.r_match), rel=1e-6)
    assert c.blend_exponent >= jet.MIN_BLEND_EXPONENT


def test_effectiveness_is_one_near_the_nozzle_and_falls_with_height_and_radius():
    """eta = 1 near the axis at H/D = 2, falls with H/D beyond the jet's core and with r, and stays in [0, 1]."""
    eta_axis = [float(jet.effectiveness(0.0, hd, 500.0)) for hd in (0.5, 1.0, 2.0, 4.0, 6.0, 8.0, 12.0, 20.0)]
    assert eta_axis[:4] == [1.0, 1.0, 1.0, 1.0]  # inside the 5 D thermal core
    assert np.all(np.diff(eta_axis) <= 0.0) and eta_axis[-2] < 0.5  # H/D = 12: 5/12
    assert float(jet.effectiveness(0.2, 2.0, 500.0)) == pytest.approx(1.0, abs=1e-3)
    # A hot jet is lighter than the room: its core is shorter (D_e = D sqrt(rho_out / rho_amb)).
    assert float(jet.effectiveness(0.0, 4.0, 500.0, density_ratio=0.47)) < 1.0
    r_over_d = np.linspace(0.0, 20.0, 401)
    for hd in (2.0, 12.0):
        for re in (500.0, 2.0e4):
            eta = jet.effectiveness(r_over_d, hd, re)
            assert np.all((eta >= 0.0) & (eta <= 1.0)) and np.all(np.diff(eta) < 0.0)
    print("eta(r/D = 0, 1, 2.5, 5) at H/D = 2, Re 500:", jet.effectiveness(np.array([0.0, 1.0, 2.5, 5.0]), 2.0, 500.0))


def test_depleted_heat_stays_within_the_enthalpy_flux(env_jet):
    """Depleted, the jet's heat into a surface at T_s >= T_amb stays below m_dot c_p (T_out - T_amb) over any disc;
    the undepleted correlations overshoot over the block. D(0) = 1 and D falls monotonically."""
    q_jet = jet.enthalpy_flux(U, R, T_OUT, T_AMB)
    q_block = jet.jet_heat_rate(U, R, H, T_OUT, T_AMB, R_BLOCK, T_S)
    q_free = jet.jet_heat_rate(U, R, H, T_OUT, T_AMB, R_BLOCK, T_S, depleted=False)
    print(f"env emitter at full power: enthalpy flux {q_jet:.3f} W, heat over r <= {R_BLOCK * 1e3:.0f} mm: "
          f"{q_block:.3f} W depleted, {q_free:.3f} W undepleted")
    assert q_free > q_jet > q_block  # the correlations alone overshoot over the block
    for args in JETS:
        u, radius, height, t_out, t_amb = args
        q_max = jet.enthalpy_flux(u, radius, t_out, t_amb)
        for r_max in (0.005, 0.02, 0.05, 0.2):
            for t_s in (t_amb, t_amb + 2.0):
                q = jet.jet_heat_rate(u, radius, height, t_out, t_amb, r_max, t_s)
                assert q <= q_max * (1 + 1e-9) + 1e-12, (args, r_max, t_s, q, q_max)
        c = jet.jet_constants(u, radius, height, t_out, t_amb, 0.2)
        d = c.depletion(np.linspace(0.0, 0.2, 41))
        assert d[0] == 1.0 and np.all(np.diff(d) < 0.0) and d[-1] > 0.0


def test_depletion_is_the_wall_jets_energy_balance(env_jet):
    """The heat the depleted jet gives a disc at T_amb, integral of h eta D 2 pi r dr, equals the closed form
    m_dot c_p (1 - D(r_max)) that follows from dE/dr = -2 pi r h eta (E / E_0) (T_out - T_amb)."""
    c = env_jet
    for r_max in (0.003, 0.01, R_BLOCK):
        num, _ = quad(lambda r: c.heat_transfer(r) * c.effectiveness(r, depleted=True) * 2 * math.pi * r, 0.0,
                      r_max, points=[c.r_match] if c.r_match < r_max else None, limit=200, epsrel=1e-10)
        closed = jet.jet_excess_heat(c, r_max)
        assert num == pytest.approx(closed, rel=1e-6)
        assert closed == pytest.approx(c.enthalpy_rate_per_kelvin * (1.0 - c.depletion(r_max)), rel=1e-12)


def test_module_quadrature_of_h_eta_matches_scipy(env_jet):
    """JetConstants.conductance(with eta) agrees with scipy's quad to 1e-6 over the block and beyond."""
    c = env_jet
    for r_max in (0.01, 0.02, 0.1):
        ref, _ = quad(lambda r: c.heat_transfer(r) * c.effectiveness(r) * 2 * math.pi * r, 0.0, r_max,
                      points=[c.r_match] if c.r_match < r_max else None, limit=200, epsrel=1e-11)
        assert c.conductance(r_max, with_eta=True) == pytest.approx(ref, rel=1e-6)


def test_reference_kernel_form_matches_the_vectorised_model(env_jet):
    """reference_heat_flux (the Warp closed form) equals the numpy h (T_aw - T) with the depletion, and is 0 beyond
    r_max."""
    c = env_jet
    params = c.kernel_parameters()
    for r in np.concatenate([np.linspace(0.0, R_BLOCK, 97), [c.r_match, R_BLOCK * 1.01]]):
        for t, t_out in ((0.0, T_OUT), (-2.0, 150.0), (0.0, T_AMB)):
            q = jet.reference_heat_flux(float(r), t, t_out, c.t_amb, depletion=c.depletion(float(r)), **params)
            expect = 0.0 if r > R_BLOCK else c.heat_flux(r, t, t_out)
            assert q == pytest.approx(expect, rel=1e-12, abs=1e-12)


def test_warp_jet_heat_flux_matches_the_host_model(device):
    """sim/emitters.py jet_heat_flux (the kernel's h, eta and interpolated D) against JetConstants.heat_flux in
    float64: within 2e-3 of the axis flux everywhere out to r_max, 0 beyond."""
    import warp as wp

    import sim
    from sim import emitters

    cfg = sim.SimConfig.preset("surface_flux", ambient_temperature=T_AMB, emitter=sim.EmitterConfig(
        nozzle_radius=R, standoff=H, max_temperature_rise=T_OUT - T_AMB))
    c = jet.surface_jet_constants(cfg.emitter, T_AMB)
    ja, jb, jc, table = emitters.jet_kernel_constants(cfg, device)

    @wp.kernel
    def flux(r: wp.array[float], t: float, t_out: float, t_amb: float, ja: wp.vec4, jb: wp.vec4, jc: wp.vec3,
             table: wp.array[float], out: wp.array[float]):
        i = wp.tid()
        out[i] = emitters.jet_heat_flux(r[i], t, t_out, t_amb, ja, jb, jc, table)

    r = np.concatenate([np.linspace(0.0, c.r_max, 301), [c.r_max * 1.01]])
    out = wp.zeros(len(r), dtype=float, device=device)
    for t, t_out in ((0.0, T_OUT), (-2.0, 150.0)):
        wp.launch(flux, len(r), inputs=[wp.array(r, dtype=float, device=device), t, t_out, T_AMB, ja, jb, jc,
                                        table, out], device=device)
        expect = np.where(r > c.r_max, 0.0, c.heat_flux(np.minimum(r, c.r_max), t, t_out))
        scale = abs(float(c.heat_flux(0.0, t, t_out)))
        assert np.abs(out.numpy() - expect).max() <= 2e-3 * scale


def test_surface_flux_level_delivers_the_correlations_heat(device):
    """A flat block of melting ice under a still emitter at the surface-flux level takes the heat the correlations
    give the disc r <= r_max, m_dot c_p (1 - D(r_max)) (T_out - T_amb), within 3 % at 2.5 mm spacing (the
    particles' areas sample the profile on the lattice; the room is at 0 C, so only the jet's excess heats)."""
    import sim

    rise = 300.0
    emitter = sim.EmitterConfig(nozzle_radius=R, standoff=H, max_temperature_rise=rise, reach=0.03)
    cfg = sim.SimConfig.preset("surface_flux", spacing=0.0025, ambient_temperature=0.0, ambient_heat_transfer=0.0,
                               wall_heat_transfer=0.0, thermal_factor=1.0, ice_thermal_factor=1.0, emitter=emitter)
    c = jet.surface_jet_constants(emitter, 0.0)
    side = 2.0 * c.r_max + 0.01
    b = sim.SceneBuilder(cfg, ((0.0, 0.0, 0.0), (side, side, 0.03)))
    b.add_box("ice", (0.0, 0.0, 0.0), (side, side, 0.005), temperature=0.0)
    b.add_emitter((side / 2, side / 2, 0.005 + H), power=1.0)
    s = b.build(device)
    s.step(0.05)
    got = s.energy_ledger()["heat_emitter"] / s.time
    expect = jet.jet_excess_heat(c) * rise
    print(f"surface-flux level under a still emitter: {got:.4f} W into the ice, correlations {expect:.4f} W")
    assert got == pytest.approx(expect, rel=0.03)


def test_air_properties_match_incropera_table():
    """Physical air: nu, k, c_p and Pr within 2 % of Incropera's Table A.4 at 300 K and 400 K."""
    table = {300.0: (15.89e-6, 0.0263, 1007.0, 0.707), 400.0: (26.41e-6, 0.0338, 1014.0, 0.690)}
    for tk, (nu, k, cp, pr) in table.items():
        t = tk - jet.KELVIN
        assert jet.air_kinematic_viscosity(t) == pytest.approx(nu, rel=0.02)
        assert jet.air_conductivity(t) == pytest.approx(k, rel=0.02)
        assert jet.air_heat_capacity(t) == pytest.approx(cp, rel=1e-6)
        assert jet.air_prandtl(t) == pytest.approx(pr, rel=0.02)


def test_heat_transfer_depends_weakly_on_emitter_power():
    """From power 0 to full power (film -1 to 149 C) h0 and Martin's h_avg(2.5 D) change by < 5 %."""
    cold = jet.jet_constants(U, R, H, T_AMB, T_AMB, r_max=R_BLOCK)
    hot = jet.jet_constants(U, R, H, T_OUT, T_AMB, r_max=R_BLOCK)
    print(f"h0 {cold.h0:.2f} -> {hot.h0:.2f}, h_avg(2.5 D) {cold.h_avg_match:.2f} -> {hot.h_avg_match:.2f} W/(m^2 K)")
    assert hot.h0 == pytest.approx(cold.h0, rel=0.05)
    assert hot.h_avg_match == pytest.approx(cold.h_avg_match, rel=0.05)


BAD_INPUTS = [
    (dict(u=0.0), "u (outlet speed)"),
    (dict(u=-1.5), "u (outlet speed)"),
    (dict(radius=0.0), "radius (nozzle radius)"),
    (dict(radius=-0.003), "radius (nozzle radius)"),
    (dict(height=0.0), "height (nozzle height above the surface)"),
    (dict(height=-0.012), "height (nozzle height above the surface)"),
    (dict(r_max=0.0), "r_max (radius of the heated surface)"),
    (dict(t_out=-300.0), "t_out"),
    (dict(t_amb=-273.16), "t_amb"),
    (dict(t_surface=-1000.0), "t_surface"),
    (dict(u=float("nan")), "u (outlet speed)"),
]


@pytest.mark.parametrize("bad,name", BAD_INPUTS)
def test_bad_input_raises_value_error_naming_parameter_and_range(bad, name):
    """Non-positive speed, radius, height, r_max or temperatures below absolute zero: ValueError with the range."""
    args = dict(u=U, radius=R, height=H, t_out=T_OUT, t_amb=T_AMB, r_max=R_BLOCK, t_surface=T_S)
    args.update(bad)
    with pytest.raises(ValueError) as err:
        jet.jet_constants(**args)
    msg = str(err.value)
    assert msg.startswith(name) and ("valid range" in msg or "[-123.15, 726.85] C" in msg), msg


def test_bad_input_raises_in_the_single_equation_functions():
    """The one-equation functions check their own inputs: speed, diameter, radius, temperature, radius arrays."""
    with pytest.raises(ValueError, match=r"u \(outlet speed\) must be .*> 0 m/s"):
        jet.reynolds_number(0.0, 0.006, 20.0)
    with pytest.raises(ValueError, match=r"d \(nozzle diameter\)"):
        jet.reynolds_number(1.5, -0.006, 20.0)
    with pytest.raises(ValueError, match=r"t must be a temperature in \[-123.15, 726.85\] C"):
        jet.air_kinematic_viscosity(-300.0)
    with pytest.raises(ValueError, match=r"radius \(nozzle radius\)"):
        jet.enthalpy_flux(1.5, 0.0, 300.0, 20.0)
    with pytest.raises(ValueError, match=r"t_amb must be a temperature"):
        jet.enthalpy_flux(1.5, 0.003, 300.0, -280.0)
    with pytest.raises(ValueError, match=r"r must be finite distances >= 0 m"):
        jet.local_heat_transfer(-0.001, U, R, H, T_OUT, T_AMB)
    with pytest.raises(ValueError, match=r"h_over_d"):
        jet.effectiveness(0.0, 0.0, 500.0)


# ------------------------------------------------------------------------------------------------------
# The SPH levels: the jet's wall heat from the correlations, the rest through the air (SimConfig.jet_wall_heat)
# ------------------------------------------------------------------------------------------------------


def test_jet_wall_heat_is_correlated_at_the_ladders_sph_levels_and_the_air_s_in_the_papers_scenes():
    import sim
    from sim.scenes.common import scene_config
    from sim.stability import surface_flux_rate

    for name in ("sph_air", "sph_air_convection", "paper", "reference"):
        cfg = sim.SimConfig.preset(name)
        assert cfg.jet_wall_heat == "correlation"
        # the explicit surface flux bounds the step there too, with the jet's h alone (the room is the air's)
        assert surface_flux_rate(cfg, sim.DEFAULT_MATERIALS, [sim.Material.ICE]) > 0.0
        assert surface_flux_rate(cfg.replace(ambient_heat_transfer=1e4), sim.DEFAULT_MATERIALS,
                                 [sim.Material.ICE]) == surface_flux_rate(cfg, sim.DEFAULT_MATERIALS,
                                                                          [sim.Material.ICE])
        assert surface_flux_rate(cfg.replace(jet_wall_heat="sph"), sim.DEFAULT_MATERIALS, [sim.Material.ICE]) == 0.0
    assert scene_config("paper", 0.005, {}).jet_wall_heat == "sph"
    with pytest.raises(ValueError, match="jet_wall_heat"):
        sim.SimConfig(jet_wall_heat="wall")


def test_sph_levels_deliver_the_correlations_heat(device):
    """Under the env's still full-power emitter a 3 x 3 x 1 cm block at 5 mm takes up the heat the correlations give
    its face (1.733 W) within 25 % at the SPH levels, the emitter's heat is the nozzle's enthalpy flux m_dot c_p
    (T_out - T_amb) within 5 % (shared between the ice and the cone's air, not added), and the ledger is closed.
    With the SPH air alone carrying the jet (jet_wall_heat = "sph") the ice takes 0.17 of it at 5 mm
    (benchmarks/results/jet_heat.md). Natural convection changes the delivered heat by < 10 % (the jet's Richardson
    number is ~0.03)."""
    from benchmarks import jet_heat

    block = jet_heat.BLOCK
    cfg = jet_heat.task("surface_flux", block, {})
    expect = jet_heat.correlation_heat(cfg, block)
    scfg = cfg.sim_config()
    e = scfg.emitter
    nozzle = jet.enthalpy_rate(e.outlet_speed, e.nozzle_radius, scfg.ambient_temperature + e.max_temperature_rise,
                               scfg.ambient_temperature) * e.max_temperature_rise
    got = {}
    for preset in ("sph_air", "sph_air_convection"):
        r = jet_heat.run(preset, 0.005, 1.0, device, block, {})
        got[preset] = r["ice_heat_w"]
        print(f"\n{preset} at 5 mm: {r['ice_heat_w']:.3f} W into the ice, correlations {expect:.3f} W "
              f"({r['ice_heat_w'] / expect:.2f}); emitter {r['emitter_w']:.3f} W of the nozzle's {nozzle:.3f} W; "
              f"ledger error {r['balance_j']:.2e} J of {r['emitter_j']:.3f} J")
        assert r["ice_heat_w"] == pytest.approx(expect, rel=0.25), preset
        assert r["emitter_w"] == pytest.approx(nozzle, rel=0.05), preset
        assert abs(r["balance_j"]) < 1e-4 * r["emitter_j"], preset
    assert got["sph_air_convection"] == pytest.approx(got["sph_air"], rel=0.1)


def test_surface_flux_level_converges_while_the_ice_melts(device):
    """The env's still emitter over the 3 x 3 x 1 cm block of benchmarks/jet_heat.py for 1 s, the top layer
    draining as it melts: the heat the ice takes is the correlations' within 5 % at 5, 2.5 and 1.25 mm (measured
    0.97 / 0.98 / 0.98). A draining particle covers what lies behind it until it has drained; without that the
    layer below took a share of the flux too, 1.18 / 1.32 at 2.5 / 1.25 mm."""
    from benchmarks import jet_heat

    block = jet_heat.BLOCK
    expect = jet_heat.correlation_heat(jet_heat.task("surface_flux", block, {}), block)
    for dx in (0.005, 0.0025, 0.00125):
        r = jet_heat.run("surface_flux", dx, 1.0, device, block, {})
        print(f"surface flux at {dx * 1e3:g} mm: {r['ice_heat_w']:.3f} W, correlations {expect:.3f} W, "
              f"melted {r['melted_g']:.3f} g")
        assert r["melted_g"] > 0.1  # the top layer drains during the run
        assert r["ice_heat_w"] == pytest.approx(expect, rel=0.05), dx
