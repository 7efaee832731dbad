"""The batched solve: every scalarized problem is one row of a jax.vmap of an augmented-
Lagrangian adam descent through the study's one-design kernel, its final design evaluated
exactly in the same compiled program, in CHUNK-sized batches."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .. import kernel
from .scalarization import AUGMENT, UTOPIA, Box
from .settings import RefineSettings

SAFETY = 1e-4
"""The solver aims at g ≤ −δ so that the exact re-evaluation finds g ≤ 0."""

FINITE_FLOOR = -1e3
"""Unset limits give g = −inf (never binding); they enter the Lagrangian as this finite value."""


def design_one(problem: kernel.DesignProblem, ic, values):
    """(margins, status, f) of ONE design: pair `ic` (traced int) at continuous
    values = (k_s, g1, g2) (SI; g1, g2 = ω_c [rad/s], ζ_c or K_p, K_d [s]); f in minimization
    form (maximized objectives negated)."""
    e = kernel.evaluate_values(problem, ic, values)
    return e.margins, e.status, e.objectives


def evaluate_designs(s, combo: np.ndarray, values: np.ndarray):
    """Exact (margins, status, f, feasible) of designs given by pair index and
    (k_s, g1, g2) values (n × 3, SI). Host arrays out."""
    e = kernel.evaluate_designs(s.problem, combo, values)
    return e.margins, e.status, e.objectives, e.feasible


CHUNK = 256
"""Problems per solver call: every stage is cut into batches of this size (the last one padded
with copies of its first row, dropped after), so that one compiled program serves every stage
and every problem count of a study: no recompilation when the counts change."""


MARGIN_SCALE = {"sampled_loop_stability": 10.0}
"""Factors on margins inside the solver's Lagrangian only (the reported margins and the
feasibility test are unscaled). The sampled-loop margin ρ − 1 spans 0.21 between its 5th and
95th percentiles over biped-knee's grid with a 1 kHz [controller], the other margins 0.6 to
55: unscaled, a penalty that holds the others barely resists the objectives' pull across
the stability boundary. On that study at the defaults, 10 raised the final designs feasible
from 33 % / 1 % (stages 1 / 2) to 72 % / 78 % and the refined front's hypervolume from
0.771 to 0.796 (grid front 0.749; 100 and 1000 gave 0.788 and 0.789)."""


def _margin_scale(constraint_names: tuple[str, ...]) -> tuple[float, ...] | None:
    """MARGIN_SCALE over a study's constraints; None when every factor is 1."""
    scale = tuple(MARGIN_SCALE.get(n, 1.0) for n in constraint_names)
    return None if all(x == 1.0 for x in scale) else scale


def _solve_key(settings: RefineSettings) -> tuple:
    """The settings the compiled solver depends on (not the scalarization counts)."""
    return (settings.rounds, settings.steps, float(settings.learning_rate),
            float(settings.penalty), float(settings.penalty_growth),
            float(settings.temperature))


@functools.lru_cache(maxsize=8)
def _solver(box: Box, varying: tuple[int, ...], key: tuple,
            margin_scale: tuple[float, ...] | None = None):
    """jit(vmap(solve one scalarized problem, then evaluate its final design exactly)) for a
    given study shape and solver settings `key` (see `_solve_key`). The exact re-evaluation
    is fused into the same program (no second dispatch, no host round trip of the designs).

    Every gradient step evaluates the design it stands on with the sweep's kernel (the
    forward pass of the value-and-gradient), so each iterate's objectives and feasibility
    come out too, at no extra evaluation: the iterates are designs evaluated like any
    other, and their feasible ones join the front (an archive of everything evaluated)."""
    rounds, steps, learning_rate, penalty, growth, tau = key
    vary = np.array(varying)
    schedule = optax.cosine_decay_schedule(learning_rate, rounds * steps, alpha=0.01)
    opt = optax.adam(schedule)

    def feasible_of(g, status, f):
        return (status == 0) & jnp.all(g <= 0) & jnp.all(jnp.isfinite(f))

    def one_problem(ic, y0, w, ideal, span, problem):
        def parts(y):
            values = box.to_values(y)
            g, status, f = design_one(problem, ic, values)
            z = (f[vary] - ideal) / span
            s = tau * jax.nn.logsumexp(w * (z - UTOPIA) / tau) + AUGMENT * jnp.sum(w * z)
            record = (values, f, feasible_of(g, status, f))
            g = jnp.where(jnp.isfinite(g), g, FINITE_FLOOR) + SAFETY
            if margin_scale is not None:
                g = g * jnp.asarray(margin_scale)  # still aims at every g ≤ −δ
            return s, g, record

        def objective_and_margins(y):
            s, g, record = parts(y)
            return (s, g), record

        def step(carry, i):
            # L = s + Σ [max(0, λ + μ g)² − λ²] / (2μ); each step evaluates the design once:
            # value, margins and (by one vector-Jacobian product) the gradient of L.
            y, state, lam, mu = carry
            (s, g), pullback, record = jax.vjp(objective_and_margins, y, has_aux=True)
            # A round ends where the next begins: λ ← max(0, λ + μ g) and μ ← growth μ from
            # the margins of the design the round ended on, which this step stands on.
            new_round = (i > 0) & (i % steps == 0)
            lam = jnp.where(new_round, jnp.maximum(0.0, lam + mu * g), lam)
            mu = jnp.where(new_round, mu * growth, mu)
            (grad,) = pullback((jnp.ones_like(s), jnp.maximum(0.0, lam + mu * g)))
            upd, state = opt.update(grad, state, y)
            y = jnp.clip(optax.apply_updates(y, upd), 0.0, 1.0)
            return (y, state, lam, mu), record

        n_g = jax.eval_shape(parts, y0)[1].shape[0]
        lam0 = jnp.zeros((n_g,), dtype=y0.dtype)
        mu0 = jnp.asarray(penalty, dtype=y0.dtype)
        (y, _, _, _), path = jax.lax.scan(step, (y0, opt.init(y0), lam0, mu0),
                                          jnp.arange(rounds * steps))
        values = box.to_values(y)
        g, status, f = design_one(problem, ic, values)
        t = rounds * steps
        path_values, path_f, path_ok = path
        return (values, f, feasible_of(g, status, f), jnp.reshape(path_values, (t, 3)),
                jnp.reshape(path_f, (t, -1)), jnp.reshape(path_ok, (t,)))

    return jax.jit(jax.vmap(one_problem, in_axes=(0, 0, 0, 0, 0, None)))


@dataclass
class Stage:
    """One batched solve: problems (pair, weight), their iterates and exact final designs.

    combo: pair per problem; values (problems × 3, SI) and f (minimization form), feasible:
    the final designs after exact re-evaluation. path_values (problems × steps × 3, SI),
    path_f, path_feasible: the design each gradient step stood on (step 0 is the start,
    a point already known) and its exact objectives and feasibility, from the forward pass
    of that step's value-and-gradient. Empty (problems × 0 …) for interpolated designs.
    """

    combo: np.ndarray
    values: np.ndarray
    f: np.ndarray
    feasible: np.ndarray
    path_values: np.ndarray
    path_f: np.ndarray
    path_feasible: np.ndarray
    steps: int = 0
    """Gradient steps per problem (0: interpolated designs, evaluated once each)."""

    @property
    def problems(self) -> int:
        return int(self.combo.size)

    @property
    def evaluations(self) -> int:
        return self.problems * (self.steps + 1)

    def archive(self, evaluated: int | None = None):
        """(objectives, pair, values) of the feasible designs among the first `evaluated`
        evaluations of every problem (all steps + 1, by default): iterates 1 … evaluated−1
        (iterate 0 is the start, a known point) and, once all are spent, the final designs."""
        total = self.path_values.shape[1]
        evaluated = total + 1 if evaluated is None else evaluated
        last = min(evaluated, total)
        ok = self.path_feasible[:, 1:last]
        combo = np.repeat(self.combo[:, None], ok.shape[1], axis=1)[ok]
        F, C, V = [self.path_f[:, 1:last][ok]], [combo], [self.path_values[:, 1:last][ok]]
        if evaluated > total:
            F.append(self.f[self.feasible])
            C.append(self.combo[self.feasible])
            V.append(self.values[self.feasible])
        return np.concatenate(F), np.concatenate(C).astype(np.int64), np.concatenate(V)


def solve_stage(s, box: Box, varying: tuple[int, ...], settings: RefineSettings,
           rows) -> Stage:
    """Solve the problems `rows` in CHUNK-sized batches (one compiled program)."""
    solve = _solver(box, varying, _solve_key(settings), _margin_scale(s.constraint_names))
    problem = s.problem
    n = rows[0].shape[0]
    outs = []
    for start in range(0, n, CHUNK):
        m = min(CHUNK, n - start)
        sl = np.arange(start, start + CHUNK)
        sl[m:] = start  # padding rows: copies of the first, dropped below
        outs.append((m, solve(*(jnp.asarray(r[sl]) for r in rows), problem)))
    # One transfer per batch after every batch has been dispatched.
    got = [(m, jax.device_get(o)) for m, o in outs]
    values, f, feasible, path_values, path_f, path_feasible = (
        np.concatenate([np.asarray(o[j])[:m] for m, o in got]) for j in range(6))
    return Stage(combo=rows[0], values=values, f=f, feasible=feasible, path_values=path_values,
                 path_f=path_f, path_feasible=path_feasible, steps=settings.total_steps)
