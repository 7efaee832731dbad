"""The linear sampled loop: the controller record, exact ZOH maps and the loop's spectral radius.

The closed-form layer's one tie to sampling: the state-transition matrix over one control
period of the linear loop (ZOH plant, computation delay, filtered derivative) and its largest
|eigenvalue|, for ONE candidate; no time-domain rollout is needed. sea_opt.rollout builds its
integrator on the same maps (`plant_maps`) and the same `Controller`.
Units: SI and rad/s; periods in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ._types import TWO_PI, Array, Scalar
from .hardware import Plant
from .model import Gains


def require_finite(owner: str, name: str, value, *, lower: float | None = None,
            strict: bool = False) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and lower is not None:
        ok = value > lower if strict else value >= lower
    if not ok:
        rel = ">" if strict else ">="
        bound = f" {rel} {lower}" if lower is not None else ""
        raise ValueError(f"{owner}.{name} must be a finite number{bound}, got {value!r}")


@partial(jax.tree_util.register_dataclass, data_fields=[],
         meta_fields=["sample_rate_hz", "substeps", "derivative_cutoff_hz", "delay_samples"])
@dataclass(frozen=True)
class Controller:
    """The sampled PD controller of eq 2 (static: fixes the compiled program).

    sample_rate_hz: control rate f_s [Hz] (> 0)
    substeps: plant integration steps per control period (≥ 1)
    derivative_cutoff_hz: first-order derivative filter cutoff [Hz]; inf = unfiltered
    delay_samples: whole control periods between the sensor reading and the motor (≥ 0)
    """

    sample_rate_hz: float = 1000.0
    substeps: int = 10
    derivative_cutoff_hz: float = math.inf
    delay_samples: int = 0

    def __post_init__(self) -> None:
        require_finite("Controller", "sample_rate_hz", self.sample_rate_hz, lower=0.0, strict=True)
        if not (isinstance(self.substeps, int) and not isinstance(self.substeps, bool)
                and self.substeps >= 1):
            raise ValueError(f"Controller.substeps must be a whole number >= 1, "
                             f"got {self.substeps!r}")
        fc = self.derivative_cutoff_hz
        if not (isinstance(fc, int | float) and (fc == math.inf or (math.isfinite(fc) and fc > 0))):
            raise ValueError(f"Controller.derivative_cutoff_hz must be positive (inf for no "
                             f"filter), got {fc!r}")
        if not (isinstance(self.delay_samples, int) and not isinstance(self.delay_samples, bool)
                and self.delay_samples >= 0):
            raise ValueError(f"Controller.delay_samples must be a whole number >= 0, "
                             f"got {self.delay_samples!r}")

    @property
    def period_s(self) -> float:
        """T = 1/f_s [s]."""
        return 1.0 / self.sample_rate_hz

    @property
    def filter_time_constant_s(self) -> float:
        """τ = 1/(2π f_cutoff) [s]; 0 without a filter."""
        fc = self.derivative_cutoff_hz
        return 0.0 if fc == math.inf else 1.0 / (TWO_PI * fc)

    def steps(self, horizon_s: float) -> int:
        """Control samples in a horizon [s] (rounded to the nearest whole period, at least 1)."""
        return max(1, int(round(horizon_s * self.sample_rate_hz)))



# ---------------------------------------------------------------------------------------------
# Discretization of the linear plant


def plant_maps(plant: Plant, h: float, dtype) -> tuple[Array, Array, Array]:
    """Exact maps over one step h [s] of ẋ = A x + B u, state (x_m, v_m), force input u [N].

    Returns Φ (2×2), Γ0 (2,) for u held constant and Γ1 (2,) for a ramp of u from 0 to 1
    over the step (first-order hold), from one 4×4 matrix exponential.
    """
    m = jnp.asarray(plant.m_m, dtype)
    k = jnp.asarray(plant.k_s, dtype)
    b = jnp.asarray(plant.b_m, dtype)
    zero = jnp.zeros((), dtype)
    one = jnp.ones((), dtype)
    inv_h = 1.0 / jnp.asarray(h, dtype)
    aug = jnp.stack([
        jnp.stack([zero, one, zero, zero]),
        jnp.stack([-k / m, -b / m, one / m, zero]),
        jnp.stack([zero, zero, zero, inv_h]),
        jnp.stack([zero, zero, zero, zero]),
    ]) * jnp.asarray(h, dtype)
    e = expm_small(aug)
    return e[:2, :2], e[:2, 2], e[:2, 3]


_MAX_SQUARINGS = 64


def matmul_small(a: Array, b: Array) -> Array:
    """a @ b for small matrices as a sum of outer products of columns and rows.

    Vmapped over many candidates this is one fused elementwise loop; a batched `dot_general`
    (or a reduction) over tiny matrices is far slower on CPU.
    """
    out = a[:, 0:1] * b[0:1, :]
    for k in range(1, a.shape[1]):
        out = out + a[:, k:k + 1] * b[k:k + 1, :]
    return out


def expm_small(a: Array) -> Array:
    """Matrix exponential of a small matrix by scaling and squaring a degree-18 Taylor series.

    Matrix products only (no LAPACK call), so it vmaps, runs on any device, and compiles to a
    fixed program: ‖a/2^s‖∞ ≤ 1/2 makes the truncation error below 0.5^19/19! ≈ 2e-23.
    """
    n = a.shape[0]
    eye = jnp.eye(n, dtype=a.dtype)
    norm = jnp.max(jnp.sum(jnp.abs(a), axis=1))
    s = jnp.clip(jnp.ceil(jnp.log2(jnp.maximum(norm, 1e-30))) + 1.0, 0.0, _MAX_SQUARINGS)
    scaled = a / jnp.exp2(s)
    e = eye
    for k in range(18, 0, -1):
        e = eye + matmul_small(scaled, e) / k
    return _squarings(e, s.astype(jnp.int32))


@jax.custom_jvp
def _squarings(e: Array, s: Array) -> Array:
    """e^(2^s): s squarings of e, stopping at s (a while loop: forward cost follows s)."""
    _, e = jax.lax.while_loop(lambda c: c[0] < s, lambda c: (c[0] + 1, matmul_small(c[1], c[1])),
                              (jnp.zeros((), jnp.int32), e))
    return e


def _squarings_fixed(e: Array, s: Array) -> Array:
    """The same products as `_squarings`, in a loop of fixed length _MAX_SQUARINGS (a product
    only while the count is below s): differentiable in both modes."""
    return jax.lax.fori_loop(0, _MAX_SQUARINGS,
                             lambda i, x: jnp.where(i < s, matmul_small(x, x), x), e)


@_squarings.defjvp
def _squarings_jvp(primals, tangents):
    # Reverse mode cannot go through a while loop whose trip count is traced; the tangent
    # goes through the fixed-length loop instead (same products, so the same derivative), and
    # the primal keeps the early-stopping loop. Only differentiated callers (refinement with a
    # sampled-loop constraint) pay for the fixed loop.
    e, s = primals
    t, _ = tangents
    _, t_out = jax.jvp(lambda x: _squarings_fixed(x, s), (e,), (t,))
    return _squarings(e, s), t_out


@partial(jax.custom_jvp, nondiff_argnums=(1,))
def spectral_radius(mat: Array, squarings: int = 48) -> Array:
    """Largest |eigenvalue| of a small matrix by normalized repeated squaring (Gelfand's formula).

    With A_0 = M/s_0 and A_{k+1} = A_k²/s_{k+1} (s the largest |entry|),
    log ρ(M) = log s_0 + Σ_k 2^{-k} log s_k + 2^{-K} log ρ(A_K), and the last term is below
    log(n)/2^K ≈ 1e-14 for K = 48. Matrix products only: no LAPACK eigen-solver (which is CPU-only
    in JAX), so it vmaps and runs on any device.

    Derivative: not that of the truncated sum (with a complex dominant pair, A_k rotates by
    2^k times the pair's angle and the terms' derivatives do not decay), but the exact one of
    a simple dominant eigenvalue λ with right and left eigenvectors v, w (w^H v = 1):
    d|λ| = Re(conj(λ)/|λ| · w^H dM v), from an eigen-decomposition on the host
    (`_radius_sensitivity`); only differentiated callers pay for it.
    """
    tiny = jnp.finfo(mat.dtype).tiny
    s0 = jnp.max(jnp.abs(mat))
    a = mat / jnp.maximum(s0, tiny)
    log_r = jnp.log(jnp.maximum(s0, tiny))

    def body(k, carry):
        a, log_r, alive = carry
        a2 = matmul_small(a, a)
        sk = jnp.max(jnp.abs(a2))
        alive = alive & (sk > tiny)
        log_r = log_r + jnp.log(jnp.maximum(sk, tiny)) * jnp.exp2(-(k + 1.0))
        return a2 / jnp.maximum(sk, tiny), log_r, alive

    _, log_r, alive = jax.lax.fori_loop(0, squarings, body,
                                        (a, log_r, jnp.asarray(True)))
    return jnp.where(alive & (s0 > tiny), jnp.exp(log_r), 0.0)


def _radius_sensitivity_host(m: np.ndarray) -> np.ndarray:
    """∂|λ_max|/∂M (real, same shape as m, any leading batch axes) from numpy's eig."""
    m = np.asarray(m)
    # A non-finite matrix (a diverged candidate, flagged by its status) gets a zero
    # sensitivity instead of an exception inside the callback; a defective one (eigenvectors
    # not independent) gets the pseudo-inverse's finite answer.
    finite = np.all(np.isfinite(m), axis=(-2, -1))
    m_safe = np.where(finite[..., None, None], m, 0.0)
    lam, vec = np.linalg.eig(m_safe)
    top = np.argmax(np.abs(lam), axis=-1)[..., None]
    lam_top = np.take_along_axis(lam, top, axis=-1)[..., 0]
    v = np.take_along_axis(vec, top[..., None, :], axis=-1)[..., 0]      # right eigenvector
    left = np.linalg.pinv(vec)                                            # rows: w^H, w^H v = 1
    w_h = np.take_along_axis(left, top[..., None], axis=-2)[..., 0, :]
    mod = np.abs(lam_top)
    phase = np.where(mod > 0, np.conj(lam_top) / np.where(mod > 0, mod, 1.0), 0.0)
    sens = np.real(phase[..., None, None] * w_h[..., :, None] * v[..., None, :])
    sens = np.where(finite[..., None, None] & np.isfinite(sens), sens, 0.0)
    return sens.astype(m.dtype)


@spectral_radius.defjvp
def _spectral_radius_jvp(squarings, primals, tangents):
    (mat,), (dmat,) = primals, tangents
    sens = jax.pure_callback(_radius_sensitivity_host,
                             jax.ShapeDtypeStruct(mat.shape, mat.dtype),
                             jax.lax.stop_gradient(mat), vmap_method="expand_dims")
    return spectral_radius(mat, squarings), jnp.sum(sens * dmat)


def sampled_loop_matrix(plant: Plant, gains: Gains, controller: Controller,
                        dtype=None) -> Array:
    """State-transition matrix over one control period of the linear sampled loop (one candidate).

    Fixed load, no saturation or dry friction, F_d = 0. State z_k = (x_m, v_m, x_m at k−1,
    D_{k−1}, the d queued commands u_{k−d} … u_{k−1}); size 4 + delay_samples. The plant part
    is the exact ZOH discretization over T; the controller part is the rollout's own update.
    """
    if dtype is None:
        dtype = jnp.asarray(plant.m_m).dtype
    return loop_matrix(plant, gains, controller.period_s, controller.filter_time_constant_s,
                       controller.delay_samples, dtype)


def loop_matrix(plant: Plant, gains: Gains, period_s: Scalar, filter_time_constant_s: Scalar,
                delay_samples: int, dtype) -> Array:
    """`sampled_loop_matrix` with the period T [s] and filter τ [s] as (traceable) numbers, so
    a sweep over sample rates is one compiled program; delay_samples is static."""
    c = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    T = c(period_s)
    tau = c(filter_time_constant_s)
    d = delay_samples
    n = 4 + d
    phi, g0, _ = plant_maps(plant, T, dtype)
    k_s, K_p = c(plant.k_s), c(gains.K_p)
    alpha = c(tau / (tau + T))
    beta = c(gains.K_d) / c(tau + T)
    eye = jnp.eye(n, dtype=dtype)
    # D_k = α D_{k-1} + β (e_k − e_{k-1}) with e = −k_s x_m;  u_k = −K_p k_s x_k + D_k
    d_row = -beta * k_s * eye[0] + beta * k_s * eye[2] + alpha * eye[3]
    u_row = d_row - K_p * k_s * eye[0]
    c_row = u_row if d == 0 else eye[4]
    rows = [
        phi[0, 0] * eye[0] + phi[0, 1] * eye[1] + g0[0] * c_row,
        phi[1, 0] * eye[0] + phi[1, 1] * eye[1] + g0[1] * c_row,
        eye[0],
        d_row,
    ]
    for i in range(d):
        rows.append(eye[5 + i] if i < d - 1 else u_row)
    return jnp.stack(rows)


def sampled_spectral_radius_one(plant: Plant, gains: Gains, controller: Controller,
                                dtype=None) -> Array:
    """Largest |eigenvalue| of `sampled_loop_matrix` (one candidate); < 1 means stable."""
    return spectral_radius(sampled_loop_matrix(plant, gains, controller, dtype))


@partial(jax.jit, static_argnames=("controller",))
def sampled_spectral_radius(plant: Plant, gains: Gains, controller: Controller) -> Array:
    """Spectral radius of the linear sampled loop per candidate (batched Plant, Gains; axis 0).

    1 − radius is a stability margin usable as an optimizer constraint (radius < 1 stable).
    """
    return jax.vmap(lambda p, g: sampled_spectral_radius_one(p, g, controller))(plant, gains)


def sampled_loop_stable(plant: Plant, gains: Gains, controller: Controller) -> Array:
    """True per candidate where every pole of the linear sampled loop lies inside |z| < 1."""
    return sampled_spectral_radius(plant, gains, controller) < 1.0
