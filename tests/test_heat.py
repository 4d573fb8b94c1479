"""Heat transfer (Eq 1) and the enthalpy phase model (Sec 5) against analytic solutions, on the CPU.

Every scene here has fluid_dynamics=False (nothing moves, no tank-wall particles), wall_heat_transfer=0
and no emitters, so heat only moves by conduction between particles and every result has a closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

import sim
from sim import phase
from sim.materials import DEFAULT_MATERIALS, Material

DX = 0.005  #: particle spacing [m] of every scene here
ICE = DEFAULT_MATERIALS[Material.ICE]
WATER = DEFAULT_MATERIALS[Material.WATER]
SOLID = DEFAULT_MATERIALS[Material.SOLID]

_erf = np.vectorize(math.erf)


def _heat_only_config(**overrides) -> sim.SimConfig:
    """A closed, heat-only scene: nothing moves, no wall cooling, no surface flux (sph air model, no air)."""
    base = {"spacing": DX, "fluid_dynamics": False, "convection": False, "air_model": "sph", "wall_heat_transfer": 0.0}
    base.update(overrides)
    return sim.SimConfig(**base)


# ------------------------------------------------------------------------------------------------------
# 1. Conduction between two media against the erf solution of two semi-infinite bodies in contact.
# ------------------------------------------------------------------------------------------------------
# Ice (z < Z0) below a slab of SOLID (soda-lime glass, z > Z0), both below 0 C so nothing melts.
N_SIDE = 16  #: cross-section in spacings: 16 dx = 8 support radii (support_factor 2)
N_ICE = 28  #: ice layers
N_SOLID = 18  #: solid layers
T_ICE, T_SOLID = -20.0, 10.0  #: initial temperatures [C]; the contact temperature stays below 0 C
Z0 = N_ICE * DX  #: interface: midway between the last ice layer and the first solid layer [m]


def _contact_scene(device: str, thermal_factor: float) -> dict:
    """Run the ice/solid contact problem to sqrt(alpha_min t_phys) = 2 h; return what the tests compare."""
    cfg = _heat_only_config(thermal_factor=thermal_factor)
    h = cfg.support_radius
    side = N_SIDE * DX
    top = (N_ICE + N_SOLID) * DX
    b = sim.SceneBuilder(cfg, tank=((0.0, 0.0, 0.0), (side, side, top)))
    b.add_box("ice", (0.0, 0.0, 0.0), (side, side, Z0), temperature=T_ICE)
    b.add_box("solid", (0.0, 0.0, Z0), (side, side, top), temperature=T_SOLID)
    s = b.build(device)
    # Physical time at which the slower medium has diffused 2 support radii; the simulation runs it F times faster.
    t_phys = (2.0 * h) ** 2 / min(ICE.diffusivity, SOLID.diffusivity)
    s.step(t_phys / thermal_factor)
    temp, media = s.temperatures(), s.media()
    # Heat the solid gave up [J, simulated], from its temperature drop and its (F-scaled) heat capacity.
    solid_c = SOLID.volumetric_heat_capacity * DX**3 / thermal_factor
    given = float((solid_c * (T_SOLID - temp[media == int(Material.SOLID)].astype(np.float64))).sum())
    return {"h": h, "side": side, "t_phys": t_phys, "x": s.positions(), "T": temp, "media": media,
            "n_substeps": s.n_substeps, "sim_time": s.time, "ledger": s.energy_ledger(), "solid_heat_given": given}


@pytest.fixture(scope="module")
def contact_runs(device) -> dict[float, dict]:
    """The contact problem with thermal factor F = 1 and F = 10 (the latter at t/F)."""
    return {f: _contact_scene(device, f) for f in (1.0, 10.0)}


def _erf_solution(z: np.ndarray, t_phys: float, thermal_factor: float) -> tuple[np.ndarray, float]:
    """T(z, t) of two semi-infinite bodies in contact at Z0, and the contact temperature Tc.

    Effusivity e = sqrt(k rho c / F) (the simulated rho c is divided by F; F cancels in Tc), diffusivity
    alpha = F k / (rho c) at simulated time t_phys / F, i.e. the physical alpha at t_phys.
    """
    e1 = math.sqrt(ICE.conductivity * ICE.volumetric_heat_capacity / thermal_factor)
    e2 = math.sqrt(SOLID.conductivity * SOLID.volumetric_heat_capacity / thermal_factor)
    tc = (e1 * T_ICE + e2 * T_SOLID) / (e1 + e2)
    a1 = ICE.diffusivity * thermal_factor
    a2 = SOLID.diffusivity * thermal_factor
    t = t_phys / thermal_factor
    below = tc + (T_ICE - tc) * _erf(np.abs(z - Z0) / (2.0 * np.sqrt(a1 * t)))
    above = tc + (T_SOLID - tc) * _erf(np.abs(z - Z0) / (2.0 * np.sqrt(a2 * t)))
    return np.where(z < Z0, below, above), tc


def _central_columns(run: dict) -> np.ndarray:
    """Mask of the particles of the 2 x 2 central columns, farthest from the free side faces."""
    c = 0.5 * run["side"]
    x = run["x"]
    return (np.abs(x[:, 0] - c) < DX) & (np.abs(x[:, 1] - c) < DX)


def test_contact_scene_is_a_valid_semi_infinite_test(contact_runs):
    """The contact scene meets the premises of the analytic comparison (size, time, no phase change)."""
    for f, run in contact_runs.items():
        h = run["h"]
        assert run["side"] >= 8.0 * h - 1e-12
        t = run["t_phys"]
        assert math.sqrt(min(ICE.diffusivity, SOLID.diffusivity) * t) >= 2.0 * h * (1.0 - 1e-9)
        # Semi-infinite over the test time: the adiabatic far end at distance L perturbs the solution by at most
        # |T_i - Tc| erfc(L / (2 sqrt(alpha t))) (its mirror image), which must stay below 0.1% of |T1 - T2|.
        _, tc = _erf_solution(np.zeros(1), t, f)
        for length, alpha, t_i in ((N_ICE * DX, ICE.diffusivity, T_ICE), (N_SOLID * DX, SOLID.diffusivity, T_SOLID)):
            assert abs(t_i - tc) * math.erfc(length / (2.0 * math.sqrt(alpha * t))) < 1e-3 * abs(T_ICE - T_SOLID)
        assert abs(run["sim_time"] - t / f) < 1e-9 * t
        assert (run["media"] == int(Material.ICE)).sum() == N_SIDE**2 * N_ICE  # no ice melted
        assert _central_columns(run).sum() == 4 * (N_ICE + N_SOLID)


@pytest.mark.parametrize("thermal_factor", [1.0, 10.0])
def test_contact_matches_erf_solution(contact_runs, thermal_factor):
    """Ice against glass: central-column T(z, t) and the contact temperature match the erf solution within 1%."""
    run = contact_runs[thermal_factor]
    col = _central_columns(run)
    z, temp = run["x"][col, 2], run["T"][col]
    exact, tc = _erf_solution(z, run["t_phys"], thermal_factor)
    scale = abs(T_ICE - T_SOLID)
    # The profile must have moved well away from the initial step, or the comparison would prove nothing.
    near = np.abs(z - Z0) < DX
    assert np.all(np.abs(temp[near] - np.where(z[near] < Z0, T_ICE, T_SOLID)) > 0.2 * scale)
    err = np.abs(temp - exact) / scale
    # Contact temperature: extrapolate each side's two layers nearest the interface linearly to Z0, in each
    # column. The same extrapolation of the exact profile shows the method's own bias is far below 1%.
    tc_err = []
    for side in (-1.0, 1.0):
        for values in (temp, exact):
            a = values[np.abs(z - (Z0 + side * 0.5 * DX)) < 0.1 * DX]
            b = values[np.abs(z - (Z0 + side * 1.5 * DX)) < 0.1 * DX]
            tc_err.append(np.abs(a + 0.5 * (a - b) - tc).max() / scale)
    assert max(tc_err[1], tc_err[3]) < 1e-3, f"extrapolation bias {tc_err[1]:.2e}, {tc_err[3]:.2e}"
    assert err.max() < 0.01, f"max |T - T_erf| = {err.max():.4f} |T1 - T2| at z = {z[err.argmax()] - Z0:+.4f} m"
    assert max(tc_err[0], tc_err[2]) < 0.01, f"contact temperature error {tc_err[0]:.4f}, {tc_err[2]:.4f} |T1 - T2|"


@pytest.mark.parametrize("thermal_factor", [1.0, 10.0])
def test_contact_conserves_heat(contact_runs, thermal_factor):
    """The gradient form conserves heat across the ice/glass jump: what the glass loses the ice gains (0.01%)."""
    run = contact_runs[thermal_factor]
    led, given = run["ledger"], run["solid_heat_given"]
    # Analytic heat through the interface per unit area: e2 (T2 - Tc) 2 sqrt(t / pi). The sim is a little low
    # (measured 2.6%; 0.7% with periodic sides): particles near the free side faces lack neighbours and conduct less.
    _, tc = _erf_solution(np.zeros(1), run["t_phys"], thermal_factor)
    e2 = math.sqrt(SOLID.conductivity * SOLID.volumetric_heat_capacity / thermal_factor)
    expected = e2 * (T_SOLID - tc) * 2.0 * math.sqrt(run["t_phys"] / thermal_factor / math.pi) * run["side"] ** 2
    assert given == pytest.approx(expected, rel=0.05)
    assert abs(led["balance_error"]) < 1e-4 * given
    assert abs(led["total_enthalpy"] - led["initial_enthalpy"]) < 1e-4 * given


def test_thermal_factor_scales_time(contact_runs):
    """With thermal factor F = 10 the temperatures at time t/F equal those of F = 1 at time t."""
    r1, r10 = contact_runs[1.0], contact_runs[10.0]
    assert r10["sim_time"] == pytest.approx(r1["sim_time"] / 10.0, rel=1e-12)
    assert r10["n_substeps"] == r1["n_substeps"]
    np.testing.assert_array_equal(r10["x"], r1["x"])
    diff = np.abs(r10["T"] - r1["T"]).max() / abs(T_ICE - T_SOLID)
    moved = np.abs(r1["T"] - np.where(r1["media"] == int(Material.ICE), T_ICE, T_SOLID)).max()
    assert moved > 0.2 * abs(T_ICE - T_SOLID)  # something happened
    assert diff < 1e-4, f"F=10 at t/10 differs from F=1 at t by {diff:.2e} |T1 - T2|"


# ------------------------------------------------------------------------------------------------------
# 2. Calorimetry: ice in warm water in a closed adiabatic box.
# ------------------------------------------------------------------------------------------------------
CALORIMETRY_F = 100.0
T_WARM, T_COLD = 40.0, -10.0


def _energy_balance(m_ice: float, m_water: float) -> dict:
    """Equilibrium of ice (T_COLD) in water (T_WARM), physical units: final T [C], melted mass [kg], heat [J]."""
    c_i, c_w, lat = ICE.heat_capacity, WATER.heat_capacity, ICE.latent_heat
    available = m_water * c_w * T_WARM + m_ice * c_i * T_COLD  # heat the water can give before all is at 0 C
    if available >= m_ice * lat:
        t_final = (available - m_ice * lat) / ((m_ice + m_water) * c_w)
        melted = m_ice
    else:
        t_final = 0.0
        melted = available / lat
    exchanged = m_water * c_w * (T_WARM - t_final)  # heat given up by the warm water
    initial = m_ice * c_i * T_COLD + m_water * (lat + c_w * T_WARM)  # enthalpy, origin: ice at 0 C
    return {"t_final": t_final, "melted": melted, "exchanged": exchanged, "initial": initial, "full": melted == m_ice}


@pytest.mark.parametrize("n_water, n_ice, outcome", [(10, 4, "melts fully"), (8, 6, "melts partly")])
def test_calorimetry_matches_energy_balance(device, n_water, n_ice, outcome):
    """Ice at -10 C in water at 40 C reaches the analytic final T and melted mass; energy closes to 0.1%."""
    F = CALORIMETRY_F
    cfg = _heat_only_config(thermal_factor=F, melt_water="particles")
    side = n_water * DX
    lo = (n_water - n_ice) // 2 * DX
    hi = lo + n_ice * DX
    b = sim.SceneBuilder(cfg, tank=((0.0, 0.0, 0.0), (side, side, side)))
    b.add_box("ice", (lo, lo, lo), (hi, hi, hi), temperature=T_COLD)
    b.add_box("water", (0.0, 0.0, 0.0), (side, side, side), temperature=T_WARM)
    s = b.build(device)
    media = s.media()
    m_ice = (media == int(Material.ICE)).sum() * ICE.rest_density * DX**3
    m_water = (media == int(Material.WATER)).sum() * WATER.rest_density * DX**3
    assert (media == int(Material.ICE)).sum() == n_ice**3
    assert s.model.particle_mass.numpy().astype(np.float64).sum() == pytest.approx(m_ice + m_water, rel=1e-6)
    expect = _energy_balance(m_ice, m_water)
    assert expect["full"] == (outcome == "melts fully")
    led0 = s.energy_ledger()
    assert led0["total_enthalpy"] * F == pytest.approx(expect["initial"], rel=1e-5)

    # Slowest mode of the box decays as exp(-pi^2 alpha t / side^2); this is ~6 e-folds for water (F-scaled).
    s.step(0.6 * side**2 / (WATER.diffusivity * F))

    led = s.energy_ledger()
    temp, frac, media = s.temperatures(), s.liquid_fraction(), s.media()
    exchanged_sim = expect["exchanged"] / F  # simulated joules
    assert led["heat_wall"] == 0.0 and led["heat_emitter"] == 0.0 and led["heat_ambient"] == 0.0
    assert led["heat_fixed"] == 0.0
    assert abs(led["balance_error"]) < 1e-3 * exchanged_sim, f"balance error {led['balance_error']:.3e} J"
    assert abs(led["total_enthalpy"] - led["initial_enthalpy"]) < 1e-3 * exchanged_sim
    t_tol = 1e-3 * (T_WARM - T_COLD)  # 0.05 K
    assert np.abs(temp - expect["t_final"]).max() < t_tol, (
        f"T in [{temp.min():.4f}, {temp.max():.4f}] C, expected {expect['t_final']:.4f} C")
    assert led["melted_mass"] == pytest.approx(expect["melted"], rel=2e-3)
    if expect["full"]:
        assert expect["t_final"] > 10.0
        assert np.all(media == int(Material.WATER)) and np.all(frac == 1.0)
    else:
        assert 0.3 * m_ice < expect["melted"] < 0.8 * m_ice
        assert (media == int(Material.ICE)).any()
        # Liquid mass: the original water plus the melted part, counted per particle as m * f.
        mass = s.model.particle_mass.numpy().astype(np.float64)
        assert (mass * frac).sum() == pytest.approx(m_water + expect["melted"], rel=1e-3)


# ------------------------------------------------------------------------------------------------------
# 3. The enthalpy phase model (sim/phase.py).
# ------------------------------------------------------------------------------------------------------
class _PhaseParticle:
    """One particle of ice/water driven through a scripted enthalpy path by phase.update_phase alone."""

    def __init__(self, device: str, medium: Material, drain: bool = False, thermal_factor: float = 1.0):
        self.device = device
        # Constants rounded to float32 as the kernel sees them, so band-edge comparisons are exact.
        def as32(v):
            return float(np.float32(v))
        self.mass = as32(ICE.rest_density * DX**3)
        self.c_lo = as32(self.mass * ICE.heat_capacity / thermal_factor)
        self.c_hi = as32(self.mass * WATER.heat_capacity / thermal_factor)
        self.lat = as32(self.mass * ICE.latent_heat / thermal_factor)
        def f32(v):
            return wp.array(np.array([v], dtype=np.float32), dtype=float, device=device)
        self.arrays = {"c_lo": f32(self.c_lo), "c_hi": f32(self.c_hi), "latent": f32(self.lat), "mass": f32(self.mass),
                       "enthalpy": f32(0.0), "volume": f32(self.mass / ICE.rest_density), "temperature": f32(0.0),
                       "liquid_fraction": f32(0.0), "ice_fraction": f32(1.0), "drained": f32(0.0)}
        self.rest = wp.array(np.array([DEFAULT_MATERIALS[m].rest_density for m in Material], dtype=np.float32),
                             dtype=float, device=device)
        self.medium = wp.array(np.array([int(medium)], dtype=np.int32), dtype=wp.int32, device=device)
        self.active = wp.array(np.array([1], dtype=np.int32), dtype=wp.int32, device=device)
        self.drain = int(drain)

    def set(self, e: float) -> dict:
        """Give the particle enthalpy e [J], run update_phase, return its state."""
        a = self.arrays
        a["enthalpy"].assign(np.array([e], dtype=np.float32))
        wp.launch(phase.update_phase, 1,
                  inputs=[a["c_lo"], a["c_hi"], a["latent"], a["mass"], self.rest, self.drain, 1, a["enthalpy"],
                          a["ice_fraction"], a["drained"]],
                  outputs=[self.medium, self.active, a["volume"], a["temperature"], a["liquid_fraction"]],
                  device=self.device)
        return {"e": float(a["enthalpy"].numpy()[0]), "T": float(a["temperature"].numpy()[0]),
                "f": float(a["liquid_fraction"].numpy()[0]), "medium": int(self.medium.numpy()[0]),
                "active": int(self.active.numpy()[0]), "volume": float(a["volume"].numpy()[0]),
                "r": float(a["ice_fraction"].numpy()[0]), "drained": float(a["drained"].numpy()[0])}

    def enthalpy_from_state(self, st: dict) -> float:
        """Enthalpy [J] rebuilt from the observables (T, f): sensible heat of ice + latent + sensible of water."""
        return self.c_lo * min(st["T"], 0.0) + self.lat * st["f"] + self.c_hi * max(st["T"], 0.0)


def test_phase_latent_band_and_hysteresis(device):
    """Heating ice through 0 C takes the full latent heat at T = 0 before it turns to water; cooling reverses it."""
    p = _PhaseParticle(device, Material.ICE)
    ramp = np.linspace(-5.0 * p.c_lo, p.lat + 5.0 * p.c_hi, 801)
    path = np.concatenate([ramp, ramp[::-1]])
    states = [p.set(float(e)) for e in path]
    n_up = len(ramp)
    switches = 0
    for k, (e, st) in enumerate(zip(path, states, strict=False)):
        heating = k < n_up
        assert st["e"] == pytest.approx(e, rel=1e-6, abs=1e-9 * p.lat)  # update_phase never changes enthalpy
        # Energy: the observables carry the whole enthalpy, latent part included.
        assert p.enthalpy_from_state(st) == pytest.approx(st["e"], rel=1e-5, abs=1e-6 * p.lat)
        if 0.0 <= st["e"] <= p.lat:
            assert st["T"] == 0.0  # the latent band sits at the melting point
            assert st["f"] == pytest.approx(st["e"] / p.lat, abs=1e-6)
        elif st["e"] < 0.0:
            assert st["T"] < 0.0 and st["f"] == 0.0
        else:
            assert st["T"] > 0.0 and st["f"] == 1.0
        # Medium: ICE -> WATER only once the whole latent heat is in; WATER -> ICE only once all of it is out.
        if heating:
            expect = Material.WATER if st["e"] >= p.lat else Material.ICE
        else:
            expect = Material.ICE if st["e"] <= 0.0 else Material.WATER
        assert st["medium"] == int(expect), f"step {k}: e/L = {st['e'] / p.lat:.4f}, medium {st['medium']}"
        expected_rho = WATER.rest_density if st["medium"] == int(Material.WATER) else ICE.rest_density
        assert st["volume"] == pytest.approx(p.mass / expected_rho, rel=1e-6)
        if k:
            switches += st["medium"] != states[k - 1]["medium"]
            df = st["f"] - states[k - 1]["f"]
            assert (df >= 0.0) if heating else (df <= 0.0), f"liquid fraction not monotone at step {k}"
    assert switches == 2  # one melt on the way up, one freeze on the way down
    assert states[n_up - 1]["medium"] == int(Material.WATER) and states[-1]["medium"] == int(Material.ICE)


def test_phase_does_not_chatter(device):
    """Enthalpy jittering across either end of the latent band switches the medium once, never back and forth."""
    p = _PhaseParticle(device, Material.ICE)
    eps = 1e-3 * p.lat
    for centre, start, end in ((p.lat, Material.ICE, Material.WATER), (0.0, Material.WATER, Material.ICE)):
        p.medium.assign(np.array([int(start)], dtype=np.int32))
        first = p.set(centre - eps if start == Material.ICE else centre + eps)
        assert first["medium"] == int(start)
        media = [p.set(centre + (eps if k % 2 == 0 else -eps))["medium"] for k in range(50)]
        flips = sum(a != b for a, b in zip([first["medium"]] + media[:-1], media, strict=False))
        assert flips == 1 and media[-1] == int(end)


def test_phase_drain_keeps_mass_and_energy(device):
    """In drained mode melt water leaves as it forms: the mass and enthalpy that leave are counted, none refreezes."""
    p = _PhaseParticle(device, Material.ICE, drain=True)
    st = p.set(0.25 * p.lat)  # a quarter melts and drains; the rest is ice at 0 C
    assert st["active"] == 1 and st["e"] == 0.0 and st["T"] == 0.0
    assert st["r"] == pytest.approx(0.75, rel=1e-6) and st["f"] == pytest.approx(0.25, rel=1e-6)
    assert st["drained"] == pytest.approx(0.25 * p.lat, rel=1e-6)
    v_full = p.mass / ICE.rest_density
    assert st["volume"] == pytest.approx(0.75 * v_full, rel=1e-5)  # exchanges heat as the ice that is left
    st = p.set(-0.1 * p.c_lo)  # cooling afterwards: the remaining 3/4 cools, the drained part cannot refreeze
    assert st["f"] == pytest.approx(0.25, rel=1e-6) and st["T"] == pytest.approx(-0.1 / 0.75, rel=1e-5)
    st = p.set(2.0 * p.lat)  # more than the remaining latent heat: the rest leaves, with all its enthalpy
    assert st["active"] == 0 and st["r"] == 0.0 and st["f"] == 1.0 and st["e"] == 0.0
    assert st["drained"] == pytest.approx(0.25 * p.lat + 2.0 * p.lat, rel=1e-6)
    q = _PhaseParticle(device, Material.ICE, drain=True)
    st = q.set(0.97 * q.lat)  # below 5% of its mass left, the sliver breaks off (at 0 C, e = 0)
    assert st["active"] == 0 and st["r"] == pytest.approx(0.03, rel=1e-4) and st["f"] == pytest.approx(0.97, rel=1e-5)


PHASE_F = 100.0
T_PLATE = 20.0  #: |temperature| of the held plate [C]

@pytest.mark.parametrize("medium, t_plate", [
    pytest.param("ice", T_PLATE, id="melting"),
    pytest.param("water", -T_PLATE, id="freezing"),
])
def test_phase_change_in_simulation(device, medium, t_plate):
    """A column at 0 C on a held plate: latent heat first at T = 0, monotone liquid fraction, heat conserved."""
    cfg = _heat_only_config(thermal_factor=PHASE_F, melt_water="particles")
    n, height, plate = 3, 6, 2
    b = sim.SceneBuilder(cfg, tank=((0.0, 0.0, 0.0), (n * DX, n * DX, (plate + height) * DX)))
    b.add_box("solid", (0.0, 0.0, 0.0), (n * DX, n * DX, plate * DX), temperature=t_plate, fixed_temperature=True)
    b.add_box(medium, (0.0, 0.0, plate * DX), (n * DX, n * DX, (plate + height) * DX), temperature=0.0)
    s = b.build(device)
    col = s.media() != int(Material.SOLID)
    mass = s.model.particle_mass.numpy().astype(np.float64)[col]
    heating = t_plate > 0.0
    start, end = (Material.ICE, Material.WATER) if heating else (Material.WATER, Material.ICE)

    def enthalpy(temp, frac):
        """Total enthalpy of the column [J, simulated] from its temperatures and liquid fractions."""
        return float((mass / PHASE_F * (ICE.heat_capacity * np.minimum(temp, 0.0) + ICE.latent_heat * frac
                                        + WATER.heat_capacity * np.maximum(temp, 0.0))).sum())

    f_prev, m_prev = s.liquid_fraction()[col], s.media()[col]
    e0 = enthalpy(s.temperatures()[col], f_prev)
    switches = np.zeros(col.sum(), dtype=int)
    for _ in range(400):
        s.step(s.dt)
        temp, frac, media = s.temperatures()[col], s.liquid_fraction()[col], s.media()[col]
        # Maximum principle: no temperature outside [plate, 0] or [0, plate].
        assert np.all(temp >= min(t_plate, 0.0) - 1e-4) and np.all(temp <= max(t_plate, 0.0) + 1e-4)
        # Liquid fraction only moves one way; the medium switches once, at the far end of the latent band.
        assert np.all(frac >= f_prev) if heating else np.all(frac <= f_prev)
        switches += media != m_prev
        assert switches.max() <= 1
        in_start = media == int(start)
        assert np.all(temp[in_start] == 0.0)  # still at the melting point while the latent heat moves
        assert np.all(frac[~in_start] == (1.0 if heating else 0.0))
        f_prev, m_prev = frac, media
    led = s.energy_ledger()
    supplied = led["heat_fixed"]  # heat the plate gave (melting) or took (freezing) [J, simulated]
    latent_total = float((mass * ICE.latent_heat / PHASE_F).sum())
    # The run went through the band: some particles switched and warmed/cooled past 0 C, others are still in it.
    assert (m_prev == int(end)).sum() >= n * n and (m_prev == int(start)).sum() >= n * n
    assert abs(supplied) > 0.3 * latent_total
    assert abs(led["balance_error"]) < 1e-3 * abs(supplied)
    assert enthalpy(temp, frac) - e0 == pytest.approx(supplied, rel=1e-3)
