"""pareto.csv rows: ONE formatter for every design row a study writes, grid or refined.

A row holds the design variables in user units (k_s, the spring's own stiffness, beside
k_effective, the spring in series with the transmission's compliance: the stiffness every
metric uses; the gains as the config gives them:
ω_c [Hz] and ζ_c, or K_p and K_d [s]), the lumped plant, the closed-form metrics, the
constraint margins and the status text (sea_opt.kernel), then, with a time-domain result
(sea_opt.verify.VerifyResult), the rollout metrics, margins and verdict. Column names carry
their units (rotary studies: N_m, N_m_per_rad, kg_m2). Floats are written as the shortest
text that reads back to the same float64 (sea_opt.io.format_float): same inputs, same bytes.

`s` below is a study setup (sea_opt.study.setup.Setup): space, config, rotary, problem, axes,
constraint_names.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from . import kernel, space
from . import task as task_eval
from ._types import TWO_PI
from .io import format_float
from .status import describe_status
from .transmission import series_stiffness


def units(rotary: bool) -> dict[str, str]:
    """Unit suffixes of the force, stiffness, mass, damping and speed columns."""
    if rotary:
        return {"force": "N_m", "stiff": "N_m_per_rad", "mass": "kg_m2", "damp": "N_m_s_per_rad",
                "speed": "rad_per_s"}
    return {"force": "N", "stiff": "N_per_m", "mass": "kg", "damp": "N_s_per_m",
            "speed": "m_per_s"}


def header(s, vr=None) -> list[str]:
    """pareto.csv's columns (without `source`)."""
    u = units(s.rotary)
    gain_cols = (["omega_c_hz", "zeta_c"] if s.space.gain_mode == "targets"
                 else ["K_p_grid", "K_d_s_grid"])
    cols = ["index", "motor", "transmission", "lead_mm" if not s.rotary else "ratio",
            f"k_s_{u['stiff']}", f"k_effective_{u['stiff']}", *gain_cols,
            f"m_m_{u['mass']}", f"b_m_{u['damp']}", f"F_sat_{u['force']}",
            f"V_sat_{u['speed']}", f"F_cont_{u['force']}", "actuator_mass_kg",
            "omega_n_hz", "omega_c_hz_actual", "Omega", "B", "B_emf", "Gamma", "zeta_c_actual",
            "K_p", "K_d_s", "lfb_hz", "cl_bandwidth_hz", "cl_peak",
            f"impedance_max_{u['stiff']}", f"stiction_error_{u['force']}", "dynamic_range",
            *task_columns(s), *[f"g_{n}" for n in s.constraint_names], "status"]
    return cols + (verify_columns(s, vr) if vr is not None else [])


def _margin(x) -> str:
    return format_float(x) if np.isfinite(x) else ("-inf" if x < 0 else "")


TASK_COLUMNS = {"task_energy_per_cycle": "task_energy_per_cycle_J",
                "task_energy_per_cycle_no_regen": "task_energy_per_cycle_no_regen_J",
                "task_peak_electrical_power": "task_peak_electrical_power_W",
                "task_rms_current": "task_rms_current_A"}
"""pareto.csv columns of the [task] objectives (sea_opt.task), with their units."""


def task_columns(s) -> list[str]:
    """The [task] objective columns of pareto.csv ([] without a [task] section)."""
    return list(TASK_COLUMNS.values()) if s.space.task is not None else []


def task_cells(s, combo: np.ndarray, k_s: np.ndarray) -> list[list[str]]:
    """The [task] objective cells of designs (pair index, k_s [N m/rad]), by the task kernel
    the design kernel calls; one empty list per design without a [task] section."""
    combo = np.asarray(combo, dtype=np.int64)
    if s.space.task is None or combo.size == 0:
        return [[] for _ in range(combo.size)]
    a = space.device_arrays(s.space)
    _, obj, _ = task_eval.evaluate(a["task_drive"].take(jnp.asarray(combo)),
                                   jnp.asarray(k_s, dtype=jnp.float64), a["task_profiles"],
                                   s.space.task.quadrant_efficiency)
    obj = {n: np.asarray(v) for n, v in obj.items()}
    return [[format_float(float(obj[n][r])) for n in TASK_COLUMNS] for r in range(combo.size)]


def format_row(s, index_text: str, combo: int, k_s: float, g1_user: float, g2: float,
               metrics: np.ndarray, margins: np.ndarray, status: int,
               task: list[str] = ()) -> list[str]:
    """The closed-form cells of one design: pair `combo`, k_s and the gains in user units
    (g1_user: ω_c [Hz] or K_p), its kernel outputs (sea_opt.kernel.DesignEval rows) and its
    [task] cells (`task_cells`)."""
    c = s.space.combos[combo]
    ff = format_float
    mt = metrics
    m_m, mass = space.combo_masses(c, k_s)  # with the spring-mass model's k_s-dependent part
    return [
        index_text, c.motor, c.transmission, ff(c.lead_mm) if not s.rotary else ff(c.reduction),
        ff(k_s), ff(series_stiffness(float(k_s), float(c.k_t))), ff(g1_user), ff(g2), ff(m_m),
        ff(c.b_m), ff(c.F_sat), ff(c.V_sat),
        ff(c.F_cont), ff(mass), ff(mt[0] / TWO_PI), ff(mt[1] / TWO_PI),
        *[ff(x) for x in mt[2:9]], ff(mt[9] / TWO_PI), ff(mt[10] / TWO_PI), ff(mt[11]),
        ff(mt[12]), ff(mt[13]), ff(mt[14]), *task, *[_margin(x) for x in margins],
        describe_status(int(status)),
    ]


def verify_columns(s, vr) -> list[str]:
    """The time-domain columns (rollout metrics, margins, status, verdict)."""
    u = units(s.rotary)
    f, k = u["force"], u["stiff"]
    names = {"sampled_radius": "rollout_sampled_radius", "step_overshoot": "rollout_step_overshoot",
             "step_rise_time_s": "rollout_step_rise_time_s",
             "step_settling_time_s": "rollout_step_settling_time_s",
             "sine_amplitude": f"rollout_sine_amplitude_{f}",
             "sine_saturation_ratio": "rollout_sine_saturation_ratio",
             "sine_held_amplitude": f"rollout_sine_held_amplitude_{f}",
             "sine_lfb_closed_form": f"closed_form_lfb_amplitude_{f}",
             "static_error": f"rollout_static_error_{f}",
             "static_error_closed_form": f"closed_form_static_error_{f}",
             "static_error_spread": f"rollout_static_error_spread_{f}",
             "impedance": f"rollout_impedance_{k}",
             "coupled_radius": "coupled_radius",
             "coupled_worst_load_mass": "coupled_worst_load_mass_" + (
                 "kg_m2" if s.rotary else "kg"),
             "coupled_worst_stiffness": f"coupled_worst_stiffness_{k}",
             "impedance_passive": "impedance_passive_continuous",
             "sampled_passivity_min": f"sampled_passivity_min_{u['damp']}",
             "sampled_passivity_frequency_hz": "sampled_passivity_frequency_hz"}
    return ([names[m] for m in names] + [f"g_{n}" for n in vr.constraint_names]
            + ["rollout_status", "rollout_verdict"])


def cell(x) -> str:
    """One float cell: shortest round-trip text, 'nan', 'inf' or '-inf'."""
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return format_float(x)


def verify_cells(vr, index: np.ndarray) -> list[list[str]]:
    """The time-domain cells of the designs `index` (vr.index keys); 'not verified' if absent."""
    rows = []
    pos = vr.lookup(np.asarray(index, dtype=np.int64))
    keys = [m for m in vr.metrics if m != "status"]
    for p in pos:
        if p < 0:
            rows.append([""] * (len(keys) + len(vr.constraint_names)) + ["", "not verified"])
            continue
        cells = [cell(vr.metrics[k][p]) for k in keys] + [cell(x) for x in vr.margins[p]]
        failed = [n for n, x in zip(vr.constraint_names, vr.margins[p], strict=True)
                  if not x <= 0]
        verdict = "pass" if not failed else "fail: " + " ".join(failed)
        if vr.marginal is not None and vr.marginal[p].any():
            near = [n for n, m in zip(vr.constraint_names, vr.marginal[p], strict=True) if m]
            verdict += " (marginal: " + " ".join(near) + ")"
        if vr.confirmed is not None and not vr.confirmed[p]:
            verdict += " (screened)"
        rows.append(cells + [describe_status(int(vr.metrics["status"][p])), verdict])
    return rows


def grid_evals(s, index: np.ndarray) -> kernel.DesignEval:
    """The kernel's outputs of flat grid indices, in the sweep's chunk shape (padded)."""
    chunk = min(s.config["outputs"]["chunk_size"], max(s.space.size, 1))
    return kernel.evaluate_indices(s.problem, s.axes, np.asarray(index, dtype=np.int64), chunk)


def grid_rows(s, index: np.ndarray, vr=None) -> list[list[str]]:
    """Rows of grid designs (flat indices); the gains as the config lists them."""
    index = np.asarray(index, dtype=np.int64)
    e = grid_evals(s, index)
    ds = s.space
    ic, ik, i1, i2 = ds.unravel(index)
    targets = ds.gain_mode == "targets"
    tc = task_cells(s, ic, ds.k_s[ik])
    rows = [format_row(s, str(int(index[r])), int(ic[r]), ds.k_s[ik[r]],
                       s.config["gains"]["omega_c_hz"][i1[r]] if targets else ds.g1[i1[r]],
                       ds.g2[i2[r]], e.metrics[r], e.margins[r], e.status[r], tc[r])
            for r in range(index.size)]
    if vr is not None:
        rows = [a + b for a, b in zip(rows, verify_cells(vr, index), strict=True)]
    return rows


def design_rows(s, index: np.ndarray, vr=None) -> tuple[list[str], list[list[str]]]:
    """pareto.csv's header and the rows of grid designs (flat indices)."""
    return header(s, vr), grid_rows(s, index, vr)


def off_grid_rows(s, combo: np.ndarray, values: np.ndarray, verified=None) -> list[list[str]]:
    """Rows of designs off the grid (pair, values = (k_s, g1, g2), SI): the index cell is
    empty; with `verified` (a VerifyResult whose row i is design i) the time-domain cells."""
    if combo.size == 0:
        return []
    e = kernel.evaluate_designs(s.problem, combo, values)
    targets = s.space.gain_mode == "targets"
    tc = task_cells(s, combo, values[:, 0])
    rows = []
    for r in range(combo.size):
        k_s, g1, g2 = values[r]
        rows.append(format_row(s, "", int(combo[r]), k_s, g1 / TWO_PI if targets else g1, g2,
                               e.metrics[r], e.margins[r], e.status[r], tc[r]))
    if verified is not None:
        cells = verify_cells(verified, np.arange(combo.size, dtype=np.int64))
        rows = [a + b for a, b in zip(rows, cells, strict=True)]
    return rows


def write_rows_csv(path: Path, s, index: np.ndarray, block: int = 4096, vr=None,
                   off_grid: list[list[str]] | None = None) -> None:
    """A pareto.csv of grid designs `index` written block by block (memory bounded whatever
    the front size); with `off_grid` rows (with [refine]), a last column `source` says grid
    or refined and the off-grid rows follow the grid rows."""
    cols = header(s, vr)
    sourced = off_grid is not None
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow([*cols, "source"] if sourced else cols)
        for start in range(0, index.size, block):
            rows = grid_rows(s, index[start:start + block], vr)
            w.writerows([*row, "grid"] for row in rows) if sourced else w.writerows(rows)
        if off_grid and len(off_grid[0]) != len(cols):
            raise RuntimeError("refined rows do not match the grid columns")
        if sourced:
            w.writerows([*row, "refined"] for row in off_grid)


def csv_text(header_row: list[str], rows: list[list[str]]) -> str:
    """A CSV document (LF line ends) as text."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header_row)
    w.writerows(rows)
    return buf.getvalue()
