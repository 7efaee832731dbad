"""Hardware identification from logged step responses: m_m, b_m, F_c, F_sat, V_sat, delay, gain.

Model (the paper's case 1, fixed load, with the nonlinearities real hardware shows):

    m_m x_m'' + b_m x_m' + F_c tanh(x_m'/v_eps) + k_s (x_m - x_l) = F_m
    F_m = clip(g · F_m_cmd(t - d), ±L(x_m')),   L(v) = F_sat · max(0, 1 - |v|/V_sat)   (eq 12)
    F_l = k_s (x_m - x_l) + offset_log

g is the command gain (the motor's torque constant is never exact), d a transport delay
(continuous: each delayed command change is placed at its exact time inside the integration
step through the input Gramian of the rest of the step, so the simulation is smooth in d),
offset_log a sensor zero, one per log (each experiment re-zeroes the spring sensor; the real
logs' rest levels differ by more than their standard errors). sign() is smoothed to
tanh(v/v_eps) so the output error has gradients; v_eps is a fixed fraction of the peak motor
speed the data show (FitSettings), and the friction force is capped at what stops the mass
in one step, so it sticks instead of chattering.

Estimation, two stages:

1. convex (cvxpy): with x_m = F_l/k_s and Savitzky-Golay derivatives on a uniform resampling,
   the equation of motion is linear in (m_m, b_m, F_c, g); a non-negative Huber fit gives the
   start, the delay by a grid search with ordinary least squares. Samples where the commanded
   force clearly exceeds the implied motor force are saturated; on them |F_m| = F_sat - c|v|
   (c = F_sat/V_sat) is again linear: a second Huber fit starts F_sat and V_sat.
2. output error (JAX): every log is simulated on a fine uniform grid (exact zero-order-hold
   discretization of the linear part, the nonlinear forces held over each step; outputs at the
   log's own irregular sample times by cubic Hermite interpolation) and the simulation error of
   all logs is minimized jointly by Levenberg-Marquardt, the Jacobian by forward-mode
   differentiation through the `lax.scan` rollout.

Uncertainty: Σ = s² (JᵀJ)⁻¹ at the optimum, s² = SSR/(N - p) (GUIDE §5), 95% CI = θ ± 1.96σ.
A parameter the logs do not determine is reported without a value, with the bound the data give.

Units: SI (kg, N s/m, N, m/s, s); a rotary log uses the same mathematics in kg m², N m s/rad,
N m, rad/s. jax float64 must be enabled (`jax.config.update("jax_enable_x64", True)`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from .design import Design, design_toml
from .errors import UserError
from .logs import StepLog

PARAMETERS = ("m_m", "b_m", "F_c", "delay_s", "command_gain", "F_sat", "V_sat")
"""The physical parameters, in the order of the parameter vector."""

_LOG_SCALED = {"m_m", "F_sat", "V_sat"}  # strictly positive: fitted as log(value)

UNITS = {
    "linear": {"m_m": "kg", "b_m": "N s/m", "k_s": "N/m", "F_sat": "N", "V_sat": "m/s",
               "F_c": "N", "delay_s": "s", "command_gain": "1", "force": "N"},
    "rotary": {"m_m": "kg m^2", "b_m": "N m s/rad", "k_s": "N m/rad", "F_sat": "N m",
               "V_sat": "rad/s", "F_c": "N m", "delay_s": "s", "command_gain": "1",
               "force": "N m"},
}

EXPERIMENTS = {
    "m_m": "log steps with a clear transient (a rise time of several samples) so the "
           "spring-mass resonance is resolved",
    "b_m": "log steps whose transient decays over many samples (or sinusoids near the "
           "resonance) so the damping is resolved",
    "F_c": "log slow, small motions (a slow ramp or a low-frequency sine of the command) "
           "where Coulomb friction is a large part of the motor force",
    "delay_s": "log steps sampled faster than the delay",
    "command_gain": "log steps that settle, so the steady spring force shows the gain",
    "F_sat": "log a step whose command exceeds the motor's peak force, so the force limit "
             "is reached and held",
    "V_sat": "log large steps (or fast sines) that drive the motor speed toward its no-load "
             "speed while force-limited",
}


@dataclass(frozen=True)
class FitSettings:
    """How to fit.

    k_s: spring stiffness [N/m; rotary N m/rad]; None fits it from logged x_m.
    units: "linear" or "rotary" (labels only; the mathematics is the same).
    delay_max_s: largest transport delay searched [s].
    step_s: internal integration step [s]; None chooses min(median dt/2, 0.25/ω_n).
    max_iter: Levenberg-Marquardt iterations at most.
    friction_smoothing: v_eps as a fraction of the peak motor speed in the data [-].
    offsets: "per-log" (one sensor zero per log) or "shared" (one for all) or "none".
    """

    k_s: float | None = None
    units: str = "linear"
    delay_max_s: float = 0.05
    step_s: float | None = None
    max_iter: int = 100
    friction_smoothing: float = 0.001
    offsets: str = "per-log"

    def __post_init__(self) -> None:
        if self.k_s is not None and not (math.isfinite(self.k_s) and self.k_s > 0):
            raise ValueError(f"FitSettings.k_s must be positive and finite, got {self.k_s!r}")
        if self.units not in UNITS:
            raise ValueError(f"FitSettings.units must be 'linear' or 'rotary', got {self.units!r}")
        if not (math.isfinite(self.delay_max_s) and self.delay_max_s >= 0):
            raise ValueError("FitSettings.delay_max_s must be non-negative and finite")
        if self.step_s is not None and not (math.isfinite(self.step_s) and self.step_s > 0):
            raise ValueError("FitSettings.step_s must be positive and finite")
        if self.max_iter < 1:
            raise ValueError("FitSettings.max_iter must be >= 1")
        if not (0 < self.friction_smoothing < 1):
            raise ValueError("FitSettings.friction_smoothing must lie in (0, 1)")
        if self.offsets not in ("per-log", "shared", "none"):
            raise ValueError("FitSettings.offsets must be 'per-log', 'shared' or 'none'")


# ---------------------------------------------------------------------------------------------
# The simulator: one log, one parameter vector; vmapped over logs.


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class LogArrays:
    """One log (or, batched, many: logs axis first) on the simulator's grids.

    t [s] sample times from the log's start; u [N] the command logged at t (held until the
    next sample); t_level [s] when the command's current level began (the first sample of
    its run of equal values); u_first [N] the command before the log; xl_fine [m] load
    position at the fine-step midpoints; xl [m] at the samples; idx, frac: fine-grid
    interval and fraction of each sample; y [N] measured F_l; w the sample weight (1, or 0
    for padding).
    """

    t: jax.Array
    u: jax.Array
    t_level: jax.Array
    u_first: jax.Array
    xl_fine: jax.Array
    xl: jax.Array
    idx: jax.Array
    frac: jax.Array
    y: jax.Array
    w: jax.Array


@functools.partial(jax.tree_util.register_dataclass, data_fields=["h", "k_s", "v_eps"],
                   meta_fields=["K"])
@dataclass(frozen=True)
class Grid:
    """Simulation settings: step h [s], k_s [N/m], v_eps [m/s] (traced, so a new value needs
    no recompilation) and the number of steps K (static: it sets array lengths)."""

    h: jax.Array
    k_s: jax.Array
    v_eps: jax.Array
    K: int


def _held_command(t: jax.Array, log: LogArrays) -> tuple[jax.Array, jax.Array]:
    """The held command at times t [N] and when its current level began [s] (-inf before
    the log: the command is taken as u_first for all earlier time)."""
    i = jnp.searchsorted(log.t, t, side="right") - 1
    before = i < 0
    j = jnp.maximum(i, 0)
    return jnp.where(before, log.u_first, log.u[j]), jnp.where(before, -jnp.inf, log.t_level[j])


def _input_gramian(a: jax.Array, b: jax.Array, tau: jax.Array) -> jax.Array:
    """Γ(τ) = ∫_0^τ e^{A s} B ds by its Taylor series to τ⁴ (τ <= h, ‖A h‖ <= ~0.5: the next
    term is below 3e-4 of one step's input and enters only at command changes)."""
    ab = a @ b
    a2b = a @ ab
    a3b = a @ a2b
    return tau * b + tau**2 / 2 * ab + tau**3 / 6 * a2b + tau**4 / 24 * a3b


def _discretize(m_m: jax.Array, b_m: jax.Array, k_s: jax.Array,
                h: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Exact zero-order-hold discretization of m x'' + b x' + k x = f over one step h."""
    zero = jnp.zeros_like(m_m)
    a = jnp.stack([
        jnp.stack([zero, zero + 1.0, zero]),
        jnp.stack([-k_s / m_m, -b_m / m_m, 1.0 / m_m]),
        jnp.stack([zero, zero, zero]),
    ]) * h
    e = _expm_small(a)
    return e[:2, :2], e[:2, 2]


def _expm_small(a: jax.Array, squarings: int = 6, order: int = 10) -> jax.Array:
    """exp(a) for a small matrix: Taylor series of a/2^squarings, then squared back.

    Straight-line code (no data-dependent branches, unlike a Pade expm), so it compiles fast
    under forward-mode differentiation; for ‖a‖ <= 4 the truncation error is below 1e-16."""
    b = a / (2.0 ** squarings)
    term = jnp.eye(a.shape[0], dtype=a.dtype)
    total = term
    for k in range(1, order + 1):
        term = term @ b / k
        total = total + term
    for _ in range(squarings):
        total = total @ total
    return total


def _friction(f_c: jax.Array, v: jax.Array, m_m: jax.Array, grid: Grid) -> jax.Array:
    """Coulomb friction F_c sign(v), smoothed to F_c tanh(v/v_eps) [N] and held within the
    force that would just stop the mass in one step (|f| <= m |v| / h): with the force held
    over the step, a larger friction force would reverse v and chatter instead of sticking."""
    f = f_c * jnp.tanh(v / grid.v_eps)
    cap = m_m * jnp.abs(v) / grid.h
    return jnp.clip(f, -cap, cap)


def simulate_log(theta: jax.Array, log: LogArrays, grid: Grid) -> tuple[jax.Array, ...]:
    """Simulate one log: (F_l at the sample times [N], without offset; fraction of fine steps
    with the force limit active [-]; peak |x_m'| [m/s]).

    theta: (m_m, b_m, F_c, delay_s, command_gain, F_sat, V_sat), SI. One log; vmap for many.
    """
    m_m, b_m, f_c, d, g, f_sat, v_sat = (theta[i] for i in range(7))
    k_s, h = grid.k_s, grid.h
    tau = jnp.arange(grid.K + 1, dtype=theta.dtype) * h
    # over fine step k the delayed command is u_a, then u_b from fraction phi of the step on
    # (one change per step at most): exact for a held command, smooth in the delay d
    u_a, _ = _held_command(tau[:-1] - d, log)
    u_b, began = _held_command(tau[1:] - d, log)
    phi = jnp.clip((began + d - tau[:-1]) / h, 0.0, 1.0)
    ad, bd = _discretize(m_m, b_m, k_s, h)
    a_c = jnp.stack([jnp.stack([jnp.zeros_like(m_m), jnp.ones_like(m_m)]),
                     jnp.stack([-k_s / m_m, -b_m / m_m])])
    b_c = jnp.stack([jnp.zeros_like(m_m), 1.0 / m_m])
    f0 = jnp.clip(g * log.u_first, -f_sat, f_sat)
    x0 = f0 / k_s + log.xl_fine[0]
    state0 = jnp.stack([x0, jnp.zeros_like(x0)])

    def forces(v, ua, ub, xl):
        limit = f_sat * jnp.maximum(0.0, 1.0 - jnp.abs(v) / v_sat)
        fa = jnp.clip(g * ua, -limit, limit)
        fb = jnp.clip(g * ub, -limit, limit)
        return fa - _friction(f_c, v, m_m, grid) + k_s * xl, fb - fa, jnp.abs(g * ub) > limit

    def step(state, inputs):
        # the nonlinear force is evaluated at the step's mid speed (predicted with the force
        # at its start), which makes the saturation and friction second-order accurate in h
        ua, ub, ph, xl = inputs
        gamma = _input_gramian(a_c, b_c, (1.0 - ph) * h)
        f_start, jump, _ = forces(state[1], ua, ub, xl)
        predicted = ad @ state + bd * f_start + gamma * jump
        f_mid, jump, saturated = forces(0.5 * (state[1] + predicted[1]), ua, ub, xl)
        new = ad @ state + bd * f_mid + gamma * jump
        return new, (new, saturated)

    _, (states, saturated) = jax.lax.scan(step, state0, (u_a, u_b, phi, log.xl_fine))
    states = jnp.concatenate([state0[None, :], states], axis=0)
    x, v = states[:, 0], states[:, 1]
    i, s = log.idx, log.frac
    s2, s3 = s * s, s * s * s
    x_t = ((2 * s3 - 3 * s2 + 1) * x[i] + (s3 - 2 * s2 + s) * h * v[i]
           + (-2 * s3 + 3 * s2) * x[i + 1] + (s3 - s2) * h * v[i + 1])
    return k_s * (x_t - log.xl), jnp.mean(saturated), jnp.max(jnp.abs(v))


def prepare(logs: Sequence[StepLog], k_s: float, h: float, v_eps: float,
            samples: int | None = None, steps: int | None = None) -> tuple[LogArrays, Grid]:
    """Put logs on the simulator's grids, padded to a common length (logs axis first).

    samples/steps: pad to at least this many samples / fine steps (so repeated fits of
    same-sized logs reuse one compiled program).
    """
    durations = [float(g.t[-1] - g.t[0]) for g in logs]
    K = _bucket(max(int(math.ceil(max(durations) / h)) + 2, steps or 0))
    S = _bucket(max(max(g.samples for g in logs), samples or 0))
    fields_: dict[str, list] = {k: [] for k in LogArrays.__dataclass_fields__}
    for g in logs:
        t = g.t - g.t[0]
        n = g.samples
        xl = g.x_l if g.x_l is not None else np.zeros(n)
        tau_mid = (np.arange(K) + 0.5) * h
        xl_fine = np.interp(tau_mid, t, xl)
        pad = S - n
        t_pad = t[-1] + h * np.arange(1, pad + 1)
        idx = np.floor(t / h).astype(np.int64)
        idx = np.clip(idx, 0, K - 1)
        frac = t / h - idx
        fields_["t"].append(np.concatenate([t, t_pad]))
        fields_["u"].append(np.concatenate([g.F_m_cmd, np.full(pad, g.F_m_cmd[-1])]))
        starts = np.concatenate([[0], np.flatnonzero(np.diff(g.F_m_cmd) != 0) + 1])
        run = np.searchsorted(starts, np.arange(n), side="right") - 1
        t_level = t[starts[run]]
        fields_["t_level"].append(np.concatenate([t_level, np.full(pad, t_level[-1])]))
        fields_["u_first"].append(g.F_m_cmd[0])
        fields_["xl_fine"].append(xl_fine)
        fields_["xl"].append(np.concatenate([xl, np.full(pad, xl[-1])]))
        fields_["idx"].append(np.concatenate([idx, np.full(pad, idx[-1])]))
        fields_["frac"].append(np.concatenate([frac, np.full(pad, frac[-1])]))
        fields_["y"].append(np.concatenate([g.F_l, np.full(pad, g.F_l[-1])]))
        fields_["w"].append(np.concatenate([np.ones(n), np.zeros(pad)]))
    arrays = {k: jnp.asarray(np.stack(v)) for k, v in fields_.items()}
    return LogArrays(**arrays), Grid(h=jnp.asarray(float(h)), k_s=jnp.asarray(float(k_s)),
                                     v_eps=jnp.asarray(float(v_eps)), K=K)


def _bucket(n: int) -> int:
    """Round a length up to a multiple of 2^(bits - 3), so that logs of similar size share one
    compiled simulator (the padding costs at most a quarter of the length)."""
    p = 1 << max(int(n - 1).bit_length() - 3, 0)
    return -(-n // p) * p


@jax.jit
def simulate_batch(theta: jax.Array, batch: LogArrays, grid: Grid) -> tuple[jax.Array, ...]:
    """simulate_log for every log of a batch: F_l (n, S) [N], saturated fraction (n,) [-],
    peak speed (n,) [m/s]."""
    return jax.vmap(simulate_log, in_axes=(None, 0, None))(theta, batch, grid)


# ---------------------------------------------------------------------------------------------
# Stage 1: convex start.


@dataclass(frozen=True)
class ConvexStart:
    """Starting values from the convex stage (SI) and what it saw.

    theta: the 7 parameters (F_sat, V_sat = inf when no saturation was seen); saturating: True
    when samples with the commanded force above the implied motor force were found;
    peak_speed [m/s]: the largest smoothed |x_m'|; window: Savitzky-Golay window [samples].
    """

    theta: np.ndarray
    saturating: bool
    peak_speed: float
    window: int
    saturated_samples: int


def _rest_offset(log: StepLog) -> float:
    """Sensor zero [N]: mean F_l before the command first changes, when the log starts at rest
    with a zero command (otherwise offset and gain cannot be told apart there: 0)."""
    change = np.flatnonzero(log.F_m_cmd != log.F_m_cmd[0])
    first = int(change[0]) if change.size else log.samples
    if first < 5 or log.F_m_cmd[0] != 0:
        return 0.0
    return float(np.mean(log.F_l[:first]))


@dataclass
class _Regression:
    """Rows of the convex regression, all logs stacked, one resampled grid per log."""

    acc: np.ndarray
    vel: np.ndarray
    x: np.ndarray
    xl: np.ndarray
    cmd: list[np.ndarray]  # per delay candidate
    valid: np.ndarray


def _regression_rows(logs: Sequence[StepLog], k_s: float, offsets: Sequence[float],
                     delays: np.ndarray, window: int) -> _Regression:
    from scipy.signal import savgol_filter

    acc, vel, x, xl_all, valid = [], [], [], [], []
    cmds: list[list[np.ndarray]] = [[] for _ in delays]
    for g, off in zip(logs, offsets, strict=True):
        t = g.t - g.t[0]
        dt = float(np.median(np.diff(t)))
        tg = np.arange(0.0, t[-1], dt)
        xl = g.x_l if g.x_l is not None else np.zeros(g.samples)
        xm = (g.F_l - off) / k_s + xl
        xg = np.interp(tg, t, xm)
        xlg = np.interp(tg, t, xl)
        right = np.clip(np.searchsorted(t, tg), 0, g.samples - 1)
        near = np.minimum(np.abs(tg - t[right]), np.abs(tg - t[np.maximum(right - 1, 0)]))
        ok = near <= 1.5 * dt
        # a gap spoils the derivatives of a whole window around it
        ok = np.convolve(ok.astype(float), np.ones(window), mode="same") >= window - 0.5
        w = min(window, len(tg) - (1 - len(tg) % 2))
        xs = savgol_filter(xg, w, 3, deriv=0)
        vs = savgol_filter(xg, w, 3, deriv=1, delta=dt)
        as_ = savgol_filter(xg, w, 3, deriv=2, delta=dt)
        # the held command on the grid, smoothed like x_m (same filter: the filtered signals
        # obey the same linear equation); a delay shifts the smoothed command
        k = np.clip(np.searchsorted(t, tg, side="right") - 1, 0, g.samples - 1)
        us = savgol_filter(g.F_m_cmd[k], w, 3, deriv=0)
        for j, d in enumerate(delays):
            cmds[j].append(np.interp(tg - d, tg, us))
        acc.append(as_)
        vel.append(vs)
        x.append(xs)
        xl_all.append(savgol_filter(xlg, w, 3, deriv=0))
        valid.append(ok)
    cat = np.concatenate
    return _Regression(acc=cat(acc), vel=cat(vel), x=cat(x), xl=cat(xl_all),
                       cmd=[cat(c) for c in cmds], valid=cat(valid))


def _huber_fit(a: np.ndarray, b: np.ndarray, nonneg: Sequence[bool]) -> np.ndarray:
    """argmin Σ huber((A θ - b)/σ) subject to θ_i ≥ 0 where nonneg[i]; columns pre-scaled."""
    import cvxpy as cp

    if a.shape[0] > 8000:  # every k-th row: enough for a start, keeps the solve fast
        k = -(-a.shape[0] // 8000)
        a, b = a[::k], b[::k]
    scale = np.maximum(np.sqrt(np.mean(a * a, axis=0)), 1e-300)
    an = a / scale
    ls, *_ = np.linalg.lstsq(an, b, rcond=None)
    res = an @ ls - b
    sigma = 1.4826 * float(np.median(np.abs(res - np.median(res)))) or float(np.std(res)) or 1.0
    th = cp.Variable(a.shape[1])
    cons = [th[i] >= 0 for i, flag in enumerate(nonneg) if flag]
    prob = cp.Problem(cp.Minimize(cp.sum(cp.huber((an @ th - b) / sigma, 1.345))), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        prob.solve(solver=cp.SCS)
    if th.value is None:
        return np.maximum(ls, 0) / scale
    return np.asarray(th.value, dtype=float) / scale


def convex_start(logs: Sequence[StepLog], k_s: float, settings: FitSettings,
                 offsets: Sequence[float], window: int) -> ConvexStart:
    """Stage 1 for one Savitzky-Golay window [samples]: start values for the 7 parameters."""
    dt = float(np.median(np.concatenate([np.diff(g.t) for g in logs])))
    n_delays = min(int(settings.delay_max_s / (dt / 4)), 80) + 1
    delays = np.linspace(0.0, settings.delay_max_s, n_delays)
    reg = _regression_rows(logs, k_s, offsets, delays, window)
    peak = float(np.quantile(np.abs(reg.vel[reg.valid]), 0.999)) or 1.0
    v_eps = settings.friction_smoothing * peak
    fric = np.tanh(reg.vel / v_eps)
    rhs = k_s * (reg.x - reg.xl)
    use = reg.valid.copy()
    best = None
    for j, d in enumerate(delays):
        a = np.stack([reg.acc, reg.vel, fric, -reg.cmd[j]], axis=1)[use]
        sol, *_ = np.linalg.lstsq(a, -rhs[use], rcond=None)
        ssr = float(np.sum((a @ sol + rhs[use]) ** 2))
        if best is None or ssr < best[0]:
            best = (ssr, j, d)
    _, j, d = best
    cmd = reg.cmd[j]
    a_all = np.stack([reg.acc, reg.vel, fric, -cmd], axis=1)
    saturated = np.zeros_like(use)
    sat_fit = None
    for _ in range(2):
        rows = use & ~saturated
        theta = _huber_fit(a_all[rows], -rhs[rows], (True, True, True, True))
        m, b, fc, gain = theta
        implied = m * reg.acc + b * reg.vel + fc * fric + rhs
        commanded = gain * cmd
        res = implied - commanded
        sigma = 1.4826 * float(np.median(np.abs(res[rows] - np.median(res[rows])))) + 1e-300
        saturated = use & (np.abs(commanded) - np.abs(implied) > 4 * sigma) & (
            np.sign(commanded) == np.sign(implied))
        if saturated.sum() < max(10, 0.002 * use.sum()):
            saturated[:] = False
            break
    n_sat = int(saturated.sum())
    if n_sat:
        a_sat = np.stack([np.ones(n_sat), -np.abs(reg.vel[saturated])], axis=1)
        sat_fit = _huber_fit(a_sat, np.abs(implied[saturated]), (True, True))
    f_inf = v_inf = math.inf
    if sat_fit is not None:
        f_inf = max(float(sat_fit[0]), float(np.max(np.abs(implied[saturated]))))
        c = float(sat_fit[1])
        v_inf = f_inf / c if c > f_inf / (20 * peak) else 20 * peak
    m = max(float(m), 1e-12)
    # off the delay grid: a delayed command change exactly on a simulation step boundary is
    # a kink of the simulation in d (its one-sided derivatives differ)
    nudge = 0.1234 * dt / 4
    d = float(d) + nudge if d + nudge <= settings.delay_max_s else max(float(d) - nudge, 0.0)
    return ConvexStart(theta=np.array([m, b, fc, d, max(gain, 1e-6), f_inf, v_inf]),
                       saturating=n_sat > 0, peak_speed=peak, window=window,
                       saturated_samples=n_sat)


# ---------------------------------------------------------------------------------------------
# Stage 2: output error, Levenberg-Marquardt.


@dataclass(frozen=True)
class _Problem:
    """The free parameters of an output-error fit and how they map to θ."""

    free: tuple[int, ...]
    base: np.ndarray          # θ at q = 0
    scale: np.ndarray         # linear kinds: θ = base + scale q; log kinds: θ = base e^q
    lower: np.ndarray
    upper: np.ndarray
    n_offsets: int
    offset_of_log: np.ndarray  # (n_logs,) index into the offsets, -1 for none


def _theta_of(q: jax.Array, base: jax.Array, scale: jax.Array, free: tuple[int, ...]) -> jax.Array:
    """θ from the free LM coordinates q: log kinds θ = base e^q, linear kinds base + scale q."""
    theta = base
    for k, i in enumerate(free):
        value = (base[i] * jnp.exp(q[k]) if PARAMETERS[i] in _LOG_SCALED
                 else base[i] + scale[i] * q[k])
        theta = theta.at[i].set(value)
    return theta


def _dtheta_dq(theta: np.ndarray, prob: _Problem) -> np.ndarray:
    return np.array([theta[i] if PARAMETERS[i] in _LOG_SCALED else prob.scale[i]
                     for i in prob.free])


def _project(q: np.ndarray, prob: _Problem) -> np.ndarray:
    q = q.copy()
    for k, i in enumerate(prob.free):
        name = PARAMETERS[i]
        if name in _LOG_SCALED:
            lo = math.log(prob.lower[i] / prob.base[i]) if prob.lower[i] > 0 else -np.inf
            hi = math.log(prob.upper[i] / prob.base[i]) if math.isfinite(prob.upper[i]) else np.inf
        else:
            lo = (prob.lower[i] - prob.base[i]) / prob.scale[i]
            hi = (prob.upper[i] - prob.base[i]) / prob.scale[i]
        q[k] = min(max(q[k], lo), hi)
    return q


def _residuals(q, base, scale, off_idx, batch, grid, free, n_off):
    n_phys = len(free)
    theta = _theta_of(q[:n_phys], base, scale, free)
    sim = jax.vmap(simulate_log, in_axes=(None, 0, None))(theta, batch, grid)[0]
    if n_off:
        o = q[n_phys:]
        off = jnp.where(off_idx >= 0, o[jnp.maximum(off_idx, 0)], 0.0)
    else:
        off = jnp.zeros(sim.shape[0], dtype=q.dtype)
    return batch.w * (batch.y - sim - off[:, None])


@functools.partial(jax.jit, static_argnames=("free", "n_off"))
def _residual_fn(q, base, scale, off_idx, batch, grid, free, n_off):
    return _residuals(q, base, scale, off_idx, batch, grid, free, n_off)


@functools.partial(jax.jit, static_argnames=("free", "n_off"))
def _normal_equations(q, base, scale, off_idx, batch, grid, free, n_off):
    """(JᵀJ, Jᵀr, rᵀr): physical columns by forward-mode through the rollout, offset columns
    in closed form (each offset shifts its own log's output one-for-one)."""
    n_phys = len(free)

    def phys(qp):
        return _residuals(jnp.concatenate([qp, q[n_phys:]]), base, scale, off_idx, batch,
                          grid, free, n_off)

    r = phys(q[:n_phys])
    jp = jax.jacfwd(phys)(q[:n_phys]).reshape(-1, n_phys)
    if n_off:
        onehot = (off_idx[:, None] == jnp.arange(n_off)[None, :]).astype(r.dtype)
        jo = -(batch.w[:, :, None] * onehot[:, None, :]).reshape(-1, n_off)
        jac = jnp.concatenate([jp, jo], axis=1)
    else:
        jac = jp
    rf = r.reshape(-1)
    return jac.T @ jac, jac.T @ rf, jnp.sum(rf * rf)


@dataclass(frozen=True)
class LMResult:
    q: np.ndarray
    ssr: float
    iterations: int
    converged: bool
    jtj: np.ndarray


def levenberg_marquardt(q0: np.ndarray, prob: _Problem, batch: LogArrays, grid: Grid,
                        max_iter: int) -> LMResult:
    """Minimize the summed squared simulation error; a small Levenberg-Marquardt with
    Marquardt's diagonal scaling, projection onto the bounds, and geodesic-free steps."""
    static = dict(free=prob.free, n_off=prob.n_offsets)
    consts = (jnp.asarray(prob.base), jnp.asarray(prob.scale), jnp.asarray(prob.offset_of_log))

    def res_fn(q, batch):
        return _residual_fn(q, *consts, batch, grid, **static)

    def normal_eq(q, batch):
        return _normal_equations(q, *consts, batch, grid, **static)

    q = np.asarray(q0, dtype=float)
    jtj, jtr, ssr = (np.asarray(a) for a in normal_eq(jnp.asarray(q), batch))
    ssr = float(ssr)
    lam = 1e-3
    converged = False
    it = 0
    while it < max_iter:
        it += 1
        diag = np.maximum(np.diag(jtj), 1e-12 * max(np.max(np.diag(jtj)), 1e-300))
        accepted = False
        for _ in range(30):
            try:
                step = np.linalg.solve(jtj + lam * np.diag(diag), -jtr)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            q_new = _project(q + step, prob)
            r_new = np.asarray(res_fn(jnp.asarray(q_new), batch))
            ssr_new = float(np.sum(r_new * r_new))
            if np.isfinite(ssr_new) and ssr_new < ssr:
                accepted = True
                break
            lam *= 4
        if not accepted:
            converged = True  # no descent direction left at machine precision
            break
        rel = (ssr - ssr_new) / max(ssr, 1e-300)
        small_step = np.max(np.abs(q_new - q)) < 1e-9
        q = q_new
        jtj, jtr, ssr_j = (np.asarray(a) for a in normal_eq(jnp.asarray(q), batch))
        ssr = float(ssr_j)
        lam = max(lam / 3, 1e-12)
        if rel < 1e-10 or small_step:
            converged = True
            break
    return LMResult(q=q, ssr=ssr, iterations=it, converged=converged, jtj=jtj)


# ---------------------------------------------------------------------------------------------
# Results.


@dataclass(frozen=True)
class ParameterEstimate:
    """One parameter: value and stderr in SI, or identifiable=False with a bound instead."""

    name: str
    unit: str
    identifiable: bool
    value: float | None = None
    stderr: float | None = None
    lower_bound: float | None = None
    upper_bound: float | None = None
    note: str = ""

    @property
    def ci95(self) -> tuple[float, float] | None:
        if self.value is None or self.stderr is None:
            return None
        return (self.value - 1.96 * self.stderr, self.value + 1.96 * self.stderr)


@dataclass(frozen=True)
class LogFit:
    """One log's outcome: role, fit % (simulation mode), its data and simulation [N]."""

    file: str
    role: str
    samples: int
    fit_percent: float
    offset: float
    t: np.ndarray
    command: np.ndarray
    measured: np.ndarray
    simulated: np.ndarray
    saturated_fraction: float
    steady_ratio: float | None


@dataclass(frozen=True)
class FitResult:
    """Everything `sea-opt fit` reports; `to_dict()` gives the fixed JSON structure."""

    parameters: dict[str, ParameterEstimate]
    k_s: float
    k_s_fitted: bool
    k_s_stderr: float | None
    logs: list[LogFit]
    residuals: dict
    units: str
    theta: np.ndarray
    diagnostics: dict = field(default_factory=dict)
    elapsed_s: float = 0.0  # wall time of the fit [s]; printed, never written (determinism)

    def to_dict(self) -> dict:
        params = {}
        for name in ("m_m", "b_m", "F_sat", "V_sat", "F_c", "delay_s", "command_gain"):
            p = self.parameters[name]
            entry: dict = {}
            if p.identifiable:
                entry["value"] = p.value
                entry["stderr"] = p.stderr
                entry["ci95"] = list(p.ci95)
            entry["unit"] = p.unit
            entry["identifiable"] = p.identifiable
            if p.lower_bound is not None:
                entry["lower_bound"] = p.lower_bound
            if p.upper_bound is not None:
                entry["upper_bound"] = p.upper_bound
            if p.note:
                entry["note"] = p.note
            params[name] = entry
        k_s = {"value": self.k_s, "unit": UNITS[self.units]["k_s"], "fitted": self.k_s_fitted}
        if self.k_s_stderr is not None:
            k_s["stderr"] = self.k_s_stderr
        logs = []
        for g in self.logs:
            e = {"file": g.file, "role": g.role, "fit_percent": g.fit_percent,
                 "samples": g.samples, "offset": g.offset,
                 "saturated_fraction": g.saturated_fraction}
            if g.steady_ratio is not None:
                e["steady_state_ratio"] = g.steady_ratio
            logs.append(e)
        return _finite({"parameters": params, "k_s": k_s, "logs": logs,
                        "residuals": self.residuals, "units": self.units,
                        "diagnostics": self.diagnostics})


def _finite(obj):
    """JSON-safe copy: NumPy scalars to Python, non-finite floats to None (never NaN text)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    """GUIDE §5: 100 (1 - ‖y - ŷ‖ / ‖y - ȳ‖), simulation mode [%]."""
    den = float(np.linalg.norm(y - np.mean(y)))
    return 100.0 * (1.0 - float(np.linalg.norm(y - y_hat)) / den) if den > 0 else -math.inf


def _steady_ratio(log: StepLog, y_hat: np.ndarray, offset: float) -> float | None:
    """Measured / simulated mean spring force over the last 20% of the log, after the last
    command change (None when that segment is short or carries no force)."""
    last_change = np.flatnonzero(np.diff(log.F_m_cmd) != 0)
    start_t = log.t[last_change[-1] + 1] if last_change.size else log.t[0]
    span = log.t[-1] - log.t[0]
    tail = log.t >= max(start_t + 0.5 * (log.t[-1] - start_t), log.t[0] + 0.8 * span)
    if tail.sum() < 10:
        return None
    sim = float(np.mean(y_hat[tail] - offset))
    meas = float(np.mean(log.F_l[tail] - offset))
    return meas / sim if abs(sim) > 1e-12 else None


def residual_checks(residuals: Sequence[np.ndarray], commands: Sequence[np.ndarray],
                    lags: int = 20) -> dict:
    """Whiteness (Ljung-Box over `lags`, per log, by sample index) and input independence
    (residual vs command cross-correlation at lags 0..lags, 99% band 2.58/√N), with verdicts."""
    from scipy.stats import chi2

    per_log = []
    white_all = indep_all = True
    for e, u in zip(residuals, commands, strict=True):
        e = e - np.mean(e)
        n = e.shape[0]
        denom = float(np.sum(e * e)) or 1e-300
        r = np.array([np.sum(e[k:] * e[:n - k]) / denom for k in range(1, lags + 1)])
        q = float(n * (n + 2) * np.sum(r * r / (n - np.arange(1, lags + 1))))
        p_white = float(chi2.sf(q, lags))
        uc = u - np.mean(u)
        du = float(np.sqrt(np.sum(uc * uc) * denom)) or 1e-300
        xc = np.array([np.sum(e[k:] * uc[:n - k]) / du for k in range(0, lags + 1)])
        band = 2.58 / math.sqrt(n)
        worst = int(np.argmax(np.abs(xc)))
        white = p_white > 0.01
        indep = bool(np.max(np.abs(xc)) < band)
        white_all &= white
        indep_all &= indep
        per_log.append({"lag1_autocorrelation": float(r[0]), "ljung_box_Q": q,
                        "ljung_box_p": p_white, "white": white,
                        "max_cross_correlation": float(xc[worst]), "at_lag_samples": worst,
                        "band_99": band, "independent_of_input": indep})
    return {
        "lags": lags,
        "whiteness": {"verdict": "white" if white_all else "not white",
                      "meaning": ("residuals look like white noise: the model explains the "
                                  "dynamics" if white_all else
                                  "residuals are correlated in time: dynamics or disturbances "
                                  "the model lacks remain (standard errors are then optimistic)")},
        "input_independence": {"verdict": "independent" if indep_all else "correlated",
                               "meaning": ("residuals are uncorrelated with the command: no "
                                           "input-driven error left" if indep_all else
                                           "residuals follow the command: the model misses "
                                           "part of the input-to-output behaviour")},
        "per_log": per_log,
    }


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


def _first_change(log: StepLog) -> int:
    change = np.flatnonzero(log.F_m_cmd != log.F_m_cmd[0])
    return int(change[0]) if change.size else log.samples


def fit(fit_logs: Sequence[StepLog], validation_logs: Sequence[StepLog] = (),
        settings: FitSettings | None = None) -> FitResult:
    """Identify the plant from `fit_logs`; report fit % on them and on `validation_logs`.

    Validation logs never enter the estimate: they are simulated with the fitted parameters,
    their sensor zero read from their rest segment before the command first changes.
    """
    settings = settings or FitSettings()
    if not jax.config.jax_enable_x64:
        raise ValueError("identify.fit needs float64: jax.config.update('jax_enable_x64', True)")
    t_start = time.perf_counter()
    if not fit_logs:
        raise UserError("no logs to fit")
    if settings.k_s is not None:
        k_s, k_s_fitted, k_s_err = float(settings.k_s), False, None
    elif all(g.x_m is not None for g in fit_logs):
        k_s, k_s_err = fit_spring(fit_logs)
        k_s_fitted = True
    else:
        raise UserError("the spring constant is unknown: give --k-s-N-per-m (or "
                        "--k-s-N-m-per-rad), or log x_m so k_s can be fitted")
    units = UNITS[settings.units]
    n_logs = len(fit_logs)
    dt = float(np.median(np.concatenate([np.diff(g.t) for g in fit_logs])))
    h = settings.step_s or dt / 2

    # stage 1: convex starts for a few smoothing windows; keep the one that simulates best
    rest = np.array([_rest_offset(g) for g in fit_logs])
    starts = [convex_start(fit_logs, k_s, settings, rest, w) for w in (7, 13, 25)
              if w <= min(g.samples for g in fit_logs) // 2] or [
        convex_start(fit_logs, k_s, settings, rest, 5)]
    v_eps = settings.friction_smoothing * max(s.peak_speed for s in starts)
    batch, grid = prepare(fit_logs, k_s, h, v_eps)

    if settings.offsets == "per-log":
        n_off, off_of, q_off = n_logs, np.arange(n_logs), rest
    elif settings.offsets == "shared":
        n_off, off_of, q_off = 1, np.zeros(n_logs, dtype=int), np.array([float(np.mean(rest))])
    else:
        n_off, off_of, q_off = 0, np.full(n_logs, -1), np.zeros(0)
    force_scale = max(float(np.max(np.abs(np.concatenate([g.F_l for g in fit_logs])))), 1e-300)

    def problem(start: ConvexStart) -> _Problem:
        saturating = start.saturating
        base = start.theta.copy()
        base[5] = base[5] if saturating else 1e300
        base[6] = base[6] if saturating else 1e300
        scale = np.array([1.0, max(base[1], 0.05 * math.sqrt(k_s * base[0])),
                          max(base[2], 0.01 * force_scale), max(dt, 1e-4), 1.0, 1.0, 1.0])
        lower = np.array([1e-300, 0.0, 0.0, 0.0, 1e-6, 1e-300, 1e-300])
        upper = np.array([np.inf, np.inf, np.inf, settings.delay_max_s, np.inf, np.inf, np.inf])
        free = (0, 1, 2, 3, 4) + ((5, 6) if saturating else ())
        return _Problem(free=free, base=base, scale=scale, lower=lower, upper=upper,
                        n_offsets=n_off, offset_of_log=off_of)

    best = None
    for s in starts:
        prob = problem(s)
        q0 = np.concatenate([np.zeros(len(prob.free)), q_off])
        r = np.asarray(_residual_fn(jnp.asarray(q0), jnp.asarray(prob.base),
                                    jnp.asarray(prob.scale), jnp.asarray(prob.offset_of_log),
                                    batch, grid, free=prob.free, n_off=n_off))
        ssr = float(np.sum(r * r))
        if np.isfinite(ssr) and (best is None or ssr < best[0]):
            best = (ssr, s, prob, q0)
    if best is None:
        raise UserError("the convex stage found no usable starting point: the logs show no "
                        "response to the command")
    _, start, prob, q0 = best
    free = list(prob.free)

    # stage 2: output error
    lm = levenberg_marquardt(q0, prob, batch, grid, settings.max_iter)
    theta = np.asarray(_theta_of(jnp.asarray(lm.q[: len(free)]), jnp.asarray(prob.base),
                                 jnp.asarray(prob.scale), prob.free))
    probe = "not needed (the convex stage saw saturation)"
    if not start.saturating:
        # A bound "F_sat >= the largest force delivered" is only true if the logs really do
        # not saturate. Probe: refit with the limit just below the largest commanded force;
        # keep it only if a likelihood-ratio test (2 extra parameters, chi2 > 13.8, p < 0.001)
        # says the limit explains the data better.
        top = float(np.max(np.abs(np.concatenate([theta[4] * g.F_m_cmd for g in fit_logs]))))
        trial = dataclasses.replace(start, saturating=True, theta=np.concatenate(
            [theta[:5], [0.95 * top, 10.0 * start.peak_speed]]))
        prob_s = problem(trial)
        q0_s = np.concatenate([np.zeros(len(prob_s.free)), lm.q[len(free):]])
        lm_s = levenberg_marquardt(q0_s, prob_s, batch, grid, settings.max_iter)
        n_obs = int(sum(g.samples for g in fit_logs))
        lr = n_obs * math.log(lm.ssr / max(lm_s.ssr, 1e-300))
        if lr > 13.8:
            prob, lm, free, start = prob_s, lm_s, list(prob_s.free), trial
            theta = np.asarray(_theta_of(jnp.asarray(lm.q[: len(free)]),
                                         jnp.asarray(prob.base), jnp.asarray(prob.scale),
                                         prob.free))
            probe = f"saturation found by the probe (likelihood ratio {lr:.3g} > 13.8)"
        else:
            probe = f"no saturation (likelihood ratio {lr:.3g} <= 13.8)"
    offsets_fit = lm.q[len(free):][off_of] if n_off else np.zeros(n_logs)

    # simulate every log (fit and validation) in one batch with the fitted parameters
    all_logs = list(fit_logs) + list(validation_logs)
    abatch, agrid = prepare(all_logs, k_s, h, v_eps)
    sim, sat_frac, peak = (np.asarray(a) for a in simulate_batch(jnp.asarray(theta), abatch,
                                                                  agrid))
    saturating = start.saturating and float(np.max(sat_frac[:n_logs])) * agrid.K >= 3

    # covariance in natural units; directions the data do not inform are flagged
    n_obs = int(sum(g.samples for g in fit_logs))
    p = lm.jtj.shape[0]
    s2 = lm.ssr / max(n_obs - p, 1)
    dq = np.concatenate([_dtheta_dq(theta, prob), np.ones(n_off)])
    jtj_nat = lm.jtj / np.outer(dq, dq)
    dn = np.sqrt(np.maximum(np.diag(jtj_nat), 1e-300))
    w, v = np.linalg.eigh(jtj_nat / np.outer(dn, dn))
    tiny = w < 1e-12 * max(w[-1], 1e-300)
    null_load = np.sum(v[:, tiny] ** 2, axis=1) if tiny.any() else np.zeros(p)
    cov = s2 * ((v[:, ~tiny] / w[~tiny]) @ v[:, ~tiny].T) / np.outer(dn, dn)
    stderr = np.sqrt(np.maximum(np.diag(cov), 0.0))
    stderr[null_load > 0.01] = np.inf

    peak_fit = float(np.max(peak[:n_logs]))
    max_force = float(np.max(np.abs(np.concatenate([theta[4] * g.F_m_cmd for g in fit_logs]))))
    params: dict[str, ParameterEstimate] = {}
    for i, name in enumerate(PARAMETERS):
        unit = units[name]
        if name == "F_sat" and not saturating:
            params[name] = ParameterEstimate(
                name, unit, False, lower_bound=max_force,
                note=("not determined: no fit log reaches the motor's force limit; the fitted "
                      f"model delivers up to {max_force:.6g} {unit} unsaturated, so "
                      f"F_sat >= {max_force:.6g} {unit}. To determine it, {EXPERIMENTS[name]}."))
            continue
        if name == "V_sat" and not saturating:
            params[name] = ParameterEstimate(
                name, unit, False, lower_bound=peak_fit,
                note=("not determined: no fit log is force-limited, so the speed where the "
                      f"limit vanishes is unseen; the motor reached {peak_fit:.6g} {unit} "
                      f"with force to spare, so V_sat > {peak_fit:.6g} {unit}. To determine "
                      f"it, {EXPERIMENTS[name]}."))
            continue
        k = free.index(i)
        val, se = float(theta[i]), float(stderr[k])
        if not math.isfinite(se) or val - 1.96 * se <= 0:
            ub = val + 1.96 * se if math.isfinite(se) else None
            params[name] = ParameterEstimate(
                name, unit, False, upper_bound=ub,
                note=("not determined: " + (
                    f"its 95% interval reaches zero; the logs bound it above by {ub:.6g} {unit}"
                    if ub is not None else "the logs carry no information on it")
                    + f". To determine it, {EXPERIMENTS[name]}."))
            continue
        params[name] = ParameterEstimate(name, unit, True, value=val, stderr=se)

    outcomes: list[LogFit] = []
    residuals, commands = [], []
    for j, g in enumerate(all_logs):
        raw = sim[j, : g.samples]
        if j < n_logs:
            role, off = "fit", float(offsets_fit[j])
            residuals.append(g.F_l - raw - off)
            commands.append(g.F_m_cmd)
        else:
            role = "validation"
            first = _first_change(g)
            off = (float(np.mean(g.F_l[:first] - raw[:first]))
                   if first >= 5 and settings.offsets != "none" else
                   float(np.mean(offsets_fit)) if n_off else 0.0)
        y_hat = raw + off
        outcomes.append(LogFit(g.file, role, g.samples, fit_percent(g.F_l, y_hat), off,
                               g.t - g.t[0], g.F_m_cmd, g.F_l, y_hat, float(sat_frac[j]),
                               _steady_ratio(g, y_hat, off)))

    checks = residual_checks(residuals, commands)
    checks["rms"] = float(math.sqrt(lm.ssr / n_obs))
    checks["unit"] = units["force"]
    checks["noise_std_estimate"] = float(math.sqrt(s2))
    diagnostics = {
        "convex_start": {k: float(x) for k, x in zip(PARAMETERS, start.theta, strict=True)},
        "convex_window_samples": start.window,
        "convex_saturated_samples": start.saturated_samples,
        "saturation_probe": probe,
        "lm_iterations": lm.iterations,
        "lm_converged": lm.converged,
        "integration_step_s": h,
        "friction_smoothing_speed": v_eps,
        "offsets": settings.offsets,
        "model": ("m_m x'' + b_m x' + F_c tanh(x'/v_eps) + k_s (x - x_l) = clip(g u(t - d), "
                  "+-F_sat max(0, 1 - |x'|/V_sat)); F_l = k_s (x - x_l) + offset"),
    }
    return FitResult(parameters=params, k_s=k_s, k_s_fitted=k_s_fitted, k_s_stderr=k_s_err,
                     logs=outcomes, residuals=checks, units=settings.units, theta=theta,
                     diagnostics=diagnostics, elapsed_s=time.perf_counter() - t_start)


def fitted_design(result: FitResult, source: str = "") -> Design:
    """The fitted plant as a sea_opt.design.Design (no gains): identifiable parameters as
    values, the others absent with the bound the logs give (Design.bounds); the fitted delay
    [s] and command gain [-] when identifiable; k_s as given or fitted."""
    par = result.parameters

    def value(name: str):
        return par[name].value if par[name].identifiable else None

    bounds = {f: (par[f].lower_bound, par[f].upper_bound) for f in ("m_m", "b_m", "F_sat",
                                                                     "V_sat")
              if not par[f].identifiable
              and (par[f].lower_bound is not None or par[f].upper_bound is not None)}
    return Design(m_m=value("m_m"), b_m=value("b_m"), k_s=result.k_s, F_sat=value("F_sat"),
                  V_sat=value("V_sat"), K_p=None, K_d=None, rotary=result.units == "rotary",
                  coulomb=value("F_c"), delay_s=value("delay_s"),
                  command_gain=value("command_gain"), bounds=bounds, source=source)


def plant_toml(result: FitResult, source: str = "") -> str:
    """The fitted plant as a design file (docs/design-file.md; `sea-opt simulate --design`
    and a study's `[parts] plant` read it). A parameter the logs do not determine is left
    out of [plant] and its bound written to [bounds]."""
    d = fitted_design(result, source="fit of " + source if source else "fit")
    notes = [f"{n} not identifiable from these logs" for n in
             ("m_m", "b_m", "F_sat", "V_sat", "F_c", "delay_s", "command_gain")
             if not result.parameters[n].identifiable]
    return design_toml(d, comment="\n".join(["sea-opt design file",
                                             "fitted plant, written by sea-opt fit"
                                             + (f" from {source}" if source else ""),
                                             *notes]))
