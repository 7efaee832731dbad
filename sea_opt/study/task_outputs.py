"""What a study with a [task] section adds to its results folder (compute only; the figures
are sea_opt.plots.task):

- task_compliance.csv: per (motor, transmission) pair, the energy-optimal k_s of the linear
  spring in closed form and under the actuator limits (sea_opt.compliance), the limit that
  binds, and the energy per cycle of the full task model (efficiency by quadrant, Coulomb
  friction) at that k_s;
- nonlinear_spring.csv: the energy-minimal spring table for the pair of the knee design
  (sea_opt.nonlinear_spring) beside the best linear spring of the same problem;
- curves for the figures: energy per cycle against k_s, and the motor torque-speed demand of
  the chosen designs over their envelopes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import compliance, nonlinear_spring, task
from ..io import csv_text, format_float

CURVE_POINTS = 400
"""k_s values of the energy curves (log-spaced over the study's k_s range)."""


@dataclass(frozen=True)
class TaskResults:
    pairs: list[dict]
    curves: dict
    demand: list[dict]
    spring: dict | None


def _drive(s) -> task.Drive:
    return task.Drive(**{k: jnp.asarray(v) for k, v in s.space.task.drive.items()})


def _profiles(s) -> task.Profiles:
    return task.stack_profiles(list(s.space.task.profiles))


def _binding(opt, i: int) -> str:
    """The limit whose interval end the constrained optimum sits on ('' if interior)."""
    c = float(opt.c_opt[i])
    lo, hi = np.asarray(opt.lower[i]), np.asarray(opt.upper[i])
    for j, name in enumerate(compliance.LIMIT_NAMES):
        for end in (lo[j], hi[j]):
            if np.isfinite(end) and abs(c - end) <= 1e-9 * max(abs(c), 1e-300):
                return name
    return ""


def pair_optima(s) -> tuple[list[dict], compliance.Optimum]:
    """Rows of task_compliance.csv and the batched Optimum."""
    ds, d, prof = s.space, _drive(s), _profiles(s)
    k_lo, k_hi = float(ds.k_s.min()), float(ds.k_s.max())
    opt = compliance.optimal(d, prof, k_lo, k_hi)
    k_opt = np.asarray(opt.k_opt)
    usable = np.where(np.isfinite(k_opt), k_opt, k_lo)
    _, obj, _ = task.evaluate(d, jnp.asarray(usable), prof, ds.task.quadrant_efficiency)
    full = np.asarray(obj["task_energy_per_cycle"])
    rows = []
    for i, c in enumerate(ds.combos):
        feasible = bool(opt.feasible[i])
        rows.append({"motor": c.motor, "transmission": c.transmission, "ratio": c.reduction,
                     "k_s_free_N_m_per_rad": float(opt.k_free[i]),
                     "energy_free_J": float(opt.energy_free[i]),
                     "feasible": feasible,
                     "k_s_opt_N_m_per_rad": float(k_opt[i]) if feasible else float("nan"),
                     "energy_opt_J": float(opt.energy_opt[i]) if feasible else float("nan"),
                     "binding_limit": _binding(opt, i) if feasible else "none feasible",
                     "energy_full_model_J": float(full[i]) if feasible else float("nan")})
    return rows, opt


def energy_curves(s, pair_index: list[int]) -> dict:
    """Energy per cycle [J] against k_s for the given pairs: the compliance model and the
    full task model, and whether every task limit holds at each k_s."""
    ds, d, prof = s.space, _drive(s), _profiles(s)
    k = np.geomspace(float(ds.k_s.min()), float(ds.k_s.max()), CURVE_POINTS)
    out = {"k_s": k, "pairs": []}
    for i in pair_index:
        di = jax.tree_util.tree_map(lambda x, i=i: jnp.full(k.size, x[i]), d)
        g, reduced, _ = task.evaluate(di, jnp.asarray(k), prof, False)
        _, full, _ = task.evaluate(di, jnp.asarray(k), prof, ds.task.quadrant_efficiency)
        out["pairs"].append({"pair": i, "reduced": np.asarray(reduced["task_energy_per_cycle"]),
                             "full": np.asarray(full["task_energy_per_cycle"]),
                             "ok": np.all(np.asarray(g) <= 0, axis=1)})
    return out


def torque_speed_demand(s, combo: np.ndarray, k_s: np.ndarray, labels) -> list[dict]:
    """Motor speed [rad/s] and torque [N m] over every profile of each chosen design, with
    its envelope: the voltage line τ = K_t (V_bus − K_t ω)/R and the torque limit."""
    d, prof = _drive(s), _profiles(s)
    out = []
    for lab, i, k in zip(labels, combo, k_s, strict=True):
        di = d.take(int(i))
        tr = jax.vmap(task.trajectories, in_axes=(None, None, 0, 0, 0, 0, 0, 0, None))(
            di, jnp.asarray(k), prof.angle, prof.velocity, prof.acceleration, prof.torque,
            prof.torque_rate, prof.torque_accel, s.space.task.quadrant_efficiency)
        f = {n: float(np.asarray(getattr(di, n))) for n in
             ("torque_constant", "resistance", "bus_voltage", "peak_torque", "current_limit")}
        c = s.space.combos[int(i)]
        out.append({"label": lab, "motor": c.motor, "transmission": c.transmission,
                    "k_s": float(k), "speed": np.asarray(tr["motor_speed"]),
                    "torque": np.asarray(tr["motor_torque"]),
                    "torque_limit": min(f["peak_torque"],
                                        f["torque_constant"] * f["current_limit"]),
                    "no_load_speed": f["bus_voltage"] / f["torque_constant"],
                    "stall_torque": f["torque_constant"] * f["bus_voltage"] / f["resistance"]})
    return out


def spring_design(s, pair: int, peak_power_weight: float = 0.0) -> dict:
    """The nonlinear spring and the best linear spring of one pair (cvxpy)."""
    ds, d, prof = s.space, _drive(s), _profiles(s)
    di = d.take(pair)
    lo, hi = float(ds.k_s.min()), float(ds.k_s.max())
    nl = nonlinear_spring.design(di, prof, lo, hi, peak_power_weight_J_per_W=peak_power_weight)
    lin = nonlinear_spring.design(di, prof, lo, hi, linear=True,
                                  peak_power_weight_J_per_W=peak_power_weight)
    c = ds.combos[pair]
    saving = (lin.energy_J - nl.energy_J) / lin.energy_J if lin.energy_J > 0 else float("nan")
    full = {}
    for name, sp in (("nonlinear", nl), ("linear", lin)):
        if sp.status.startswith("optimal"):
            g, summ = nonlinear_spring.evaluate_table(di, prof, sp.torque_knots,
                                                      sp.deflection_knots,
                                                      ds.task.quadrant_efficiency)
            full[name] = {"energy_J": float(np.mean(np.asarray(summ["energy_regen"]))),
                          "margins": {n: float(x) for n, x in
                                      zip(task.TASK_CONSTRAINTS, np.asarray(g), strict=True)}}
    return {"pair": pair, "motor": c.motor, "transmission": c.transmission,
            "nonlinear": nl, "linear": lin, "saving_fraction": saving, "full_model": full}


def compute(s, chosen) -> TaskResults:
    """Every task output of a study (chosen: sea_opt.study.chosen.ChosenDesigns)."""
    rows, _ = pair_optima(s)
    picks = list(dict.fromkeys(int(i) for i in chosen.combo))
    feasible_pairs = [i for i, r in enumerate(rows) if r["feasible"]]
    best = min(feasible_pairs, key=lambda i: rows[i]["energy_opt_J"]) if feasible_pairs \
        else None
    shown = picks if picks else ([best] if best is not None else [])
    curves = energy_curves(s, shown)
    demand = torque_speed_demand(s, chosen.combo, chosen.values[:, 0], list(chosen.labels))
    knee = picks[0] if picks else best
    spring = None
    if knee is not None and rows[knee]["feasible"]:
        spring = spring_design(s, knee)
    return TaskResults(pairs=rows, curves=curves, demand=demand, spring=spring)


def compliance_csv(rows: list[dict]) -> str:
    header = list(rows[0])
    cells = [[str(r[h]) if isinstance(r[h], str | bool) else format_float(r[h])
              for h in header] for r in rows]
    return csv_text([list(col) for col in zip(*([header] + cells), strict=True)])


def spring_csv(sp: dict) -> str:
    nl, lin = sp["nonlinear"], sp["linear"]
    header = ["torque_N_m", "deflection_nonlinear_rad", "deflection_linear_rad"]
    cells = [[format_float(a), format_float(b), format_float(c)] for a, b, c in
             zip(nl.torque_knots, nl.deflection_knots, lin.deflection_knots, strict=True)]
    return csv_text([list(col) for col in zip(*([header] + cells), strict=True)])


def write(out: Path, s, chosen) -> tuple[TaskResults, dict]:
    """Write the task CSVs into `out`; return the results and a summary.json block."""
    r = compute(s, chosen)
    (out / "task_compliance.csv").write_text(compliance_csv(r.pairs), encoding="utf-8")
    block = {"profiles": [{"file": p.name, "period_s": p.period_s, "samples": p.samples,
                           "peak_torque_N_m": float(np.max(np.abs(p.torque))),
                           "peak_speed_rad_s": float(np.max(np.abs(p.velocity)))}
                          for p in s.space.task.profiles],
             "pairs_with_feasible_linear_optimum": sum(x["feasible"] for x in r.pairs)}
    if r.spring is not None:
        sp = r.spring
        (out / "nonlinear_spring.csv").write_text(spring_csv(sp), encoding="utf-8")
        block["nonlinear_spring"] = {
            "motor": sp["motor"], "transmission": sp["transmission"],
            "status": sp["nonlinear"].status, "linear_status": sp["linear"].status,
            "energy_nonlinear_J": sp["nonlinear"].energy_J,
            "energy_best_linear_J": sp["linear"].energy_J,
            "saving_fraction": sp["saving_fraction"],
            "model": "sea_opt.compliance model (one efficiency on the load torque, viscous "
                     "friction), same limits for both springs",
            "full_model": {**sp["full_model"], "note": (
                "both springs through the full task model (efficiency by quadrant, Coulomb "
                "friction): energy per cycle and the task margins (<= 0 met)")}}
    return r, block
