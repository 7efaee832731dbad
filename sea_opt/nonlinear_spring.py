"""A nonlinear series spring designed for a task: a non-parametric torque-deflection profile
that minimizes energy per cycle under the actuator limits, posed as a convex problem (cvxpy).

The spring is a table of deflections φ_j [rad] at torque knots τ_j [N m] (increasing, one of
them 0 with φ = 0), linear between knots. Over a profile the deflection is δ(t) = φ(τ_l(t)),
linear in the knot deflections (δ = W φ), and the motor follows θ_m = N(θ_l + δ),
ω_m = N(ω_l + D δ), α_m = N(α_l + D² δ), D the exact periodic (spectral) differentiation of
the samples: for a linear spring (φ = c τ) this is the linear model of sea_opt.compliance.

Model and limits are those of sea_opt.compliance (one efficiency η_f on the load term,
viscous friction): τ_m = J α_m + b ω_m + τ_l/(N η_f) is affine in φ; the energy per cycle
T·mean(R τ_m²/K_t² + τ_m ω_m) is a convex quadratic in φ, because D is skew-symmetric and the
inertial term J α_m ω_m has a zero quadratic part. Constraints: φ monotone with tangent
stiffness in [k_min, k_max] (Δφ_j between Δτ_j/k_max and Δτ_j/k_min); |τ_m| ≤ the torque
limit; |V| ≤ V_bus; |δ| ≤ travel; winding temperature T_amb + R_th·H(R τ_m²/K_t²) ≤ T_max at
every sample (H: the thermal node's periodic filter as a matrix, its tiny negative entries from
the trigonometric interpolation clipped to 0, which only tightens the limit); every limit is
tightened by LIMIT_SHRINK (1e-7) against the solver's tolerance. Optional peak-power
term: weight × V_bus × max|i|, an upper bound of the peak electrical power drawn (|V| ≤ V_bus),
convex in φ. The best linear spring is the same problem with φ = c τ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .task import Drive, Profiles, margins, motion_summary, periodic_first_order, spring_motion

LIMIT_SHRINK = 1e-7
"""The actuator limits of the convex problems are tightened by this fraction, so that the
solver's tolerance (about 1e-9 relative) cannot put a solution over a limit it touches."""


def spectral_derivative_matrix(n: int, period_s: float) -> np.ndarray:
    """D (n × n): D @ x is the derivative of the trigonometric interpolant of x at the
    samples (the Nyquist term dropped for even n, so D is real and skew-symmetric)."""
    w = 2.0 * np.pi * np.fft.rfftfreq(n, d=period_s / n)
    gain = 1j * w
    if n % 2 == 0:
        gain[-1] = 0.0
    eye = np.eye(n)
    return np.fft.irfft(np.fft.rfft(eye, axis=0) * gain[:, None], n=n, axis=0)


def thermal_filter_matrix(n: int, period_s: float, time_constant_s: float) -> np.ndarray:
    """H (n × n): H @ p is sea_opt.task.periodic_first_order(p) (negative entries → 0)."""
    import jax
    import jax.numpy as jnp

    one = jax.vmap(periodic_first_order, in_axes=(0, None, None))
    cols = np.asarray(one(jnp.asarray(np.eye(n)), jnp.asarray(period_s),
                          jnp.asarray(time_constant_s)))
    return np.maximum(cols.T, 0.0)


def interpolation_matrix(x: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """W (len(x) × len(knots)): W @ v is the piecewise-linear interpolant through
    (knots, v) at x (knots increasing, x within their range)."""
    j = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, knots.size - 2)
    t = (x - knots[j]) / (knots[j + 1] - knots[j])
    w = np.zeros((x.size, knots.size))
    w[np.arange(x.size), j] = 1.0 - t
    w[np.arange(x.size), j + 1] = t
    return w


def torque_knots(prof: Profiles, count: int) -> np.ndarray:
    """`count` equally spaced torque knots [N m] over the task's torque range (and 0), the
    knot nearest 0 moved to 0 (the unloaded spring)."""
    tq = np.asarray(prof.torque)
    lo, hi = min(float(tq.min()), 0.0), max(float(tq.max()), 0.0)
    knots = np.linspace(lo, hi, count)
    knots[np.argmin(np.abs(knots))] = 0.0
    return knots


@dataclass(frozen=True)
class SpringDesign:
    """A solved spring: knots [N m], deflections [rad], energy per cycle [J] (mean over the
    profiles), the objective value [J] (energy + peak-power term), cvxpy status."""

    torque_knots: np.ndarray
    deflection_knots: np.ndarray
    energy_J: float
    objective_J: float
    status: str

    @property
    def tangent_stiffness(self) -> np.ndarray:
        """Δτ/Δφ of each table segment [N m/rad]."""
        return np.diff(self.torque_knots) / np.diff(self.deflection_knots)


def _pieces(d: Drive, prof: Profiles, knots: np.ndarray, linear: bool):
    """Variable, and per profile the affine expressions τ_m, ω_m, δ and the energy."""
    import cvxpy as cp

    g = {k: float(np.asarray(v)) for k, v in vars(d).items()}
    n_ = g["ratio"]
    phi = cp.Variable() if linear else cp.Variable(knots.size)
    out = []
    for p in range(np.asarray(prof.torque).shape[0]):
        tq = np.asarray(prof.torque[p], dtype=np.float64)
        om = np.asarray(prof.velocity[p], dtype=np.float64)
        al = np.asarray(prof.acceleration[p], dtype=np.float64)
        period = float(prof.period[p])
        n = tq.size
        dm = spectral_derivative_matrix(n, period)
        delta = tq * phi if linear else interpolation_matrix(tq, knots) @ phi
        d1 = dm @ delta
        d2 = dm @ d1
        omega_m = n_ * (om + d1)
        alpha_m = n_ * (al + d2)
        load = tq / (n_ * g["efficiency_forward"])
        tau_m = g["inertia"] * alpha_m + g["viscous"] * omega_m + load
        r = g["resistance"] / g["torque_constant"] ** 2
        # τ_m ω_m = J α_m ω_m + b ω_m² + τ_l ω_m/(N η): J α_m ω_m is affine in φ (D skew).
        j_n2 = g["inertia"] * n_ * n_
        inertial = j_n2 * (al @ om + al @ d1 + om @ d2)
        load_power = (tq @ (om + d1)) / g["efficiency_forward"]
        energy = (period / n) * (r * cp.sum_squares(tau_m)
                                 + g["viscous"] * cp.sum_squares(omega_m) + inertial + load_power)
        out.append({"tau_m": tau_m, "omega_m": omega_m, "delta": delta, "energy": energy,
                    "period": period, "n": n})
    return phi, out, g


def design(d: Drive, prof: Profiles, k_min: float, k_max: float, knot_count: int = 41,
           peak_power_weight_J_per_W: float = 0.0, linear: bool = False,
           solver: str = "CLARABEL") -> SpringDesign:
    """The energy-minimal spring for ONE pair (scalar Drive fields) over the task's profiles:
    a table (linear=False) or the best linear spring (linear=True), k_s bounds [N m/rad]."""
    import cvxpy as cp

    knots = torque_knots(prof, knot_count)
    phi, parts, g = _pieces(d, prof, knots, linear)
    kt = g["torque_constant"]
    inside = 1.0 - LIMIT_SHRINK
    torque_limit = inside * min(g["peak_torque"], kt * g["current_limit"])
    rise = inside * (g["winding_max_C"] - g["ambient_C"])
    cons = []
    if linear:
        cons += [phi >= 1.0 / k_max, phi <= 1.0 / k_min]
    else:
        step = np.diff(knots)
        dphi = cp.diff(phi)
        zero = int(np.flatnonzero(knots == 0.0)[0])
        cons += [phi[zero] == 0, dphi >= step / k_max, dphi <= step / k_min]
    current_peak = []
    for q in parts:
        tau_m, omega_m = q["tau_m"], q["omega_m"]
        volt = g["resistance"] * tau_m / kt + kt * omega_m
        cons += [cp.abs(tau_m) <= torque_limit, cp.abs(volt) <= inside * g["bus_voltage"]]
        if np.isfinite(g["max_deflection"]):
            cons.append(cp.abs(q["delta"]) <= inside * g["max_deflection"])
        h = thermal_filter_matrix(q["n"], q["period"], g["winding_time_constant"])
        scale = g["thermal_resistance"] * g["resistance"] / kt**2
        cons.append(scale * (h @ cp.square(tau_m)) <= rise)
        current_peak.append(cp.max(cp.abs(tau_m)) / kt)
    energy = sum(q["energy"] for q in parts) / len(parts)
    objective = energy
    if peak_power_weight_J_per_W > 0:
        objective = energy + peak_power_weight_J_per_W * g["bus_voltage"] * cp.max(
            cp.hstack(current_peak))
    problem = cp.Problem(cp.Minimize(objective), cons)
    problem.solve(solver=solver)
    if problem.status not in ("optimal", "optimal_inaccurate"):
        return SpringDesign(torque_knots=knots, deflection_knots=np.full(knots.size, np.nan),
                            energy_J=float("nan"), objective_J=float("nan"),
                            status=problem.status)
    values = knots * float(phi.value) if linear else np.asarray(phi.value, dtype=np.float64)
    return SpringDesign(torque_knots=knots, deflection_knots=values, energy_J=float(energy.value),
                        objective_J=float(problem.value), status=problem.status)


def evaluate_table(d: Drive, prof: Profiles, torque_knots: np.ndarray,
                   deflection_knots: np.ndarray, quadrant_efficiency: bool = True):
    """A spring table through the full task model (sea_opt.task: efficiency by quadrant,
    Coulomb friction): δ(t) = φ(τ_l(t)) by linear interpolation, its derivatives by exact
    periodic differentiation of the samples. Returns (margins in TASK_CONSTRAINTS order,
    summary with one value per profile), as sea_opt.task.evaluate_one."""
    import jax.numpy as jnp

    per = []
    for p in range(np.asarray(prof.torque).shape[0]):
        tq = np.asarray(prof.torque[p], dtype=np.float64)
        dm = spectral_derivative_matrix(tq.size, float(prof.period[p]))
        delta = np.interp(tq, torque_knots, deflection_knots)
        rate = dm @ delta
        tr = spring_motion(d, jnp.asarray(delta), jnp.asarray(rate), jnp.asarray(dm @ rate),
                           prof.angle[p], prof.velocity[p], prof.acceleration[p],
                           prof.torque[p], quadrant_efficiency)
        per.append(motion_summary(d, tr, prof.period[p]))
    s = {k: jnp.stack([q[k] for q in per]) for k in per[0]}
    return margins(d, s), s
