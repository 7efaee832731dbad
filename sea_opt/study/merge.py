"""A study's refinement stage: refine its front (sea_opt.refine), roll the refined designs out
with the study's time-domain checks (sea_opt.verify), merge them with the grid front, and write
the merged pareto.csv through the one row formatter (sea_opt.rows).

`s` below is a study setup (sea_opt.study.setup.Setup).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .. import kernel, quality, refine, rows
from .. import verify as verify_stage


def verify_designs(s, vs, combo: np.ndarray, values: np.ndarray):
    """The study's time-domain stage (sea_opt.verify: same scenarios, margins and seeds'
    rule) on off-grid designs. Returns a sea_opt.verify_stage.VerifyResult whose `index` is the
    row number 0 … n−1; the sensor noise of row i is seeded by (seed, grid size + i), a key
    no grid design uses."""
    t0 = time.perf_counter()
    ds = s.space
    n = int(combo.size)
    cols = verify_stage.plant_columns(s, combo, values[:, 0], values[:, 1], values[:, 2])
    keys = (ds.size + np.arange(n, dtype=np.int64)).astype(np.uint32)
    # Every row is written, so every scenario of every row is confirmed: no screen.
    st = verify_stage.screen_and_confirm(vs, cols, keys, screen=False,
                                         front_rows=lambda G, met, passed: np.arange(n))
    G = st["G"]
    return verify_stage.VerifyResult(
        mode="refined", index=np.arange(n, dtype=np.int64), metrics=st["met"], margins=G,
        constraint_names=vs.constraint_names, passed=np.all(G <= 0, axis=1), settings=vs,
        timings={"refine_verify_s": time.perf_counter() - t0}, confirmed=st["confirmed"],
        marginal=st["marginal"], screen_error_max=st["screen_error_max"], noise_keys=keys,
        screened=st["screened"])


def verify_rows(vr, rows: np.ndarray):
    """The VerifyResult of designs `rows` only, renumbered 0 … len(rows)−1."""
    return dataclasses.replace(vr, index=np.arange(rows.size, dtype=np.int64),
                   metrics={k: np.asarray(v)[rows] for k, v in vr.metrics.items()},
                   margins=vr.margins[rows], passed=vr.passed[rows],
                   confirmed=None if vr.confirmed is None else vr.confirmed[rows],
                   marginal=None if vr.marginal is None else vr.marginal[rows],
                   noise_keys=None if vr.noise_keys is None else vr.noise_keys[rows])


@dataclass
class StudyRefinement:
    """The merged front of a study: grid designs (flat indices) and refined designs.

    grid_index, grid_f: the study front's grid designs still on the merged front; combo,
    values (k_s [N/m or N m/rad], then ω_c [rad/s] and ζ_c, or K_p and K_d [s]), f: the
    refined designs on it (minimization form); verified: their time-domain VerifyResult
    (row i ↔ refined design i) when the study has [verify], else None; summary: counts and
    timings for summary.json; rejected_combo, rejected_values, rejected_verified: the refined
    designs on the closed-form merged front that the time domain rejected, and their
    VerifyResult (None without rejections).
    """

    grid_index: np.ndarray
    grid_f: np.ndarray
    combo: np.ndarray
    values: np.ndarray
    f: np.ndarray
    verified: object
    summary: dict
    sweep_front_f: np.ndarray
    rejected_combo: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    rejected_values: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    rejected_verified: object = None

    @property
    def front_f(self) -> np.ndarray:
        return np.concatenate([self.grid_f, self.f])

    def summary_for(self, ideal, nadir) -> dict:
        """The summary plus the hypervolumes of the sweep's front and of the merged front,
        both normalized by (ideal, nadir) (the sweep's grid front's, recorded as
        normalization_sweep_front), reference point 1.1, computed the same way
        (sea_opt.pareto.hypervolume: exact)."""
        out = dict(self.summary)
        if ideal is not None and self.front_f.shape[0]:
            grid = quality.normalized_hypervolume(self.sweep_front_f, ideal, nadir)
            merged = quality.normalized_hypervolume(self.front_f, ideal, nadir)
            out["hypervolume_sweep_front"] = grid
            out["hypervolume_merged_front"] = merged
            out["normalization_sweep_front"] = {"ideal": [float(x) for x in ideal],
                                                "nadir": [float(x) for x in nadir]}
            out["note"] = ("pareto.csv holds the merged front (column source); the chosen "
                           "designs, the plots, and front_size, normalization and hypervolume "
                           "of summary.json are the merged front's; the two hypervolumes here "
                           "are both normalized by the sweep's grid front "
                           "(normalization_sweep_front)")
        return out

    def line(self) -> str:
        s = self.summary
        t = s["timings"]["refine_total_s"]
        out = (f"refinement: {s['evaluations']} evaluations in {t:.2f} s, "
               f"{s['front_refined_rows']} refined + {s['front_grid_rows']} grid designs on "
               f"the merged front (pareto.csv)")
        return out + (f"\nnote: {s['hint']}" if s.get("hint") else "")


def _merge(grid_f: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the grid rows and the refined rows on the front of their union."""
    A = np.concatenate([grid_f, f])
    keep = refine.non_dominated_rows(A) if A.shape[0] else np.zeros(0, dtype=bool)
    return keep[:grid_f.shape[0]], keep[grid_f.shape[0]:]


def for_study(s, front_index: np.ndarray, front_f: np.ndarray,
              vr=None) -> StudyRefinement:
    """Refine a study (settings from its [refine] section) and merge the refined designs into
    its front (`front_index`, `front_f`: the sweep's front, after the time-domain stage when
    there is one). With [verify] on (`s.verify`), the refined designs that reach the merged
    closed-form front are rolled out with the same scenarios; those failing are dropped and
    the front merged again. Deterministic for a given study."""
    t0 = time.perf_counter()
    st = refine.settings_from_config(s.config["refine"])
    r = refine.refine(s, st)
    f, combo, values = r.archive()
    combo, values, f = _new_designs(front_f, combo, values, f)
    g_keep, r_keep = _merge(front_f, f)
    combo, values, f = combo[r_keep], values[r_keep], f[r_keep]
    # Evaluated again by the kernel pareto.csv's columns come from (a separate program):
    # a design whose margin rounds the other way there is dropped, never reported.
    recheck = np.ones(combo.size, dtype=bool)
    if combo.size:
        e = kernel.evaluate_designs(s.problem, combo, values)
        recheck = (e.status == 0) & np.all(e.margins <= 0, axis=1)
    dropped_on_recheck = int((~recheck).sum())
    if dropped_on_recheck:
        combo, values, f = combo[recheck], values[recheck], f[recheck]
        g_keep, r_keep = _merge(front_f, f)
        combo, values, f = combo[r_keep], values[r_keep], f[r_keep]
    order = np.lexsort(tuple(f[:, j] for j in range(f.shape[1] - 1, -1, -1)))
    combo, values, f = combo[order], values[order], f[order]
    rolled = _TimeDomain(on_closed_form_front=int(combo.size))
    if vr is not None and s.verify is not None and combo.size:
        rolled = _roll_out(s, front_f, combo, values, f)
        if rolled.kept is not None:
            g_keep, combo, values, f = rolled.kept
    summary = _summary(st, r, front_index, g_keep, combo, dropped_on_recheck, rolled, t0)
    return StudyRefinement(grid_index=front_index[g_keep], grid_f=front_f[g_keep],
                           combo=combo, values=values, f=f, verified=rolled.verified,
                           summary=summary, sweep_front_f=front_f, **rolled.rejected_designs)


def _new_designs(front_f: np.ndarray, combo: np.ndarray, values: np.ndarray, f: np.ndarray):
    """(combo, values, f) without the rows that repeat another's objectives: they add nothing
    to the front (several solves of one pair can take the same first step). The first of
    equal (pair, objectives) rows is kept, and a refined design equal in objectives to a grid
    design gives way to the grid row."""
    if not f.shape[0]:
        return combo, values, f
    _, first = np.unique(np.column_stack([combo, f]), axis=0, return_index=True)
    first = np.sort(first)
    combo, values, f = combo[first], values[first], f[first]
    on_grid = {tuple(row) for row in front_f.tolist()}
    new = np.array([tuple(row) not in on_grid for row in f.tolist()], dtype=bool)
    return combo[new], values[new], f[new]


@dataclass
class _TimeDomain:
    """The refined designs' rollouts: how many reached the closed-form merged front, their
    VerifyResult (the passing designs on the front), the rejections by reason, a hint, the
    rejected designs (StudyRefinement's rejected_* fields) and, after rejections, the front
    merged again as (grid mask, combo, values, f)."""

    on_closed_form_front: int
    verified: object = None
    rejected: int = 0
    rejected_by: dict = field(default_factory=dict)
    hint: str | None = None
    rejected_designs: dict = field(default_factory=dict)
    kept: tuple | None = None


def _roll_out(s, front_f: np.ndarray, combo: np.ndarray, values: np.ndarray,
              f: np.ndarray) -> _TimeDomain:
    """Roll the refined designs on the merged closed-form front out with the study's
    time-domain checks; the failing ones are dropped and the front merged again."""
    out = _TimeDomain(on_closed_form_front=int(combo.size))
    verified = verify_designs(s, s.verify, combo, values)
    passed = verified.passed
    out.rejected = rejected = int((~passed).sum())
    G = verified.margins
    rejected_by = {n: int(np.sum(~passed & (G[:, j] > 0)))
                   for j, n in enumerate(verified.constraint_names)}
    out.rejected_by = rejected_by = {n: c for n, c in rejected_by.items() if c}
    if (s.controller is None and rejected == combo.size
            and rejected_by.get("rollout_sampled_stability", 0) > rejected // 2):
        out.hint = ("every refined design failed the time domain, most of them for sampled-loop "
                    "stability, which the closed-form stage does not apply without "
                    "[controller]: set [controller] sample_rate_hz (and delay_samples, "
                    "derivative_cutoff_hz) as in [verify] so that the sweep and the refinement "
                    "apply it")
    if rejected:
        gone = np.flatnonzero(~passed)
        out.rejected_designs = dict(rejected_combo=combo[gone], rejected_values=values[gone],
                                    rejected_verified=verify_rows(verified, gone))
        combo, values, f = combo[passed], values[passed], f[passed]
        g_keep, r_keep = _merge(front_f, f)
        out.kept = (g_keep, combo[r_keep], values[r_keep], f[r_keep])
        verified = verify_rows(verified, np.flatnonzero(passed)[r_keep])
    out.verified = verified
    return out


def _summary(st, r, front_index: np.ndarray, g_keep: np.ndarray, combo: np.ndarray,
             dropped_on_recheck: int, rolled: _TimeDomain, t0: float) -> dict:
    """The refinement block of summary.json (before the hypervolumes, `summary_for`)."""
    ok = r.feasible
    verified = rolled.verified
    return {
        "settings": {k: getattr(st, k) for k in st.__dataclass_fields__},
        "problems": [x.problems for x in r.stages],
        "evaluations_per_problem": [x.steps + 1 for x in r.stages],
        "evaluations": r.evaluations,
        "pair_screen_evaluations": r.screen_evaluations,
        "start_grid_candidates": r.grid_candidates,
        "refined_feasible": int(ok.sum()),
        "refined_infeasible_dropped": int((~ok).sum()),
        "evaluated_feasible_off_grid": int(r.archive()[0].shape[0]),
        "dropped_on_recheck": dropped_on_recheck,
        "refined_on_closed_form_front": rolled.on_closed_form_front,
        "refined_rejected_by_time_domain": rolled.rejected if verified is not None else None,
        "refined_rejected_by_reason": rolled.rejected_by if verified is not None else None,
        "front_size_grid": int(front_index.size),
        "front_size_merged": int(g_keep.sum() + combo.size),
        "front_grid_rows": int(g_keep.sum()),
        "front_refined_rows": int(combo.size),
        "hint": rolled.hint,
        "timings": {**{k: float(v) for k, v in r.seconds.items()},
                    **(verified.timings if verified is not None else {}),
                    "refine_total_s": time.perf_counter() - t0},
    }


def refined_rows(s, rr: StudyRefinement, vr=None) -> list[list[str]]:
    """pareto.csv rows of the refined designs (sea_opt.rows.off_grid_rows): the index is
    empty (off the grid), the design variables are the refined values in user units."""
    return rows.off_grid_rows(s, rr.combo, rr.values, rr.verified if vr is not None else None)


def write_pareto(path, s, rr: StudyRefinement, vr=None, block: int = 4096) -> None:
    """pareto.csv of the merged front: pareto.csv's columns plus `source` (grid or
    refined); grid rows first (by flat index), then refined rows (by objectives)."""
    rows.write_rows_csv(path, s, rr.grid_index, block, vr, off_grid=refined_rows(s, rr, vr))


def write_rejected(path, s, rr: StudyRefinement, grid_index: np.ndarray, vr,
                   block: int = 4096) -> None:
    """time_domain_rejected.csv with [refine]: the closed-form front's grid designs
    `grid_index` and the refined designs on the closed-form merged front that the time domain
    rejected, in pareto.csv's columns (`source` included); grid rows first."""
    off = rows.off_grid_rows(s, rr.rejected_combo, rr.rejected_values, rr.rejected_verified) \
        if rr.rejected_verified is not None else []
    rows.write_rows_csv(path, s, grid_index, block, vr, off_grid=off)
