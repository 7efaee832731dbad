"""Stage 2 of identification: output error by Levenberg-Marquardt over independent groups.

Every log has 9 columns: the simulator's θ (8, natural units) and its sensor offset. A Layout
says which LM coordinate q drives each column (or that it is held): a shared parameter is one
q for all logs, a per-log delay or offset one q per log, and a fit of every log alone is one
group of q per log. Groups are independent (no log depends on two groups), so each has its own
damping and accepts or rejects its own steps; a joint fit is the case of a single group.

The Jacobian comes per log from one compiled program (forward mode through the rollout,
`simulator.log_normal_equations`), whatever the layout: a new layout never recompiles. Where
a second core is idle when the fit starts, the Jacobian pass runs the logs in two parts on two
threads; each log's numbers are the same either way.
"""

from __future__ import annotations

import functools
import os
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .simulator import N_THETA, Grid, LogArrays, log_normal_equations, simulate_logs

COLUMNS = N_THETA + 1
"""Columns per log: θ (8) and the sensor offset."""


@dataclass(frozen=True)
class Layout:
    """How the LM coordinates q map onto each log's columns.

    index (n_logs, 9): the q that drives a column, -1 where it is held at `held` (n_logs, 9).
    For each q: base (value at q = 0), scale (linear kinds: value = base + scale q),
    log_kind (value = base e^q: strictly positive quantities), lower/upper bounds (natural
    units) and group (its independent group).
    """

    index: np.ndarray
    held: np.ndarray
    base: np.ndarray
    scale: np.ndarray
    log_kind: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    group: np.ndarray

    @property
    def n_q(self) -> int:
        return int(self.base.shape[0])

    def natural(self, q: np.ndarray) -> np.ndarray:
        """The value of every q in natural units."""
        with np.errstate(over="ignore"):
            return np.where(self.log_kind, self.base * np.exp(q), self.base + self.scale * q)

    def derivative(self, q: np.ndarray) -> np.ndarray:
        """d value / d q for every q."""
        return np.where(self.log_kind, self.natural(q), self.scale)

    def columns(self, q: np.ndarray) -> np.ndarray:
        """Every log's 9 columns (θ, offset) at q: (n_logs, 9)."""
        nat = self.natural(q)
        return np.where(self.index >= 0, nat[np.maximum(self.index, 0)], self.held)

    def project(self, q: np.ndarray) -> np.ndarray:
        """q clipped onto the bounds."""
        with np.errstate(divide="ignore", invalid="ignore"):
            lo = np.where(self.log_kind, np.log(np.maximum(self.lower, 0) / self.base),
                          (self.lower - self.base) / self.scale)
            hi = np.where(self.log_kind, np.log(self.upper / self.base),
                          (self.upper - self.base) / self.scale)
        return np.clip(q, np.nan_to_num(lo, nan=-np.inf), np.nan_to_num(hi, nan=np.inf))

    def log_group(self) -> np.ndarray:
        """The group of each log (-1: nothing of it is fitted)."""
        out = np.full(self.index.shape[0], -1)
        for j, row in enumerate(self.index):
            used = row[row >= 0]
            if used.size:
                groups = np.unique(self.group[used])
                if groups.size != 1:
                    raise ValueError(f"log {j} depends on groups {groups.tolist()}")
                out[j] = groups[0]
        return out


@dataclass(frozen=True)
class LMResult:
    """q at the optimum, SSR (total and per log), iterations, convergence and JᵀJ in q."""

    q: np.ndarray
    ssr: float
    ssr_per_log: np.ndarray
    iterations: int
    converged: bool
    jtj: np.ndarray


CHUNKS = 2
"""The Jacobian pass runs in at most this many equal parts of the logs, each on its own thread:
it is a long serial chain whose cost grows slowly with the logs it carries (ten real logs: 62
ms for five, 102 ms for ten), so two parts use two cores. The simulation alone is bound by the
per-operation cost of the loop, not by the logs (17 ms for five, 19 ms for ten): it runs the
whole batch on one thread. A split does not change a number (each log is computed on its
own); it only costs CPU time where no core is free."""


@functools.cache
def _pool() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=CHUNKS, thread_name_prefix="identify")


def free_cores() -> float:
    """Cores this process may use less the other runnable threads now (Linux /proc/loadavg,
    the least of three looks 5 ms apart, so a passing kernel thread does not count;
    elsewhere the 1-minute load average) [-]."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)
    try:
        running = []
        for k in range(3):
            if k:
                time.sleep(0.005)
            with open("/proc/loadavg", encoding="ascii") as fh:
                running.append(int(fh.read().split()[3].split("/")[0]))
        return float(cores - (min(running) - 1))
    except (OSError, ValueError, IndexError):
        pass
    try:
        return cores - os.getloadavg()[0]
    except OSError:
        return float(cores)


def chunk_rows(n_logs: int, parts: int | None = None) -> int:
    """Logs per part (the compiled programs' batch size) for n_logs logs in `parts` parts
    (default: CHUNKS where a second core is idle, else one)."""
    if parts is None:
        parts = CHUNKS if free_cores() >= 1.5 else 1
    if n_logs < 2 * MIN_PART_LOGS:  # a one-log program is scalar code: other last bits
        parts = 1
    return -(-n_logs // max(parts, 1))


MIN_PART_LOGS = 2
"""Fewest logs per part of a split: XLA compiles a one-log batch to scalar code whose last
bits can differ from the vectorized code of two or more logs, so a split never makes one."""


def split_batch(batch: LogArrays, rows: int) -> list[LogArrays]:
    """The batch in parts of `rows` logs, the last padded with copies of the first log at
    weight 0."""
    fields = {k: np.asarray(v) for k, v in batch.__dict__.items()}
    n = fields["w"].shape[0]
    parts = []
    for a in range(0, n, rows):
        pick = np.arange(a, a + rows)
        pad = pick >= n
        pick[pad] = 0
        part = {k: v[pick] for k, v in fields.items()}
        part["w"] = part["w"] * (~pad)[:, None]
        parts.append(type(batch)(**{k: jnp.asarray(v) for k, v in part.items()}))
    return parts


class Evaluator:
    """The two compiled programs over one batch of logs: per-log SSR, and the normal
    equations in q for a layout. The Jacobian program runs on parts of `rows` logs, the
    simulation on parts of `sim_rows` (default for both: the whole batch), CHUNKS parts at
    once."""

    def __init__(self, batch: LogArrays, grid: Grid, programs: tuple | None = None,
                 rows: int | None = None, sim_rows: int | None = None):
        self.batch, self.grid = batch, grid
        self.w = np.asarray(batch.w)
        self.y = np.asarray(batch.y)
        self.n = self.w.shape[0]
        self.rows = rows or self.n
        self.sim_rows = sim_rows or self.n
        self.parts = self._split(self.rows)
        self.sim_parts = self._split(self.sim_rows)
        # ahead-of-time compiled (simulate_logs for `sim_rows` logs, log_normal_equations
        # for `rows` logs)
        self.programs = programs or (simulate_logs, log_normal_equations)

    def _split(self, rows: int) -> list[LogArrays]:
        return [self.batch] if rows == self.n else split_batch(self.batch, rows)

    def with_batch(self, batch: LogArrays) -> Evaluator:
        """The same programs on another batch (any number of logs)."""
        return Evaluator(batch, self.grid, self.programs, self.rows, self.sim_rows)

    def with_grid(self, grid: Grid) -> Evaluator:
        """The same programs with other traced grid values (the same K)."""
        return Evaluator(self.batch, grid, self.programs, self.rows, self.sim_rows)

    def _run(self, program, parts: list[LogArrays], rows: int,
             *per_log: np.ndarray) -> list[np.ndarray]:
        """program(per-log arrays of one part..., part, grid) over every part, joined."""
        total = len(parts) * rows
        padded = [np.concatenate([a, np.repeat(a[:1], total - self.n, axis=0)]) for a in per_log]

        def one(i: int):
            sl = slice(i * rows, (i + 1) * rows)
            out = program(*(jnp.asarray(a[sl]) for a in padded), parts[i], self.grid)
            return [np.asarray(o) for o in out]

        outs = list(_pool().map(one, range(len(parts)))) if len(parts) > 1 else [one(0)]
        return [np.concatenate(p)[: self.n] for p in zip(*outs, strict=True)]

    def simulate(self, columns: np.ndarray) -> np.ndarray:
        """F_l without offset for every log (n, S)."""
        return self.simulate_all(columns)[0]

    def simulate_all(self, columns: np.ndarray) -> tuple[np.ndarray, ...]:
        """(F_l without offset (n, S), saturated fraction (n,), peak speed (n,))."""
        return tuple(self._run(self.programs[0], self.sim_parts, self.sim_rows,
                               np.asarray(columns[:, :N_THETA])))

    def ssr_per_log(self, columns: np.ndarray) -> np.ndarray:
        sim = self.simulate(columns)
        r = self.w * (self.y - sim - columns[:, N_THETA:])
        return np.sum(r * r, axis=1)

    def normal_equations(self, layout: Layout, q: np.ndarray):
        """(JᵀJ, Jᵀr) in q and the SSR per log."""
        cols = layout.columns(q)
        jtj_l, jtr_l, ssr = self._run(self.programs[1], self.parts, self.rows,
                                      cols[:, :N_THETA], cols[:, N_THETA])
        d = layout.derivative(q)
        jtj = np.zeros((layout.n_q, layout.n_q))
        jtr = np.zeros(layout.n_q)
        for j, row in enumerate(layout.index):
            used = np.flatnonzero(row >= 0)
            if not used.size:
                continue
            k = row[used]
            dk = d[k]
            np.add.at(jtj, (k[:, None], k[None, :]),
                      jtj_l[j][np.ix_(used, used)] * np.outer(dk, dk))
            np.add.at(jtr, k, jtr_l[j][used] * dk)
        return jtj, jtr, ssr


STEP_TOLERANCE = 0.01
CHI2_TOLERANCE = 0.1
"""An LM group has converged when its accepted step moves every one of its coordinates by less
than STEP_TOLERANCE of that coordinate's standard error (s² (JᵀJ)⁻¹ at the step's start) while
lowering its SSR by less than CHI2_TOLERANCE noise variances (Δχ²): what is left moves the
estimate by a small fraction of its uncertainty. (A tiny step that still buys a large decrease
is a crawl along a steep, rough valley, not the optimum: the Δχ² condition keeps it going.)"""


def levenberg_marquardt(q0: np.ndarray, layout: Layout, evaluator: Evaluator, max_iter: int,
                        progress: Callable[[str], None] | None = None, label: str = "",
                        decide_at: float | None = None, stop_below: bool = True,
                        step_tolerance: float | None = None) -> LMResult:
    """Minimize the summed squared simulation error; Levenberg-Marquardt with Marquardt's
    diagonal scaling and projection onto the bounds, one damping per independent group.

    A group stops when its step moves every coordinate by less than step_tolerance (default
    STEP_TOLERANCE; 0: never) of its standard error while its SSR falls by less than
    CHI2_TOLERANCE noise variances, or its SSR falls by less than 1e-4 of the noise variance.
    decide_at: a fit that only has to say on which side of this SSR its minimum lies (a
    likelihood-ratio test) stops early: when its SSR falls below it (if stop_below), or when,
    after 3 iterations, even 10x the Gauss-Newton prediction of the decrease still left can
    not bring it below (the data reject this model clearly)."""
    tol = STEP_TOLERANCE if step_tolerance is None else step_tolerance
    log_group = layout.log_group()
    groups = np.unique(layout.group)
    members = {g: np.flatnonzero(layout.group == g) for g in groups}
    logs_of = {g: np.flatnonzero(log_group == g) for g in groups}
    q = layout.project(np.asarray(q0, dtype=float))
    jtj, jtr, ssr_log = evaluator.normal_equations(layout, q)
    lam = dict.fromkeys(groups, 1e-3)
    samples = {g: max(float(np.sum(evaluator.w[logs_of[g]])), 1.0) for g in groups}
    active = set(groups.tolist())
    stalled: set = set()  # groups stopped where their derivatives overflowed
    it = 0
    while active and it < max_iter:
        it += 1
        se = {g: _stderr(jtj, members[g], float(np.sum(ssr_log[logs_of[g]])), samples[g])
              for g in active}
        q_try = q.copy()
        pending = set(active)
        accepted: dict = {}
        for _ in range(30):
            for g in pending:
                q_try[members[g]] = q[members[g]] + _step(jtj, jtr, members[g], lam[g])
            q_try = np.where(np.isin(np.arange(layout.n_q), np.concatenate(
                [members[g] for g in pending])), layout.project(q_try), q_try)
            ssr_new = evaluator.ssr_per_log(layout.columns(q_try))
            for g in list(pending):
                old, new = float(np.sum(ssr_log[logs_of[g]])), float(np.sum(ssr_new[logs_of[g]]))
                if np.isfinite(new) and new < old:
                    moved = np.abs(q_try[members[g]] - q[members[g]])
                    accepted[g] = ((old - new) / max(old, 1e-300), float(np.max(moved)),
                                   float(np.max(moved / se[g])))
                    pending.discard(g)
                else:
                    lam[g] *= 4
                    q_try[members[g]] = q[members[g]]
            if not pending:
                break
        active -= pending  # no descent direction left at machine precision
        for g, (rel, moved, moved_se) in accepted.items():
            lam[g] = max(lam[g] / 3, 1e-12)
            # converged when the step moves the estimate by a small fraction of its stderr,
            # or the decrease is below 1e-4 of the noise variance (Δχ² < 1e-4)
            if (moved_se < tol and rel * samples[g] < CHI2_TOLERANCE) \
                    or rel * samples[g] < 1e-4 or moved < 1e-9:
                active.discard(g)
        if not accepted:
            break
        last = (q, jtj, jtr, ssr_log)
        q = q_try
        jtj, jtr, ssr_log = evaluator.normal_equations(layout, q)
        for g in groups:
            m = members[g]
            if np.all(np.isfinite(jtj[np.ix_(m, m)])) and np.all(np.isfinite(jtr[m])):
                continue
            # the forward-mode derivatives overflowed at the group's accepted point (its
            # simulation is finite): the group ends, not converged, at its last point with
            # finite ones (groups share no log, so the others go on)
            q, jtj, jtr, ssr_log = q.copy(), jtj.copy(), jtr.copy(), ssr_log.copy()
            q[m], jtr[m] = last[0][m], last[2][m]
            jtj[np.ix_(m, m)] = last[1][np.ix_(m, m)]
            ssr_log[logs_of[g]] = last[3][logs_of[g]]
            active.discard(g)
            stalled.add(g)
        if progress is not None:
            progress(f"{label}iteration {it}: SSR {float(np.sum(ssr_log)):.6g}")
        if decide_at is not None and _decided(jtj, jtr, float(np.sum(ssr_log)), decide_at,
                                              it, stop_below):
            break
    return LMResult(q=q, ssr=float(np.sum(ssr_log)), ssr_per_log=ssr_log, iterations=it,
                    converged=not active and not stalled, jtj=jtj)


def _step(jtj: np.ndarray, jtr: np.ndarray, k: np.ndarray, lam: float) -> np.ndarray:
    """The damped Gauss-Newton step of the coordinates k (Marquardt's diagonal scaling)."""
    a = jtj[np.ix_(k, k)]
    diag = np.maximum(np.diag(a), 1e-12 * max(float(np.max(np.diag(a))), 1e-300))
    try:
        return np.linalg.solve(a + lam * np.diag(diag), -jtr[k])
    except np.linalg.LinAlgError:
        return np.zeros(k.size)


def _stderr(jtj: np.ndarray, k: np.ndarray, ssr: float, samples: float) -> np.ndarray:
    """Standard error of each coordinate k in q: s² (JᵀJ)⁻¹ with s² = SSR/(samples - |k|);
    inf along directions JᵀJ does not inform."""
    a = jtj[np.ix_(k, k)]
    if not np.all(np.isfinite(a)):  # no usable derivatives (the start): no information
        return np.full(k.size, np.inf)
    s2 = ssr / max(samples - k.size, 1.0)
    d = np.sqrt(np.maximum(np.diag(a), 1e-300))
    w, v = np.linalg.eigh(a / np.outer(d, d))
    tiny = w < 1e-12 * max(float(w[-1]), 1e-300)
    var = np.sum(v[:, ~tiny] ** 2 / w[~tiny], axis=1) * s2 / d**2
    var[np.sum(v[:, tiny] ** 2, axis=1) > 0.01] = np.inf
    return np.sqrt(np.maximum(var, 1e-300))


def _decided(jtj: np.ndarray, jtr: np.ndarray, ssr: float, decide_at: float, it: int,
             stop_below: bool) -> bool:
    """Whether a likelihood-ratio test against SSR `decide_at` is settled (see
    levenberg_marquardt)."""
    if ssr < decide_at:
        return stop_below
    if it < 3:
        return False
    d = np.sqrt(np.maximum(np.diag(jtj), 1e-300))
    try:
        step = np.linalg.lstsq(jtj / np.outer(d, d), jtr / d, rcond=1e-12)[0]
    except np.linalg.LinAlgError:
        return False
    predicted = float(np.dot(jtr / d, step))  # Gauss-Newton decrease of the SSR
    return ssr - 10.0 * max(predicted, 0.0) > decide_at
