"""How closely `--precision float32` agrees with float64 on the closed-form metrics.

Draws a broad seeded random set of lumped candidates (log-uniform: m_m 1e-3..1e4 kg,
k_s 1e2..1e8 N/m, open-loop damping ratio B/2 1e-7..3, K_p 1e-2..1e4, closed-loop damping
ζ_c 1e-7..3 through K_d, F_sat 1e1..1e5 N, V_sat 1e-2..1e1 m/s), evaluates them in both
precisions with sea_opt.evaluate.evaluate_arrays, and prints, per metric, the largest and the
99.9th-percentile relative difference over the rows that are ok in both, and the rows that
float32 flags but float64 does not.

    python benchmarks/float32_agreement.py [N] [SEED]
"""

from __future__ import annotations

import sys

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from sea_opt.evaluate import EvaluationSettings, evaluate_arrays  # noqa: E402

METRICS = ("lfb_hz", "cl_bandwidth_hz", "cl_peak", "impedance_max_N_per_m",
           "stiction_error_N")


def candidates(n: int, seed: int) -> dict[str, np.ndarray]:
    """The random set described in the module docstring (SI columns)."""
    rng = np.random.default_rng(seed)

    def logu(lo, hi):
        return 10.0 ** rng.uniform(np.log10(lo), np.log10(hi), n)

    m = logu(1e-3, 1e4)
    k = logu(1e2, 1e8)
    wn = np.sqrt(k / m)
    b = 2.0 * logu(1e-7, 3.0) * np.sqrt(k * m)  # B = b wn / k = 2 zeta_n
    kp = logu(1e-2, 1e4)
    omega = np.sqrt(kp + 1.0)
    zeta_c = logu(1e-7, 3.0)
    # zeta_c = (Gamma + B)/(2 Omega), Gamma = K_d wn: K_d from the target, clipped at 0.
    kd = np.maximum(2.0 * zeta_c * omega - b * wn / k, 0.0) / wn
    return {"m_m": m, "b_m": b, "k_s": k, "K_p": kp, "K_d": kd,
            "F_sat": logu(1e1, 1e5), "V_sat": logu(1e-2, 1e1)}


def agreement(n: int = 200_000, seed: int = 13) -> dict[str, tuple[float, float]]:
    """metric -> (max, 99.9th percentile) relative float32/float64 difference; also prints."""
    cols = candidates(n, seed)
    common = dict(force_required=500.0, stiction_force=20.0, impedance_band_hz=10.0)
    r64 = evaluate_arrays(cols, EvaluationSettings(**common, precision="float64"))
    r32 = evaluate_arrays(cols, EvaluationSettings(**common, precision="float32"))
    ok = (r64["status"] == 0) & (r32["status"] == 0)
    print(f"{n} candidates (seed {seed}): {int(ok.sum())} ok in both; "
          f"{int(((r64['status'] == 0) & (r32['status'] != 0)).sum())} flagged by float32 "
          f"only; {int(((r64['status'] != 0) & (r32['status'] == 0)).sum())} by float64 only")
    out = {}
    for c in METRICS:
        a, b = r64[c][ok], r32[c][ok].astype(np.float64)
        scale = np.maximum(np.abs(a), np.finfo(np.float32).tiny)
        rel = np.abs(b - a) / scale
        worst = int(np.argmax(rel))
        out[c] = (float(rel.max()), float(np.quantile(rel, 0.999)))
        print(f"  {c:24s} max {out[c][0]:.2e}  99.9% {out[c][1]:.2e}  "
              f"(worst row: {', '.join(f'{k}={v[ok][worst]:.3g}' for k, v in cols.items())})")
    return out


if __name__ == "__main__":
    agreement(*(int(x) for x in sys.argv[1:3]))
