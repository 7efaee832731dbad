"""The design-sweep study (`sea-opt run`, kind = 'design-sweep') as a sequence of stages:
setup → the streaming sweep (sea_opt.sweep) → the time-domain stage (sea_opt.verify) →
refinement merged into the front (merge) → k_s intervals, chosen designs and their curves,
the front's hypervolume → the results folder (outputs), replaced atomically.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import checkpoint as ckpt
from .. import infeasibility, jobsize, quality, verify_summary
from .. import verify as verify_stage
from ..errors import ConfigError
from ..plots import drawing
from ..progress import Progress
from ..results import StudySummary
from ..rows import design_rows
from ..sweep import Checkpointing, SweepResult, rss, run_sweep
from . import merge
from .chosen import chosen_designs, design_curves_at
from .intervals import ks_intervals
from .outputs import Outcome, StageTimes, closing_lines, write_results
from .setup import Setup, setup, time_estimate_s

CURVE_FREQUENCIES_HZ = (0.1, 1000.0, 400)
"""The chosen designs' curves: 400 log-spaced frequencies from 0.1 Hz to 1 kHz."""


def run_sweep_study(config: dict, path: Path, out_dir: Path, quiet: bool = False,
                    resume: bool = False) -> StudySummary:
    """The `sea-opt run` job for kind = 'design-sweep'. Results replace `out_dir` atomically.

    The sweep checkpoints to `<out_dir>.checkpoint.npz` every outputs.checkpoint_interval_s;
    resume=True continues from it (see docs/scaling.md); it is removed once results are in."""
    t_start = time.perf_counter()
    s = setup(config, path)
    if s.config["outputs"]["plots"]:
        drawing.start()  # the drawing process imports matplotlib while the sweep runs
    want_parquet = check_job(s, path, quiet)
    ck = Checkpointing(path=ckpt.path_for(out_dir),
                       interval_s=s.config["outputs"]["checkpoint_interval_s"], resume=resume)
    res = sweep_stage(s, ck, want_parquet, quiet)
    o = Outcome(res=res, want_parquet=want_parquet)
    time_domain_stage(s, o, quiet)
    post = Progress(f"{s.config['study']['name']}: post-processing (refine, k_s intervals, "
                    "chosen designs)", quiet=quiet)
    refine_stage(s, o)
    t_post = time.perf_counter()  # post_s excludes the time-domain stage (timed above)
    o.intervals = ks_intervals(s)
    choice_stage(s, o)
    front_quality_stage(s, o)
    post.close()
    times = StageTimes(start=t_start, post=t_post, plots=time.perf_counter(), rss_post=rss())
    write_results(out_dir, s, o, times, quiet)
    ck.path.unlink(missing_ok=True)
    return StudySummary(out_dir=out_dir, lines=closing_lines(s, o, out_dir, ck.path))


def check_job(s: Setup, path: Path, quiet: bool) -> bool:
    """Say when the job looks long; refuse a candidates.parquet over its size cap. Returns
    whether candidates.parquet is written."""
    estimate_s, how = time_estimate_s(s)
    jobsize.note_if_long(f"{s.config['study']['name']} ({how})", estimate_s, quiet)
    o = s.config["outputs"]
    if o["candidates_parquet"] and s.space.size > o["candidates_parquet_max"]:
        raise ConfigError(f"{path}: outputs.candidates_parquet with {s.space.size} candidates "
                          f"exceeds outputs.candidates_parquet_max = {o['candidates_parquet_max']}")
    return o["candidates_parquet"]


def sweep_stage(s: Setup, ck: Checkpointing, want_parquet: bool, quiet: bool) -> SweepResult:
    """Every candidate through the closed-form kernel (checkpointed); the feasible indices
    are kept for the time-domain stage when there is one."""
    vs = s.verify
    return run_sweep(s, quiet=quiet, keep_candidates=want_parquet,
                     collect_feasible=vs.max_candidates if vs is not None else 0, checkpoint=ck)


def time_domain_stage(s: Setup, o: Outcome, quiet: bool) -> None:
    """With [verify]: roll the closed-form-feasible designs out; the front becomes the
    verified front (the closed-form one is kept as o.cf_front, o.cf_front_f)."""
    res = o.res
    o.cf_front, o.cf_front_f = res.front_index, res.front_f
    if s.verify is None:
        return
    o.vr = verify_stage.verify(s, s.verify, res.feasible_index, o.cf_front, quiet=quiet)
    res.front_index, res.front_f = verify_stage.verified_front(s, o.vr)
    o.verify_summary = verify_summary.summary(s, o.vr, o.cf_front, res.front_index)
    res.timings.update(o.vr.timings)


def refine_stage(s: Setup, o: Outcome) -> None:
    """With [refine] enabled: gradient refinement merged into the front pareto.csv holds."""
    if s.config["refine"]["enabled"]:
        o.refined = merge.for_study(s, o.res.front_index, o.res.front_f, o.vr)


def choice_stage(s: Setup, o: Outcome) -> None:
    """The chosen designs of the front pareto.csv holds (the grid front, or with [refine]
    the merged front: grid rows first, then refined rows) and their curves."""
    res, refined = o.res, o.refined
    o.header, _ = design_rows(s, res.front_index[:0], o.vr)
    if refined is None:
        o.front_f = res.front_f
        o.chosen = chosen_designs(s, o.front_f, res.front_index)
    else:
        o.front_f = refined.front_f
        o.chosen = chosen_designs(s, o.front_f, refined.grid_index, refined.combo,
                                  refined.values)
    freq = np.geomspace(*CURVE_FREQUENCIES_HZ)
    o.curves = design_curves_at(s, o.chosen.combo, o.chosen.values, freq) \
        if o.chosen.row.size else None


def front_quality_stage(s: Setup, o: Outcome) -> None:
    """The front's normalization and exact hypervolume (one dispatch for the grid front and
    the merged front alike; the refinement block keeps the sweep front's normalization),
    and why nothing is feasible when the front is empty."""
    front_f, res = o.front_f, o.res
    o.ideal = front_f.min(axis=0) if front_f.size else None
    o.nadir = front_f.max(axis=0) if front_f.size else None
    o.hv = quality.normalized_hypervolume(front_f, o.ideal, o.nadir) if front_f.shape[0] \
        else 0.0
    o.grid_ideal = res.front_f.min(axis=0) if res.front_f.size else None
    o.grid_nadir = res.front_f.max(axis=0) if res.front_f.size else None
    o.nothing = nothing_feasible(s, res, o.verify_summary, int(front_f.shape[0]))


def nothing_feasible(s: Setup, res: SweepResult, verify_summary: dict | None,
                     front_size: int) -> dict | None:
    """The summary's explanation when the front is empty (None otherwise)."""
    if front_size:
        return None
    if res.n_feasible and verify_summary is not None:
        return infeasibility.time_domain(verify_summary)
    if res.n_feasible:
        return None
    labels = [f"{c.motor} + {c.transmission}" for c in s.space.combos]
    pc = res.pair_counts
    return infeasibility.explain(s.constraint_names, labels, pc.valid, pc.violations,
                                 res.n - res.n_valid)
