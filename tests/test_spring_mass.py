"""Spring mass from stored energy, against hand calculations from the spring's own geometry,
and lumping with efficiency by direction and a rotary spring."""

import math

import numpy as np
import pytest

from sea_opt import spring_mass, sweep
from sea_opt.hardware import (
    Actuator,
    Ballscrew,
    Gearbox,
    Motor,
    Spring,
    lump,
    transmission_friction_N,
)
from sea_opt.space import combo_masses
from sea_opt.study import load_config
from sea_opt.study import setup as study_setup

from .test_study_config import BASE

STEEL = spring_mass.SpringMaterial(modulus_Pa=80e9, allowable_stress_Pa=787e6)


def test_torsion_bar_mass_equals_the_bar_that_has_that_stiffness():
    # Outside truth: a solid round bar, radius r, length L, in torsion (Shigley eq. 4-5 form):
    # k = G J / L, the allowable torque T = tau J / r, J = pi r^4 / 2, mass rho pi r^2 L.
    # The model, given only k and T, must return exactly that bar's mass.
    r, length = 0.005, 0.3
    j = math.pi * r**4 / 2
    k = 80e9 * j / length
    torque = 787e6 * j / r
    bar = 7850 * math.pi * r**2 * length
    model = spring_mass.spring_mass_kg("torsion_bar", k, torque, STEEL)
    assert model == pytest.approx(bar, rel=1e-12)  # an identity: only rounding differs


def test_leaf_mass_equals_the_cantilever_that_has_that_stiffness():
    # A rectangular cantilever b x h x L with an end load: k = 3 E I / L^3, I = b h^3/12,
    # F_allow = sigma I / (L h/2); mass rho b h L.
    b, h, length = 0.02, 0.002, 0.1
    e, sigma = 200e9, 1000e6
    inertia = b * h**3 / 12
    k = 3 * e * inertia / length**3
    force = sigma * inertia / (length * h / 2)
    mat = spring_mass.SpringMaterial(modulus_Pa=e, allowable_stress_Pa=sigma)
    assert spring_mass.spring_mass_kg("leaf", k, force, mat) == pytest.approx(
        7850 * b * h * length, rel=1e-12)


def test_helical_compression_mass_equals_the_wire_of_a_coil_spring():
    # A coil spring (mean diameter D, wire d, n active coils): k = G d^4/(8 D^3 n) and the
    # uncorrected wire stress tau = 8 F D/(pi d^3) (Shigley eqs. 10-2, 10-9 without the
    # curvature factor); the active wire is pi D n long. The model returns its mass.
    d, dm, n = 0.004, 0.03, 8
    k = 80e9 * d**4 / (8 * dm**3 * n)
    force = 787e6 * math.pi * d**3 / (8 * dm)
    wire = 7850 * math.pi * d**2 / 4 * math.pi * dm * n
    assert spring_mass.spring_mass_kg("helical_compression", k, force, STEEL) == pytest.approx(
        wire, rel=1e-12)


def test_default_material_is_music_wire_at_5_mm():
    # Shigley Table 10-4: S_ut = 2211 MPa mm^0.145 / d^0.145; Table 10-6: 45 % for static
    # helical springs; Table 10-5: G = 80.0 GPa for d > 0.125 in.
    assert spring_mass.MUSIC_WIRE.allowable_stress_Pa == pytest.approx(
        0.45 * 2211e6 / 5**0.145, rel=1e-12)
    assert spring_mass.MUSIC_WIRE.modulus_Pa == 80e9


def test_mass_objective_trades_k_s_against_spring_mass(tmp_path):
    # kind = helical_compression, design force 1000 N: m_spring = C/k_s with
    # C = rho F^2 G / (2 (1/4) tau^2); the actuator mass objective and m_m (1/3 of it) follow.
    p = tmp_path / "study.toml"
    p.write_text(BASE.replace("[spring]\n", '[spring]\nkind = "helical_compression"\n'
                              "design_force_N = 1000\nmass_g = 50\n"))
    s = study_setup.setup(load_config(p), p)
    tau = spring_mass.MUSIC_WIRE.allowable_stress_Pa
    c = 7850 * 1000**2 * 80e9 / (0.5 * tau**2)
    combo = s.space.combos[0]
    assert combo.spring_mass_coeff == pytest.approx(c, rel=1e-12)
    masses = [combo_masses(combo, k)[1] for k in s.space.k_s]
    assert np.all(np.diff(masses) < 0)  # stiffer springs are lighter
    fixed = combo.mass
    for k, m in zip(s.space.k_s, masses, strict=True):
        assert m == pytest.approx(fixed + c / k, rel=1e-12)
    # The kernel's objective and plant use the same mass.
    metrics, _, _ = sweep.evaluate_indices(s, np.arange(s.space.size))
    per_k = s.space.g1.size * s.space.g2.size
    for ik, k in enumerate(s.space.k_s):
        m_m = combo.m_m + c / k / 3
        assert metrics[ik * per_k, 0] == pytest.approx(math.sqrt(k / m_m), rel=1e-12)


MOTOR = Motor("m", rotor_inertia_kg_m2=1.0e-5, torque_constant_N_m_per_A=0.05,
              peak_torque_N_m=0.5, continuous_torque_N_m=0.25, no_load_speed_rad_s=800.0,
              mass_kg=0.4)


def test_gearbox_refuses_spring_mass_without_rotary_inertia():
    # Issue 15: with a gearbox m_m is kg m^2; adding 1/3 of a spring's kg is a unit error.
    gear = Gearbox("g", ratio=100.0, efficiency=0.8, inertia_kg_m2=7.9e-6, mass_kg=0.68)
    spring = Spring(k_s_N_per_m=300.0, mass_kg=0.3, max_deflection_m=0.2)
    with pytest.raises(ValueError, match="rotary_inertia_kg_m2"):
        _ = Actuator(MOTOR, gear, spring).plant
    inertia = Spring(k_s_N_per_m=300.0, mass_kg=0.3, max_deflection_m=0.2,
                     rotary_inertia_kg_m2=3e-4)
    p = lump(MOTOR, gear, inertia)
    assert p.m_m == pytest.approx((1.0e-5 + 7.9e-6) * 100**2 + 3e-4 / 3, rel=1e-14)
    assert lump(MOTOR, gear, spring, 0.0).m_m == pytest.approx(0.179, rel=1e-14)


def test_efficiency_by_direction_keeps_the_free_acceleration():
    # Outside truth: with no load force the rotor accelerates at tau/J whatever the gear's
    # losses (the losses scale with the transmitted torque, here the inertial one), so the
    # nut accelerates at tau/(J N). The driving plant (eta J N^2, eta tau N) gives exactly
    # that; the kinetic plant (J N^2, eta tau N) under-states it by eta.
    screw = Ballscrew("s", lead_m=0.002, efficiency=0.9, inertia_kg_m2=0.0, nut_mass_kg=0.0,
                      mass_kg=0.3, backdrive_efficiency=0.8)
    spring = Spring(k_s_N_per_m=3e5, mass_kg=0.0, max_deflection_m=0.01)
    n = 2 * math.pi / 0.002
    drive = lump(MOTOR, screw, spring, direction="driving")
    kinetic = lump(MOTOR, screw, spring)
    back = lump(MOTOR, screw, spring, direction="backdriven")
    assert drive.F_sat / drive.m_m == pytest.approx(0.5 / (1e-5 * n), rel=1e-14)
    assert kinetic.F_sat / kinetic.m_m == pytest.approx(0.9 * 0.5 / (1e-5 * n), rel=1e-14)
    # Back-driven, the load must push J N^2 / eta' and overcome tau N / eta'.
    assert back.m_m == pytest.approx(1e-5 * n**2 / 0.8, rel=1e-14)
    assert back.F_sat == pytest.approx(0.5 * n / 0.8, rel=1e-14)
    # Issue 15's figure: eta = 0.9 at 1350 N dissipates 135 N.
    assert transmission_friction_N(1350.0, 0.9) == pytest.approx(135.0, rel=1e-12)
    with pytest.raises(ValueError, match="direction"):
        lump(MOTOR, screw, spring, direction="forward")


@pytest.mark.parametrize("eta_back", [0.85, 0.8, 0.75])
def test_kinetic_plant_understates_the_backdriven_impedance(eta_back):
    # docs/catalog.md's stated error: the Table I motor on 2 mm/rev (J N^2 = 128 kg, 0.1 kg nut,
    # b 635 N s/m) at 315 kN/m with gains for omega_c = 35 Hz, zeta_c = 0.7. Back-driven the
    # load sees J N^2/eta'; |Z| over 0-8 Hz is inertia-dominated, so it grows by about 1/eta'
    # (within 2 %: the b and k terms add a little), i.e. the kinetic plant under-states it.
    import jax

    from sea_opt import model
    from sea_opt.hardware import Plant

    with jax.enable_x64(True):
        n = 2 * math.pi / 0.002
        req = model.Requirements(force_required=750.0, stiction_force=40.0,
                                 impedance_band=2 * math.pi * 8)
        kin = Plant(m_m=128.1, b_m=635.0, k_s=315e3, F_sat=0.9 * 0.4775 * n, V_sat=0.25)
        gains = model.gains_for(kin, 2 * math.pi * 35, 0.7)
        back = Plant(m_m=128.0 / eta_back + 0.1, b_m=635.0, k_s=315e3,
                     F_sat=0.4775 * n / eta_back, V_sat=0.25)
        ratio = float(model.metrics(back, gains, req).impedance_max
                      / model.metrics(kin, gains, req).impedance_max)
    assert 1 / eta_back < ratio < 1.02 / eta_back
