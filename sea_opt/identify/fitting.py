"""fit(): identify the plant from step logs, check the logs agree, report what they support.

Stages: data checks (gaps, onsets, offsets, reference sensor) -> convex start -> joint
output-error fit (shared m_m, b_m, F_c, g [, F_sat, V_sat, deadband]; per-log delay and
offset) -> saturation probe / profile likelihood over F_sat and V_sat with the gain free ->
per-log fits (every log alone) -> between-log intervals and disagreement flags -> ringing
check -> validation. jax float64 must be enabled.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np
from threadpoolctl import threadpool_limits

from ..errors import UserError
from ..logs import StepLog
from . import consistency as C
from .convex import ConvexStart, convex_start, rest_offset
from .lm import (
    COLUMNS,
    Evaluator,
    Layout,
    LMResult,
    chunk_rows,
    levenberg_marquardt,
    split_batch,
)
from .report import (
    FitResult,
    LogFit,
    ParameterEstimate,
    fit_percent,
    residual_checks,
    steady_ratio,
)
from .settings import EXPERIMENTS, LOG_SCALED, PARAMETERS, UNITS, FitSettings
from .simulator import LogArrays, log_normal_equations, prepare, simulate_logs

INACTIVE = 1e30
"""F_sat, V_sat [N, m/s] of a model without the eq 12 limit (no real drive comes near)."""

LR_SATURATION = 13.8   # chi2, 2 dof, p = 0.001: a force limit must explain the data clearly
LR_PROFILE = 3.84      # chi2, 1 dof, p = 0.05: the edge of the profile-likelihood interval
PROBE_START = (0.95, 10.0)
"""Start of the saturation probe: (F_sat / the largest commanded force, V_sat / the convex
stage's peak speed): a limit that clips the largest step and nothing else."""
_GAP_WINDOW = (0.005, 0.03)  # a gap from 5 ms before to 30 ms after a step hides the onset [s]
M, B, FC, D, G, FSAT, VSAT, DB, OFF = range(COLUMNS)
NAMES = PARAMETERS + ("offset",)


def _select(batch: LogArrays, rows: np.ndarray, active: np.ndarray) -> LogArrays:
    """Rows of a batch (padding rows get weight 0), so every call has the same shape; the
    indexing runs in NumPy (JAX indexing would compile a gather per field)."""
    picked = {k: np.asarray(v)[rows] for k, v in batch.__dict__.items()}
    picked["w"] = picked["w"] * np.asarray(active, float)[:, None]
    return type(batch)(**{k: jnp.asarray(v) for k, v in picked.items()})


def build_layout(values: np.ndarray, modes: Sequence[str], scale: np.ndarray,
                 lower: np.ndarray, upper: np.ndarray, independent: bool = False) -> Layout:
    """A Layout from per-column modes ("shared", "per-log", "held") and per-log values
    (n, 9), scales (9,) and bounds (n, 9); independent: one group per log (no shared)."""
    n = values.shape[0]
    index = np.full((n, COLUMNS), -1)
    base, sc, kind, lo, hi, group = [], [], [], [], [], []
    for c, mode in enumerate(modes):
        rows = [[*range(n)]] if mode == "shared" else [[j] for j in range(n)] \
            if mode == "per-log" else []
        for r in rows:
            index[r, c] = len(base)
            base.append(float(np.mean(values[r, c])))
            sc.append(float(scale[c]))
            kind.append(NAMES[c] in LOG_SCALED)
            lo.append(float(np.max(lower[r, c])))
            hi.append(float(np.min(upper[r, c])))
            group.append(r[0] if independent else 0)
    return Layout(index=index, held=values.copy(), base=np.array(base), scale=np.array(sc),
                  log_kind=np.array(kind, bool), lower=np.array(lo), upper=np.array(hi),
                  group=np.array(group, int))


def _covariance(lm: LMResult, layout: Layout, n_obs: int, logs: np.ndarray | None = None):
    """Σ in natural units over all q (or the q of `logs`): s² (JᵀJ)⁻¹, directions JᵀJ does
    not inform set to inf. Returns (stderr per q, covariance)."""
    ssr = lm.ssr if logs is None else float(np.sum(lm.ssr_per_log[logs]))
    p = lm.jtj.shape[0]
    s2 = ssr / max(n_obs - p, 1)
    d = layout.derivative(lm.q)
    jtj = lm.jtj / np.outer(d, d)
    dn = np.sqrt(np.maximum(np.diag(jtj), 1e-300))
    w, v = np.linalg.eigh(jtj / np.outer(dn, dn))
    tiny = w < 1e-12 * max(w[-1], 1e-300)
    null_load = np.sum(v[:, tiny] ** 2, axis=1) if tiny.any() else np.zeros(p)
    cov = s2 * ((v[:, ~tiny] / w[~tiny]) @ v[:, ~tiny].T) / np.outer(dn, dn)
    stderr = np.sqrt(np.maximum(np.diag(cov), 0.0))
    stderr[null_load > 0.01] = np.inf
    return stderr, cov


class _Fitter:
    """State shared by the stages of one fit."""

    def __init__(self, logs: Sequence[StepLog], settings: FitSettings, k_s: float,
                 progress: Callable[[str], None] | None):
        self.logs, self.settings, self.k_s = list(logs), settings, k_s
        self.say = progress or (lambda _msg: None)
        self.n = len(self.logs)
        self.n_obs = int(sum(g.samples for g in self.logs))
        self.dt = float(np.median(np.concatenate([np.diff(g.t) for g in self.logs])))
        self.h = settings.step_s or self.dt / 2
        self.force_scale = max(float(np.max(np.abs(np.concatenate([g.F_l for g in logs])))),
                               1e-300)
        self.cmd_scale = max(float(np.max(np.abs(np.concatenate([g.F_m_cmd for g in logs])))),
                             1e-300)
        self.gaps = [C.sampling_gaps(g, *_GAP_WINDOW) for g in self.logs]
        self.onsets = [C.onset_s(g) for g in self.logs]
        # a gap that ends at the logged step: the command may have changed anywhere in it
        self.delay_lower = np.array([-gp["step_time_uncertainty_s"] for gp in self.gaps])

    def scale(self, theta: np.ndarray) -> np.ndarray:
        return np.array([1.0, max(theta[B], 0.05 * math.sqrt(self.k_s * theta[M])),
                         max(theta[FC], 0.01 * self.force_scale), max(self.dt, 1e-4), 1.0,
                         1.0, 1.0, 0.01 * self.cmd_scale, 1.0])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lower = np.tile([1e-300, 0.0, 0.0, 0.0, 1e-6, 1e-300, 1e-300, 0.0, -np.inf],
                        (self.n, 1))
        lower[:, D] = self.delay_lower
        upper = np.tile([np.inf, np.inf, np.inf, self.settings.delay_max_s, np.inf, np.inf,
                         np.inf, np.inf, np.inf], (self.n, 1))
        return lower, upper

    def joint_modes(self, saturating: bool, fsat: str | None = None,
                    vsat: str | None = None) -> list[str]:
        s = self.settings
        free_sat = "shared" if saturating else "held"
        return ["shared", "shared", "shared", "per-log" if s.delays == "per-log" else "shared",
                "shared", fsat or free_sat, vsat or free_sat,
                "shared" if s.deadband else "held",
                {"per-log": "per-log", "shared": "shared", "none": "held"}[s.offsets]]

    def run(self, values: np.ndarray, modes: Sequence[str], label: str,
            independent: bool = False, decide_at: float | None = None,
            stop_below: bool = True) -> tuple[Layout, LMResult]:
        lower, upper = self.bounds()
        layout = build_layout(values, modes, self.scale(values[0]), lower, upper, independent)
        # every fit stops once a step moves no estimate by 1 % of its stderr while lowering
        # the SSR by less than 0.1 noise variance (lm.STEP_TOLERANCE, CHI2_TOLERANCE)
        lm = levenberg_marquardt(np.zeros(layout.n_q), layout, self.evaluator,
                                 self.settings.max_iter, self.say, label, decide_at,
                                 stop_below)
        return layout, lm

    def ssr_at(self, ssr_best: float, lr: float) -> float:
        """The SSR whose likelihood ratio against ssr_best is lr."""
        return ssr_best * math.exp(lr / self.n_obs)

    def lr(self, ssr_alt: float, ssr_best: float) -> float:
        return self.n_obs * math.log(max(ssr_alt, 1e-300) / max(ssr_best, 1e-300))


def _best_start(f: _Fitter, starts: Sequence[ConvexStart],
                rest: np.ndarray) -> tuple[ConvexStart, np.ndarray]:
    """The convex start that simulates best, as per-log columns (n, 9); per-log delays are
    aligned by each log's onset relative to the median onset."""
    best = None
    for st in starts:
        values = _columns_of(f, st, rest)
        ssr = float(np.sum(f.evaluator.ssr_per_log(values)))
        if np.isfinite(ssr) and (best is None or ssr < best[0]):
            best = (ssr, st, values)
    if best is None:
        raise UserError("the convex stage found no usable starting point: the logs show no "
                        "response to the command")
    return best[1], best[2]


def _columns_of(f: _Fitter, st: ConvexStart, rest: np.ndarray) -> np.ndarray:
    theta = st.theta.copy()
    if not st.saturating:
        theta[FSAT] = theta[VSAT] = INACTIVE
    values = np.tile(np.concatenate([theta, [0.0]]), (f.n, 1))
    values[:, OFF] = rest if f.settings.offsets == "per-log" else (
        float(np.mean(rest)) if f.settings.offsets == "shared" else 0.0)
    known = [o for o in f.onsets if o is not None]
    if f.settings.delays == "per-log" and known:
        mid = float(np.median(known))
        for j, o in enumerate(f.onsets):
            if o is not None:
                values[j, D] = float(np.clip(theta[D] + o - mid, f.delay_lower[j] + 1e-6,
                                             f.settings.delay_max_s))
    return values


def _saturation(f: _Fitter, start: ConvexStart, layout: Layout, lm: LMResult):
    """Decide whether the logs determine F_sat and V_sat. Without saturation in the convex
    stage: probe with a limit just below the largest commanded force (kept when a likelihood
    ratio > 13.8 says it explains the data). With saturation: profile the likelihood over
    F_sat with the gain free (F_sat at 1.5x, 3x and no limit, stopping at the first point the
    data reject: past the optimum the profile rises); when no limit fits as well (ratio <
    3.84), a step clipped at F_sat is a step scaled by a gain and F_sat is only bounded; the
    same for V_sat (no back-EMF limit). Returns (saturating, v_sat_free, layout, lm, diag)."""
    values = layout.columns(lm.q)
    diag: dict = {}
    saturating = start.saturating
    if not saturating:
        top = float(np.max(np.abs(np.concatenate([values[0, G] * g.F_m_cmd for g in f.logs]))))
        trial = values.copy()
        trial[:, FSAT], trial[:, VSAT] = PROBE_START[0] * top, PROBE_START[1] * start.peak_speed
        # the probe need not converge once the data clearly reject it
        lay_s, lm_s = f.run(trial, f.joint_modes(True), "saturation probe ",
                            decide_at=f.ssr_at(lm.ssr, -LR_SATURATION), stop_below=False)
        lr = f.lr(lm.ssr, lm_s.ssr)
        probe = lay_s.columns(lm_s.q)
        largest = _largest_command(f, probe)
        reached = float(probe[0, FSAT]) <= largest
        if lr > LR_SATURATION and reached:
            layout, lm, saturating = lay_s, lm_s, True
            diag["saturation_probe"] = f"saturation found by the probe (likelihood ratio " \
                                       f"{lr:.3g} > {LR_SATURATION})"
        elif lr > LR_SATURATION:
            # the probe asks whether the largest steps are clipped; it ended with the limit
            # above every command, so no step is: what it fits is a loss growing with speed
            # (eq 12's line acting only while the motor moves), which the logs cannot tell
            # from other speed-dependent losses, and which extrapolates past them
            diag["saturation_probe"] = (
                f"no saturation: the probe's limit ({float(probe[0, FSAT]):.4g} at rest, "
                f"falling with speed) fits better (likelihood ratio {lr:.3g}) but lies above "
                f"every command ({largest:.4g}), so no step reaches it; "
                f"not used")
            return False, False, layout, lm, diag
        else:
            diag["saturation_probe"] = f"no saturation (likelihood ratio {lr:.3g} <= " \
                                       f"{LR_SATURATION})"
            return False, False, layout, lm, diag
    else:
        diag["saturation_probe"] = "not needed (the convex stage saw saturation)"
    values = layout.columns(lm.q)
    f_hat = float(values[0, FSAT])
    profile, best_alt = [], None
    for factor in (1.5, 3.0, math.inf):
        trial = values.copy()
        trial[:, FSAT] = f_hat * factor if math.isfinite(factor) else INACTIVE
        if not math.isfinite(factor):
            trial[:, VSAT] = INACTIVE
        modes = f.joint_modes(True, fsat="held",
                              vsat="held" if not math.isfinite(factor) else "shared")
        # a profile point stops as soon as the test is settled; only the no-limit fit, which
        # may become the reported model, runs to convergence
        lay_p, lm_p = f.run(trial, modes, f"F_sat profile x{factor:g} ",
                            decide_at=f.ssr_at(lm.ssr, LR_PROFILE),
                            stop_below=math.isfinite(factor))
        lr = f.lr(lm_p.ssr, lm.ssr)
        profile.append({"F_sat": f_hat * factor if math.isfinite(factor) else None,
                        "likelihood_ratio": lr})
        if not math.isfinite(factor):
            best_alt = (lr, lay_p, lm_p)
        elif lr >= LR_PROFILE:
            break  # a larger limit is already rejected: the profile rises from here on
    diag["F_sat_profile"] = profile
    if best_alt is not None and best_alt[0] < LR_PROFILE:
        diag["F_sat_confounded"] = ("a larger force limit (or none, with the gain free) fits "
                                    "as well: the clipped steps are indistinguishable from "
                                    "scaled ones")
        _, layout, lm = best_alt
        return False, False, layout, lm, diag
    trial = values.copy()
    trial[:, VSAT] = INACTIVE
    lay_v, lm_v = f.run(trial, f.joint_modes(True, vsat="held"), "V_sat profile ",
                        decide_at=f.ssr_at(lm.ssr, LR_PROFILE), stop_below=False)
    lr = f.lr(lm_v.ssr, lm.ssr)
    diag["V_sat_profile"] = {"likelihood_ratio_without_limit": lr}
    if lr < LR_PROFILE:
        return True, False, lay_v, lm_v, diag
    return True, True, layout, lm, diag


def _per_log_fits(f: _Fitter, values: np.ndarray) -> list[dict]:
    """Every log fitted alone (m_m, b_m, F_c, delay, gain, offset free; F_sat, V_sat and the
    deadband held at the joint fit's), from the joint optimum: estimates and stderrs."""
    modes = ["per-log"] * 5 + ["held"] * 3 + [
        "held" if f.settings.offsets == "none" else "per-log"]
    layout, lm = f.run(values, modes, "per-log fits ", independent=True)
    cols = layout.columns(lm.q)
    out = []
    for j, g in enumerate(f.logs):
        idx = layout.index[j][layout.index[j] >= 0]
        sub = LMResult(q=lm.q[idx], ssr=float(lm.ssr_per_log[j]), ssr_per_log=lm.ssr_per_log[[j]],
                       iterations=lm.iterations, converged=lm.converged,
                       jtj=lm.jtj[np.ix_(idx, idx)])
        sub_layout = Layout(index=np.arange(idx.size)[None, :], held=cols[[j]],
                            base=layout.base[idx], scale=layout.scale[idx],
                            log_kind=layout.log_kind[idx], lower=layout.lower[idx],
                            upper=layout.upper[idx], group=np.zeros(idx.size, int))
        stderr, _ = _covariance(sub, sub_layout, g.samples)
        entry = {"file": g.file}
        for k, c in enumerate(np.flatnonzero(layout.index[j] >= 0)):
            entry[NAMES[c]] = {"value": float(cols[j, c]), "stderr": float(stderr[k])}
        out.append(entry)
    return out


def fit_spring(logs: Sequence[StepLog]) -> tuple[float, float]:
    """k_s [N/m] and its stderr from logged x_m: F_l = k_s (x_m - x_l) + offset per log (LS)."""
    rows, y, cols = [], [], len(logs)
    for j, g in enumerate(logs):
        defl = g.x_m - (g.x_l if g.x_l is not None else 0.0)
        a = np.zeros((g.samples, 1 + cols))
        a[:, 0] = defl
        a[:, 1 + j] = 1.0
        rows.append(a)
        y.append(g.F_l)
    a = np.concatenate(rows)
    yy = np.concatenate(y)
    sol, *_ = np.linalg.lstsq(a, yy, rcond=None)
    res = yy - a @ sol
    s2 = float(res @ res) / max(len(yy) - a.shape[1], 1)
    cov = s2 * np.linalg.pinv(a.T @ a)
    k_s = float(sol[0])
    if not (k_s > 0 and math.isfinite(k_s)):
        raise UserError(f"x_m does not determine k_s (the fitted slope of F_l against x_m is "
                        f"{k_s!r}); give the calibrated spring with --k-s-N-per-m")
    return k_s, float(math.sqrt(max(cov[0, 0], 0.0)))


def _exclusions(logs: Sequence[StepLog], settings: FitSettings):
    """(logs kept, [(log, reasons)] left out) under settings.exclude_inconsistent: a log is
    left out when it disagrees with its reference sensor or its rest offset is large."""
    if not settings.exclude_inconsistent:
        return list(logs), []
    kept, out = [], []
    for g in logs:
        reasons = []
        ref = C.reference_agreement(g, settings.reference_tolerance)
        if ref is not None and not ref["agrees"]:
            reasons.append(f"disagrees with the reference (step ratio {ref['step_ratio']:.3g}, "
                           f"rest difference {ref['rest_difference']:+.3g})")
        step = _data_step(g)
        if step is not None and C.offset_check(rest_offset(g), step)["large"]:
            reasons.append(f"large rest offset ({rest_offset(g):+.3g} against a step of "
                           f"{step:.3g})")
        (out.append((g, reasons)) if reasons else kept.append(g))
    if not kept:
        raise UserError("--exclude-inconsistent leaves no log to fit: every log is flagged ("
                        + "; ".join(f"{g.file}: {', '.join(r)}" for g, r in out) + ")")
    return kept, out


def _spring_constant(logs: Sequence[StepLog], settings: FitSettings):
    if settings.k_s is not None:
        return float(settings.k_s), False, None
    if all(g.x_m is not None for g in logs):
        k_s, err = fit_spring(logs)
        return k_s, True, err
    raise UserError("the spring constant is unknown: give --k-s-N-per-m (or "
                    "--k-s-N-m-per-rad), or log x_m so k_s can be fitted")


def fit(fit_logs: Sequence[StepLog], validation_logs: Sequence[StepLog] = (),
        settings: FitSettings | None = None,
        progress: Callable[[str], None] | None = None) -> FitResult:
    """Identify the plant from `fit_logs`; report fit % on them and on `validation_logs`.

    Validation logs never enter the estimate: they are simulated with the fitted parameters,
    their sensor zero read from their rest segment before the command first changes and
    (per-log delays) their delay aligned by their response onset. progress(message) is
    called at each stage and LM iteration.
    """
    # One BLAS thread: numpy's linear algebra here is small (LM steps, the convex stage's
    # least squares), and OpenBLAS's idle workers spin after each call on the cores XLA's
    # Jacobian passes run on (measured: the joint fit 4.3-4.6 s -> 3.2-3.4 s on 2 cores).
    with threadpool_limits(limits=1, user_api="blas"):
        return _fit(fit_logs, validation_logs, settings, progress)


def _fit(fit_logs: Sequence[StepLog], validation_logs: Sequence[StepLog],
         settings: FitSettings | None, progress: Callable[[str], None] | None) -> FitResult:
    settings = settings or FitSettings()
    if not jax.config.jax_enable_x64:
        raise ValueError("identify.fit needs float64: jax.config.update('jax_enable_x64', True)")
    t_start = time.perf_counter()
    say = progress or (lambda _msg: None)
    if not fit_logs:
        raise UserError("no logs to fit")
    fit_logs, excluded = _exclusions(fit_logs, settings)
    k_s, k_s_fitted, k_s_err = _spring_constant(fit_logs, settings)
    f = _Fitter(fit_logs, settings, k_s, progress)
    f.roles = ["validation"] * len(validation_logs) + ["excluded"] * len(excluded)
    all_logs = list(fit_logs) + list(validation_logs) + [g for g, _ in excluded]
    rest = np.array([rest_offset(g) for g in fit_logs])

    # one padded batch for every log: the fit batch and validation chunks share the compiled
    # programs (the simulation n_fit logs per call, the Jacobian `rows`; same sample and step
    # counts); both compile in the background while the convex stage runs (v_eps is traced:
    # set afterwards)
    full, grid = prepare(all_logs, k_s, f.h, 1.0)
    batch = _select(full, np.arange(f.n), np.ones(f.n))
    rows = chunk_rows(f.n)
    part = split_batch(batch, rows)[0]
    say("compiling the simulator and its Jacobian (in the background); convex start")
    with ThreadPoolExecutor(max_workers=2) as pool:
        zeros = jnp.zeros((rows, 8))
        sim_job = pool.submit(lambda: simulate_logs.lower(jnp.zeros((f.n, 8)), batch,
                                                          grid).compile())
        jac_job = pool.submit(lambda: log_normal_equations.lower(
            zeros, jnp.zeros(rows), part, grid).compile())
        windows = [w for w in (7, 13, 25) if w <= min(g.samples for g in f.logs) // 2] or [5]
        starts = [convex_start(f.logs, k_s, settings, rest, w) for w in windows]
        v_eps = settings.friction_smoothing * max(st.peak_speed for st in starts)
        grid = type(grid)(h=grid.h, k_s=grid.k_s, v_eps=jnp.asarray(float(v_eps)), K=grid.K)
        programs = (sim_job.result(), jac_job.result())
    f.evaluator = Evaluator(batch, grid, programs, rows, sim_rows=f.n)
    start, values = _best_start(f, starts, rest)

    say(f"joint fit of {f.n} log(s), {f.n_obs} samples")
    layout, lm = f.run(values, f.joint_modes(start.saturating), "joint fit ")
    say("force limit: saturation probe / profile likelihood of F_sat and V_sat")
    saturating, v_sat_free, layout, lm, sat_diag = _saturation(f, start, layout, lm)
    cols = layout.columns(lm.q)
    sim, sat_frac, peak = (np.asarray(a) for a in _simulate(f, cols))
    saturating = saturating and float(np.max(sat_frac)) * grid.K >= 3
    stderr_q, _ = _covariance(lm, layout, f.n_obs)

    per_log = []
    if settings.per_log_fits and f.n >= 2:
        say("per-log fits (consistency)")
        per_log = _per_log_fits(f, cols)
    # a limit above every command acts only through eq 12's speed term (see _parameters)
    beyond = saturating and float(cols[0, FSAT]) > _largest_command(f, cols)
    params, between = _parameters(f, layout, lm, stderr_q, cols, saturating, v_sat_free,
                                  peak, per_log, beyond)
    say("validation")
    outcomes, residuals, commands = _outcomes(f, all_logs, cols, sim, sat_frac, full, grid,
                                              params)
    checks = residual_checks(residuals, commands)
    checks["rms"] = float(math.sqrt(lm.ssr / f.n_obs))
    checks["unit"] = UNITS[settings.units]["force"]
    checks["noise_std_estimate"] = float(math.sqrt(lm.ssr / max(f.n_obs - layout.n_q, 1)))
    block = C.summarize(outcomes, per_log, between, params, k_s, settings.units)
    block["excluded"] = [{"file": g.file, "reasons": r} for g, r in excluded]
    if beyond:
        extrapolated = _extrapolated_limit(params, cols, v_sat_free)
        sat_diag["force_limit_extrapolated"] = extrapolated
        block.setdefault("warnings", []).append(
            f"F_sat, V_sat: {extrapolated['summary']}")
    theta = cols[0, :8].copy()
    theta[D] = params["delay_s"].value if params["delay_s"].value is not None else theta[D]
    diagnostics = {
        "convex_start": {k: float(x) for k, x in zip(PARAMETERS, start.theta, strict=True)},
        "convex_window_samples": start.window,
        "convex_saturated_samples": start.saturated_samples,
        **sat_diag,
        "lm_iterations": lm.iterations,
        "lm_converged": lm.converged,
        "integration_step_s": f.h,
        "friction_smoothing_speed": v_eps,
        "offsets": settings.offsets,
        "delays": settings.delays,
        "model": ("m_m x'' + b_m x' + F_c tanh(x'/v_eps) + k_s (x - x_l) = clip(g D(u(t - d)), "
                  "+-F_sat max(0, 1 - |x'|/V_sat)); D(u) = sign(u) max(|u| - deadband, 0); "
                  "F_l = k_s (x - x_l) + offset"),
    }
    return FitResult(parameters=params, k_s=k_s, k_s_fitted=k_s_fitted, k_s_stderr=k_s_err,
                     logs=outcomes, residuals=checks, units=settings.units, theta=theta,
                     diagnostics=diagnostics, consistency=block,
                     elapsed_s=time.perf_counter() - t_start)


def _largest_command(f: _Fitter, cols: np.ndarray) -> float:
    """The largest force the fitted model is commanded to deliver, g·max(|F_m_cmd| − deadband)
    over the fit logs [N]."""
    cmd = np.concatenate([g.F_m_cmd for g in f.logs])
    return float(cols[0, G] * np.max(np.maximum(np.abs(cmd) - cols[0, DB], 0.0)))


def _extrapolated_limit(params: dict, cols: np.ndarray, v_sat_free: bool) -> dict:
    """The fitted force limit of a fit whose every command stays below it (diagnostics)."""
    f_sat, v_sat = float(cols[0, FSAT]), float(cols[0, VSAT]) if v_sat_free else math.inf
    unit = params["F_sat"].unit
    return {"F_sat_at_rest": f_sat, "V_sat_at_no_force": v_sat,
            "largest_command": params["F_sat"].lower_bound,
            "summary": (f"the model's force limit ({f_sat:.4g} {unit} at rest, falling with "
                        f"speed) is above every command ({params['F_sat'].lower_bound:.4g} "
                        f"{unit}): the logs "
                        "show the force falling with speed, not the limit itself; both are "
                        "reported as bounds (the simulation and fit % keep the fitted line)")}


def _simulate(f: _Fitter, cols: np.ndarray):
    return f.evaluator.simulate_all(cols)


def _estimate(name: str, unit: str, value: float, stderr: float,
              interval: tuple[float, float], basis: str) -> ParameterEstimate:
    """An estimate, or not identifiable when its interval reaches zero or is unbounded."""
    if not math.isfinite(stderr) or interval[0] <= 0:
        ub = interval[1] if math.isfinite(stderr) else None
        return ParameterEstimate(
            name, unit, False, upper_bound=ub,
            note=("not determined: " + (
                f"its 95% interval reaches zero; the logs bound it above by {ub:.6g} {unit}"
                if ub is not None else "the logs carry no information on it")
                + f". To determine it, {EXPERIMENTS[name]}."))
    return ParameterEstimate(name, unit, True, value=value, stderr=stderr,
                             interval=interval, basis=basis)


def _parameters(f: _Fitter, layout: Layout, lm: LMResult, stderr_q: np.ndarray,
                cols: np.ndarray, saturating: bool, v_sat_free: bool, peak: np.ndarray,
                per_log: list[dict], beyond: bool):
    """The reported estimates: the joint fit's value; its interval widened to the
    between-log one (random effects over the per-log fits) when that is wider; the delay
    (per-log) summarized over the logs. beyond: the fitted limit lies above every command.
    Returns (estimates, between-log summaries)."""
    units = UNITS[f.settings.units]
    names = list(("m_m", "b_m", "F_sat", "V_sat", "F_c", "delay_s", "command_gain"))
    if f.settings.deadband:
        names.append("command_deadband")
    max_force = _largest_command(f, cols)
    peak_fit = float(np.max(peak))
    # A limit every command stays below acts only through eq 12's speed term: the logs show
    # the force falling with speed, and F_sat (at rest) and V_sat (at no force) are that
    # line extrapolated beyond every force and speed logged, not observed (no force level
    # on the far side of F_sat): both are reported as bounds, the line in the note
    f_sat_fit, v_sat_fit = float(cols[0, FSAT]), float(cols[0, VSAT])
    units_f, units_v = units["F_sat"], units["V_sat"]
    line = (f"the fitted limit falls from {f_sat_fit:.4g} {units_f} at rest to 0 at "
            f"{v_sat_fit:.4g} {units_v}" if v_sat_free else
            f"the fitted limit is {f_sat_fit:.4g} {units_f}")
    params: dict[str, ParameterEstimate] = {}
    between: dict[str, dict] = {}
    for name in names:
        c = PARAMETERS.index(name)
        unit = units[name]
        if name == "F_sat" and beyond:
            params[name] = ParameterEstimate(
                name, unit, False, lower_bound=max_force,
                note=(f"not determined: no fit log commands more than {max_force:.6g} {unit}, "
                      f"below the fitted force limit at rest; the logs show the available "
                      f"force falling with speed ({line}), so F_sat >= {max_force:.6g} {unit} "
                      f"is what they support, and the limit at rest is an extrapolation. To "
                      f"determine it, {EXPERIMENTS[name]}."))
            continue
        if name == "V_sat" and beyond:
            params[name] = ParameterEstimate(
                name, unit, False, lower_bound=peak_fit,
                note=(f"not determined: the logs show the available force falling with speed "
                      f"({line}), but every force and speed logged lies inside that line's "
                      f"ends, so both ends are extrapolations of it; the motor reached "
                      f"{peak_fit:.6g} {unit}, so V_sat > {peak_fit:.6g} {unit}. To determine "
                      f"it, {EXPERIMENTS[name]}."))
            continue
        if name == "F_sat" and not saturating:
            params[name] = ParameterEstimate(
                name, unit, False, lower_bound=max_force,
                note=("not determined: no fit log is shown to reach the motor's force limit "
                      "(a larger limit, or none with the gain free, fits as well); the fitted "
                      f"model delivers up to {max_force:.6g} {unit} unsaturated, so "
                      f"F_sat >= {max_force:.6g} {unit}. To determine it, {EXPERIMENTS[name]}."))
            continue
        if name == "V_sat" and not (saturating and v_sat_free):
            params[name] = ParameterEstimate(
                name, unit, False, lower_bound=peak_fit,
                note=("not determined: the logs do not show the force limit falling with speed; "
                      f"the motor reached {peak_fit:.6g} {unit} with force to spare, so "
                      f"V_sat > {peak_fit:.6g} {unit}. To determine it, {EXPERIMENTS[name]}."))
            continue
        q_of_log = layout.index[:, c]
        if name == "delay_s" and f.settings.delays == "per-log" and f.n >= 2:
            re = C.random_effects(cols[:, D], stderr_q[q_of_log])
            between[name] = re
            if "mean" in re:
                # each log determines its own delay; the interval is the spread of the logs'
                # (it may reach below zero: a gap at the step lets a logged step run late)
                params[name] = ParameterEstimate(
                    name, unit, True, value=re["mean"], stderr=re["stderr"],
                    interval=tuple(re["ci95"]), basis=f"between logs ({f.n} per-log delays)")
                continue
        value, se = float(cols[0, c]), float(stderr_q[q_of_log[0]])
        interval, basis = (value - 1.96 * se, value + 1.96 * se), "joint fit"
        if per_log and name in per_log[0]:
            re = C.random_effects(np.array([e[name]["value"] for e in per_log]),
                                  np.array([e[name]["stderr"] for e in per_log]))
            re["joint_value"], re["joint_stderr"] = value, se
            between[name] = re
            if "mean" in re and math.isfinite(se):
                half = 0.5 * (re["ci95"][1] - re["ci95"][0])
                if half > 1.96 * se and value - 1.96 * se > 0:
                    # the joint fit determines it; the logs spread it wider: the between-log
                    # interval (clipped at zero: these parameters are non-negative)
                    params[name] = ParameterEstimate(
                        name, unit, True, value=value, stderr=re["stderr"],
                        interval=(max(value - half, 0.0), value + half),
                        basis=f"between logs ({re['logs']} per-log fits)")
                    continue
        params[name] = _estimate(name, unit, value, se, interval, basis)
    return params, between


def _data_step(log: StepLog) -> float | None:
    lv = C.step_levels(log, log.F_l)
    return None if lv is None else lv[2] - lv[0]


def _validation_columns(f: _Fitter, logs: Sequence[StepLog], cols: np.ndarray,
                        params: dict) -> np.ndarray:
    """Columns for held-out logs: the fitted θ; the delay aligned by the log's own response
    onset (per-log delays: onset minus the fit logs' median onset-to-delay lag); offset 0."""
    out = np.tile(cols[0], (len(logs), 1))
    out[:, OFF] = 0.0
    d_mean = params["delay_s"].value if params["delay_s"].value is not None else cols[0, D]
    out[:, D] = d_mean
    lags = [o - cols[j, D] for j, o in enumerate(f.onsets) if o is not None]
    if f.settings.delays == "per-log" and lags:
        lag = float(np.median(lags))
        for k, g in enumerate(logs):
            o = C.onset_s(g)
            gaps = C.sampling_gaps(g, *_GAP_WINDOW)
            if o is not None:
                out[k, D] = float(np.clip(o - lag, -gaps["step_time_uncertainty_s"],
                                          f.settings.delay_max_s))
    return out


def _outcomes(f: _Fitter, all_logs: Sequence[StepLog], cols: np.ndarray, sim: np.ndarray,
              sat_frac: np.ndarray, full: LogArrays, grid, params: dict):
    """Per-log outcomes (fit logs first, then held-out ones, simulated by the fit's programs
    in parts of their size), and the fit logs' residuals and commands."""
    held = list(all_logs[f.n:])
    vcols = _validation_columns(f, held, cols, params)
    vsim, vsat = [], []
    if held:
        rows = np.arange(f.n, len(all_logs))
        vsim, vsat, _ = f.evaluator.with_batch(_select(full, rows, np.ones(rows.size))) \
            .simulate_all(vcols)
    outcomes, residuals, commands = [], [], []
    roles = getattr(f, "roles", None) or ["validation"] * len(held)
    for j, g in enumerate(all_logs):
        if j < f.n:
            raw, frac, role = sim[j, : g.samples], float(sat_frac[j]), "fit"
            off, delay = float(cols[j, OFF]), float(cols[j, D])
            residuals.append(g.F_l - raw - off)
            commands.append(g.F_m_cmd)
        else:
            k = j - f.n
            raw, frac, role = vsim[k][: g.samples], float(vsat[k]), roles[k]
            delay = float(vcols[k, D])
            first = C.first_change(g)
            off = (float(np.mean(g.F_l[:first] - raw[:first]))
                   if first >= 5 and f.settings.offsets != "none" else
                   float(np.mean(cols[:, OFF])))
        y_hat = raw + off
        step = _data_step(g)
        step = step if step is not None else float(np.ptp(raw))
        outcomes.append(LogFit(
            g.file, role, g.samples, fit_percent(g.F_l, y_hat), off, g.t - g.t[0], g.F_m_cmd,
            g.F_l, y_hat, frac, steady_ratio(g, y_hat, off), delay_s=delay,
            sampling=C.sampling_gaps(g, *_GAP_WINDOW),
            offset_check=C.offset_check(off, step),
            reference=C.reference_agreement(g, f.settings.reference_tolerance),
            ringing_hz=C.ringing_frequency_hz(g)))
    return outcomes, residuals, commands
