"""The paper's design procedure as a study stage: the closed-form k_s interval of every
(motor, transmission, ω_c, ζ_c) (sea_opt.constraints.ks_interval) and what binds it, for
ks_intervals.csv and summary.json."""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .. import constraints, space
from ..hardware import Plant
from ..io import format_float
from ..rows import csv_text
from .setup import Setup


@dataclass
class IntervalTable:
    rows: list[dict]


def ks_intervals(s: Setup) -> IntervalTable | None:
    """One row per (motor, transmission, ω_c, ζ_c): the open k_s interval and what binds.

    Only for gains from targets (eqs 19-20); with a K_p/K_d grid the gains do not scale with
    k_s and there is no closed form (None).
    """
    ds = s.space
    if ds.gain_mode != "targets":
        return None
    a = ds.combo_arrays
    nc, n1, n2 = len(ds.combos), ds.g1.size, ds.g2.size
    ic, i1, i2 = np.meshgrid(np.arange(nc), np.arange(n1), np.arange(n2), indexing="ij")
    ic, i1, i2 = ic.ravel(), i1.ravel(), i2.ravel()

    def one(m_m, b_m, F_sat, V_sat, F_cont, ratings, wc, z):
        plant = Plant(m_m=m_m, b_m=b_m, k_s=m_m, F_sat=F_sat, V_sat=V_sat)
        return constraints.ks_interval(plant, wc, z, F_cont, s.req, s.lim, ratings)

    f = jax.jit(jax.vmap(one))
    res = jax.device_get(f(*(jnp.asarray(a[k][ic]) for k in ("m_m", "b_m", "F_sat", "V_sat",
                                                                "F_cont")),
                           space.ratings_of({k: jnp.asarray(v[ic]) for k, v in a.items()}),
                           jnp.asarray(ds.g1[i1]), jnp.asarray(ds.g2[i2])))
    lower, upper, fixed = np.array(res.lower), np.array(res.upper), np.asarray(res.fixed)
    # The bounds hold for the series stiffness of spring and transmission; the spring's own
    # k_s is k/(1 - k/k_t) (inf where k >= k_t). Spring travel (column 1) bounds k_s itself.
    lower[:, 0] = space.spring_from_series(lower[:, 0], a["k_t"][ic])
    upper[:] = space.spring_from_series(upper, a["k_t"][ic][:, None])
    rows = []
    lo_names = constraints.INTERVAL_BOUNDS[:2]
    hi_names = constraints.INTERVAL_BOUNDS[2:]
    for j in range(ic.size):
        combo = ds.combos[ic[j]]
        k_min = float(lower[j].max())
        k_max = float(upper[j].min())
        failed = [constraints.FIXED_CHECKS[q] for q in range(fixed.shape[1]) if fixed[j, q] > 0]
        binding_lo = lo_names[int(np.argmax(lower[j]))] if k_min > 0 else "none"
        binding_hi = hi_names[int(np.argmin(upper[j]))] if np.isfinite(k_max) else "none"
        empty = bool(failed) or not (k_min <= k_max)
        if failed:
            why = "fails " + " and ".join(failed) + " whatever k_s"
        elif not np.isfinite(k_min):
            why = "F_sat below F_req: no k_s reaches the large-force bandwidth"
        elif k_min > k_max:
            why = f"{binding_lo} lower bound exceeds {binding_hi} upper bound"
        else:
            why = ""
        rows.append({
            "motor": combo.motor, "transmission": combo.transmission, "lead_mm": combo.lead_mm,
            "omega_c_hz": float(s.config["gains"]["omega_c_hz"][i1[j]]),
            "zeta_c": float(ds.g2[i2[j]]),
            "k_min": k_min, "k_max": k_max, "empty": empty, "binding_lower": binding_lo,
            "binding_upper": binding_hi, "reason": why,
            **{f"k_{n}": float(lower[j, q]) for q, n in enumerate(lo_names)},
            **{f"k_{n}": float(upper[j, q]) for q, n in enumerate(hi_names)},
        })
    return IntervalTable(rows=rows)



def interval_summary(t: IntervalTable | None):
    if t is None:
        return "not applicable: gains on a K_p/K_d grid do not scale with k_s (no closed form)"
    open_rows = [r for r in t.rows if not r["empty"]]
    return {"rows": len(t.rows), "open": len(open_rows), "empty": len(t.rows) - len(open_rows)}


def intervals_csv(t: IntervalTable, rotary: bool) -> str:
    unit = "N_m_per_rad" if rotary else "N_per_m"
    keys = ["motor", "transmission", "lead_mm", "omega_c_hz", "zeta_c", "k_min", "k_max",
            "empty", "binding_lower", "binding_upper", "reason",
            *[f"k_{n}" for n in constraints.INTERVAL_BOUNDS]]
    header = [k if not k.startswith("k_") else f"{k}_{unit}" for k in keys]
    rows = []
    for r in t.rows:
        row = []
        for k in keys:
            v = r[k]
            if isinstance(v, bool):
                row.append("true" if v else "false")
            elif isinstance(v, float):
                row.append(format_float(v) if math.isfinite(v) else ("inf" if v > 0 else ""))
            elif v is None:
                row.append("")
            else:
                row.append(str(v))
        rows.append(row)
    return csv_text(header, rows)

