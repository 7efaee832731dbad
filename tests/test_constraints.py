"""Constraint margins and the closed-form k_s interval against outside truth."""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from sea_opt import constraints, model
from sea_opt.hardware import Plant

INF = float("inf")
M, B, FS, VS = 128.0, 635.0, 1350.0, 0.25  # Table I prototype: kg, N s/m, N, m/s


def limits(**kw):
    base = dict(omega_o=0.0, stiction_error_max=INF, impedance_max=INF, peak_force=0.0,
                task_speed=0.0, rms_force=0.0, travel=INF, zeta_min=0.0, zeta_max=INF)
    base.update(kw)
    return constraints.Limits(**base)


def lfb_numeric(k, f_req):
    """LFB by a dense frequency grid on eq 16 (not the closed form)."""
    wn = np.sqrt(k / M)
    b_emf = (B + FS / VS) * wn / k
    w = np.linspace(0, 20 * wn, 400_001)
    ratio = 1 / np.sqrt((1 - (w / wn) ** 2) ** 2 + (b_emf * w / wn) ** 2)
    ok = FS * ratio >= f_req
    return w[np.argmin(ok)] if not ok.all() else w[-1]


@pytest.mark.parametrize("f_req,f_o", [(750.0, 8.0), (1000.0, 5.0), (300.0, 20.0)])
def test_lfb_lower_bound_is_the_root_of_lfb_equals_omega_o(f_req, f_o):
    wo = 2 * np.pi * f_o
    k_lo = float(constraints.lfb_lower_bound(M, B, FS, VS, f_req, wo))

    def gap(k):
        wn = np.sqrt(k / M)
        b_emf = (B + FS / VS) * wn / k
        return float(model.large_force_bandwidth(wn, b_emf, FS, f_req)) - wo

    root = brentq(gap, 1e2, 1e9, xtol=1e-9, rtol=1e-13)
    assert k_lo == pytest.approx(root, rel=1e-9)  # both exact; brentq tolerance 1e-13
    # Monotone: below the bound the LFB falls short, above it is reached (dense grid oracle,
    # grid step 20 omega_n / 4e5 bounds the oracle's error).
    assert lfb_numeric(0.9 * k_lo, f_req) < wo < lfb_numeric(1.1 * k_lo, f_req)


def test_lfb_bound_infinite_when_force_unreachable():
    assert np.isinf(float(constraints.lfb_lower_bound(M, B, FS, VS, 2 * FS, 10.0)))


def test_impedance_bound_is_linear_in_k_and_matches_dense_grid():
    wc, z, band = 2 * np.pi * 35, 0.7, 2 * np.pi * 8
    req = model.Requirements(force_required=750.0, stiction_force=40.0, impedance_band=band)
    iv = constraints.ks_interval(Plant(m_m=M, b_m=B, k_s=1.0, F_sat=FS, V_sat=VS), wc, z,
                                 750.0, req, limits(impedance_max=2.0e4))
    k_imp = float(iv.upper[1])
    w = np.linspace(0, band, 200_001)
    for k in (0.5 * k_imp, k_imp, 2 * k_imp):
        plant = Plant(m_m=M, b_m=B, k_s=k, F_sat=FS, V_sat=VS)
        gains = model.gains_for(plant, wc, z)
        zmax = np.max(np.abs(np.asarray(model.impedance(1j * jnp.asarray(w), plant, gains))))
        # Exact linearity in k: |Z|max = 2e4 * k/k_imp; grid step band/2e5 limits accuracy.
        assert zmax == pytest.approx(2.0e4 * k / k_imp, rel=1e-6)


def test_stiction_and_kp_bounds_closed_form():
    wc = 2 * np.pi * 35
    req = model.Requirements(force_required=750.0, stiction_force=40.0, impedance_band=1.0)
    iv = constraints.ks_interval(Plant(m_m=M, b_m=B, k_s=1.0, F_sat=FS, V_sat=VS), wc, 0.7,
                                 750.0, req, limits(stiction_error_max=2.5))
    k_st = float(iv.upper[0])
    # At k_st the stiction error F_s/(K_p+1) equals the limit exactly.
    plant = Plant(m_m=M, b_m=B, k_s=k_st, F_sat=FS, V_sat=VS)
    kp = float(model.gains_for(plant, wc, 0.7).K_p)
    assert 40.0 / (kp + 1) == pytest.approx(2.5, rel=1e-12)
    assert float(iv.upper[2]) == pytest.approx(M * wc**2, rel=1e-14)  # K_p = 0 at m w_c^2


def test_paper_spring_inside_interval_with_study_assumptions():
    # Table I: 315 kN/m at omega_c = 35 Hz; study assumptions F_req 750 N, f_o 8 Hz,
    # F_s 40 N, F_e,max 2.5 N (studies/robinson1999.toml).
    req = model.Requirements(force_required=750.0, stiction_force=40.0, impedance_band=1.0)
    iv = constraints.ks_interval(Plant(m_m=M, b_m=B, k_s=1.0, F_sat=FS, V_sat=VS),
                                 2 * np.pi * 35, 1.0, 750.0, req,
                                 limits(omega_o=2 * np.pi * 8, stiction_error_max=2.5))
    assert float(iv.k_min) < 315e3 < float(iv.k_max)


def _candidate(k, wc=2 * np.pi * 35, z=0.7):
    plant = Plant(m_m=M, b_m=B, k_s=k, F_sat=FS, V_sat=VS)
    gains = model.gains_for(plant, wc, z)
    req = model.Requirements(force_required=750.0, stiction_force=40.0, impedance_band=50.0)
    m = model.metrics(plant, gains, req)
    return constraints.Candidate(plant=plant, gains=gains, metrics=m,
                                 continuous_force=jnp.asarray(700.0))


def test_margins_against_closed_forms():
    c = _candidate(315e3)
    lim = limits(omega_o=2 * np.pi * 8, stiction_error_max=2.5, peak_force=1000.0,
                 task_speed=0.2, rms_force=750.0, travel=0.01, zeta_min=0.5, zeta_max=0.6)
    g = dict(zip(constraints.CONSTRAINTS, np.asarray(constraints.margins(c, lim)), strict=True))
    assert g["peak_force"] == pytest.approx(1000 / 1350 - 1, rel=1e-14)
    assert g["no_load_speed"] == pytest.approx(0.2 / 0.25 - 1, rel=1e-14)
    # Force at speed by hand: eq 12 leaves 1350 (1 - 0.2/0.25) = 270 N at 0.2 m/s.
    assert g["force_at_speed"] == pytest.approx(1000 / 270 - 1, rel=1e-12)
    assert g["continuous_force"] == pytest.approx(750 / 700 - 1, rel=1e-14)
    assert g["spring_travel"] == pytest.approx(1000 / 315e3 / 0.01 - 1, rel=1e-13)
    assert g["damping"] == pytest.approx(0.7 - 0.6, rel=1e-12)  # zeta_c = 0.7 exactly (eq 20)
    kp = (2 * np.pi * 35) ** 2 * M / 315e3 - 1
    assert g["stiction"] == pytest.approx(40 / (kp + 1) / 2.5 - 1, rel=1e-12)
    assert g["proportional_gain"] == pytest.approx(-kp, rel=1e-12)


def test_unset_limits_never_bind():
    g = np.asarray(constraints.margins(_candidate(315e3), limits()))
    names = list(constraints.CONSTRAINTS)
    for n in ("large_force_bandwidth", "stiction", "impedance", "peak_force", "no_load_speed",
              "force_at_speed", "continuous_force", "spring_travel"):
        assert g[names.index(n)] == -np.inf


def test_force_at_speed_is_infinite_past_the_no_load_speed():
    """At or past V_sat eq 12 leaves no force: the margin is +inf, never a finite pass."""
    lim = limits(peak_force=100.0, task_speed=0.3)
    g = dict(zip(constraints.CONSTRAINTS, np.asarray(
        constraints.margins(_candidate(315e3), lim)), strict=True))
    assert g["force_at_speed"] == np.inf
