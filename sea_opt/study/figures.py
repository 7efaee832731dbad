"""A design-sweep study's figures and report data: what sea_opt.plots draws (the sweep, the
k_s intervals, the chosen designs, the [task] and, with [verify], the time-domain responses of
the chosen designs, whose trajectories are rolled out here) and report_points.json."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import report, verify_trajectories
from ..plots import study as plots_study
from ..plots import task as plots_task
from ..plots.drawing import Batch
from ..progress import Progress
from ..report import points as report_points
from .chosen import ChosenDesigns, choose, grid_design_values
from .setup import Setup

if TYPE_CHECKING:
    from .outputs import Outcome


def draw(tmp: Path, s: Setup, o: Outcome, task_results, quiet: bool) -> list[str]:
    """Draw every figure into `tmp`, write report_points.json; the figure files (and
    report.html, built once summary.json is in). The figures are queued to the drawing
    process (sea_opt.plots.drawing) as soon as their data are ready; this process rolls out
    the chosen designs' trajectories, writes report_points.json, then draws what is left."""
    drawing = Progress(f"{s.config['study']['name']}: plots", quiet=quiet)
    res, refined = o.res, o.refined
    with Batch() as batch:
        if refined is None:
            plots = plots_study.draw_all(tmp, s, res, o.intervals, o.chosen, o.curves,
                                         draw=batch.add)
        else:
            plots = plots_study.draw_all(tmp, s, res, o.intervals, o.chosen, o.curves,
                                         front_f=refined.grid_f, refined_f=refined.f,
                                         draw=batch.add)
        if task_results is not None:
            plots += plots_task.draw_all(tmp, task_results, draw=batch.add)
        report_traj = (None, [])
        if o.vr is not None:
            verify_plots, report_traj = _time_domain_figures(tmp, s, o, batch)
            plots += verify_plots
        report_points.write(tmp, s, res, *report_traj,
                            vs=s.verify if o.vr is not None else None)
        # leaving the block draws here what the process has not taken, waits for the rest
    plots.append(report.REPORT_FILE)  # built from the folder once summary.json is in
    drawing.close()
    return plots


def _time_domain_figures(tmp: Path, s: Setup, o: Outcome, batch: Batch
                         ) -> tuple[list[str], tuple]:
    """The time-domain figures of the chosen designs (and of the closed-form knee when the
    time domain rejected it); (figure files, (the front's grid-design trajectories for
    report.html, their flat indices as text))."""
    vr, refined, res = o.vr, o.refined, o.res
    shown = _shown_designs(s, vr, o.chosen, refined)
    cf_picks = choose(o.cf_front_f, s.objectives)
    if cf_picks:
        knee = int(o.cf_front[cf_picks[0][1]])
        p = vr.lookup(np.array([knee]))[0]
        if p >= 0 and not vr.passed[p] and knee not in o.chosen.index:
            kc, kv = grid_design_values(s.space, np.array([knee]))
            shown.append(_Shown("closed-form knee", knee, int(kc[0]), kv[0], knee,
                                _grid_check(vr, knee)))
    shown_index = np.array([d.index for d in shown], dtype=np.int64)
    # One batch of trajectories: the drawn designs, then the front's grid designs
    # (report.html shows them on click).
    extra = res.front_index[:report_points.ROLLOUT_CAP]
    ec, ev = grid_design_values(s.space, extra)
    traj_all = verify_trajectories.design_trajectories(
        s, s.verify, np.concatenate([[d.combo for d in shown], ec]).astype(np.int64),
        np.concatenate([np.array([d.values for d in shown]).reshape(-1, 3), ev]),
        np.concatenate([[d.key for d in shown], extra]).astype(np.uint32))
    traj = report_points.take(traj_all, slice(0, len(shown)))
    report_traj = (report_points.take(traj_all, slice(len(shown), None)),
                   [str(int(i)) for i in extra])
    # With [refine], a chosen design may be off the grid: its verdict is the
    # refined rollout's (same scenarios, its own noise key).
    checks = note = None
    if refined is not None:
        checks = [d.check for d in shown]
        rs = refined.summary
        note = (f"refined on the merged front: {rs['refined_on_closed_form_front']}\n"
                f"rolled out, {rs['refined_rejected_by_time_domain'] or 0} rejected")
    names = [plots_study.design_name(s, d.label, d.combo, d.values[0]) for d in shown]
    plots = plots_study.draw_verify(tmp, s, vr, o.cf_front, names, shown_index, traj,
                                    checks=checks, note=note, draw=batch.add)
    return plots, report_traj


@dataclass(frozen=True)
class _Shown:
    """A design drawn in verify_responses.png: label, flat index (−1 off the grid), pair,
    values (k_s, g1, g2; SI), noise key, and (identification, failing rollout margins)."""

    label: str
    index: int
    combo: int
    values: np.ndarray
    key: int
    check: tuple[str, list[str]]



def _failing(names, margins) -> list[str]:
    return [n.removeprefix("rollout_") for n, g in zip(names, margins, strict=True)
            if not g <= 0]


def _grid_check(vr, index: int) -> tuple[str, list[str]]:
    p = int(vr.lookup(np.array([index], dtype=np.int64))[0])
    if p < 0:
        return f"index {index}", ["not verified"]
    return f"index {index}", _failing(vr.constraint_names, vr.margins[p])


def _shown_designs(s: Setup, vr, chosen: ChosenDesigns, refined) -> list[_Shown]:
    """The chosen designs as drawn by the time-domain figures: a grid design with its flat
    index as noise key and vr's verdict; an off-grid one with the key and verdict of its
    refined rollout (sea_opt.refine.StudyRefinement.verified), so the drawn trajectory is the
    one judged."""
    out = []
    for q, lab in enumerate(chosen.labels):
        i = int(chosen.index[q])
        if i >= 0:
            key, check = i, _grid_check(vr, i)
        else:
            r = int(chosen.refined_row[q])
            rv = refined.verified if refined is not None else None
            if rv is None:  # not rolled out (cannot happen while [verify] is on): said so
                key, check = 0, (f"refined, row {chosen.row[q] + 1} of pareto.csv",
                                 ["not verified"])
            else:
                key = int(rv.noise_keys[r])
                check = (f"refined, row {int(chosen.row[q]) + 1} of pareto.csv",
                         _failing(rv.constraint_names, rv.margins[r]))
        out.append(_Shown(lab, i, int(chosen.combo[q]), chosen.values[q], key, check))
    return out
