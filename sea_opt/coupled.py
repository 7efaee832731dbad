"""Stability of the sampled force loop against the load it drives (actuator + load, exact).

The sampled-loop check of sea_opt.rollout fixes the load (x_l = 0). Here the spring's output
carries a load mass m_l [kg] tied to the environment by a stiffness k_e [N/m] and a damper
b_e [N s/m]:

    m_m ẍ_m = F_m − b_m ẋ_m − k_s (x_m − x_l)
    m_l ẍ_l = k_s (x_m − x_l) − b_e ẋ_l − k_e x_l

under the same sampled PD controller (sensor F_l = k_s (x_m − x_l), zero-order hold, the
rollout's backward-Euler derivative filter, `delay_samples` periods of delay, F_d = 0). The
plant is discretized exactly (matrix exponential over one period) and the loop's one-period
transition matrix built as sea_opt.rollout.loop_matrix builds it; its spectral radius is
exact (numpy's eigenvalues). State: δ = x_m − x_l, v_m, x_l, v_l, δ at k−1, D_{k−1}, the d
queued commands. A free load (k_e = 0) leaves x_l a pure integrator that feeds nothing back
(its eigenvalue 1 is the load's position, not an instability): it is dropped. The fixed load
(k_e = ∞) is the rollout's own loop matrix, the limit of infinite stiffness.

Over a study's load ranges the largest radius is taken on a grid (log-spaced mass and
stiffness, the listed dampings, and both limits where the range includes them); tests
refine the grid to show no unstable load is missed between its points on the shipped
designs. Units: SI (rotary: kg m², N m/rad, N m s/rad; the same equations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from . import model
from ._types import TWO_PI, Array
from .hardware import Plant
from .model import Gains
from .sampled import Controller, expm_small, matmul_small


@dataclass(frozen=True)
class LoadRange:
    """The loads an actuator must be stable against (SI)."""

    mass: tuple[float, float]
    mass_count: int
    stiffness: tuple[float, float]
    stiffness_count: int
    damping: tuple[float, ...]

    def grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(m_l, k_e, b_e) columns of every grid load; k_e may hold 0 (free) and inf
        (fixed), in which case the free/fixed limits are included as their own points."""
        m = _log_grid(*self.mass, self.mass_count)
        lo, hi = self.stiffness
        finite_lo, finite_hi = (lo if lo > 0 else None), (hi if math.isfinite(hi) else None)
        ks = []
        if lo == 0:
            ks.append(0.0)
        if finite_lo is not None or finite_hi is not None:
            a = finite_lo if finite_lo is not None else (finite_hi / 1e6)
            b = finite_hi if finite_hi is not None else (finite_lo * 1e6)
            ks.extend(_log_grid(a, b, self.stiffness_count))
        if not math.isfinite(hi):
            ks.append(math.inf)
        M, K, B = np.meshgrid(m, np.asarray(ks), np.asarray(self.damping), indexing="ij")
        return M.ravel(), K.ravel(), B.ravel()


def _log_grid(lo: float, hi: float, n: int) -> np.ndarray:
    if n <= 1 or lo == hi:
        return np.array([lo])
    return np.geomspace(lo, hi, n)


def _zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH maps (Φ, Γ) of batched ẋ = A x + B u over T (scipy's batched expm)."""
    n = A.shape[-1]
    aug = np.zeros(A.shape[:-2] + (n + 1, n + 1))
    aug[..., :n, :n] = A * T
    aug[..., :n, n] = B * T
    e = scipy.linalg.expm(aug)
    return e[..., :n, :n], e[..., :n, n]


def _plant(kind: str, m_m, b_m, k_s, m_l, k_e, b_e) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the plant with δ = x_m − x_l as state 0: "fixed" (δ, v_m), "free"
    (δ, v_m, v_l) or "coupled" (δ, v_m, x_l, v_l); input F_m [N]."""
    p = {"fixed": 2, "free": 3, "coupled": 4}[kind]
    A = np.zeros(m_m.shape + (p, p))
    B = np.zeros(m_m.shape + (p,))
    A[..., 1, 0] = -k_s / m_m
    A[..., 1, 1] = -b_m / m_m
    B[..., 1] = 1.0 / m_m
    A[..., 0, 1] = 1.0
    if kind != "fixed":
        vl = p - 1
        A[..., 0, vl] = -1.0
        A[..., vl, 0] = k_s / m_l
        A[..., vl, vl] = -b_e / m_l
    if kind == "coupled":
        A[..., 2, 3] = 1.0
        A[..., 3, 2] = -k_e / m_l
    return A, B


def loop_matrices(kind: str, m_m, b_m, k_s, K_p, K_d, m_l, k_e, b_e, period_s: float,
                  filter_time_constant_s: float, delay_samples: int) -> np.ndarray:
    """One-period transition matrices of the sampled loop with the load `kind` (batched 1-d
    inputs of one length). State: the plant's (`_plant`), then δ at k−1, D_{k−1} and the
    queued commands u_{k−d} … u_{k−1}; the controller is sea_opt.rollout.loop_matrix's."""
    A, Bv = _plant(kind, m_m, b_m, k_s, m_l, k_e, b_e)
    phi, gam = _zoh(A, Bv, period_s)
    T, tau, d = period_s, filter_time_constant_s, delay_samples
    p = A.shape[-1]
    n = p + 2 + d
    i_prev, i_d, i_q = p, p + 1, p + 2
    alpha = tau / (tau + T)
    beta = K_d / (tau + T)
    shape = m_m.shape
    d_row = np.zeros(shape + (n,))  # D_k = α D_{k−1} + β (e_k − e_{k−1}), e = −k_s δ
    d_row[..., 0] = -beta * k_s
    d_row[..., i_prev] = beta * k_s
    d_row[..., i_d] = alpha
    u_row = d_row.copy()  # u_k = −K_p k_s δ_k + D_k
    u_row[..., 0] -= K_p * k_s
    if d == 0:
        c_row = u_row
    else:
        c_row = np.zeros(shape + (n,))
        c_row[..., i_q] = 1.0
    Z = np.zeros(shape + (n, n))
    Z[..., :p, :p] = phi
    Z[..., :p, :] += gam[..., :, None] * c_row[..., None, :]
    Z[..., i_prev, 0] = 1.0
    Z[..., i_d, :] = d_row
    for i in range(d):
        if i < d - 1:
            Z[..., i_q + i, i_q + i + 1] = 1.0
        else:
            Z[..., i_q + i, :] = u_row
    return Z


def radius(m_m, b_m, k_s, K_p, K_d, m_l, k_e, b_e, period_s: float,
           filter_time_constant_s: float, delay_samples: int) -> np.ndarray:
    """Spectral radius of the sampled loop per (broadcast) design and load: k_e = inf is the
    fixed load (the actuator's own loop), k_e = 0 a free load (x_l dropped: it feeds
    nothing back), finite k_e > 0 the coupled loop. numpy eigenvalues: exact to rounding."""
    args = np.broadcast_arrays(*(np.asarray(a, float) for a in
                                 (m_m, b_m, k_s, K_p, K_d, m_l, k_e, b_e)))
    shape = args[0].shape
    flat = [a.ravel() for a in args]
    k_e = flat[6]
    out = np.empty(k_e.shape)
    for kind, mask in (("fixed", np.isinf(k_e)), ("free", k_e == 0),
                       ("coupled", np.isfinite(k_e) & (k_e > 0))):
        if not mask.any():
            continue
        sub = [a[mask] for a in flat]
        Z = loop_matrices(kind, *sub, period_s, filter_time_constant_s, delay_samples)
        out[mask] = np.abs(np.linalg.eigvals(Z)).max(axis=-1)
    return out.reshape(shape)


def worst_radius(cols: dict[str, np.ndarray], load: LoadRange, period_s: float,
                 filter_time_constant_s: float, delay_samples: int,
                 chunk: int = 4096) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(largest radius over the load grid, its load mass, its environment stiffness) per
    design (`cols`: m_m, b_m, k_s, K_p, K_d arrays)."""
    m_l, k_e, b_e = load.grid()
    n = np.asarray(cols["m_m"]).size
    worst = np.empty(n)
    at_m = np.empty(n)
    at_k = np.empty(n)
    per = max(1, chunk // max(m_l.size, 1))
    for s0 in range(0, n, per):
        sl = slice(s0, min(n, s0 + per))
        d = [np.asarray(cols[k], float)[sl, None] for k in ("m_m", "b_m", "k_s", "K_p", "K_d")]
        r = radius(*d, m_l[None], k_e[None], b_e[None], period_s, filter_time_constant_s,
                   delay_samples)
        r = np.where(np.isnan(r), np.inf, r)
        j = np.argmax(r, axis=1)
        worst[sl] = r[np.arange(r.shape[0]), j]
        at_m[sl], at_k[sl] = m_l[j], k_e[j]
    return worst, at_m, at_k


# ---------------------------------------------------------------------------------------------
# Passivity of the output impedance (docs/rollout.md, "Passivity"): ONE candidate, pure JAX


def output_impedance(omega: Array, plant: Plant, gains: Gains) -> Array:
    """Z_o(jω) = −F_l/v_l [N s/m] of the continuous loop (eq 6 divided by −jω): the force the
    actuator's output resists a load velocity with, F_d = 0. Re Z_o ≥ 0: it absorbs energy."""
    s = 1j * omega
    return -model.impedance(s, plant, gains) / s


def passive_continuous(plant: Plant, gains: Gains) -> Array:
    """Whether Re Z_o(jω) ≥ 0 at every ω (closed form, docs/rollout.md): b_m (K_p + 1) ≥ 0 and
    K_d ≥ 0; with b_m ≥ 0 and K_p > −1, K_d ≥ 0."""
    return (plant.b_m * (gains.K_p + 1.0) >= 0) & (gains.K_d >= 0)


def _solve_small(a: Array, b: Array) -> Array:
    """a⁻¹ b for a small square (complex) matrix: Gauss-Jordan with partial pivoting, static
    loops (no LAPACK call, so it vmaps and runs on any device)."""
    n = a.shape[0]
    m = jnp.concatenate([a, b[:, None]], axis=1)
    rows = jnp.arange(n)
    for col in range(n):
        piv = jnp.argmax(jnp.where(rows >= col, jnp.abs(m[:, col]), -1.0))
        top, other = m[col], m[piv]
        m = m.at[col].set(other).at[piv].set(top)
        m = m.at[col].set(m[col] / m[col, col])
        factor = jnp.where(rows == col, 0.0, m[:, col])
        m = m - factor[:, None] * m[col][None, :]
    return m[:, n]


def sampled_output_impedance(omega: Array, plant: Plant, gains: Gains,
                             controller: Controller) -> Array:
    """Z_s(jω) [N s/m] of the sampled loop (ZOH, the rollout's derivative filter and delay,
    F_d = 0) for ONE candidate at one ω [rad/s], 0 < ω, ω ≠ multiples of π f_s: with
    x_l = X e^{jωt} imposed, the periodic steady state's F_l component at e^{jωt}, F_1, gives
    Z_s = −F_1/(jω X). Only that component carries power against v_l, so the mean power the
    loop absorbs from x_l = |X| cos ωt is ½ ω² |X|² Re Z_s(jω). Exact: matrix exponentials
    of the plant with the held command and an oscillator, and the steady state of the
    one-period map (docs/rollout.md, "Passivity")."""
    cdt = jnp.complex128 if jnp.asarray(plant.m_m).dtype == jnp.float64 else jnp.complex64
    c = lambda x: jnp.asarray(x, cdt)  # noqa: E731
    m, b, k = c(plant.m_m), c(plant.b_m), c(plant.k_s)
    K_p, K_d = c(gains.K_p), c(gains.K_d)
    T = controller.period_s
    tau = controller.filter_time_constant_s
    dly = controller.delay_samples
    jw = 1j * c(omega)
    z0, o1 = c(0.0), c(1.0)
    # Augmented continuous system (x_m, v_m, u held, oscillator o = e^{jωτ}), x_l = X o.
    M = jnp.stack([jnp.stack([z0, o1, z0, z0]),
                   jnp.stack([-k / m, -b / m, o1 / m, k / m]),
                   jnp.stack([z0, z0, z0, z0]),
                   jnp.stack([z0, z0, z0, jw])])
    # One 5×5 exponential gives both matrix functions needed: with N = M − jω I,
    # expm([[Nᵀ, e₀], [0, 0]] T) holds e^{NᵀT} (top left; e^{MT} = e^{jωT} (e^{NᵀT})ᵀ) and
    # ∫₀ᵀ e^{Nᵀτ} e₀ dτ (top right), the first row of ∫₀ᵀ e^{−jωτ} e^{Mτ} dτ used below.
    N = M - jw * jnp.eye(4, dtype=cdt)
    X = expm_small(jnp.zeros((5, 5), cdt).at[:4, :4].set(N.T).at[0, 4].set(o1) * T)
    E = jnp.exp(jw * T) * X[:4, :4].T
    phi, gam, W = E[:2, :2], E[:2, 2], E[:2, 3]
    # One period of the loop: z = (x_m, v_m, e_{k−1}, D_{k−1}, queued commands), input x_l,k.
    n = 4 + dly
    eye = jnp.eye(n, dtype=cdt)
    alpha, beta = c(tau / (tau + T)), K_d / c(tau + T)
    e_row, e_in = -k * eye[0], k
    d_row, d_in = beta * e_row - beta * eye[2] + alpha * eye[3], beta * k
    u_row, u_in = K_p * e_row + d_row, K_p * k + d_in
    c_row, c_in = (u_row, u_in) if dly == 0 else (eye[4], z0)
    rows = [phi[0, 0] * eye[0] + phi[0, 1] * eye[1] + gam[0] * c_row,
            phi[1, 0] * eye[0] + phi[1, 1] * eye[1] + gam[1] * c_row, e_row, d_row]
    ins = [gam[0] * c_in + W[0], gam[1] * c_in + W[1], e_in, d_in]
    for i in range(dly):
        rows.append(eye[5 + i] if i < dly - 1 else u_row)
        ins.append(z0 if i < dly - 1 else u_in)
    Z = jnp.stack(rows)
    zbar = _solve_small(jnp.exp(jw * T) * eye - Z, jnp.stack(ins))
    cmd = jnp.sum(c_row * zbar) + c_in
    # ∫₀ᵀ e^{−jωτ} x_m(τ) dτ = (first row of ∫₀ᵀ e^{(M − jω)τ} dτ) · y(0).
    y0 = jnp.stack([zbar[0], zbar[1], cmd, o1])
    x_int = matmul_small(X[:4, 4][None, :], y0[:, None])[0, 0]
    F1 = k * (x_int - c(T)) / c(T)
    return -F1 / jw


PASSIVITY_FREQUENCIES = 256
"""Frequencies of the sampled-passivity grid: log-spaced from f_s/10⁴ to 0.499 f_s."""


def passivity_frequencies_hz(sample_rate_hz: float, count: int = PASSIVITY_FREQUENCIES
                             ) -> np.ndarray:
    """The grid `sampled_passivity` takes its minimum over [Hz]."""
    return np.geomspace(sample_rate_hz * 1e-4, 0.499 * sample_rate_hz, count)


def sampled_passivity(plant: Plant, gains: Gains, controller: Controller,
                      count: int = PASSIVITY_FREQUENCIES) -> tuple[Array, Array]:
    """(min Re Z_s(jω) [N s/m], its frequency [Hz]) over `passivity_frequencies_hz` for ONE
    candidate: < 0 means the sampled loop gives energy to a load moving at that frequency
    (the delay and the hold break the continuous loop's passivity); vmappable."""
    dtype = jnp.asarray(plant.m_m).dtype
    f = jnp.asarray(passivity_frequencies_hz(controller.sample_rate_hz, count), dtype)
    re = jnp.real(jax.vmap(lambda w: sampled_output_impedance(w, plant, gains, controller))(
        TWO_PI * f))
    i = jnp.argmin(re)
    return re[i], f[i]


@partial(jax.jit, static_argnames=("controller", "count"))
def sampled_passivity_batch(plant: Plant, gains: Gains, controller: Controller,
                            count: int = PASSIVITY_FREQUENCIES) -> tuple[Array, Array]:
    """`sampled_passivity` per candidate (batched Plant, Gains; axis 0), jitted."""
    return jax.vmap(lambda p, g: sampled_passivity(p, g, controller, count))(plant, gains)
