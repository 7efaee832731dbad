"""Closed forms at the edges of the arithmetic: tiny m_m, lightly damped loops in float32,
values outside the float32 range. Oracles: the same quadratics in dimensional form solved in
50-digit decimal arithmetic (stdlib `decimal`), and python-control's frequency response."""

import csv
import math
from decimal import Decimal, getcontext

import numpy as np
import pytest

from sea_opt.cli import main
from sea_opt.evaluate import EvaluationSettings, evaluate_arrays

F_REQ, F_S, BAND_HZ = 750.0, 50.0, 5.0
ROW = {"b_m": 600.0, "k_s": 315000.0, "K_p": 15.0, "K_d": 0.002, "F_sat": 1350.0,
       "V_sat": 0.25}


def decimal_lfb_and_bandwidth_hz(m_m: float, row: dict) -> tuple[float, float]:
    """LFB and -3 dB bandwidth [Hz] from the dimensional quadratics in x = ω², 50 digits.

    LFB (eq 16 with B_emf): (m/k)² x² + ((b + F/V)²/k² − 2m/k) x − (r − 1) = 0, r = (F/F_req)².
    |G_cl|² = 1/2 (eq 5): (m/k)² x² + ((b/k + K_d)² − 2K_d² − 2Ω² m/k) x − Ω⁴ = 0, Ω² = K_p+1.
    Larger root in product form 2C/(P + √(P² + 4AC)), exact in 50 digits at any exponent."""
    getcontext().prec = 50
    m, b, k = Decimal(m_m), Decimal(row["b_m"]), Decimal(row["k_s"])
    kp, kd = Decimal(row["K_p"]), Decimal(row["K_d"])
    f, v = Decimal(row["F_sat"]), Decimal(row["V_sat"])
    two_pi = 2 * Decimal(math.pi)

    def root(a, p, c):  # a x² + p x − c = 0, c > 0
        return 2 * c / (p + (p * p + 4 * a * c).sqrt())

    a = (m / k) ** 2
    r = (f / Decimal(F_REQ)) ** 2
    lfb = root(a, ((b + f / v) / k) ** 2 - 2 * m / k, r - 1).sqrt() / two_pi
    o2 = kp + 1
    bw = root(a, (b / k + kd) ** 2 - 2 * kd * kd - 2 * o2 * m / k, o2 * o2).sqrt() / two_pi
    return float(lfb), float(bw)


def _evaluate(m_values, precision="float64", **over):
    cols = {c: np.full(len(m_values), over.get(c, v)) for c, v in ROW.items()}
    cols["m_m"] = np.asarray(m_values, dtype=float)
    return evaluate_arrays(cols, EvaluationSettings(F_REQ, F_S, BAND_HZ, precision=precision))


def test_tiny_m_m_is_exact_or_flagged():
    """m_m from ordinary down to 1e-300: lfb and bandwidth match the 50-digit oracle (the
    float64 formulas were 0 with status ok below 1e-155); the smallest subnormal is flagged."""
    ms = [1.0, 1e-30, 1e-151, 1e-155, 1e-200, 1e-300, 5e-324]
    got = _evaluate(ms)
    for i, m in enumerate(ms[:-1]):
        lfb, bw = decimal_lfb_and_bandwidth_hz(m, ROW)
        assert got["status"][i] == 0
        # 1e-12: a handful of float64 roundings through a cancellation-free quadratic root
        assert got["lfb_hz"][i] == pytest.approx(lfb, rel=1e-12)
        assert got["cl_bandwidth_hz"][i] == pytest.approx(bw, rel=1e-12)
    assert got["status"][-1] != 0  # ω_n = √(k/m) overflows: flagged, not a number


def test_tiny_m_m_in_float32_accurate_or_flagged():
    """float32: m_m = 1e-30 is still accurate; at 1e-40 B² overflows float32: flagged in
    status, never returned as a number."""
    got = _evaluate([1e-30, 1e-40], precision="float32")
    lfb, bw = decimal_lfb_and_bandwidth_hz(1e-30, ROW)
    assert got["status"][0] == 0
    # 1e-5: float32 rounds each input and step by 6e-8; a few dozen roundings
    assert got["lfb_hz"][0] == pytest.approx(lfb, rel=1e-5)
    assert got["cl_bandwidth_hz"][0] == pytest.approx(bw, rel=1e-5)
    assert got["status"][1] != 0


@pytest.mark.parametrize("zeta", [1e-3, 1e-5, 1e-6])
def test_float32_lightly_damped_peak_and_impedance(zeta):
    """Lightly damped loops: float32 cl_peak and impedance maximum agree with float64 (which
    agrees with python-control's response at the peak frequency)."""
    import control

    m, k, kp = 2.0, 2.0e5, 30.0
    wn = math.sqrt(k / m)
    omega = math.sqrt(kp + 1.0)
    b = zeta * math.sqrt(k * m)            # B = 2 zeta
    kd = (2 * zeta * omega - b * wn / k) / wn
    row = {**ROW, "k_s": k, "K_p": kp, "K_d": kd, "b_m": b}
    cols = {c: np.array([v]) for c, v in row.items()}
    cols["m_m"] = np.array([m])
    wide = EvaluationSettings(F_REQ, F_S, 1e4, precision="float64")
    r64 = evaluate_arrays(cols, wide)
    r32 = evaluate_arrays(cols, EvaluationSettings(F_REQ, F_S, 1e4, precision="float32"))
    g_cl = control.tf([kd, kp + 1.0], [m / k, (b + k * kd) / k, kp + 1.0])
    z = control.tf([-m, -b, 0.0], [m / k, (b + k * kd) / k, kp + 1.0])
    # Evaluate the oracles at their analytic peak frequency (lightly damped: near ω_c).
    w = np.linspace(0.999, 1.001, 20001) * wn * omega
    peak = float(np.max(np.abs(g_cl(1j * w))))
    zmax = float(np.max(np.abs(z(1j * w))))
    # 1e-6: the grid brackets the peak with 1e-7 spacing relative to ω_c (|G| is flat to
    # second order there); float64 closed form vs python-control
    assert r64["cl_peak"][0] == pytest.approx(peak, rel=1e-6)
    assert r64["impedance_max_N_per_m"][0] == pytest.approx(zmax, rel=1e-6)
    # 2e-6: float32 carries 6e-8 per rounding; the cancellation-free forms keep it to a few
    # roundings (the former forms were off by up to 100 % here)
    assert r32["status"][0] == 0
    assert r32["cl_peak"][0] == pytest.approx(r64["cl_peak"][0], rel=2e-6)
    assert r32["impedance_max_N_per_m"][0] == pytest.approx(r64["impedance_max_N_per_m"][0],
                                                            rel=2e-6)


def test_float32_range_message(tmp_path, capsys):
    """A value float32 cannot hold is named as outside the float32 range, not 'invalid'."""
    src, out = tmp_path / "c.csv", tmp_path / "m.csv"
    with open(src, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["m_m", "b_m", "k_s", "K_p", "K_d", "F_sat", "V_sat"])
        w.writerow(["1e39", "600", "315000", "15", "0.002", "1350", "0.25"])
        w.writerow(["128", "600", "315000", "15", "0.002", "1350", "0.25"])
    assert main(["evaluate", str(src), "--out", str(out), "--quiet", "--precision", "float32",
                 "--force-required", "750", "--stiction-force", "50",
                 "--impedance-band-hz", "5"]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert "m_m" in rows[0]["status"] and "outside the float32 range" in rows[0]["status"]
    assert "invalid" not in rows[0]["status"] and rows[1]["status"] == "ok"


def test_gradients_finite_across_branches(rng):
    """The refinement stage differentiates the closed forms: every metric's gradient is finite
    on both sides of each branch (LFB met or not, resonant peak or none, band-limited or
    not); test_model checks a gradient's value against a central difference."""
    import jax
    import jax.numpy as jnp

    from sea_opt import model
    from sea_opt.hardware import Plant

    def metric_sum(theta, b, kd, f_sat):
        m, k, kp = jnp.exp(theta)
        mt = model.metrics(Plant(m_m=m, b_m=b, k_s=k, F_sat=f_sat, V_sat=0.3),
                           model.Gains(K_p=kp, K_d=kd),
                           model.Requirements(force_required=500.0, stiction_force=10.0,
                                              impedance_band=60.0))
        return mt.lfb + mt.cl_bandwidth + mt.cl_peak + 1e-3 * mt.impedance_max

    n = 200
    theta = np.stack([rng.uniform(-3, 4, n), rng.uniform(2, 7, n), rng.uniform(-2, 4, n)], 1)
    b = 10 ** rng.uniform(-3, 3, n)
    kd = 10 ** rng.uniform(-6, -1, n) * (rng.random(n) > 0.2)
    f_sat = 10 ** rng.uniform(2, 3.5, n)  # F_req = 500 N: about a third cannot meet it
    grads = jax.jit(jax.vmap(jax.grad(metric_sum)))(theta, b, kd, f_sat)
    assert np.all(np.isfinite(np.asarray(grads)))
