"""A design-sweep study's results folder: pareto.csv (the one row formatter, sea_opt.rows),
time_domain_rejected.csv, ks_intervals.csv, candidates.parquet, the [task] outputs, the
figures and report.html, summary.json; written into a temporary folder that replaces the
results folder atomically. Also the closing lines `sea-opt run` prints. Nothing is computed
here but the rows' formatting."""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import infeasibility, report
from ..io import atomic_directory
from ..objectives import OBJECTIVES
from ..results import config_hash, json_safe, versions
from ..rows import design_rows, write_rows_csv
from ..sweep import METRIC_NAMES, SweepResult, design_space_hash, rss
from . import figures, merge, spring_rollout, task_outputs
from .chosen import ChosenDesigns
from .intervals import IntervalTable, interval_summary, intervals_csv
from .setup import Setup


@dataclass
class Outcome:
    """What the stages of a design-sweep study found, stage by stage (sea_opt.study.pipeline):
    the sweep's result (its front the verified front with [verify]); the closed-form front
    (cf_front, cf_front_f) and the time-domain result and summary; the refinement merged
    into the front; the k_s intervals; pareto.csv's header, the front it holds (front_f) and
    its chosen designs with their curves; the front's normalization, hypervolume and the
    sweep front's normalization; why nothing is feasible (None when something is)."""

    res: SweepResult
    want_parquet: bool = False
    cf_front: np.ndarray | None = None
    cf_front_f: np.ndarray | None = None
    vr: object = None
    verify_summary: dict | None = None
    refined: merge.StudyRefinement | None = None
    intervals: IntervalTable | None = None
    header: list[str] = dataclasses.field(default_factory=list)
    front_f: np.ndarray | None = None
    chosen: ChosenDesigns | None = None
    curves: dict | None = None
    ideal: np.ndarray | None = None
    nadir: np.ndarray | None = None
    hv: float = 0.0
    grid_ideal: np.ndarray | None = None
    grid_nadir: np.ndarray | None = None
    nothing: dict | None = None


@dataclass(frozen=True)
class StageTimes:
    """perf_counter marks [s]: the study's start, the end of refinement, the start of the
    outputs; and the peak resident memory before the outputs [MiB]."""

    start: float
    post: float
    plots: float
    rss_post: float


def write_results(out_dir: Path, s: Setup, o: Outcome, times: StageTimes, quiet: bool) -> None:
    """Write every output into a temporary folder that then replaces `out_dir`."""
    with atomic_directory(out_dir, s.config["study"]["name"], "design-sweep") as tmp:
        write_tables(tmp, s, o)
        task_block = task_results = None
        if s.space.task is not None:  # the [task] outputs (sea_opt.study.task_outputs)
            task_results, task_block = task_outputs.write(tmp, s, o.chosen)
            rolled = spring_rollout.write(tmp, s, o.chosen, task_results.spring)
            if rolled is not None:  # the designed springs in the time domain
                task_block["nonlinear_spring_rollout"] = rolled
        plots = []
        if s.config["outputs"]["plots"]:
            plots = figures.draw(tmp, s, o, task_results, quiet)
        t_end = time.perf_counter()
        summary = study_summary(s, o, plots, times, t_end)
        if task_block is not None:
            summary["task"] = task_block
        (tmp / "summary.json").write_text(json.dumps(json_safe(summary), indent=2) + "\n",
                                          encoding="utf-8")
        if s.config["outputs"]["plots"]:
            report.build(tmp)


def write_tables(tmp: Path, s: Setup, o: Outcome) -> None:
    """pareto.csv, time_domain_rejected.csv, ks_intervals.csv and candidates.parquet."""
    res, vr, refined = o.res, o.vr, o.refined
    if refined is None:
        write_rows_csv(tmp / "pareto.csv", s, res.front_index, vr=vr)
    else:
        merge.write_pareto(tmp / "pareto.csv", s, refined, vr)
    if vr is not None:
        # The closed-form front's designs the time domain rejected, with the reasons.
        # With [refine], also the refined designs the time domain rejected (column source).
        rej = vr.index[~vr.passed]
        rej = rej[np.isin(rej, o.cf_front)]
        if refined is None:
            write_rows_csv(tmp / "time_domain_rejected.csv", s, rej, vr=vr)
        else:
            merge.write_rejected(tmp / "time_domain_rejected.csv", s, refined, rej, vr)
    if o.intervals is not None:
        (tmp / "ks_intervals.csv").write_text(intervals_csv(o.intervals, s.rotary),
                                              encoding="utf-8")
    if o.want_parquet:
        write_parquet(tmp / "candidates.parquet", s, res)


def study_summary(s: Setup, o: Outcome, plots: list[str], times: StageTimes,
                  t_end: float) -> dict:
    """summary.json (before json_safe)."""
    res, refined = o.res, o.refined
    return {
        "study": s.config["study"]["name"],
        "config": json_safe(s.config), "config_hash": config_hash(json_safe(s.config)),
        "design_space_sha256": design_space_hash(
            s.space, s.config["parts"]["peak_current_A"]),
        "versions": versions(),
        "devices": res.devices, "resumed_from_candidate": res.resumed_from,
        "candidates": res.n, "valid": res.n_valid, "feasible": res.n_feasible,
        "violations": res.violations, "sole_violations": res.sole_violations,
        "front_size": int(o.front_f.shape[0]),
        **({} if o.nothing is None else {"nothing_feasible": o.nothing}),
        "objectives": {n: {"sense": OBJECTIVES[n][0], "unit": OBJECTIVES[n][1]}
                       for n in s.objectives},
        "normalization": None if o.ideal is None else {
            "ideal": [float(x) for x in o.ideal], "nadir": [float(x) for x in o.nadir],
            "note": "minimization form (maximized objectives negated); ideal and nadir "
                    "are the front's extremes; reference point 1.1"
                    + ("" if refined is None else
                       "; the front is the merged front of pareto.csv (grid and refined "
                       "rows)")},
        "hypervolume": o.hv, "hypervolume_std_error": 0.0,
        "hypervolume_method": "exact",
        "chosen": _flag_doubtful(s, _chosen_entries(s, o.chosen, o.header, o.vr, refined)),
        "doubtful_parts": s.doubtful or {},
        "ks_intervals": interval_summary(o.intervals),
        "plots": plots,
        "refinement": refined.summary_for(o.grid_ideal, o.grid_nadir)
        if refined is not None else "not run: set [refine] enabled = true",
        "time_domain": o.verify_summary if o.verify_summary is not None else
        "not run: add a [verify] section to roll out the closed-form-feasible designs",
        "sampled_loop_stability": (
            "applied: spectral radius of the linear sampled loop < 1 at "
            f"{s.controller.sample_rate_hz:g} Hz (sea_opt.rollout)" if s.controller is not None
            else "not applied: set [controller] sample_rate_hz to apply it"),
        "timings": {**res.timings, "post_s": times.plots - times.post,
                    "plots_s": t_end - times.plots, "total_s": t_end - times.start,
                    "peak_rss_mib_after_post": times.rss_post,
                    "peak_rss_mib_after_plots": rss()},
    }


def _flag_doubtful(s: Setup, entries: list[dict]) -> list[dict]:
    """A chosen design whose motor or transmission carries a catalog doubt gets `doubtful`
    (part name → note); designs built from undoubted parts have no such key."""
    notes = s.doubtful or {}
    for e in entries:
        parts = (e["row"]["motor"], e["row"]["transmission"])
        doubts = {p: notes[p] for p in parts if p in notes}
        if doubts:
            e["doubtful"] = doubts
    return entries


def _chosen_entries(s: Setup, chosen: ChosenDesigns, header: list[str], vr,
                    refined) -> list[dict]:
    """summary.json → chosen: label, flat index (None off the grid), the row in pareto.csv's
    columns; with [refine] also `source` (grid or refined, as pareto.csv's last column)."""
    grid_rows = iter(design_rows(s, chosen.index[chosen.on_grid], vr)[1])
    if refined is None:
        return [{"label": lab, "index": int(i), "row": dict(zip(header, next(grid_rows),
                                                                strict=True))}
                for lab, i in zip(chosen.labels, chosen.index, strict=True)]
    sel = chosen.refined_row[~chosen.on_grid]
    sub = dataclasses.replace(refined, combo=refined.combo[sel], values=refined.values[sel],
                              f=refined.f[sel], verified=None if refined.verified is None
                              else merge.verify_rows(refined.verified, sel))
    refined_rows = iter(merge.refined_rows(s, sub, vr))
    out = []
    for lab, i in zip(chosen.labels, chosen.index, strict=True):
        source = "grid" if i >= 0 else "refined"
        row = next(grid_rows) if i >= 0 else next(refined_rows)
        out.append({"label": lab, "index": int(i) if i >= 0 else None, "source": source,
                    "row": dict(zip([*header, "source"], [*row, source], strict=True))})
    return out


def closing_lines(s: Setup, o: Outcome, out_dir: Path, checkpoint_path: Path) -> list[str]:
    """What `sea-opt run` prints when the study is done."""
    res, refined, intervals = o.res, o.refined, o.intervals
    lines = [
        f"{s.config['study']['name']}: {res.n} candidates, {res.n_valid} valid, "
        f"{res.n_feasible} feasible; Pareto front {o.front_f.shape[0]} designs "
        + ("" if refined is None else
           f"(merged: {refined.grid_index.size} grid + {refined.combo.size} refined) ")
        + f"(hypervolume {o.hv:.4g})",
        "removed by (any violation): " + ", ".join(
            f"{k} {v}" for k, v in res.violations.items() if v),
        f"results and plots in {out_dir}/",
    ]
    if o.nothing is not None:
        lines[2:2] = infeasibility.lines(o.nothing)
    if s.doubtful:
        lines.insert(-1, f"doubtful datasheet values in {len(s.doubtful)} swept part(s) "
                         "(summary.json doubtful_parts; chosen designs flag theirs)")
    if res.resumed_from:
        lines.insert(1, f"resumed from {checkpoint_path} at candidate {res.resumed_from}")
    if o.verify_summary is not None:
        v = o.verify_summary
        lines.insert(2, f"time domain: {v['verified']} designs rolled out ({v['mode']}), "
                        f"{v['rejected']} rejected: " + (", ".join(
                            f"{k} {n}" for k, n in v["rejected_by_reason"].items()) or "none")
                     + f"; front {v['closed_form_front_size']} -> "
                       f"{v['front_size_after_time_domain']}")
    if refined is not None:
        lines.insert(2, refined.line())
    if intervals is not None:
        open_rows = [r for r in intervals.rows if not r["empty"]]
        lines.insert(2, f"k_s intervals: {len(open_rows)} of {len(intervals.rows)} "
                        "(motor, transmission, omega_c, zeta_c) open (ks_intervals.csv)")
    return lines


def write_parquet(path: Path, s: Setup, res: SweepResult) -> None:
    """Every candidate's flat index, status, metrics and margins (candidates.parquet)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    c = res.candidates
    cols = {"index": c["index"], "status": c["status"]}
    for j, n in enumerate(METRIC_NAMES):
        cols[n] = c["metrics"][:, j]
    for j, n in enumerate(s.constraint_names):
        cols[f"g_{n}"] = c["margins"][:, j]
    pq.write_table(pa.table(cols), path)
