"""The designed springs of a [task] study with [verify], rolled out in the time domain.

sea_opt.study.task_outputs designs, for the pair of the knee design, the energy-minimal
nonlinear spring (a torque-deflection table) and the best linear spring of the same convex
problem (sea_opt.nonlinear_spring). Here both run through every [verify] scenario with the
knee design's gain targets (or K_p, K_d in grid mode) and the study's backlash:

- the spring's table, in series with the transmission's stiffness, is the rollouts' spring
  (sea_opt.verify_drivetrain); the linear spring runs as its (linear) table too, so both
  go through one program;
- the plant's k_s, from which the gains follow (eqs 19-20) and which the sampled-loop
  spectral radius, the passivity check and a deflection sensor's force quantum use, is the
  table's small-signal stiffness (mean of the slopes either side of zero,
  sea_opt.spring_table.small_signal_stiffness) in series with the transmission;
- every scenario of both springs is confirmed (float64, verify.reference_substeps,
  verify.reference_runs runs; sea_opt.confirm), so the verdicts do not depend on
  verify.substeps.

Output: nonlinear_spring_rollout.csv (one row per spring) and a summary.json block. Units: SI
(rotary N m, rad).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import verify as verify_stage
from .. import verify_drivetrain
from ..io import csv_text, format_float
from ..spring_table import SpringTable, small_signal_stiffness

SPRINGS = ("nonlinear", "linear")


def _table(design) -> SpringTable:
    """The design's table; the knot at zero torque at exactly zero deflection (the problem's
    constraint, which the solver meets to its tolerance only)."""
    d = np.array(design.deflection_knots, dtype=float)
    tq = np.asarray(design.torque_knots, dtype=float)
    d[tq == 0.0] = 0.0
    return SpringTable(d, tq)


def rollout(s, chosen, spring: dict | None) -> dict | None:
    """Rollout rows of the designed springs (None without [verify], without a solved
    spring design, or when no chosen design sits on the spring's pair)."""
    vs = s.verify
    if vs is None or spring is None:
        return None
    designs = [spring[name] for name in SPRINGS]
    if not all(d.status.startswith("optimal") for d in designs):
        return None
    pair = int(spring["pair"])
    on_pair = np.flatnonzero(np.asarray(chosen.combo) == pair)
    if on_pair.size == 0:
        return None
    j = int(on_pair[0])
    a = s.space.combo_arrays
    k_t = np.asarray(a["k_t"], float)
    tables = [_table(d) for d in designs]
    k_small = np.array([small_signal_stiffness(t) for t in tables])
    combo = np.full(len(tables), pair, dtype=np.int64)
    g1 = np.full(len(tables), chosen.values[j, 1])
    g2 = np.full(len(tables), chosen.values[j, 2])
    cols = verify_stage.plant_columns(s, combo, k_small, g1, g2)
    dt = vs.drivetrain or verify_drivetrain.DrivetrainSettings(
        np.zeros(len(s.space.combos)), None, "none")
    cols.update(verify_drivetrain.columns(
        dt, k_t, combo, tables=[verify_drivetrain.series_table(t, float(k_t[pair]))
                                for t in tables]))
    keys = np.arange(len(tables), dtype=np.uint32)
    every = np.arange(len(tables))
    st = verify_stage.screen_and_confirm(vs, cols, keys, screen=False,  # all confirmed
                                         front_rows=lambda G, met, passed: every)
    G = st["G"]
    rows = []
    for i, name in enumerate(SPRINGS):
        row = {"spring": name, "motor": s.space.combos[pair].motor,
               "transmission": s.space.combos[pair].transmission,
               "k_s_small_signal": float(k_small[i]), "k_plant": float(cols["k_s"][i]),
               "K_p": float(cols["K_p"][i]), "K_d_s": float(cols["K_d"][i]),
               "backlash": float(cols[verify_drivetrain.BACKLASH_COLUMN][i])}
        row.update({m: float(st["met"][m][i]) for m in verify_stage.METRIC_COLUMNS
                    if m != "status"})
        row.update({f"g_{n}": float(G[i, c]) for c, n in enumerate(vs.constraint_names)})
        row["confirmed"] = bool(st["confirmed"][i])
        row["verdict"] = "pass" if np.all(G[i] <= 0) else "fail"
        rows.append(row)
    return {"rows": rows, "design_label": chosen.labels[j]}


def _header(rotary: bool) -> dict[str, str]:
    k, x = ("N_m_per_rad", "rad") if rotary else ("N_per_m", "m")
    return {"k_s_small_signal": f"k_s_small_signal_{k}", "k_plant": f"k_plant_{k}",
            "backlash": f"backlash_{x}"}


def write(out: Path, s, chosen, spring: dict | None) -> dict | None:
    """Write nonlinear_spring_rollout.csv; return the summary.json block (or None)."""
    r = rollout(s, chosen, spring)
    if r is None:
        return None
    rows = r["rows"]
    rename = _header(s.rotary)
    header = [rename.get(k, k) for k in rows[0]]
    cells = [[v if isinstance(v, str) else str(v).lower() if isinstance(v, bool)
              else format_float(v) if np.isfinite(v) else repr(float(v))
              for v in row.values()] for row in rows]
    (out / "nonlinear_spring_rollout.csv").write_text(
        csv_text([list(col) for col in zip(*([header] + cells), strict=True)]),
        encoding="utf-8")
    return {"file": "nonlinear_spring_rollout.csv", "gains_of": r["design_label"],
            "verdicts": {row["spring"]: row["verdict"] for row in rows},
            "note": ("both designed springs (tables, in series with the transmission) "
                     "through every [verify] scenario with the study's backlash, confirmed in "
                     "float64 at verify.reference_substeps; gains and the linear checks use "
                     "each table's small-signal stiffness in series with the transmission")}
