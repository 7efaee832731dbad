"""The chosen designs of a study's front (the knee point and the best design per
objective) and their curves; computed here, drawn by sea_opt.plots."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import model, pareto, space
from .._types import TWO_PI
from ..hardware import Plant
from .setup import Setup


def choose(front_f: np.ndarray, names: tuple[str, ...]) -> list[tuple[str, int]]:
    """(label, row in front) for the knee point (closest to the ideal in normalized
    objectives) and the best row per objective, without repeats."""
    if front_f.shape[0] == 0:
        return []
    ideal, nadir = front_f.min(axis=0), front_f.max(axis=0)
    z = pareto.normalize(front_f, ideal, nadir)
    picks = [("knee", int(np.argmin(np.linalg.norm(z, axis=1))))]
    for j, n in enumerate(names):
        # Best in objective j; ties broken by the smallest normalized sum.
        r = int(np.lexsort((z.sum(axis=1), front_f[:, j]))[0])
        picks.append((f"best {n.replace('_', ' ')}", r))
    out, seen = [], set()
    for label, r in picks:
        if r not in seen:
            seen.add(r)
            out.append((label, r))
    return out


@dataclass(frozen=True)
class ChosenDesigns:
    """The chosen designs of a front whose rows are grid designs, then (with [refine])
    off-grid ones: one entry per label (knee, best per objective).

    labels: the `choose` labels; row: row in the front; combo: (motor, transmission) pair
    index; values (n × 3): k_s [N/m or N m/rad], then ω_c [rad/s] and ζ_c, or K_p and
    K_d [s] (the study's gain mode); index: flat grid index, −1 for an off-grid design;
    refined_row: row among the front's off-grid designs (sea_opt.refine.StudyRefinement's
    combo, values, verified), −1 for a grid design; f: objectives, minimization form.
    """

    labels: tuple[str, ...]
    row: np.ndarray
    combo: np.ndarray
    values: np.ndarray
    index: np.ndarray
    refined_row: np.ndarray
    f: np.ndarray

    @property
    def on_grid(self) -> np.ndarray:
        return self.index >= 0


def grid_design_values(ds: space.DesignSpace, index: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(pair index, values (n × 3): k_s, g1, g2 in SI) of flat grid indices."""
    ic, ik, i1, i2 = ds.unravel(np.asarray(index, dtype=np.int64))
    return (np.asarray(ic, dtype=np.int64),
            np.stack([ds.k_s[ik], ds.g1[i1], ds.g2[i2]], axis=1).reshape(-1, 3))


def chosen_designs(s: Setup, front_f: np.ndarray, grid_index: np.ndarray,
                   refined_combo: np.ndarray | None = None,
                   refined_values: np.ndarray | None = None) -> ChosenDesigns:
    """`choose` on a front of grid rows (flat indices `grid_index`, first) and off-grid rows
    (`refined_combo`, `refined_values`, after them), rows of `front_f` in that order; the
    picks as (pair, values) for everything computed from them. O(front) (the choice itself
    is a few passes over front_f)."""
    n_grid = int(grid_index.size)
    if refined_combo is None:
        refined_combo = np.empty(0, dtype=np.int64)
        refined_values = np.empty((0, 3))
    if front_f.shape[0] != n_grid + refined_combo.size:
        raise ValueError(f"front_f has {front_f.shape[0]} rows, expected {n_grid} grid + "
                         f"{refined_combo.size} off-grid rows")
    picks = choose(front_f, s.objectives)
    rows = np.array([r for _, r in picks], dtype=np.int64)
    on_grid = rows < n_grid
    index = np.full(rows.size, -1, dtype=np.int64)
    index[on_grid] = np.asarray(grid_index, dtype=np.int64)[rows[on_grid]]
    refined_row = np.where(on_grid, -1, rows - n_grid).astype(np.int64)
    gc, gv = grid_design_values(s.space, index[on_grid])
    combo = np.zeros(rows.size, dtype=np.int64)
    values = np.zeros((rows.size, 3))
    combo[on_grid], values[on_grid] = gc, gv
    off = ~on_grid
    combo[off] = np.asarray(refined_combo, dtype=np.int64)[refined_row[off]]
    values[off] = np.asarray(refined_values, dtype=np.float64)[refined_row[off]]
    return ChosenDesigns(labels=tuple(lab for lab, _ in picks), row=rows, combo=combo,
                         values=values, index=index, refined_row=refined_row,
                         f=front_f[rows].reshape(rows.size, front_f.shape[1]))


def design_curves(s: Setup, index: np.ndarray, freq_hz: np.ndarray) -> dict[str, np.ndarray]:
    """|G_cl(jω)|, |Z(jω)| and F_l,max(ω) of grid designs (flat indices) on a frequency grid
    [Hz]; see `design_curves_at`."""
    combo, values = grid_design_values(s.space, index)
    return design_curves_at(s, combo, values, freq_hz)


def design_curves_at(s: Setup, combo: np.ndarray, values: np.ndarray,
                     freq_hz: np.ndarray) -> dict[str, np.ndarray]:
    """|G_cl(jω)| [-], |Z(jω)| [N/m or N m/rad] and F_l,max(ω) [N or N m] of designs given as
    (pair index, values = (k_s, g1, g2), SI, the study's gain mode), grid or off-grid, on a
    frequency grid [Hz] (rows: designs, columns: frequencies)."""
    ds = s.space
    a = ds.combo_arrays
    ic = np.asarray(combo, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64).reshape(-1, 3)

    def col(x):  # designs down the rows, frequencies across: plain broadcasting, no compile
        return np.asarray(x, dtype=np.float64).reshape(-1, 1)

    m_m, k_series = space.lumped_at(a, ic, values[:, 0])
    plant = Plant(m_m=col(m_m), b_m=col(a["b_m"][ic]), k_s=col(k_series),
                  F_sat=col(a["F_sat"][ic]), V_sat=col(a["V_sat"][ic]))
    gains = model.gains_for(plant, col(values[:, 1]), col(values[:, 2])) \
        if ds.gain_mode == "targets" else model.Gains(K_p=col(values[:, 1]),
                                                      K_d=col(values[:, 2]))
    g = model.groups(plant, gains)
    w = np.asarray(freq_hz, dtype=np.float64).reshape(1, -1) * TWO_PI
    gcl = np.asarray(model.closed_loop(1j * w, plant, gains))
    z = np.abs(np.asarray(model.impedance(1j * w, plant, gains)))
    lfb = np.asarray(plant.F_sat * model.lfb_ratio(w / np.asarray(g.omega_n),
                                                   np.asarray(g.B_emf)))
    return {"freq_hz": freq_hz, "gcl": np.abs(gcl), "gcl_phase_deg": np.degrees(np.angle(gcl)),
            "impedance": z, "lfb_force": lfb}
