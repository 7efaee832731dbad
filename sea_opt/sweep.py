"""The streaming sweep engine: every candidate of a design space through the one-design
kernel (sea_opt.kernel, vmapped once and jitted) in fixed-size chunks of flat indices, split
over the JAX devices, with a running state: per-constraint and per-pair counts, a
deterministic plot sample and a Pareto front merged chunk by chunk (memory bounded by chunk +
front, whatever N), checkpointed atomically for --resume (sea_opt.checkpoint).

`s` below is a study setup (sea_opt.study.setup.Setup): its space, problem, axes,
objectives, constraint names and resolved config.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import resource
import sys
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import numpy as np

from . import batching, kernel, pareto, space
from . import checkpoint as ckpt
from .errors import Interrupted, UserError
from .progress import Progress
from .results import json_safe, versions
from .rows import grid_evals

if TYPE_CHECKING:
    from .study.setup import Setup

METRIC_NAMES = kernel.METRIC_NAMES


def design_space_hash(ds: space.DesignSpace, peak_current_A: float | None = None) -> str:
    """SHA-256 of the swept space itself: every (motor, transmission) pair's catalog-derived
    figures, the k_s values and the gain axes. The config hash names the parts; this one
    changes when a catalog row behind them changes. `peak_current_A` [A] (the amplifier cap,
    `[parts] peak_current_A`) is hashed when set, even where it caps no motor."""
    h = hashlib.sha256(repr(ds.combos).encode())
    for axis in (ds.k_s, ds.g1, ds.g2):
        h.update(np.ascontiguousarray(axis, dtype=np.float64).tobytes())
    h.update(ds.gain_mode.encode())
    if ds.task is not None:
        h.update(ds.task.digest())
    if peak_current_A is not None:
        h.update(f"peak_current_A={float(peak_current_A)!r}".encode())
    return h.hexdigest()



@dataclass(frozen=True)
class PairCounts:
    """Per (motor, transmission) pair (rows in DesignSpace.combos order): valid candidates,
    feasible ones, and the valid ones violating each constraint (columns: constraint names)."""

    valid: np.ndarray
    feasible: np.ndarray
    violations: np.ndarray


def _count_pairs(st: _State, combo: np.ndarray, valid: np.ndarray, feas: np.ndarray,
                 viol: np.ndarray) -> None:
    """Add one chunk's per-pair counts to the running state (combo: pair of each row)."""
    n_pairs = st.pair_valid.size
    st.pair_valid += np.bincount(combo[valid], minlength=n_pairs)
    st.pair_feasible += np.bincount(combo[feas], minlength=n_pairs)
    for j in range(viol.shape[1]):
        st.pair_violations[:, j] += np.bincount(combo[viol[:, j]], minlength=n_pairs)


@dataclass
class SweepResult:
    n: int
    n_valid: int
    n_feasible: int
    violations: dict[str, int]
    sole_violations: dict[str, int]
    pair_counts: PairCounts
    front_index: np.ndarray
    front_f: np.ndarray
    sample_index: np.ndarray
    sample_f: np.ndarray
    sample_feasible: np.ndarray
    timings: dict[str, float]
    candidates: dict[str, np.ndarray] | None
    feasible_index: np.ndarray | None = None
    """Every feasible flat index (sorted) when run_sweep was asked to collect up to
    `collect_feasible` and there were no more than that; else None."""
    devices: int = 1
    """JAX devices each chunk was split over."""
    resumed_from: int = 0
    """First candidate this process evaluated (> 0 when continued from a checkpoint)."""


MERGE_ROWS = 1 << 16
"""Chunk fronts wait in a buffer until at least this many rows (or one chunk) are there; then
they are merged with the running front in one non-dominated filter."""


@dataclass(frozen=True)
class Checkpointing:
    """How run_sweep checkpoints: the file (sea_opt.checkpoint), the seconds between writes
    (0: after every chunk; inf: never) and whether to continue from the file if present."""

    path: Path
    interval_s: float
    resume: bool = False


def checkpoint_key(s: Setup) -> str:
    """What a checkpoint must have been written for: every resolved config key but
    outputs.checkpoint_interval_s, the design space's hash, the candidate count, the
    constraint and objective names, x64, and the sea-opt, jax and jaxlib versions and backend
    (chunks computed by another compiler would not give the same bytes)."""
    cfg = {sec: dict(v) for sec, v in json_safe(s.config).items()}
    cfg["outputs"].pop("checkpoint_interval_s", None)
    return ckpt.key({"config": cfg, "design_space_sha256": design_space_hash(s.space),
                           "candidates": s.space.size, "constraints": list(s.constraint_names),
                           "objectives": list(s.objectives),
                           "x64": bool(jax.config.jax_enable_x64),
                           "sea_opt": versions()["sea-opt"], "jax": jax.__version__,
                           "jaxlib": _jaxlib_version(), "backend": jax.default_backend()})


def _jaxlib_version() -> str:
    try:
        return metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        return "not installed"


TRIM_EVERY_CHUNKS = 50
"""How often the sweep hands freed heap memory back to the OS (glibc malloc_trim)."""


@functools.lru_cache(maxsize=1)
def _malloc_trim():
    """glibc's malloc_trim, or None where there is none (not Linux, another libc)."""
    import ctypes

    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return None


def _trim_heap() -> None:
    """Return freed heap pages to the OS. Each chunk's many chunk-sized temporaries leave the
    heap fragmented; without this the peak resident memory of a 10^8-candidate sweep creeps up
    by about a quarter over its 1526 chunks; with it the peak is the same as at 10^6
    (docs/scaling.md)."""
    trim = _malloc_trim()
    if trim is not None:
        trim(0)


class _State:
    """The running state of a sweep: everything a checkpoint holds and a resume restores."""

    def __init__(self, n_constraints: int, n_objectives: int, collect: bool,
                 n_pairs: int = 1) -> None:
        self.start = 0
        self.n_valid = self.n_feasible = 0
        self.violations = np.zeros(n_constraints, dtype=np.int64)
        self.sole = np.zeros(n_constraints, dtype=np.int64)
        # Per (motor, transmission) pair: valid candidates, feasible ones, and the valid ones
        # violating each constraint (to say which constraints emptied a pair).
        self.pair_valid = np.zeros(n_pairs, dtype=np.int64)
        self.pair_feasible = np.zeros(n_pairs, dtype=np.int64)
        self.pair_violations = np.zeros((n_pairs, n_constraints), dtype=np.int64)
        self.front_i = np.empty(0, dtype=np.int64)
        self.front_f = np.empty((0, n_objectives))
        self.buf_i: list[np.ndarray] = []
        self.buf_f: list[np.ndarray] = []
        self.buffered = 0
        self.samp_i: list[np.ndarray] = []
        self.samp_f: list[np.ndarray] = []
        self.samp_ok: list[np.ndarray] = []
        self.feas_i: list[np.ndarray] | None = [] if collect else None
        self.t_eval = self.t_front = 0.0

    def to_checkpoint(self) -> tuple[dict, dict[str, np.ndarray]]:
        k = self.front_f.shape[1]
        meta = {"next_start": self.start, "n_valid": self.n_valid,
                "n_feasible": self.n_feasible, "buffered": self.buffered,
                "feasible_collected": self.feas_i is not None,
                "evaluate_s": self.t_eval, "pareto_s": self.t_front}
        arrays = {
            "violations": self.violations, "sole_violations": self.sole,
            "pair_valid": self.pair_valid, "pair_feasible": self.pair_feasible,
            "pair_violations": self.pair_violations,
            "front_index": self.front_i, "front_f": self.front_f,
            "buffer_index": np.concatenate([np.empty(0, dtype=np.int64), *self.buf_i]),
            "buffer_f": np.concatenate([np.empty((0, k)), *self.buf_f]),
            "sample_index": np.concatenate([np.empty(0, dtype=np.int64), *self.samp_i]),
            "sample_f": np.concatenate([np.empty((0, k)), *self.samp_f]),
            "sample_feasible": np.concatenate([np.empty(0, dtype=bool), *self.samp_ok]),
        }
        if self.feas_i is not None:
            arrays["feasible_index"] = np.concatenate([np.empty(0, dtype=np.int64),
                                                       *self.feas_i])
        return meta, arrays

    def restore(self, meta: dict, a: dict[str, np.ndarray]) -> None:
        self.start = int(meta["next_start"])
        self.n_valid, self.n_feasible = int(meta["n_valid"]), int(meta["n_feasible"])
        self.buffered = int(meta["buffered"])
        self.t_eval, self.t_front = float(meta["evaluate_s"]), float(meta["pareto_s"])
        self.violations, self.sole = a["violations"], a["sole_violations"]
        self.pair_valid, self.pair_feasible = a["pair_valid"], a["pair_feasible"]
        self.pair_violations = a["pair_violations"]
        self.front_i, self.front_f = a["front_index"], a["front_f"]
        self.buf_i, self.buf_f = [a["buffer_index"]], [a["buffer_f"]]
        self.samp_i, self.samp_f = [a["sample_index"]], [a["sample_f"]]
        self.samp_ok = [a["sample_feasible"]]
        self.feas_i = [a["feasible_index"]] if meta["feasible_collected"] else None




@dataclass(frozen=True)
class _Plan:
    """How a sweep runs: candidates, chunk size, devices and their sharding, the problem and
    axes placed on them, the plot-sample stride, candidates per pair, the merge threshold
    and the constraint names."""

    n: int
    chunk: int
    n_dev: int
    sharding: object
    problem: kernel.DesignProblem
    axes: dict
    stride: int
    per_pair: int
    merge_at: int
    names: tuple[str, ...]


def _plan(s: Setup, devices: list | None) -> _Plan:
    ds = s.space
    n = ds.size
    sharding = batching.batch_sharding(devices)
    n_dev = batching.device_count(sharding)
    requested = s.config["outputs"]["chunk_size"]
    if ds.task is not None:  # a task candidate holds P x n samples: bound the chunk's memory
        requested = min(requested, ds.task.max_chunk)
    chunk = batching.plan_chunk(requested, max(n, 1), n_dev)
    problem = dataclasses.replace(s.problem, pairs=batching.replicate(s.problem.pairs, sharding),
                                  task=batching.replicate(s.problem.task, sharding))
    return _Plan(n=n, chunk=chunk, n_dev=n_dev, sharding=sharding, problem=problem,
                 axes=batching.replicate(s.axes, sharding),
                 stride=max(1, math.ceil(n / s.config["outputs"]["plot_sample"])),
                 per_pair=int(np.prod(ds.shape[1:], dtype=np.int64)),
                 merge_at=max(chunk, MERGE_ROWS), names=s.constraint_names)


def _checkpointing(s: Setup, st: _State, checkpoint: Checkpointing | None,
                   keep_candidates: bool) -> tuple[Checkpointing | None, str | None, int]:
    """(the checkpointing in force, its key, the candidate resumed from): none for runs
    that keep candidates or have several processes (refusing --resume there); the state
    restored from the file with `resume`."""
    if checkpoint is not None and (keep_candidates or jax.process_count() > 1):
        if checkpoint.resume and checkpoint.path.exists():
            why = ("outputs.candidates_parquet is on" if keep_candidates
                   else "the run has several JAX processes")
            raise UserError(f"--resume: {checkpoint.path} cannot be used because {why} "
                            f"(such runs are not checkpointed); remove the file or run "
                            f"without --resume")
        checkpoint = None
    key = checkpoint_key(s) if checkpoint is not None else None
    resumed_from = 0
    if checkpoint is not None and checkpoint.path.exists():
        if checkpoint.resume:
            st.restore(*ckpt.load(checkpoint.path, key))
            resumed_from = st.start
        else:
            print(f"note: {checkpoint.path} exists; starting over (pass --resume to continue "
                  "from it); it will be replaced", file=sys.stderr)
    return checkpoint, key, resumed_from


def _add_chunk(st: _State, plan: _Plan, idx: np.ndarray, m: int, e, last: bool,
               collect_feasible: int) -> None:
    """Fold one chunk's evaluations (its first `m` rows are real) into the running state:
    counts, per-pair counts, the feasible indices, the front and the plot sample."""
    g, status, f, feas = e.margins[:m], e.status[:m], e.objectives[:m], e.feasible[:m]
    valid = status == 0
    st.n_valid += int(valid.sum())
    viol = (g > 0) & valid[:, None]
    st.violations += viol.sum(axis=0)
    one = viol.sum(axis=1) == 1
    st.sole += (viol & one[:, None]).sum(axis=0)
    st.n_feasible += int(feas.sum())
    _count_pairs(st, idx[:m] // plan.per_pair, valid, feas, viol)
    if st.feas_i is not None:
        st.feas_i = (None if st.n_feasible > collect_feasible
                     else st.feas_i + [idx[:m][feas]])
    tb = time.perf_counter()
    if feas.any():
        # Filter the chunk's own front first, buffer it, and merge with the running front
        # when the buffer is full (bounded: at most `merge_at` rows wait).
        mask = pareto.non_dominated(f[feas])
        st.buf_i.append(idx[:m][feas][mask])
        st.buf_f.append(f[feas][mask])
        st.buffered += int(mask.sum())
    if st.buffered >= plan.merge_at or (last and st.buffered):
        cand_i = np.concatenate([st.front_i, *st.buf_i])
        cand_f = np.concatenate([st.front_f, *st.buf_f])
        mask = pareto.non_dominated(cand_f)
        st.front_i, st.front_f = cand_i[mask], cand_f[mask]
        st.buf_i, st.buf_f, st.buffered = [], [], 0
    st.t_front += time.perf_counter() - tb
    pick = (idx[:m] % plan.stride) == 0
    st.samp_i.append(idx[:m][pick])
    st.samp_f.append(np.where(np.isfinite(f[pick]), f[pick], np.nan))
    st.samp_ok.append(feas[pick])


def run_sweep(s: Setup, quiet: bool = True, keep_candidates: bool = False,
              collect_feasible: int = 0, checkpoint: Checkpointing | None = None,
              devices: list | None = None) -> SweepResult:
    """Evaluate every candidate in chunks; return counts, the front and a plot sample.

    collect_feasible > 0: also keep the feasible flat indices while there are at most that
    many (memory bounded by it); SweepResult.feasible_index is None if there were more.
    Each chunk is split over `devices` (default: every JAX device) along a one-axis Mesh
    (sea_opt.batching); the kernel is elementwise, so the device count changes no bit.
    checkpoint: write the running state every `interval_s` and, with `resume`, continue
    from a checkpoint written for the same config and design space (sea_opt.checkpoint);
    ignored with keep_candidates (those rows are not checkpointed) or several processes."""
    t0 = time.perf_counter()
    plan = _plan(s, devices)
    n, chunk = plan.n, plan.chunk
    st = _State(len(plan.names), len(s.objectives), collect_feasible > 0, s.space.shape[0])
    keep: dict[str, list] = {"index": [], "metrics": [], "margins": [], "status": []}
    checkpoint, key, resumed_from = _checkpointing(s, st, checkpoint, keep_candidates)
    last_save = time.perf_counter()
    bar = Progress(f"{s.config['study']['name']}: closed-form sweep", total=n, unit="candidates",
                   quiet=quiet, initial=st.start)
    stop_request = _InterruptAtChunkEnd()
    try:
        for start in range(st.start, n, chunk):
            stop = min(start + chunk, n)
            idx = np.arange(start, start + chunk, dtype=np.int64)
            idx[stop - start:] = start  # pad: reuse one compiled shape, padded rows dropped below
            ta = time.perf_counter()
            e = batching.fetch(kernel.evaluate_grid_batch(
                plan.problem, plan.axes, batching.shard_batch(idx, plan.sharding)))
            st.t_eval += time.perf_counter() - ta
            m = stop - start
            _add_chunk(st, plan, idx, m, e, stop == n, collect_feasible)
            if keep_candidates:
                keep["index"].append(idx[:m])
                keep["metrics"].append(e.metrics[:m])
                keep["margins"].append(e.margins[:m])
                keep["status"].append(e.status[:m])
            st.start = stop
            # The last chunk is checkpointed too when the sweep took longer than the interval:
            # a failure in the stages after it then resumes without sweeping again.
            now = time.perf_counter()
            if checkpoint is not None and ((stop < n and now - last_save >= checkpoint.interval_s)
                                           or (stop == n and now - t0 >= checkpoint.interval_s)):
                _save(st, plan, checkpoint, key)
                last_save = time.perf_counter()
            if (start // chunk) % TRIM_EVERY_CHUNKS == TRIM_EVERY_CHUNKS - 1:
                _trim_heap()
            bar.update(m)
            if stop_request.requested:  # Ctrl-C: the state is whole here; save it and stop
                bar.close("interrupted")
                _raise_interrupted(st, plan, checkpoint, key)
    finally:
        stop_request.restore()
    bar.close()
    return _result(s, st, plan, keep if keep_candidates else None, t0, resumed_from)


def _save(st: _State, plan: _Plan, checkpoint: Checkpointing, key: str | None) -> None:
    meta, state = st.to_checkpoint()
    ckpt.save(checkpoint.path, key, {**meta, "candidates": plan.n, "chunk": plan.chunk,
                                     "devices": plan.n_dev}, state)


def _result(s: Setup, st: _State, plan: _Plan, keep: dict | None, t0: float,
            resumed_from: int) -> SweepResult:
    """The SweepResult of a finished sweep's state (the front in flat-index order)."""
    order = np.argsort(st.front_i, kind="stable")
    cands = None
    if keep is not None:
        cands = {k: np.concatenate(v) for k, v in keep.items()}
    k = len(s.objectives)
    names = plan.names
    return SweepResult(
        n=plan.n, n_valid=st.n_valid, n_feasible=st.n_feasible,
        violations=dict(zip(names, map(int, st.violations), strict=True)),
        sole_violations=dict(zip(names, map(int, st.sole), strict=True)),
        pair_counts=PairCounts(st.pair_valid, st.pair_feasible, st.pair_violations),
        front_index=st.front_i[order], front_f=st.front_f[order],
        sample_index=np.concatenate([np.empty(0, dtype=np.int64), *st.samp_i]),
        sample_f=np.concatenate([np.empty((0, k)), *st.samp_f]),
        sample_feasible=np.concatenate([np.empty(0, dtype=bool), *st.samp_ok]),
        timings={"evaluate_s": st.t_eval, "pareto_s": st.t_front,
                 "sweep_total_s": time.perf_counter() - t0, "peak_rss_mib_after_sweep": rss()},
        candidates=cands,
        feasible_index=None if st.feas_i is None else np.concatenate(
            [np.empty(0, dtype=np.int64), *st.feas_i]),
        devices=plan.n_dev, resumed_from=resumed_from)


class _InterruptAtChunkEnd:
    """The first Ctrl-C (SIGINT) during a sweep is held until the chunk in flight is done,
    so the checkpoint written then is whole; a second one interrupts at once."""

    def __init__(self) -> None:
        import signal
        import threading

        self.requested = False
        self._previous = None
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)

    def _handler(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def restore(self) -> None:
        import signal

        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None



def _raise_interrupted(st: _State, plan: _Plan, checkpoint: Checkpointing | None,
                       key: str | None) -> None:
    """Write the checkpoint of an interrupted sweep (when the run checkpoints) and raise
    Interrupted saying where it is and how to continue."""
    n = plan.n
    if checkpoint is None:
        raise Interrupted(f"interrupted at candidate {st.start:,} of {n:,}; this run is not "
                          "checkpointed (outputs.candidates_parquet or several processes), "
                          "so nothing was written; previous results are untouched")
    _save(st, plan, checkpoint, key)
    raise Interrupted(f"interrupted at candidate {st.start:,} of {n:,}; checkpoint written to "
                      f"{checkpoint.path}; previous results are untouched; continue with the "
                      "same command and --resume")


def evaluate_indices(s: Setup, index: np.ndarray, with_objectives: bool = False) -> tuple:
    """(metrics, margins, status) of chosen flat indices (host arrays; sea_opt.kernel);
    with_objectives: also the objectives (minimization form) as a fourth array."""
    e = grid_evals(s, index)
    out = (e.metrics, e.margins, e.status, e.objectives)
    return out if with_objectives else out[:3]



def rss() -> float:
    """Peak resident memory of this process so far [MiB] (ru_maxrss is in KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
