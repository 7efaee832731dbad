"""The time-domain stage of a design study: rollouts of the closed-form-feasible designs.

The closed forms (sea_opt.model, sea_opt.constraints) pick the feasible set and the Pareto
front; this stage asks whether those designs survive what the closed forms leave out: motor
saturation (eq 12), stiction and Coulomb friction, a sampled controller with delay, sensor
noise and quantization, the spring's hard stop. It runs the study's `[verify]` scenarios with
sea_opt.rollout (one candidate per kernel, `jax.vmap` over designs, fixed-size padded
batches; every scenario as a sea_opt.scenarios.Combined in the longest horizon, so one
compiled program per precision serves all of them) and turns the rollout metrics into named
margins g ≤ 0, like the closed-form constraints:

- rollout_sampled_stability: spectral radius of the sampled linear loop − 1 (+inf where a
  rollout diverged);
- rollout_step_overshoot, rollout_step_settling: step overshoot / limit − 1, 2 % settling
  time / limit − 1;
- rollout_sine_amplitude: |A − A_cmd| / A_cmd / limit − 1 for the sine at the operational
  frequency with saturation on (A = F_l's fundamental);
- rollout_static_error: largest |F_d − F_l| on a slow ramp with stiction, friction and the
  sensor, over the stiction-error limit − 1 (the time-domain version of eq 23);
- rollout_impedance: |F_l| / |x_l| of the imposed-motion test over the impedance limit − 1.

Which designs: every closed-form-feasible design when there are at most `max_candidates`;
otherwise the closed-form front and its design-grid neighbourhood (k_s ± `neighbourhood_k_s_steps`
grid steps and the adjacent gain targets, closed-form-feasible ones only), cut to
`max_candidates` nearest the front in k_s steps. The rollouts run in float32 (the fast path of
sea_opt.rollout); the noise of a design is seeded by (seed, flat design index), so it does not
depend on which other designs are verified. Units: SI inside (N, m, s; rotary N m, rad).
"""

from __future__ import annotations

import itertools
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from . import confirm, kernel, model, pareto, space, verify_drivetrain
from ._types import TWO_PI
from .coupled import radius as loop_radius
from .coupled import sampled_passivity_batch, worst_radius
from .hardware import Plant
from .objectives import VERIFY_OBJECTIVES
from .parallel import Background, ordered_map
from .progress import Progress
from .rollout import (
    CPU_COMPILER_OPTIONS,
    STATUS_DIVERGED,
    STATUS_SAMPLED_UNSTABLE,
    Controller,
    Friction,
    Limits,
    RolloutMetrics,
    Sensor,
    rollout_one,
)
from .scenarios import Combined
from .verify_settings import (  # noqa: F401  (re-exported: the stage's settings)
    CONSTRAINTS_BY_SCENARIO,
    METRIC_COLUMNS,
    VerifySettings,
    settings,
)

# ---------------------------------------------------------------------------------------------
# Which designs


def neighbourhood(ds: space.DesignSpace, front_index: np.ndarray, k_steps: int) -> np.ndarray:
    """Flat indices of the front and its grid neighbours: same (motor, transmission), k_s
    within ± k_steps grid steps, each gain target within ± 1 step (sorted, unique)."""
    if front_index.size == 0:
        return front_index.astype(np.int64)
    ic, ik, i1, i2 = ds.unravel(front_index)
    dk = np.arange(-k_steps, k_steps + 1)
    d1 = np.arange(-1, 2)
    ok, o1, o2 = (a.ravel() for a in np.meshgrid(dk, d1, d1, indexing="ij"))
    nk, n1, n2 = ds.shape[1:]
    K = ik[:, None] + ok[None, :]
    G1 = i1[:, None] + o1[None, :]
    G2 = i2[:, None] + o2[None, :]
    C = np.broadcast_to(ic[:, None], K.shape)
    inside = (K >= 0) & (K < nk) & (G1 >= 0) & (G1 < n1) & (G2 >= 0) & (G2 < n2)
    flat = np.ravel_multi_index((C[inside], K[inside], G1[inside], G2[inside]), ds.shape)
    return np.unique(np.concatenate([flat, front_index]).astype(np.int64))


def closed_form(s, index: np.ndarray):
    """(metrics, margins, status, objectives in minimization form, feasible) of flat indices,
    from the study's one-design kernel (sea_opt.kernel; the sweep's chunk shape reused)."""
    chunk = min(s.config["outputs"]["chunk_size"], max(s.space.size, 1))
    e = kernel.evaluate_indices(s.problem, s.axes, index, chunk)
    return e.metrics, e.margins, e.status, e.objectives, e.feasible


def select(s, vs: VerifySettings, feasible_index: np.ndarray | None,
           front_index: np.ndarray) -> tuple[np.ndarray, str]:
    """The designs to verify and the mode: 'all' (every closed-form-feasible design; the sweep
    collected them because there were at most max_candidates) or 'neighbourhood'."""
    if feasible_index is not None:
        return np.sort(feasible_index.astype(np.int64)), "all"
    cand = neighbourhood(s.space, front_index, vs.neighbourhood_k_s_steps)
    _, _, _, _, feas = closed_form(s, cand)
    cand = cand[feas | np.isin(cand, front_index)]
    if cand.size > vs.max_candidates:
        # Keep the front, then the neighbours closest to it in k_s grid steps.
        ic, ik, i1, i2 = s.space.unravel(cand)
        fc, fk, f1, f2 = s.space.unravel(front_index)
        dist = np.full(cand.size, np.inf)
        for j in range(front_index.size):
            same = (ic == fc[j])
            d = np.abs(ik - fk[j]) + np.abs(i1 - f1[j]) + np.abs(i2 - f2[j])
            dist = np.where(same, np.minimum(dist, d), dist)
        order = np.lexsort((cand, dist))[:max(vs.max_candidates, front_index.size)]
        cand = np.sort(cand[order])
    return cand, "neighbourhood"


# ---------------------------------------------------------------------------------------------
# Rollouts


@partial(jax.jit, static_argnames=("controller", "sensor", "keep_trajectory"),
         compiler_options=CPU_COMPILER_OPTIONS)
def _rollouts(plant, gains, index, seed, scenario, controller, friction, sensor, limits,
              keep_trajectory=False, drivetrain=None):
    """Batched rollout_one (batch axis first) with per-design noise keys fold_in(seed, index);
    drivetrain: a batched Drivetrain (sea_opt.verify_drivetrain), or None (linear spring)."""
    base = jax.random.key(seed)

    def one(p, g, i, dt):
        key = jax.random.fold_in(base, i)
        kw = {} if dt is None else {"drivetrain": dt}
        return rollout_one(p, g, scenario, controller, friction, sensor, limits, key,
                           keep_trajectory, check_stability=False, **kw)  # `radius_of` has it

    return jax.vmap(one)(plant, gains, index, drivetrain)


@partial(jax.jit, static_argnames=("targets",))
def _gains_and_groups(plant: Plant, g1, g2, targets: bool):
    """Gains (eqs 19-20 from (ω_c, ζ_c) targets, or the K_p/K_d grid values), ω_n and B_emf
    of a batch of plants (one-candidate model kernels, vmapped)."""
    def one(p, a, b):
        gains = kernel.design_gains(p, "targets" if targets else "grid", a, b)
        gr = model.groups(p, gains)
        return gains, gr.omega_n, gr.B_emf

    return jax.vmap(one)(plant, g1, g2)


def plant_columns(s, combo: np.ndarray, k_s: np.ndarray, g1: np.ndarray,
                  g2: np.ndarray) -> dict[str, np.ndarray]:
    """Float64 columns of designs given as (motor-transmission pair index, k_s [N/m or
    N m/rad], the two gain values of the study's gain mode): the lumped plant, K_p, K_d,
    omega_n [rad/s] and B_emf, for grid and off-grid (refined) designs alike."""
    a = s.space.combo_arrays
    # m_m with the spring-mass model's share; k_s the series stiffness of spring and
    # transmission (sea_opt.space.lumped_at): the plant the closed forms saw.
    m_m, k_series = space.lumped_at(a, np.asarray(combo), k_s)
    cols = {"m_m": m_m, "b_m": a["b_m"][combo], "k_s": k_series,
            "F_sat": a["F_sat"][combo], "V_sat": a["V_sat"][combo]}
    # in padded blocks of GAINS_BATCH: one compiled shape for the stage's designs and the
    # figures' few (a design's numbers do not depend on its block)
    g1, g2 = np.broadcast_to(g1, np.shape(m_m)), np.broadcast_to(g2, np.shape(m_m))
    n = np.size(m_m)
    out = {"K_p": [], "K_d": [], "omega_n": [], "B_emf": []}
    for start in range(0, n, GAINS_BATCH):
        rows = _pad(np.arange(start, min(n, start + GAINS_BATCH)), GAINS_BATCH)
        p64 = Plant(**{k: jnp.asarray(np.asarray(v)[rows], jnp.float64)
                       for k, v in cols.items()})
        gains, w_n, b_emf = jax.device_get(_gains_and_groups(
            p64, jnp.asarray(g1[rows]), jnp.asarray(g2[rows]),
            s.space.gain_mode == "targets"))
        m = min(n, start + GAINS_BATCH) - start
        for k, v in (("K_p", gains.K_p), ("K_d", gains.K_d), ("omega_n", w_n),
                     ("B_emf", b_emf)):
            out[k].append(np.asarray(v)[:m])
    cols.update({k: np.concatenate(v) if v else np.empty(0) for k, v in out.items()})
    vs = s.verify
    if vs is not None and vs.drivetrain is not None:  # backlash, a spring table
        cols.update(verify_drivetrain.columns(vs.drivetrain, a["k_t"], combo))
    return cols


GAINS_BATCH = 1024
"""Designs per call of the gains-and-groups program in `plant_columns` (padded)."""


def _plants(s, index: np.ndarray) -> dict[str, np.ndarray]:
    """`plant_columns` of flat grid indices."""
    ds = s.space
    ic, ik, i1, i2 = ds.unravel(index)
    return plant_columns(s, ic, ds.k_s[ik], ds.g1[i1], ds.g2[i2])


def _own_scenario(vs: VerifySettings, name: str):
    return {"step": vs.step, "sine": vs.sine, "impedance": vs.impedance,
            "stiction": vs.stiction}[name]


def _scenario(vs: VerifySettings, name: str) -> Combined:
    """Scenario `name` as the stage runs it: a Combined scenario in the longest horizon of
    vs.scenarios, so every scenario of a precision shares one compiled program (its numbers
    are the scenario's own; its trajectory is cut to its own length by rollout_columns)."""
    horizon = max(_own_scenario(vs, sc).horizon_s for sc in {*vs.scenarios, name})
    return Combined.of(_own_scenario(vs, name), horizon, vs.controller.sample_rate_hz)


def _friction(vs: VerifySettings, name: str) -> Friction:
    """Dry friction where it is the point (stiction ramp, impedance, step, sine): every
    scenario runs with the study's friction; kept as a function so a scenario can differ."""
    del name
    return vs.friction


@dataclass
class VerifyResult:
    """Per-design rollout metrics and margins of the verified designs (sorted flat indices)."""

    mode: str
    index: np.ndarray
    metrics: dict[str, np.ndarray]
    margins: np.ndarray
    constraint_names: tuple[str, ...]
    passed: np.ndarray
    settings: VerifySettings
    timings: dict[str, float]
    confirmed: np.ndarray | None = None
    """Per row: the metrics and verdict are the float64 confirmation's (sea_opt.confirm);
    False: the screen's (a design it put clearly inside every limit)."""
    marginal: np.ndarray | None = None
    """(rows × margins) True where a confirmed margin lies within two standard errors of 0."""
    screen_error_max: np.ndarray | None = None
    """Per margin: largest |g_screen − g_confirmed| over the confirmed margins the screen put
    inside their limit."""
    noise_keys: np.ndarray | None = None
    """Sensor-noise key of each row (noise seeded by fold_in(seed, key)); None: the flat
    grid indices `index` are the keys (grid designs). Off-grid designs carry theirs here."""
    confirmed_by_scenario: dict | None = None
    """Designs whose float64 confirmation ran, per scenario."""
    screen_band_holds: bool | None = None
    """False where a confirmed margin shows the screen's error reaching verify.screen_band
    (sea_opt.confirm.Confirmation.state)."""
    screened: bool = True
    """False: no float32 screen ran (at most verify.screen_above_designs designs): every
    scenario of every design is confirmed but those the exact spectral radius rejects."""

    def lookup(self, index: np.ndarray) -> np.ndarray:
        """Rows of `index` in this result (−1 where a design was not verified)."""
        pos = np.searchsorted(self.index, index)
        pos = np.clip(pos, 0, max(self.index.size - 1, 0))
        hit = (self.index.size > 0) & (self.index[pos] == index) if self.index.size else \
            np.zeros(index.shape, bool)
        return np.where(hit, pos, -1)

    def rejected_counts(self) -> tuple[dict[str, int], dict[str, int]]:
        """(designs failing each margin, designs whose FIRST failing margin it is): the second
        sums to the number rejected. A NaN margin counts as failing."""
        fail = ~(self.margins <= 0)
        anyc = {n: int(fail[:, j].sum()) for j, n in enumerate(self.constraint_names)}
        first = np.argmax(fail, axis=1)
        rej = fail.any(axis=1)
        prim = {n: int((rej & (first == j)).sum()) for j, n in enumerate(self.constraint_names)}
        return anyc, prim


def run_rollouts(s, vs: VerifySettings, index: np.ndarray, keep_trajectory: bool = False,
                 progress=None):
    """Rollout metrics of flat indices per scenario (dict name → RolloutMetrics as numpy),
    the sampled-loop spectral radius, the designs' float64 columns, and, with keep_trajectory
    (a few designs), trajectories. Noise keys: the flat indices."""
    cols = _plants(s, index)
    keys = np.asarray(index, dtype=np.int64).astype(np.uint32)
    roll, radius, trajs = rollout_columns(vs, cols, keys, keep_trajectory, progress)
    return roll, radius, cols, trajs


SCREEN_BATCH = 1024
"""Designs per rollout batch where the caller names no batch (the screen): at most
verify.chunk_size."""


def rollout_columns(vs: VerifySettings, cols: dict[str, np.ndarray], keys: np.ndarray,
                    keep_trajectory: bool = False, progress=None, *,
                    controller: Controller | None = None, dtype=np.float32,
                    scenarios: tuple[str, ...] | None = None, sensor: Sensor | None = None,
                    batch: int | None = None, with_radius: bool = True,
                    trajectory_program: bool = False, compile_only: bool = False):
    """The [verify] scenarios of designs given as `plant_columns` (rollouts in `dtype`, padded
    batches of SCREEN_BATCH designs (vs.chunk_size if smaller), or of exactly `batch` designs
    each, on every core (sea_opt.parallel); design i's sensor noise seeded by
    fold_in(seed, keys[i])). `controller`, `scenarios` and `sensor` default to the
    settings' own; with_radius=False skips the spectral radius (returned empty).
    trajectory_program: run the program that also records trajectories even when they are
    not kept (the same metrics, bit for bit): the float64 confirmation and
    sea_opt.verify_trajectories then share one compiled program (every scenario's).
    compile_only: compile the first batch's program (every scenario's) and run nothing
    (returns None): a later call of the same shapes then only runs.
    progress: a sea_opt.progress.Progress told of each batch (designs x scenarios), or None.

    Returns (dict scenario → metric name → array, spectral radius, trajectories)."""
    controller = controller or vs.controller
    sensor = sensor or vs.sensor
    plant = Plant(**{k: np.asarray(cols[k], dtype) for k in ("m_m", "b_m", "k_s", "F_sat",
                                                              "V_sat")})
    gains = model.Gains(K_p=np.asarray(cols["K_p"], dtype), K_d=np.asarray(cols["K_d"], dtype))
    n = keys.size
    # Fixed batch shapes (padded), so one compiled program serves any number of
    # designs, in this study and the next (the persistent compilation cache).
    chunk = int(batch) if batch is not None else min(vs.chunk_size, SCREEN_BATCH)
    limits = Limits(saturation=True, spring_travel_m=jnp.asarray(dtype(vs.spring_travel)),
                    motor_envelope=vs.motor_envelope)
    backlash = verify_drivetrain.has_backlash(vs, cols)
    train = {k: cols[k] for k in (verify_drivetrain.BACKLASH_COLUMN,
                                  *verify_drivetrain.TABLE_COLUMNS) if k in cols}
    out: dict[str, dict] = {}
    trajs: dict[str, list] = {}
    batches = []
    for start in range(0, n, chunk):
        m = min(chunk, n - start)
        sl = _pad(np.arange(start, start + m), chunk)
        p = jax.tree_util.tree_map(lambda x, sl=sl: x[sl], plant)  # numpy: no device ops
        g = jax.tree_util.tree_map(lambda x, sl=sl: x[sl], gains)
        dt = verify_drivetrain.drivetrain_of({k: np.asarray(v)[sl] for k, v in train.items()},
                                             backlash, dtype)
        batches.append((m, p, g, keys[sl], dt))
    names = tuple(vs.scenarios if scenarios is None else scenarios)
    if compile_only:
        if batches and names:  # one program serves every scenario (Combined)
            _m, p, g, k, dt = batches[0]
            _rollouts.lower(p, g, k, vs.seed, _scenario(vs, names[0]), controller,
                            _friction(vs, names[0]), sensor, limits,
                            keep_trajectory=keep_trajectory or trajectory_program,
                            drivetrain=dt).compile()
        return None

    def job(item):  # one (scenario, batch): independent of every other, run on any thread
        name, (m, p, g, k, dt) = item
        met, traj = _rollouts(p, g, k, vs.seed, _scenario(vs, name), controller,
                              _friction(vs, name), sensor, limits,
                              keep_trajectory=keep_trajectory or trajectory_program,
                              drivetrain=dt)
        met = jax.device_get(met)
        part = {f: np.asarray(getattr(met, f))[:m] for f in met.__dataclass_fields__}
        if keep_trajectory:  # the scenario's own length
            own = _scenario(vs, name).steps
            traj = jax.tree_util.tree_map(lambda x: np.asarray(x)[:m, :own],
                                          jax.device_get(traj))
        return name, m, part, traj if keep_trajectory else None

    done: dict[str, list] = {name: [] for name in names}
    items = [(nm, b) for b in batches for nm in names]
    # The first job alone: it compiles (or loads) the one program every job runs, once
    # (threads starting together would each compile it); the rest on every core.
    head = [job(items[0])] if items else []
    for name, m, part, traj in itertools.chain(head, ordered_map(job, items[1:])):
        done[name].append(part)
        if progress is not None:
            progress.update(m)
        if keep_trajectory:
            trajs.setdefault(name, []).append(traj)
    for name in names:
        parts = done[name]
        if parts:
            out[name] = {f: np.concatenate([q[f] for q in parts]) for f in parts[0]}
        else:  # no design to roll out (nothing feasible): empty columns, same names
            out[name] = {f: np.empty(0, dtype=dtype) for f in _ROLLOUT_FIELDS}
            out[name]["status"] = np.empty(0, dtype=np.int32)
            out[name]["spring_limit_hit"] = np.empty(0, dtype=bool)
    trajs = {name: jax.tree_util.tree_map(lambda *x: np.concatenate(x), *parts)
             for name, parts in trajs.items()}
    return out, radius_of(cols, controller) if with_radius else np.empty(0), trajs


_ROLLOUT_FIELDS = tuple(RolloutMetrics.__dataclass_fields__)


def _unscreened(n: int) -> dict[str, np.ndarray]:
    """Rollout columns of n designs not screened: NaN metrics (they need confirmation), no
    status bit, no spring-limit hit."""
    out = {f: np.full(n, np.nan) for f in _ROLLOUT_FIELDS}
    out["status"] = np.zeros(n, dtype=np.int32)
    out["spring_limit_hit"] = np.zeros(n, dtype=bool)
    return out


def _pad(sl: np.ndarray, size: int) -> np.ndarray:
    if sl.size == size:
        return sl
    return np.concatenate([sl, np.full(size - sl.size, sl[0] if sl.size else 0)])


def _over(value: np.ndarray, limit: float) -> np.ndarray:
    """value/limit − 1; −inf for an unset (infinite) limit; NaN values stay NaN (failing)."""
    if math.isinf(limit):
        return np.where(np.isnan(value), np.nan, -np.inf)
    return value / limit - 1.0


def margins_and_metrics(vs: VerifySettings, roll: dict, radius: np.ndarray, cols: dict
                        ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Rollout margins (columns in vs.constraint_names order) and the per-design metrics."""
    n = radius.size
    nan = np.full(n, np.nan)
    status = np.zeros(n, dtype=np.int64)
    for r in roll.values():
        status |= r["status"].astype(np.int64)
    # The rollouts skip the spectral radius (computed once above for every scenario); its
    # status bit is set here, as rollout_one would set it.
    status |= np.where(((status & ~STATUS_DIVERGED) == 0) & ~(radius < 1.0),
                       STATUS_SAMPLED_UNSTABLE, 0)
    diverged = (status & STATUS_DIVERGED) != 0
    g = {"rollout_sampled_stability": np.where(diverged, np.inf, radius - 1.0)}
    met = {"sampled_radius": radius, "status": status}
    for k in METRIC_COLUMNS:
        met.setdefault(k, nan)
    # Continuous-time passivity of Z (eq 6): Re Z(jω) ≥ 0 for all ω iff b_m ≥ 0, K_d ≥ 0.
    met["impedance_passive"] = ((cols["K_d"] >= 0) & (cols["b_m"] >= 0)).astype(float)
    if vs.load is not None:
        met["coupled_radius"] = cols["coupled_radius"]
        met["coupled_worst_load_mass"] = cols["coupled_worst_load_mass"]
        met["coupled_worst_stiffness"] = cols["coupled_worst_stiffness"]
        g["coupled_stability"] = cols["coupled_radius"] - 1.0
    # Closed-form predictions of the same quantities (float64 from the closed-form kernel).
    w_sine = TWO_PI * vs.sine.frequency_hz
    met["sine_lfb_closed_form"] = cols["F_sat"] * np.asarray(
        model.lfb_ratio(w_sine / cols["omega_n"], cols["B_emf"]))
    met["static_error_closed_form"] = float(vs.friction.stiction_N) / (cols["K_p"] + 1.0)
    if "step" in roll:
        r = roll["step"]
        met["step_overshoot"] = r["overshoot"].astype(float)
        met["step_rise_time_s"] = r["rise_time_s"].astype(float)
        met["step_settling_time_s"] = r["settling_time_s"].astype(float)
        g["rollout_step_overshoot"] = _over(met["step_overshoot"], vs.step_overshoot_max)
        g["rollout_step_settling"] = _over(met["step_settling_time_s"],
                                           vs.step_settling_time_max_s)
    if "sine" in roll:
        r = roll["sine"]
        a = r["amplitude_N"].astype(float)
        ratio = r["saturation_ratio_max"].astype(float)
        met["sine_amplitude"] = a
        met["sine_saturation_ratio"] = ratio
        # Largest amplitude held without saturating: exact for a linear run (ratio <= 1).
        met["sine_held_amplitude"] = np.where(ratio > 0, a / np.maximum(ratio, 1e-300), np.inf)
        err = np.abs(a - vs.sine.amplitude_N) / vs.sine.amplitude_N
        g["rollout_sine_amplitude"] = _over(err, vs.sine_amplitude_error_max)
    if "stiction" in roll:
        met["static_error"] = roll["stiction"]["max_error_N"].astype(float)
        g["rollout_static_error"] = _over(met["static_error"], vs.static_error_max)
    if "impedance" in roll:
        met["impedance"] = roll["impedance"]["amplitude_N"].astype(float) / vs.impedance.amplitude_m
        g["rollout_impedance"] = _over(met["impedance"], vs.impedance_max)
    G = np.stack([g[nm] for nm in vs.constraint_names], axis=1) if n else \
        np.empty((0, len(vs.constraint_names)))
    return G, met


def with_coupled_radius(vs: VerifySettings, cols: dict[str, np.ndarray]) -> dict:
    """`cols` plus the worst spectral radius over [load] and where it is (sea_opt.coupled)."""
    if vs.load is None or "coupled_radius" in cols:
        return cols

    c = vs.controller
    r, m_l, k_e = worst_radius(cols, vs.load, c.period_s, c.filter_time_constant_s,
                               c.delay_samples)
    return dict(cols, coupled_radius=r, coupled_worst_load_mass=m_l,
                coupled_worst_stiffness=k_e)


def _linear_loop(cols: dict[str, np.ndarray], rows: np.ndarray | None = None
                 ) -> tuple[Plant, model.Gains]:
    """(Plant, Gains) of float64 numpy arrays, the designs `rows` of `cols` (all: None); the
    linear loop has no force limit, so F_sat and V_sat are placeholders (a limit may be
    infinite)."""
    def col(k):
        a = np.asarray(cols[k], float)
        return a if rows is None else a[rows]
    m_m = col("m_m")
    plant = Plant(m_m=m_m, b_m=col("b_m"), k_s=col("k_s"), F_sat=np.ones_like(m_m),
                  V_sat=np.ones_like(m_m))
    return plant, model.Gains(K_p=col("K_p"), K_d=col("K_d"))


def sampled_passivity_rows(vs: VerifySettings, cols: dict[str, np.ndarray],
                           rows: np.ndarray) -> dict[str, np.ndarray]:
    """The sampled loop's passivity of designs `rows` (NaN elsewhere: rows no output writes):
    min over frequency of Re Z_s(jω) [N s/m] with the hold, derivative filter and delay, and
    where it is [Hz] (sea_opt.coupled.sampled_passivity, float64; negative: the loop feeds
    energy to the load). About 1.6 ms per design on one CPU core, hence only the written
    rows."""
    n = np.asarray(cols["K_p"]).size
    low, where_hz = np.full(n, np.nan), np.full(n, np.nan)
    rows = np.unique(np.asarray(rows, dtype=np.int64))
    if rows.size:
        low[rows], where_hz[rows] = sampled_passivity_batch(*_linear_loop(cols, rows),
                                                            vs.controller)
    return {"sampled_passivity_min": low, "sampled_passivity_frequency_hz": where_hz}


_COMPILED_AHEAD: set[int] = set()
_AHEAD_LOCK = threading.Lock()


def compile_ahead(vs: VerifySettings) -> None:
    """Compile the program of the confirmation (every scenario, float64, its batch shape;
    sea_opt.verify_trajectories runs the same one) on placeholder designs: the calls on the
    real designs then only run. Meant for a background thread (sea_opt.parallel.Background)
    while the screen runs. Once per settings in a process (a later call returns at once)."""
    try:
        key = hash(vs)
    except TypeError:  # settings holding arrays (a drive train): this object
        key = id(vs)  # (a reused id only skips compiling ahead; the call compiles)
    with _AHEAD_LOCK:
        if key in _COMPILED_AHEAD:
            return
        _COMPILED_AHEAD.add(key)
    ctl, sensor = confirm.reference_settings(vs)
    n = confirm.confirmation_batch(vs)
    one = np.ones(n)
    cols = {"m_m": one, "b_m": one, "k_s": 1e3 * one, "F_sat": 1e3 * one, "V_sat": one,
            "K_p": one, "K_d": 0.01 * one}
    if vs.drivetrain is not None:  # the same program as the designs': their drive train
        pairs = np.asarray(vs.drivetrain.backlash_by_combo).size
        cols.update(verify_drivetrain.columns(vs.drivetrain, np.full(pairs, np.inf),
                                              np.zeros(n, np.int64)))
    rollout_columns(vs, cols, np.zeros(n, np.uint32), controller=ctl, dtype=np.float64,
                    sensor=sensor, batch=confirm.confirmation_batch(vs), with_radius=False,
                    trajectory_program=True, compile_only=True)


def radius_of(cols: dict[str, np.ndarray], controller: Controller) -> np.ndarray:
    """Float64 spectral radius of the sampled linear loop (fixed load) of every design under
    `controller`: numpy's eigenvalues of sea_opt.coupled's loop matrix (host code, no
    compiled program; the same to ~1e-12 as sea_opt.sampled's Gelfand-formula radius)."""
    c = {k: np.asarray(cols[k], float) for k in ("m_m", "b_m", "k_s", "K_p", "K_d")}
    if c["m_m"].size == 0:
        return np.empty(0)
    return loop_radius(c["m_m"], c["b_m"], c["k_s"], c["K_p"], c["K_d"], 1.0, np.inf, 0.0,
                       controller.period_s, controller.filter_time_constant_s,
                       controller.delay_samples)


def sampled_radius(vs: VerifySettings, cols: dict[str, np.ndarray]) -> np.ndarray:
    """`radius_of` under the study's controller."""
    return radius_of(cols, vs.controller)


def screen_and_confirm(vs: VerifySettings, cols: dict[str, np.ndarray], keys: np.ndarray,
                       front_rows=None, progress=None, after_screen=None,
                       screen: bool | None = None) -> dict:
    """Screen designs (float32, vs.controller.substeps), confirm the scenarios near or past a
    limit or ordering the front (sea_opt.confirm), then every scenario of
    `front_rows(G, metrics, passed)` (rows the merged result gives) until those hold
    confirmed scenarios only. after_screen: called once the screen is done (or None).
    screen=False: no screen (every value NaN, so every scenario of every design is
    confirmed), for designs that are all confirmed anyway; None (default): a screen only
    when there are more than vs.screen_above_designs designs (fewer take at most one
    confirmation batch per scenario, cheaper than compiling the screen's programs).

    Returns sea_opt.confirm.Confirmation.state() plus "radius", "screened" and "timings"."""
    import time

    t0 = time.perf_counter()
    if screen is None:
        screen = keys.size > vs.screen_above_designs
    # The confirmation's programs compile on another core while the screen runs.
    ahead = Background(lambda: compile_ahead(vs) if keys.size else None,
                       "sea-opt-compile-ahead")
    cols = with_coupled_radius(vs, cols)
    if screen:
        roll, _, _ = rollout_columns(vs, cols, keys, progress=progress, with_radius=False)
    else:  # nothing to overlap the compilation with: wait for it (not compile twice)
        ahead.join()
        roll = {name: _unscreened(keys.size) for name in vs.scenarios}
    radius = sampled_radius(vs, cols)
    t1 = time.perf_counter()
    if after_screen is not None:
        after_screen()
    c = confirm.Confirmation(vs, cols, keys, roll, radius, rollout_columns,
                             margins_and_metrics)
    diverged = {sc: (np.asarray(r["status"]).astype(np.int64) & STATUS_DIVERGED) != 0
                for sc, r in roll.items()}
    for sc, need in confirm.scenario_needs(vs, c.G_screen, radius, diverged).items():
        c.confirm(sc, np.flatnonzero(need))
    state = c.state()
    # A scenario whose screen the confirmations contradicted is confirmed for every design
    # (but those an exact radius rejects): its verdicts then rest on no screened value.
    untrusted = confirm.untrusted_screens(vs, state, radius)
    if any(rows.size for rows in untrusted.values()):
        for sc, rows in untrusted.items():
            if rows.size:
                c.confirm(sc, rows)
        state = c.state()
    for _ in range(c.keys.size + 1):
        if front_rows is None:
            break
        passed = np.all(state["G"] <= 0, axis=1)
        rows = np.asarray(front_rows(state["G"], state["met"], passed), dtype=np.int64)
        rows = rows[~state["confirmed"][rows]]
        if rows.size == 0:
            break
        for sc in vs.scenarios:
            c.confirm(sc, rows)
        state = c.state()
    t2 = time.perf_counter()
    if front_rows is not None:  # the rows written: their sampled-loop passivity
        passed = np.all(state["G"] <= 0, axis=1)
        rows = np.asarray(front_rows(state["G"], state["met"], passed), dtype=np.int64)
        state["met"].update(sampled_passivity_rows(vs, cols, rows))
    ahead.join()
    state["timings"] = {"verify_screen_s": t1 - t0, "verify_confirm_s": t2 - t1,
                        "verify_passivity_s": time.perf_counter() - t2}
    state["radius"] = radius
    state["screened"] = bool(screen)
    return state


def verify(s, vs: VerifySettings, feasible_index: np.ndarray | None,
           front_index: np.ndarray, quiet: bool = True,
           after_screen: Callable[[], None] | None = None) -> VerifyResult:
    """Select the designs, screen and confirm their rollouts (sea_opt.confirm), and return
    their metrics, margins and verdicts (quiet=False: a progress line on stderr for the
    screen, sea_opt.progress; after_screen: called once the screen is done, when there are
    designs)."""
    import time

    t0 = time.perf_counter()
    index, mode = select(s, vs, feasible_index, front_index)
    t1 = time.perf_counter()
    cols = _plants(s, index)
    keys = np.asarray(index, dtype=np.int64).astype(np.uint32)
    after_screen = after_screen if index.size else None

    cf_rows = np.flatnonzero(np.isin(index, front_index))

    def front_rows(G, met, passed):
        # The verified front (pareto.csv) and the closed-form front (its rejected designs
        # are time_domain_rejected.csv; verify_vs_closed_form.png draws all of it): every
        # number written or drawn is confirmed.
        vr = VerifyResult(mode=mode, index=index, metrics=met, margins=G,
                          constraint_names=vs.constraint_names, passed=passed, settings=vs,
                          timings={})
        front, _ = verified_front(s, vr)
        return np.union1d(vr.lookup(front), cf_rows)

    with Progress(f"{s.config['study']['name']}: time domain", total=index.size *
                  len(vs.scenarios), unit="rollouts", quiet=quiet) as bar:
        st = screen_and_confirm(vs, cols, keys, front_rows, progress=bar,
                                after_screen=after_screen)
    G = st["G"]
    t2 = time.perf_counter()
    return VerifyResult(mode=mode, index=index, metrics=st["met"], margins=G,
                        constraint_names=vs.constraint_names, passed=np.all(G <= 0, axis=1),
                        settings=vs, confirmed=st["confirmed"], marginal=st["marginal"],
                        screen_error_max=st["screen_error_max"],
                        confirmed_by_scenario=st["confirmed_by_scenario"],
                        screen_band_holds=st["screen_band_holds"],
                        screened=st["screened"],
                        timings={"verify_select_s": t1 - t0, "verify_rollouts_s": t2 - t1,
                                 **st["timings"]})


def objective_values(vr: VerifyResult, rows: np.ndarray) -> np.ndarray:
    """The rollout objectives of verified rows (columns in vr.settings.objectives order),
    in minimization form (maximized ones negated); NaN where a metric is undefined."""
    vs = vr.settings
    m = vr.metrics
    cols = []
    for name in vs.objectives:
        if name == "rollout_sine_error":
            a = m["sine_amplitude"][rows]
            value = np.abs(a - vs.sine.amplitude_N) / vs.sine.amplitude_N
        else:
            key = {"rollout_static_error": "static_error",
                   "rollout_sine_held_amplitude": "sine_held_amplitude",
                   "rollout_step_overshoot": "step_overshoot",
                   "rollout_step_settling_time": "step_settling_time_s",
                   "rollout_impedance": "impedance"}[name]
            value = m[key][rows]
        sign = 1.0 if VERIFY_OBJECTIVES[name][0] == "min" else -1.0
        cols.append(sign * np.asarray(value, dtype=float))
    return np.stack(cols, axis=1) if cols else np.empty((rows.size, 0))


def verified_front(s, vr: VerifyResult) -> tuple[np.ndarray, np.ndarray]:
    """The Pareto front of the designs that pass both the closed-form and rollout constraints
    (flat indices sorted, closed-form objectives in minimization form).

    With rollout objectives (`verify.objectives`) the front is non-dominated over the
    closed-form objectives and those together; a design whose rollout objective is undefined
    (NaN) is left out, an infinite one kept as the largest finite value of its sign. The
    returned objective columns are the closed-form ones."""
    rows = np.flatnonzero(vr.passed)
    keep = vr.index[rows]
    if keep.size == 0:
        return keep, np.empty((0, len(s.objectives)))
    _, _, _, f, feas = closed_form(s, keep)
    extra = objective_values(vr, rows)
    ok = feas & ~np.isnan(extra).any(axis=1)
    # An infinite rollout objective (a step that never settles: +inf; a sine that never
    # saturates: held amplitude inf, -inf in minimization form) is the worst or best there
    # is: kept, at the largest finite magnitude, which orders it the same way.
    big = np.finfo(float).max
    keep, f, extra = keep[ok], f[ok], np.clip(extra[ok], -big, big)
    mask = pareto.non_dominated(np.concatenate([f, extra], axis=1))
    return keep[mask], f[mask]
