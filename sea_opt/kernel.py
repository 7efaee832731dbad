"""The one home of "evaluate one design": `DesignProblem` and `evaluate_design`.

A design is a (motor, transmission) pair (an index into the problem's pair arrays) with
continuous values k_s [N/m or N m/rad] and two gain values g1, g2: (ω_c [rad/s], ζ_c) when
gain_mode == 'targets' (eqs 19-20), (K_p, K_d [s]) when 'grid'. `evaluate_design` gives
every closed-form metric, constraint margin (g ≤ 0 feasible), status bit mask and objective
(minimization form) of ONE such design from sea_opt.model, sea_opt.constraints and, with a
controller, sea_opt.sampled. Every batched form is one `jax.vmap` of it:

- `evaluate_grid_index`: one flat index into the study grid (sea_opt.space), decoded in the
  kernel (nothing of size N is built); `evaluate_grid_batch` vmaps it;
- `evaluate_values`: one design as (pair, values = (k_s, g1, g2)), off the grid;
  `evaluate_values_batch` vmaps it;
- `evaluate_indices` / `evaluate_designs`: host entry points over any count, in padded
  fixed-size chunks (one compiled program per chunk size, memory bounded by the chunk).

Units: SI and rad/s inside; dtype is the pair arrays' (float64 unless asked otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from . import constraints, model, space
from . import task as task_eval
from ._types import TWO_PI, Array
from .hardware import SPRING_EFFECTIVE_MASS_FRACTION, Plant
from .objectives import OBJECTIVES
from .objectives import signs as objective_signs
from .sampled import Controller, sampled_spectral_radius_one
from .task_config import TASK_CONSTRAINTS
from .transmission import series_stiffness

METRIC_NAMES = ("omega_n", "omega_c", "Omega", "B", "B_emf", "Gamma", "zeta_c", "K_p", "K_d",
                "lfb", "cl_bandwidth", "cl_peak", "impedance_max", "stiction_error",
                "dynamic_range")
"""The rows of DesignEval.metrics (SI, rad/s; dynamic_range dimensionless)."""

CONSTRAINT_NAMES = tuple(constraints.CONSTRAINTS)
"""The closed-form margins, in order; `sampled_loop_stability` follows with a controller."""

GAIN_MODES = ("targets", "grid")


@partial(jax.tree_util.register_dataclass,
         data_fields=["pairs", "req", "lim", "sensor_resolution", "task"],
         meta_fields=["gain_mode", "objectives", "controller"])
@dataclass(frozen=True)
class DesignProblem:
    """What every design of a study is judged against (a pytree: arrays are data, the rest static).

    pairs: per-pair arrays (sea_opt.space.COMBO_FIELDS: m_m, b_m, F_sat, V_sat, F_cont, mass;
        SI, one entry per (motor, transmission) pair)
    req: requirements of the metrics (sea_opt.model.Requirements)
    lim: constraint limits (sea_opt.constraints.Limits)
    sensor_resolution: the force sensor: a deflection step [m or rad], or (deflection step,
        force step [N or N m]); a force resolution of 0 leaves dynamic range NaN
    gain_mode: 'targets' (g1, g2 = ω_c [rad/s], ζ_c) or 'grid' (g1, g2 = K_p, K_d [s])
    objectives: objective names (sea_opt.objectives.OBJECTIVES), 1 or more
    controller: a sea_opt.sampled.Controller adds the sampled-loop stability margin; None not
    task: the study's [task] arrays (sea_opt.task: drive, profiles, quadrant) adding the task
        margins and objectives, or None
    """

    pairs: dict[str, Array]
    req: model.Requirements
    lim: constraints.Limits
    sensor_resolution: Array | float
    gain_mode: str = "targets"
    objectives: tuple[str, ...] = ("actuator_mass", "large_force_bandwidth")
    controller: Controller | None = None
    task: dict | None = None

    def __post_init__(self) -> None:
        # Static fields only: the data fields may be tracers or placeholders under jax transforms.
        if self.gain_mode not in GAIN_MODES:
            raise ValueError(f"DesignProblem.gain_mode must be 'targets' or 'grid', "
                             f"got {self.gain_mode!r}")
        unknown = [n for n in self.objectives if n not in OBJECTIVES]
        if not self.objectives or unknown:
            raise ValueError(f"DesignProblem.objectives: unknown {unknown or 'none given'}; "
                             f"known: {', '.join(OBJECTIVES)}")
        if self.controller is not None and not isinstance(self.controller, Controller):
            raise ValueError("DesignProblem.controller must be a sea_opt.sampled.Controller "
                             f"or None, got {type(self.controller).__name__}")

    @property
    def constraint_names(self) -> tuple[str, ...]:
        extra = ("sampled_loop_stability",) if self.controller is not None else ()
        tasks = TASK_CONSTRAINTS if self.task is not None else ()
        return CONSTRAINT_NAMES + extra + tasks

    @property
    def n_pairs(self) -> int:
        return int(np.shape(self.pairs["m_m"])[0])

    @classmethod
    def from_space(cls, ds: space.DesignSpace, req: model.Requirements,
                   lim: constraints.Limits, sensor_resolution: float,
                   objectives: tuple[str, ...], controller: Controller | None = None,
                   dtype=jnp.float64) -> DesignProblem:
        """The problem of a design space's pairs (its k_s and gain axes are `grid_axes`).
        dtype: float64 (the default, what studies use) or float32, explicit."""
        arrays = space.device_arrays(ds, dtype=dtype)
        pairs = {f: arrays[f] for f in ds.combo_arrays}
        task = None if ds.task is None else {"drive": arrays["task_drive"],
                                             "profiles": arrays["task_profiles"],
                                             "quadrant": arrays["task_quadrant"]}
        return cls(pairs=pairs, req=req, lim=lim, sensor_resolution=sensor_resolution,
                   gain_mode=ds.gain_mode, objectives=tuple(objectives), controller=controller,
                   task=task)


def problem_from_parts(parts, req: model.Requirements, lim: constraints.Limits,
                       sensor_resolution: float = 0.0, gain_mode: str = "targets",
                       objectives: tuple[str, ...] = ("actuator_mass", "large_force_bandwidth"),
                       controller: Controller | None = None,
                       spring_fraction: float = SPRING_EFFECTIVE_MASS_FRACTION,
                       dtype=jnp.float64) -> DesignProblem:
    """A DesignProblem whose pairs are (motor, transmission, spring) records
    (sea_opt.hardware), lumped with `lump` (efficiency explicit in the transmission record;
    spring_fraction: share of the spring's mass moving with the motor, lump's default unless
    given). Pair i of the problem
    is parts[i]; dtype float64 unless asked for float32."""
    combos = [space.make_combo(m, t, sp, spring_fraction, None) for m, t, sp in parts]
    if not combos:
        raise ValueError("problem_from_parts: no (motor, transmission, spring) given")
    pairs = {f: jnp.asarray([getattr(c, f) for c in combos], dtype=dtype)
             for f in space.COMBO_FIELDS}
    return DesignProblem(pairs=pairs, req=req, lim=lim, sensor_resolution=sensor_resolution,
                         gain_mode=gain_mode, objectives=tuple(objectives),
                         controller=controller)


def grid_axes(ds: space.DesignSpace, dtype=jnp.float64) -> dict[str, Array]:
    """The grid's k_s, g1 and g2 axes as device arrays (small: nothing of size N)."""
    return {"k_s": jnp.asarray(ds.k_s, dtype=dtype), "g1": jnp.asarray(ds.g1, dtype=dtype),
            "g2": jnp.asarray(ds.g2, dtype=dtype)}


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class DesignEval:
    """Everything the closed form says about one design (or a batch, axis 0 first).

    metrics: METRIC_NAMES values (SI, rad/s); margins: the problem's constraint_names
    (g ≤ 0 met; −inf when a limit is unset); status: bit mask (sea_opt.status, 0 = ok);
    objectives: the problem's objectives in minimization form (maximized ones negated);
    feasible: status ok, every margin ≤ 0 and every objective finite."""

    metrics: Array
    margins: Array
    status: Array
    objectives: Array
    feasible: Array = field(default=None)


def design_plant(problem: DesignProblem, pair, k_s) -> tuple[Plant, dict[str, Array]]:
    """The lumped plant of pair `pair` (int, may be traced) with spring k_s, and the pair's
    scalars (sea_opt.space.COMBO_FIELDS): m_m with the spring-mass model's share, and the
    plant's stiffness the series stiffness of spring and transmission."""
    p = space.gather(problem.pairs, pair)
    spring_mass = space.spring_mass(p, k_s)
    plant = Plant(m_m=p["m_m"] + p["spring_mass_fraction"] * spring_mass, b_m=p["b_m"],
                  k_s=series_stiffness(k_s, p["k_t"]), F_sat=p["F_sat"], V_sat=p["V_sat"])
    return plant, {**p, "spring_mass": spring_mass}


def design_gains(plant: Plant, gain_mode: str, g1, g2) -> model.Gains:
    """K_p, K_d of a design: eqs 19-20 from targets (ω_c [rad/s], ζ_c), or the values as is."""
    if gain_mode == "targets":  # static: the study's gain mode, not a traced value
        return model.gains_for(plant, g1, g2)
    return model.Gains(K_p=g1, K_d=g2)


def evaluate_design(problem: DesignProblem, pair, k_s, g1, g2) -> DesignEval:
    """Metrics, margins, status, objectives (minimization form) and feasibility of ONE design:
    pair index `pair`, k_s [N/m or N m/rad], g1, g2 in the problem's gain mode (scalars)."""
    plant, p = design_plant(problem, pair, k_s)
    gains = design_gains(plant, problem.gain_mode, g1, g2)
    m = model.metrics(plant, gains, problem.req)
    cand = constraints.Candidate(plant=plant, gains=gains, metrics=m, continuous_force=p["F_cont"],
                                 ratings=space.ratings_of(p), spring_k_s=k_s)
    g = constraints.margins(cand, problem.lim)
    if problem.controller is not None:  # static: the study's choice, not a traced value
        radius = sampled_spectral_radius_one(plant, gains, problem.controller)
        g = jnp.concatenate([g, jnp.reshape(radius - 1.0, (1,))])
    status = model.status_flags(plant, gains, m)
    # The one sensor's force resolution: (deflection step, force step) gives k_s × the first
    # plus the second; a scalar is a deflection step.
    resolution = jnp.asarray(problem.sensor_resolution)
    force_step = (k_s * resolution[0] + resolution[1] if resolution.shape == (2,)
                  else k_s * resolution)
    dyn = jnp.where(force_step > 0, plant.F_sat / force_step, jnp.nan)
    gr = m.groups
    metrics = jnp.stack([gr.omega_n, gr.omega_c, gr.Omega, gr.B, gr.B_emf, gr.Gamma, gr.zeta_c,
                         gains.K_p, gains.K_d, m.lfb, m.cl_bandwidth, m.cl_peak,
                         m.impedance_max, m.stiction_error, dyn])
    values = {
        "actuator_mass": p["mass"] + p["spring_mass"], "large_force_bandwidth": m.lfb / TWO_PI,
        "impedance_max": m.impedance_max, "stiction_error": m.stiction_error,
        "closed_loop_bandwidth": m.cl_bandwidth / TWO_PI, "dynamic_range": dyn,
        "continuous_force": p["F_cont"],
    }
    if problem.task is not None:  # static: the study has a [task] section (sea_opt.task)
        t = problem.task
        tg, tobj, _ = task_eval.evaluate_one(t["drive"].take(pair), k_s, t["profiles"],
                                             t["quadrant"])
        g = jnp.concatenate([g, tg])
        values.update(tobj)
    f = jnp.stack([values[n] for n in problem.objectives]) \
        * jnp.asarray(objective_signs(problem.objectives))
    feasible = (status == 0) & jnp.all(g <= 0) & jnp.all(jnp.isfinite(f))
    return DesignEval(metrics=metrics, margins=g, status=status, objectives=f, feasible=feasible)


def evaluate_values(problem: DesignProblem, pair, values) -> DesignEval:
    """`evaluate_design` with values = (k_s, g1, g2) as one length-3 array."""
    return evaluate_design(problem, pair, values[0], values[1], values[2])


def evaluate_grid_index(problem: DesignProblem, axes: dict[str, Array], index) -> DesignEval:
    """`evaluate_design` of the grid design with flat index `index` (traced int64) on the grid
    (pairs × axes['k_s'] × axes['g1'] × axes['g2'], row-major: sea_opt.space.decode)."""
    shape = (problem.n_pairs, axes["k_s"].shape[0], axes["g1"].shape[0], axes["g2"].shape[0])
    ic, ik, i1, i2 = space.decode(index, shape)
    return evaluate_design(problem, ic, axes["k_s"][ik], axes["g1"][i1], axes["g2"][i2])


@jax.jit
def evaluate_grid_batch(problem: DesignProblem, axes: dict[str, Array],
                        index: Array) -> DesignEval:
    """`evaluate_grid_index` over a batch of flat indices (axis 0)."""
    return jax.vmap(evaluate_grid_index, in_axes=(None, None, 0))(problem, axes, index)


@jax.jit
def evaluate_values_batch(problem: DesignProblem, pair: Array, values: Array) -> DesignEval:
    """`evaluate_values` over a batch of designs: pair (n,), values (n, 3)."""
    return jax.vmap(evaluate_values, in_axes=(None, 0, 0))(problem, pair, values)


def _empty(problem: DesignProblem) -> DesignEval:
    return DesignEval(metrics=np.empty((0, len(METRIC_NAMES))),
                      margins=np.empty((0, len(problem.constraint_names))),
                      status=np.empty(0, dtype=np.int32),
                      objectives=np.empty((0, len(problem.objectives))),
                      feasible=np.empty(0, dtype=bool))


def padded_chunks(n: int, chunk: int):
    """(start, rows, positions) per chunk of `chunk` rows covering 0 … n−1: positions is the
    chunk's row numbers, the tail padded with copies of the chunk's first row (dropped by the
    caller: rows real rows), so every call has the same shape."""
    for start in range(0, n, chunk):
        rows = min(chunk, n - start)
        pos = np.full(chunk, start, dtype=np.int64)
        pos[:rows] = np.arange(start, start + rows)
        yield start, rows, pos


def _gather(outs) -> DesignEval:
    """Fetch every dispatched chunk (after all were dispatched) and drop the padding."""
    got = [(rows, jax.device_get(o)) for rows, o in outs]
    return DesignEval(*(np.concatenate([np.asarray(getattr(o, f))[:rows] for rows, o in got])
                        for f in ("metrics", "margins", "status", "objectives", "feasible")))


def evaluate_indices(problem: DesignProblem, axes: dict[str, Array], index: np.ndarray,
                     chunk: int) -> DesignEval:
    """Host DesignEval of flat grid indices, in padded chunks of `chunk` rows."""
    index = np.asarray(index, dtype=np.int64)
    if index.size == 0:
        return _empty(problem)
    outs = [(rows, evaluate_grid_batch(problem, axes, jnp.asarray(index[pos])))
            for _, rows, pos in padded_chunks(index.size, chunk)]
    return _gather(outs)


DESIGN_BATCHES = (64, 512, 4096)
"""The padded batch sizes `evaluate_designs` picks from when the caller names none: a few
compiled shapes serve any number of designs (the kernel is elementwise along the batch, so
the padding changes no result)."""


def evaluate_designs(problem: DesignProblem, pair: np.ndarray, values: np.ndarray,
                     chunk: int | None = None) -> DesignEval:
    """Host DesignEval of designs (pair (n,), values (n, 3) = k_s, g1, g2; SI), off the grid
    or on it, in padded chunks of `chunk` rows (None: the smallest of DESIGN_BATCHES that holds
    them, chunks of the largest beyond)."""
    pair = np.asarray(pair, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64).reshape(-1, 3)
    n = int(pair.size)
    if n == 0:
        return _empty(problem)
    dtype = problem.pairs["m_m"].dtype
    if chunk is None:
        chunk = next((b for b in DESIGN_BATCHES if b >= n), DESIGN_BATCHES[-1])
    outs = [(rows, evaluate_values_batch(problem, jnp.asarray(pair[pos]),
                                         jnp.asarray(values[pos], dtype=dtype)))
            for _, rows, pos in padded_chunks(n, chunk)]
    return _gather(outs)
