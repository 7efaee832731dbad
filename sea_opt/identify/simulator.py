"""The identification simulator: one log, one parameter vector, `jax.vmap`ped over logs.

Model (the paper's case 1, fixed load, with the nonlinearities real hardware shows):

    m_m x_m'' + b_m x_m' + F_c tanh(x_m'/v_eps) + k_s (x_m - x_l) = F_m
    F_m = clip(g · D(F_m_cmd(t - d)), ±L(x_m')),   L(v) = F_sat · max(0, 1 - |v|/V_sat)   (eq 12)
    F_l = k_s (x_m - x_l) + offset_log

D(u) = sign(u) max(|u| - δ, 0) is an optional command deadband (δ = 0: none). The delay d is
continuous: each delayed command change is placed at its exact time inside the integration
step through the input Gramian of the rest of the step, so the simulation is smooth in d.
sign() is smoothed to tanh(v/v_eps) so the output error has gradients, and the friction force
is capped at what stops the mass in one step, so it sticks instead of chattering.

θ = (m_m, b_m, F_c, delay_s, command_gain, F_sat, V_sat, deadband), SI. Units: SI (kg, N s/m,
N, m/s, s); a rotary log uses the same mathematics in kg m², N m s/rad, N m, rad/s.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..logs import StepLog

N_THETA = 8
"""Length of the simulator's parameter vector θ."""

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


def _gramian_terms(a: jax.Array, b: jax.Array) -> tuple[jax.Array, ...]:
    """(B, A B, A² B, A³ B): the terms of _input_gramian, fixed over a log."""
    ab = a @ b
    a2b = a @ ab
    return b, ab, a2b, a @ a2b


def _input_gramian(terms: tuple[jax.Array, ...], tau: jax.Array) -> jax.Array:
    """Γ(τ) = ∫_0^τ e^{A s} B ds by its Taylor series to τ⁴ (τ <= h, ‖A h‖ <= ~0.5: the next
    term is below 3e-4 of one step's input and enters only at command changes)."""
    b, ab, a2b, a3b = terms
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


def _deadband(u: jax.Array, width: jax.Array) -> jax.Array:
    """The command with a deadband: sign(u) max(|u| - width, 0) [N] (width 0: u itself)."""
    return jnp.sign(u) * jnp.maximum(jnp.abs(u) - width, 0.0)


def simulate_log(theta: jax.Array, log: LogArrays, grid: Grid) -> tuple[jax.Array, ...]:
    """Simulate one log: (F_l at the sample times [N], without offset; fraction of fine steps
    with the force limit active [-]; peak |x_m'| [m/s]).

    theta: (m_m, b_m, F_c, delay_s, command_gain, F_sat, V_sat[, deadband]), SI (a 7-vector
    means no deadband). One log; vmap for many.
    """
    if theta.shape[0] < N_THETA:
        theta = jnp.concatenate([theta, jnp.zeros(N_THETA - theta.shape[0], theta.dtype)])
    m_m, b_m, f_c, d, g, f_sat, v_sat, dead = (theta[i] for i in range(N_THETA))
    k_s, h = grid.k_s, grid.h
    tau = jnp.arange(grid.K + 1, dtype=theta.dtype) * h
    # over fine step k the delayed command is u_a, then u_b from fraction phi of the step on
    # (one change per step at most): exact for a held command, smooth in the delay d
    u_a, _ = _held_command(tau[:-1] - d, log)
    u_b, began = _held_command(tau[1:] - d, log)
    u_a, u_b = _deadband(u_a, dead), _deadband(u_b, dead)
    phi = jnp.clip((began + d - tau[:-1]) / h, 0.0, 1.0)
    ad, bd = _discretize(m_m, b_m, k_s, h)
    a_c = jnp.stack([jnp.stack([jnp.zeros_like(m_m), jnp.ones_like(m_m)]),
                     jnp.stack([-k_s / m_m, -b_m / m_m])])
    b_c = jnp.stack([jnp.zeros_like(m_m), 1.0 / m_m])
    terms = _gramian_terms(a_c, b_c)
    f0 = jnp.clip(g * _deadband(log.u_first, dead), -f_sat, f_sat)
    x0 = f0 / k_s + log.xl_fine[0]
    v0 = jnp.zeros_like(x0)
    # the input Gramian of each step's remainder after its command change, and the maps'
    # entries, written out so that each step is elementwise arithmetic on scalars
    gx, gv = jax.vmap(lambda p: _input_gramian(terms, (1.0 - p) * h))(phi).T
    a00, a01, a10, a11 = ad[0, 0], ad[0, 1], ad[1, 0], ad[1, 1]
    b0, b1 = bd[0], bd[1]

    def forces(v, ua, ub, xl):
        limit = f_sat * jnp.maximum(0.0, 1.0 - jnp.abs(v) / v_sat)
        fa = jnp.clip(g * ua, -limit, limit)
        fb = jnp.clip(g * ub, -limit, limit)
        return fa - _friction(f_c, v, m_m, grid) + k_s * xl, fb - fa, jnp.abs(g * ub) > limit

    def step(state, inputs):
        # the nonlinear force is evaluated at the step's mid speed (predicted with the force
        # at its start), which makes the saturation and friction second-order accurate in h
        x, v = state
        ua, ub, gx_k, gv_k, xl = inputs
        free_x = a00 * x + a01 * v
        free_v = a10 * x + a11 * v
        f_start, jump, _ = forces(v, ua, ub, xl)
        v_predicted = free_v + b1 * f_start + gv_k * jump
        f_mid, jump, saturated = forces(0.5 * (v + v_predicted), ua, ub, xl)
        new = (free_x + b0 * f_mid + gx_k * jump, free_v + b1 * f_mid + gv_k * jump)
        return new, (*new, saturated)

    _, (xs, vs, saturated) = jax.lax.scan(step, (x0, v0), (u_a, u_b, gx, gv, log.xl_fine))
    x = jnp.concatenate([x0[None], xs])
    v = jnp.concatenate([v0[None], vs])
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



@jax.jit
def simulate_logs(thetas: jax.Array, batch: LogArrays, grid: Grid) -> tuple[jax.Array, ...]:
    """simulate_log with one θ per log: thetas (n, 8) -> F_l (n, S) [N], saturated fraction
    (n,) [-], peak speed (n,) [m/s]."""
    return jax.vmap(simulate_log, in_axes=(0, 0, None))(thetas, batch, grid)


@jax.jit
def log_normal_equations(thetas: jax.Array, offsets: jax.Array, batch: LogArrays,
                         grid: Grid) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Per log j, of r_j = w (y - F_l(θ_j) - offset_j): (JᵀJ (n, 9, 9), Jᵀr (n, 9), rᵀr (n,))
    with J = ∂r/∂(θ_j, offset_j), θ in natural units; the θ columns by forward-mode
    differentiation through the rollout, the offset column in closed form (-w)."""

    def one(theta, offset, log):
        def residual(th):
            return log.w * (log.y - simulate_log(th, log, grid)[0] - offset)

        # one forward pass carries the residual and its 8 directional derivatives
        r, d_theta = jax.vmap(lambda e: jax.jvp(residual, (theta,), (e,)), out_axes=(None, 1))(
            jnp.eye(theta.shape[0], dtype=theta.dtype))
        jac = jnp.concatenate([d_theta, -log.w[:, None]], axis=1)
        return jac.T @ jac, jac.T @ r, jnp.sum(r * r)

    return jax.vmap(one)(thetas, offsets, batch)
