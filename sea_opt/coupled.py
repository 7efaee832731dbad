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

import numpy as np
import scipy.linalg

from . import model
from ._types import TWO_PI, Array
from .hardware import Plant
from .model import Gains
from .sampled import Controller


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


def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for stacks of small matrices stored matrix axes first: (p, q, ...) @ (q, r, ...)."""
    return np.einsum("ik...,kj...->ij...", a, b)


def _phi_functions(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(e^X, φ1(X), φ2(X)) of a stack of small complex matrices X (matrix axes first), with
    φ1(X) = Σ X^k/(k+1)!, φ2(X) = Σ X^k/(k+2)!: so ∫₀ᵀ e^{At} dt = T φ1(AT) and
    ∫₀ᵀ (T − t) e^{At} dt = T² φ2(AT). Scaling and squaring: X/2^s with ‖X/2^s‖∞ ≤ 1/2 (s per
    matrix), a Taylor series to X^18 (truncation below 0.5^19/19! ≈ 2e-23), then s doublings
    e(2X) = e(X)², φ1(2X) = φ1(X)(e(X) + I)/2, φ2(2X) = (φ2(X) + e(X) φ2(X) + φ1(X))/4."""
    n = x.shape[0]
    eye = np.eye(n).reshape((n, n) + (1,) * (x.ndim - 2))
    norm = np.max(np.sum(np.abs(x), axis=1), axis=0)
    s = np.clip(np.ceil(np.log2(np.maximum(norm, 1e-300))) + 1.0, 0.0, 64.0).astype(int)
    y = x / np.exp2(s)
    term = np.broadcast_to(eye, x.shape).astype(x.dtype)
    e, f1, f2 = term.copy(), term.copy(), term / 2.0
    for k in range(1, 19):
        term = _matmul(term, y) / k  # y^k / k!
        e = e + term
        f1 = f1 + term / (k + 1)
        f2 = f2 + term / ((k + 1) * (k + 2))
    for i in range(int(s.max(initial=0))):
        more = i < s
        e_next = _matmul(e, e)
        f1_next = _matmul(f1, e + eye) / 2.0
        f2_next = (f2 + _matmul(e, f2) + f1) / 4.0
        e, f1, f2 = (np.where(more, a, b) for a, b in ((e_next, e), (f1_next, f1), (f2_next, f2)))
    return e, f1, f2


def sampled_output_impedance(omega, plant: Plant, gains: Gains,
                             controller: Controller) -> np.ndarray:
    """Z_s(jω) [N s/m] of the sampled loop (ZOH, the rollout's derivative filter and delay,
    F_d = 0) at ω [rad/s], 0 < ω, ω ≠ multiples of π f_s, numpy, broadcasting ω against the
    plant's and gains' arrays: with x_l = X e^{jωt} imposed, the periodic steady state's F_l
    component at e^{jωt}, F_1, gives Z_s = −F_1/(jω X). Only that component carries power
    against v_l, so the mean power the loop absorbs from x_l = |X| cos ωt is
    ½ ω² |X|² Re Z_s(jω). Exact: the plant's ZOH maps, the oscillator's response and the
    integrals over a period as φ-functions of (A − jω) T (`_phi_functions`), and the steady
    state of the one-period map (docs/rollout.md, "Passivity"); on the host, no compiled
    program."""
    m, b, k, K_p, K_d, w = np.broadcast_arrays(*(np.asarray(v, float) for v in (
        plant.m_m, plant.b_m, plant.k_s, gains.K_p, gains.K_d, omega)))
    T = controller.period_s
    tau = controller.filter_time_constant_s
    dly = controller.delay_samples
    shape = w.shape
    jw = 1j * w
    z = np.exp(jw * T)
    # H = [[A, B_u], [0, 0]] on (x_m, v_m, u held), Ã = A − jω; x_l = e^{jωt} enters as
    # B_o = (0, k/m). Over one period: e^{HT} = e^{jωT} e^{(H − jω)T} (Φ, Γ_u), the
    # oscillator's response W = e^{jωT} T φ1(ÃT) B_o, and the first row of
    # ∫₀ᵀ e^{−jωt} (response to x_m, v_m, u, x_l) dt: T φ1((H − jω)T) and T² φ2(ÃT) B_o
    # (the top-left blocks of φ of (H − jω)T are those of ÃT). Balanced first (x_m scaled by
    # ω_n = √(k/m), u by 1/(m ω_n): every coupling becomes ω_n T), so few doublings are
    # needed: φ(D X D⁻¹) = D φ(X) D⁻¹.
    w_n = np.sqrt(k / m)
    d = np.stack([w_n, np.ones(shape), 1.0 / (m * w_n)])
    h = np.zeros((3, 3) + shape, complex)
    h[0, 0] = h[1, 1] = h[2, 2] = -jw * T
    h[0, 1] = w_n * T
    h[1, 0] = -w_n * T
    h[1, 1] += -b / m * T
    h[1, 2] = w_n * T
    e3, f1, f2 = (f * d[None, :] / d[:, None] for f in _phi_functions(h))
    phi = np.moveaxis(z * e3[:2, :2], (0, 1), (-2, -1))
    gam = np.moveaxis(z * e3[:2, 2], 0, -1)
    kb = k / m
    W = (z * T * f1[0, 1] * kb, z * T * f1[1, 1] * kb)
    r_x, r_v, r_u = T * f1[0, 0], T * f1[0, 1], T * f1[0, 2]
    r_o = T * T * f2[0, 1] * kb
    # One period of the loop: z = (x_m, v_m, e_{k−1}, D_{k−1}, queued commands), input x_l,k.
    n = 4 + dly
    eye = np.eye(n)
    alpha = tau / (tau + T)
    beta = K_d / (tau + T)
    e_row = -k[..., None] * eye[0]
    d_row = beta[..., None] * (e_row - eye[2]) + alpha * eye[3]
    u_row = K_p[..., None] * e_row + d_row
    e_in, d_in = k, beta * k
    u_in = K_p * k + d_in
    if dly == 0:
        c_row, c_in = u_row, u_in
    else:
        c_row, c_in = np.broadcast_to(eye[4], shape + (n,)), np.zeros(shape)
    rows = [phi[..., 0, 0, None] * eye[0] + phi[..., 0, 1, None] * eye[1]
            + gam[..., 0, None] * c_row,
            phi[..., 1, 0, None] * eye[0] + phi[..., 1, 1, None] * eye[1]
            + gam[..., 1, None] * c_row, e_row, d_row]
    ins = [gam[..., 0] * c_in + W[0], gam[..., 1] * c_in + W[1], e_in, d_in]
    for i in range(dly):
        rows.append(np.broadcast_to(eye[5 + i], shape + (n,)) if i < dly - 1 else u_row)
        ins.append(np.zeros(shape) if i < dly - 1 else u_in)
    loop = np.stack([np.broadcast_to(r, shape + (n,)) for r in rows], axis=-2)
    rhs = np.stack([np.broadcast_to(v, shape) for v in ins], axis=-1).astype(complex)
    zbar = np.linalg.solve(z[..., None, None] * eye - loop, rhs[..., None])[..., 0]
    cmd = np.sum(c_row * zbar, axis=-1) + c_in
    x_int = r_x * zbar[..., 0] + r_v * zbar[..., 1] + r_u * cmd + r_o
    return -k * (x_int - T) / T / jw


PASSIVITY_FREQUENCIES = 256
"""Frequencies of the sampled-passivity grid: log-spaced from f_s/10⁴ to 0.499 f_s."""


def passivity_frequencies_hz(sample_rate_hz: float, count: int = PASSIVITY_FREQUENCIES
                             ) -> np.ndarray:
    """The grid `sampled_passivity` takes its minimum over [Hz]."""
    return np.geomspace(sample_rate_hz * 1e-4, 0.499 * sample_rate_hz, count)


PASSIVITY_DESIGNS = 64
"""Designs per block of `sampled_passivity_batch` (× the frequency grid): bounds memory."""


def sampled_passivity(plant: Plant, gains: Gains, controller: Controller,
                      count: int = PASSIVITY_FREQUENCIES) -> tuple[float, float]:
    """(min Re Z_s(jω) [N s/m], its frequency [Hz]) over `passivity_frequencies_hz` for ONE
    candidate: < 0 means the sampled loop gives energy to a load moving at that frequency
    (the delay and the hold break the continuous loop's passivity)."""
    one = lambda v: np.atleast_1d(np.asarray(v, float))  # noqa: E731
    batch = Plant(one(plant.m_m), one(plant.b_m), one(plant.k_s), 1.0, 1.0)  # no limit here
    g = Gains(K_p=np.atleast_1d(np.asarray(gains.K_p, float)),
              K_d=np.atleast_1d(np.asarray(gains.K_d, float)))
    low, where = sampled_passivity_batch(batch, g, controller, count)
    return float(low[0]), float(where[0])


def sampled_passivity_batch(plant: Plant, gains: Gains, controller: Controller,
                            count: int = PASSIVITY_FREQUENCIES) -> tuple[np.ndarray, np.ndarray]:
    """`sampled_passivity` per candidate (batched Plant, Gains; axis 0), numpy on the host
    (no compiled program), in blocks of PASSIVITY_DESIGNS designs."""
    f = passivity_frequencies_hz(controller.sample_rate_hz, count)
    cols = [np.atleast_1d(np.asarray(v, float)) for v in (
        plant.m_m, plant.b_m, plant.k_s, gains.K_p, gains.K_d)]
    n = cols[0].size
    low, where = np.empty(n), np.empty(n)
    for a in range(0, n, PASSIVITY_DESIGNS):
        sl = slice(a, min(n, a + PASSIVITY_DESIGNS))
        m, b, k, kp, kd = (c[sl, None] for c in cols)
        # (F_sat, V_sat play no part in the linear loop)
        re = sampled_output_impedance(TWO_PI * f[None, :], Plant(m, b, k, 1.0, 1.0),
                                      Gains(kp, kd), controller).real
        i = np.argmin(re, axis=1)
        low[sl], where[sl] = re[np.arange(re.shape[0]), i], f[i]
    return low, where
