"""Time-domain rollouts of the SEA under sampled PD force control, with its nonlinearities.

One candidate per kernel (`rollout_one`), a `lax.scan` over the control samples of a fixed
horizon, vmapped over candidates once at the public entry point (`rollout`), jit there.

Plant (Fig. 2): mass m_m [kg] at x_m [m], viscous friction b_m [N s/m], spring k_s [N/m] to the
load at x_l [m]; spring force F_l = k_s (x_m − x_l) [N]:

    m_m ẍ_m = F_m − b_m ẋ_m − F_f − k_s (x_m − x_l)

Controller (eq 2) at f_s = sample_rate_hz with zero-order hold: at t_k = k/f_s it reads the
sensor, e_k = F_d − F_meas, and commands F_m,cmd = F_d + K_p e_k + D_k with the derivative

    D_k = (τ D_{k−1} + K_d (e_k − e_{k−1})) / (τ + T),    τ = 1/(2π derivative_cutoff_hz)

(backward-Euler discretization of K_d s/(τ s + 1); τ = 0, no filter, is the backward
difference). The command reaches the motor `delay_samples` periods later and is held.

Between samples the plant is advanced in `substeps` fixed steps of h = T/substeps by the exact
exponential (ZOH) map of the linear mass-spring-damper, with the motor force, dry friction and
saturation limit held over each sub-step and the imposed load position first-order held. The
linear regime is therefore exact at any sub-step count; the nonlinear terms are first order in
h (tests check both). Nonlinearities:

- motor saturation, eq 12: |F_m| ≤ F_sat (1 − |v_m|/V_sat), zero past V_sat, evaluated at each
  sub-step from the motor speed. Below the limit the motor delivers the command exactly (a
  current-controlled motor: back-EMF does NOT damp the loop, it only shrinks the limit);
- dry friction: Coulomb F_c when moving, stiction F_s at rest, solved implicitly each sub-step
  (the friction impulse is whatever stops the mass, up to the limit): the mass really sticks,
  with v = 0 and x frozen exactly, until |F_m − F_l| exceeds F_s (Karnopp's condition);
- spring travel limit: an inelastic hard stop at |x_m − x_l| = spring_travel_m;
- force sensor: additive Gaussian noise (seeded `jax.random` key, one draw per sample) and a
  quantization step; an optional encoder quantizes x_m for the logs.

Beyond the linear spring (sea_opt.rollout_records.Drivetrain): transmission backlash, a
deadband between motor and spring, and a nonlinear spring given as a force-deflection table
(sea_opt.spring_table). Both make the spring piecewise linear; each sub-step advances the
plant by the exact map of the piece holding the deflection at its start, so a piece change is
located at the sub-step boundary (first order in h, like stick-slip). The load-coupled
scenarios (LoadRelease, WallImpact) add a load mass m_l on the spring's output with an
environment stiffness and damping (`Load`): the plant is then (x_m, v_m, x_l, v_l), advanced
by the exact 4-state map of the piece and of the environment mode (off or against the wall).

Metrics are accumulated in the scan carry, so memory is flat in the horizon when no trajectory
is kept. Units: SI, rad/s inside; record fields carry their units in their names.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from . import model
from ._types import Array
from .hardware import Plant
from .model import Gains
from .rollout_load import UNROLL_MAX, LoadCouplingSteps, coupled_maps
from .rollout_noise import gaussian_pair, mix32, noise_seed, pack_state, unpack_state
from .rollout_records import (  # noqa: F401  (the records, re-exported for callers)
    ARCMIN_RAD,
    MOTOR_ENVELOPES,
    Drivetrain,
    Friction,
    Limits,
    Load,
    RolloutMetrics,
    Sensor,
    Trajectory,
    backlash_at_output,
)
from .sampled import (  # noqa: F401  (the sampled-loop names, re-exported for callers)
    Controller,
    expm_small,
    loop_matrix,
    matmul_small,
    plant_maps,
    sampled_loop_matrix,
    sampled_loop_stable,
    sampled_spectral_radius,
    sampled_spectral_radius_one,
    spectral_radius,
)
from .scenarios import Scenario
from .spring_table import SpringTable, segments_of
from .status import (  # noqa: F401  (re-exported: the status bits live in sea_opt.status)
    STATUS_DIVERGED,
    STATUS_SAMPLED_UNSTABLE,
    describe_status,
)

CPU_COMPILER_OPTIONS = {"xla_cpu_prefer_vector_width": 512}
"""XLA options for the rollout programs. The sub-step chain is a long serial dependency per
candidate, so on CPU it is bound by latency, not arithmetic: 16-wide (AVX-512) vectors carry
twice the candidates through each chain of 8-wide ones, about 1.5-2x the throughput where the
processor has them (without AVX-512 the code generator falls back to what it has). Other
backends ignore the option."""

NO_FRICTION = Friction()
IDEAL_SENSOR = Sensor()
DEFAULT_LIMITS = Limits()
LINEAR_SPRING = Drivetrain()
"""The defaults: no dry friction, an exact sensor, eq 12 on (symmetric), a linear spring."""



# ---------------------------------------------------------------------------------------------
# The kernel: one candidate


def _window(scenario: Scenario, controller: Controller, dtype) -> tuple[int, Array]:
    """(n_steps, first window step): for a periodic scenario the window holds whole periods.

    The first window step may depend on the scenario's data (its frequency), so it is traced.
    """
    n = controller.steps(scenario.horizon_s)
    f_s = controller.sample_rate_hz
    if scenario.combined:  # the window of the scenario it stands for, from its data
        own = jnp.asarray(scenario.steps, jnp.int32)
        f = jnp.asarray(scenario.frequency_hz, dtype)
        periods = jnp.maximum(jnp.floor(scenario.window_s * f + 1e-9), 1.0)
        length = jnp.clip(jnp.round(periods / f * f_s), 1, own).astype(jnp.int32)
        return n, jnp.where(scenario.periodic_row, own - length,
                            jnp.asarray(scenario.first_window_step, jnp.int32))
    if scenario.periodic:
        f = jnp.asarray(scenario.frequency_hz, dtype)
        periods = jnp.maximum(jnp.floor((scenario.horizon_s - scenario.settle_s) * f + 1e-9), 1.0)
        length = jnp.clip(jnp.round(periods / f * f_s), 1, n).astype(jnp.int32)
        return n, n - length
    start = int(math.ceil(scenario.settle_s * f_s - 1e-9))
    return n, jnp.asarray(min(start, n - 1), jnp.int32)


class _Kernel(LoadCouplingSteps):
    """The constants and per-step functions of one candidate's rollout (traced once)."""

    def __init__(self, plant: Plant, gains: Gains, scenario: Scenario, controller: Controller,
                 friction: Friction, sensor: Sensor, limits: Limits, key: Array | None,
                 drivetrain: Drivetrain, load: Load | None, dtype) -> None:
        c = self.c = lambda x: jnp.asarray(x, dtype)  # noqa: E731
        self.dtype, self.scenario, self.controller = dtype, scenario, controller
        self.friction, self.sensor, self.limits = friction, sensor, limits
        self.k_s = c(plant.k_s)
        self.F_sat, self.V_sat = c(plant.F_sat), c(plant.V_sat)
        self.K_p, self.K_d = c(gains.K_p), c(gains.K_d)
        self.F_c, self.F_s = c(friction.coulomb_N), c(friction.stiction_N)
        self.travel = c(limits.spring_travel_m)
        self.v_win = c(friction.velocity_window_m_per_s)
        T = self.T = controller.period_s
        self.n_sub = controller.substeps
        h = self.h = T / self.n_sub
        tau = controller.filter_time_constant_s
        self.d = controller.delay_samples
        self.n_steps, self.k_win = _window(scenario, controller, dtype)
        # A Combined scenario runs its own `steps` periods, then stands still to n_steps.
        self.n_own = jnp.asarray(scenario.steps, jnp.int32) if scenario.combined else None
        self.n_win = ((self.n_steps if self.n_own is None else self.n_own)
                      - self.k_win).astype(dtype)
        self.moves_load = scenario.moves_load
        self.coupled = scenario.couples_load
        self.omega_ref = scenario.reference_frequency if scenario.periodic else None
        self.level = scenario.step_level if scenario.has_step else None
        self.step_start = scenario.start_s if scenario.has_step else 0.0

        phi, g0, g1 = plant_maps(plant, h, dtype)
        self.p00, self.p01, self.p10, self.p11 = phi[0, 0], phi[0, 1], phi[1, 0], phi[1, 1]
        self.g0x, self.g0v, self.g1x, self.g1v = g0[0], g0[1], g1[0], g1[1]
        self.hold_s = self.g0v * self.F_s  # |v_free| a stiction force F_s can cancel in h
        self.hold_c = self.g0v * self.F_c  # ... and a kinetic force F_c
        self.x_per_v = self.g0x / self.g0v  # position per velocity change of a force impulse
        self.inv_v_sat = 1.0 / self.V_sat
        self.f_alpha = c(tau / (tau + T))
        self.f_beta = self.K_d / c(tau + T)
        # Force noise and quantum: a load cell's own, or k_s times a deflection sensor's.
        self.noisy = sensor.noise_std_N > 0 or sensor.deflection_noise_std_m > 0
        self.quantized = sensor.quantization_N > 0 or sensor.deflection_resolution_m > 0
        self.noise_std = (c(sensor.noise_std_N) if sensor.noise_std_N > 0
                          else self.k_s * c(sensor.deflection_noise_std_m))
        self.quantum = (c(sensor.quantization_N) if sensor.quantization_N > 0
                        else self.k_s * c(sensor.deflection_resolution_m))
        self.seed = noise_seed(key) if self.noisy else None
        self.q_offset = c(0.0)
        if self.quantized and sensor.random_quantizer_phase:
            phase_bits = mix32(noise_seed(jax.random.fold_in(key, 0x51A5E))[0])
            self.q_offset = self.quantum * (phase_bits.astype(dtype) / 4294967296.0 - 0.5)
        self.four_quadrant = limits.motor_envelope == "four_quadrant"
        self.pieces = drivetrain.active or self.coupled
        if self.pieces:
            self._piece_maps(plant, drivetrain, load)

    def _piece_maps(self, plant: Plant, drivetrain: Drivetrain, load: Load | None) -> None:
        """The spring's pieces (sea_opt.spring_table) and each piece's exact maps: the fixed
        or moving-end plant's (2 states), and with a load mass the coupled plant's per piece
        and environment mode (free of the wall, against it)."""
        c, dtype, h = self.c, self.dtype, self.h
        backlash = drivetrain.backlash_m if drivetrain.has_backlash else 0.0
        self.seg = segments_of(plant.k_s, backlash, drivetrain.spring, dtype)
        self.travel_eff = self.travel + 0.5 * c(backlash)
        m_m, b_m = c(plant.m_m), c(plant.b_m)
        self.m_m = m_m
        self.pmaps = jax.vmap(lambda k: plant_maps(
            Plant(m_m, b_m, k, self.F_sat, self.V_sat), h, dtype))(self.seg.k)
        if not self.coupled:
            return
        if load is None:
            raise ValueError(f"{type(self.scenario).__name__} couples a load mass: pass "
                             "load=Load(mass_kg=...)")
        m_l, k_e, b_e = c(load.mass_kg), c(load.stiffness_N_per_m), c(load.damping_N_s_per_m)
        self.m_l = m_l
        wall = c(self.scenario.gap_m) if self.scenario.wall else c(0.0)
        zero = c(0.0)
        modes = (jnp.stack([zero, k_e]), jnp.stack([zero, b_e]))
        per_piece = lambda k, c0: jax.vmap(  # noqa: E731
            lambda ke, be: coupled_maps(m_m, b_m, k, c0, m_l, ke, be, wall, h, dtype))(*modes)
        self.cmaps = jax.vmap(per_piece)(self.seg.k, self.seg.c)
        self.wall = wall

    # -- the motor ------------------------------------------------------------------------

    def limit(self, v, cmd):
        """The force the motor can give at speed v [N] in the direction of cmd: eq 12's
        line (symmetric, or driving only in four quadrants; braking: the current limit)."""
        line = self.F_sat * jnp.maximum(1.0 - jnp.abs(v) * self.inv_v_sat, 0.0)
        return jnp.where(cmd * v > 0, line, self.F_sat) if self.four_quadrant else line

    def speed_share(self, v, cmd):
        """|v|/V_sat where eq 12's line applies (the saturation ratio's speed part)."""
        r = jnp.abs(v) * self.inv_v_sat
        return jnp.where(cmd * v > 0, r, 0.0) if self.four_quadrant else r

    def motor_force(self, v, cmd):
        if self.limits.saturation:
            f_lim = self.limit(v, cmd)
            return jnp.clip(cmd, -f_lim, f_lim)
        return cmd

    def at_rest(self, v):
        return (v == 0.0) if self.friction.velocity_window_m_per_s == 0 \
            else jnp.abs(v) <= self.v_win

    def spring_force(self, deflection):
        """F_l [N] at δ = x_m − x_l: k_s δ, or the drive train's pieces."""
        return self.seg.force(deflection) if self.pieces else self.k_s * deflection

    # -- one sub-step h -------------------------------------------------------------------

    def _stop(self, x_new, v_new, x_l1, v_l1, travel, moves_load):
        """The inelastic hard stop on the deflection x_m − x_l at ±travel."""
        if moves_load:
            defl = x_new - x_l1
            over = jnp.abs(defl) > travel
            x_new = jnp.where(over, x_l1 + jnp.clip(defl, -travel, travel), x_new)
            v_new = jnp.where(over & ((v_new - v_l1) * defl > 0), v_l1, v_new)
        else:  # the same with x_l = v_l = 0, fewer operations
            x_stop = jnp.clip(x_new, -travel, travel)
            over = x_stop != x_new
            v_new = jnp.where(over & (v_new * x_new > 0), 0.0, v_new)
            x_new = x_stop
        return x_new, v_new, over

    def substep(self, x, v, cmd, x_l0, x_l1, v_l1, moves_load=None):
        """One sub-step h, linear spring: exact linear map, saturation, implicit dry friction,
        hard stop. moves_load: the load end moves (default the scenario's)."""
        moves_load = self.moves_load if moves_load is None else moves_load
        at_rest = self.at_rest(v)
        f_m = self.motor_force(v, cmd)
        u0 = f_m + self.k_s * x_l0 if moves_load else f_m
        x_free = self.p00 * x + self.p01 * v + self.g0x * u0
        v_free = self.p10 * x + self.p11 * v + self.g0v * u0
        if moves_load:
            du = self.k_s * (x_l1 - x_l0)
            x_free = x_free + self.g1x * du
            v_free = v_free + self.g1v * du
        # Implicit dry friction: the impulse that stops the mass, capped at F_s at rest, F_c
        # moving. Friction force f over the sub-step changes v by −g0v f and x by −g0x f, so
        # v_new = v_free − clip(v_free, ±g0v f_max) and x moves with it by g0x/g0v. At rest
        # and held (v_new = 0 exactly) the position is frozen exactly.
        hold = jnp.where(at_rest, self.hold_s, self.hold_c)
        v_new = v_free - jnp.clip(v_free, -hold, hold)
        stuck = at_rest & (v_new == 0.0)
        x_new = jnp.where(stuck, x, x_free - self.x_per_v * (v_free - v_new))
        return self._stop(x_new, v_new, x_l1, v_l1, self.travel, moves_load)

    def substep_pieces(self, x, v, cmd, x_l0, x_l1, v_l1, moves_load=None):
        """`substep` with the spring piece that holds the deflection at the sub-step's start
        (its own exact map; a piece change is located at the sub-step boundary, first order
        in h like the friction and saturation switching)."""
        moves_load = self.moves_load if moves_load is None else moves_load
        at_rest = self.at_rest(v)
        f_m = self.motor_force(v, cmd)
        i = self.seg.index(x - x_l0)
        phi, g0, g1 = self.pmaps[0][i], self.pmaps[1][i], self.pmaps[2][i]
        k_i = self.seg.k[i]
        u0 = f_m - self.seg.c[i] + k_i * x_l0
        x_free = phi[0, 0] * x + phi[0, 1] * v + g0[0] * u0
        v_free = phi[1, 0] * x + phi[1, 1] * v + g0[1] * u0
        if moves_load:
            du = k_i * (x_l1 - x_l0)
            x_free = x_free + g1[0] * du
            v_free = v_free + g1[1] * du
        hold = jnp.where(at_rest, g0[1] * self.F_s, g0[1] * self.F_c)
        v_new = v_free - jnp.clip(v_free, -hold, hold)
        stuck = at_rest & (v_new == 0.0)
        x_new = jnp.where(stuck, x, x_free - g0[0] / g0[1] * (v_free - v_new))
        return self._stop(x_new, v_new, x_l1, v_l1, self.travel_eff, moves_load)

    # -- one control period ---------------------------------------------------------------

    def measure(self, k, f_l, pair):
        """The sensor's reading of F_l at sample k (noise drawn one sample ahead, carried in
        `pair`), and the next pair."""
        dtype = self.dtype
        meas = f_l
        if self.seed is not None:
            # The draw for sample k was made in an earlier iteration: read from the carry, it
            # is computed once instead of inside every consumer of the measurement. A new
            # Box-Muller pair every other sample (k is the same for every candidate, so the
            # branch is a real branch under vmap).
            eta = jnp.where(k % 2 == 0, jnp.real(pair), jnp.imag(pair))
            meas = meas + self.noise_std * eta
            pair = jax.lax.cond(k % 2 == 1,
                                lambda: gaussian_pair(self.seed, (k + 1) // 2, dtype),
                                lambda: pair)
        if self.quantized:
            q = self.quantum
            meas = q * jnp.round((meas + self.q_offset) / q) - self.q_offset
        return jax.lax.optimization_barrier(meas), pair

    def control(self, f_d, meas, e_prev, deriv, buf):
        """Eq 2 with the filtered derivative and the delay queue: (e, D, u, the command
        reaching the motor now, the queue)."""
        e = f_d - meas
        deriv = self.f_alpha * deriv + self.f_beta * (e - e_prev)
        u = f_d + self.K_p * e + deriv
        if self.d > 0:
            cmd = buf[0]
            buf = jnp.concatenate([buf[1:], u[None]])
        else:
            cmd = u
        # Materialize the controller's outputs once: without the barrier XLA's loop fusion
        # would recompute the sensor and controller inside every consumer of them.
        e, deriv, u, cmd = jax.lax.optimization_barrier((e, deriv, u, cmd))
        return e, deriv, u, cmd, buf

    def accumulate(self, acc, k, t, f_d, f_l, v, cmd):
        """The sample-rate metrics at t_k (the state at t_k, the command held from t_k);
        returns the accumulators and the delivered force f_m0."""
        c, dtype, T = self.c, self.dtype, self.T
        (peak_f, peak_v, sat_n, sum_e2, max_e, proj_s, proj_c,
         y_prev, t10, t90, y_max, t_out, ratio_max) = acc
        if self.limits.saturation:
            lim0 = self.limit(v, cmd)
            f_m0 = jnp.clip(cmd, -lim0, lim0)
            ratio = jnp.abs(cmd) / self.F_sat + self.speed_share(v, cmd)
            sat_n = sat_n + (ratio > 1.0).astype(dtype)
        else:
            f_m0 = cmd
            ratio = jnp.zeros((), dtype)
        peak_f = jnp.maximum(peak_f, jnp.abs(f_m0))
        peak_v = jnp.maximum(peak_v, jnp.abs(v))
        in_win = k >= self.k_win
        err = f_d - f_l
        sum_e2 = sum_e2 + jnp.where(in_win, err * err, 0.0)
        max_e = jnp.maximum(max_e, jnp.where(in_win, jnp.abs(err), 0.0))
        ratio_max = jnp.maximum(ratio_max, jnp.where(in_win, ratio, 0.0))
        if self.omega_ref is not None:
            ref_phase = c(self.omega_ref) * t
            proj_s = proj_s + jnp.where(in_win, f_l * jnp.sin(ref_phase), 0.0)
            proj_c = proj_c + jnp.where(in_win, f_l * jnp.cos(ref_phase), 0.0)
        if self.level is not None:
            y = f_l / c(self.level)
            dy = jnp.where(y == y_prev, 1.0, y - y_prev)
            t_prev = t - c(T)
            first = k > 0
            t10 = jnp.where(jnp.isinf(t10) & (y >= 0.1) & (y_prev < 0.1) & first,
                            t_prev + (0.1 - y_prev) / dy * c(T), t10)
            t90 = jnp.where(jnp.isinf(t90) & (y >= 0.9) & (y_prev < 0.9) & first,
                            t_prev + (0.9 - y_prev) / dy * c(T), t90)
            y_max = jnp.maximum(y_max, y)
            t_out = jnp.where(jnp.abs(y - 1.0) > 0.02, t, t_out)
            y_prev = y
        return (peak_f, peak_v, sat_n, sum_e2, max_e, proj_s, proj_c,
                y_prev, t10, t90, y_max, t_out, ratio_max), f_m0

    def advance(self, x, v, hit, t, cmd):
        """The plant over one control period (fixed or imposed load): `substeps` sub-steps,
        unrolled up to UNROLL_MAX (a loop beyond: compile time grows with the unrolled
        length). A Combined scenario branches on whether its load moves (the same branch
        for every candidate: a real branch under vmap), so a fixed load costs what it costs
        in its own scenario."""
        if self.scenario.combined:
            return jax.lax.cond(self.scenario.load_m != 0,
                                lambda: self._advance(x, v, hit, t, cmd, True),
                                lambda: self._advance(x, v, hit, t, cmd, False))
        return self._advance(x, v, hit, t, cmd, self.moves_load)

    def _advance(self, x, v, hit, t, cmd, moves_load: bool):
        c, dtype, h, n_sub = self.c, self.dtype, self.h, self.n_sub
        sub = self.substep_pieces if self.pieces else self.substep
        scenario = self.scenario
        x_new, v_new = x, v
        zero = jnp.zeros((), dtype)
        if n_sub <= UNROLL_MAX:
            if moves_load:
                t_sub = [t + c(j * h) for j in range(n_sub + 1)]
                loads = [scenario.signals(tj)[1:] for tj in t_sub]
            else:
                loads = [(zero, zero)] * (n_sub + 1)
            for j in range(n_sub):
                x_new, v_new, over = sub(x_new, v_new, cmd, loads[j][0], loads[j + 1][0],
                                         loads[j + 1][1], moves_load)
                hit = hit | over
            return x_new, v_new, hit

        def sub_body(j, state):
            xs, vs_, hs = state
            if moves_load:
                xl0 = scenario.signals(t + j.astype(dtype) * c(h))[1]
                xl1, vl1 = scenario.signals(t + (j + 1).astype(dtype) * c(h))[1:]
            else:
                xl0 = xl1 = vl1 = zero
            xs, vs_, over = sub(xs, vs_, cmd, xl0, xl1, vl1, moves_load)
            return xs, vs_, hs | over

        return jax.lax.fori_loop(0, n_sub, sub_body, (x_new, v_new, hit))

    def unpack(self, state):
        """(x_m, v_m, hard-stop flag, x_l or None, v_l or None) from the carried state."""
        if self.coupled:
            z, zl = state
            x, v, hit = unpack_state(z)
            return x, v, hit, jnp.real(zl), jnp.imag(zl)
        x, v, hit = unpack_state(state)
        return x, v, hit, None, None

    def step(self, carry, _):
        if self.n_own is None:
            return self._step(carry)

        def still(carry):  # past the scenario's own horizon: nothing moves
            rec = None
            if self.keep_trajectory:
                zero = jnp.zeros((), self.dtype)
                rec = Trajectory(*([zero] * len(dataclasses.fields(Trajectory))))
            return (carry[0] + 1, *carry[1:]), rec

        # k is the same for every candidate: a real branch under vmap
        return jax.lax.cond(carry[0] < self.n_own, self._step, still, carry)

    def _step(self, carry):
        k, state, pair, e_prev, deriv, buf, acc = carry
        x, v, hit, xl_state, vl_state = self.unpack(state)
        t = k.astype(self.dtype) * self.c(self.T)
        f_d, x_l, _ = self.scenario.signals(t)
        if self.coupled:
            x_l = xl_state
        f_l = self.spring_force(x - x_l)
        meas, pair = self.measure(k, f_l, pair)
        e, deriv, u, cmd, buf = self.control(f_d, meas, e_prev, deriv, buf)
        acc, f_m0 = self.accumulate(acc, k, t, f_d, f_l, v, cmd)
        if self.coupled:
            x_new, v_new, xl_new, vl_new, hit = self.advance_coupled(
                x, v, xl_state, vl_state, hit, t, cmd)
            state_new = (pack_state(x_new, v_new, hit), jax.lax.complex(xl_new, vl_new))
        else:
            x_new, v_new, hit = self.advance(x, v, hit, t, cmd)
            state_new = pack_state(x_new, v_new, hit)
        new_carry = (k + 1, state_new, pair, e, deriv, buf, acc)
        if self.keep_trajectory:
            x_meas = x
            if self.sensor.encoder_resolution_m > 0:
                r = self.c(self.sensor.encoder_resolution_m)
                x_meas = r * jnp.round(x / r)
            rec = Trajectory(t=t, F_d=f_d, F_m_cmd=u, F_m=f_m0, F_l=f_l, F_l_meas=meas, x_m=x,
                             x_m_meas=x_meas, v_m=v, x_l=x_l)
            return new_carry, rec
        return new_carry, None

    def initial_carry(self):
        c, dtype = self.c, self.dtype
        zero = jnp.zeros((), dtype)
        inf = c(jnp.inf)
        acc0 = (zero, zero, zero, zero, zero, zero, zero,
                zero, inf, inf, c(-jnp.inf), c(-1.0), zero)
        buf0 = jnp.zeros((self.d,), dtype)
        z0 = pack_state(zero, zero, jnp.zeros((), bool))
        if self.coupled:
            z0 = (z0, jax.lax.complex(zero, zero))
        pair0 = (jax.lax.complex(zero, zero) if self.seed is None
                 else gaussian_pair(self.seed, jnp.zeros((), jnp.int32), dtype))
        return (jnp.zeros((), jnp.int32), z0, pair0, zero, zero, buf0, acc0)

    def finish(self, carry, plant: Plant, gains: Gains, check_stability: bool) -> RolloutMetrics:
        """The metrics from the final carry."""
        c, T, n_steps = self.c, self.T, self.n_steps
        _, state, _, _, _, _, acc = carry
        x, v, hit, xl_state, _ = self.unpack(state)
        (peak_f, peak_v, sat_n, sum_e2, max_e, proj_s, proj_c,
         _, t10, t90, y_max, t_out, sat_ratio_win) = acc
        nan = c(jnp.nan)
        inf = c(jnp.inf)
        sc = self.scenario
        if self.omega_ref is not None:
            a_s = 2.0 * proj_s / self.n_win
            a_c = 2.0 * proj_c / self.n_win
            amplitude = jnp.sqrt(a_s * a_s + a_c * a_c)
            phase = jnp.arctan2(a_c, a_s)
            if sc.combined:
                amplitude = jnp.where(sc.periodic_row, amplitude, nan)
                phase = jnp.where(sc.periodic_row, phase, nan)
        else:
            amplitude, phase = nan, nan
        if self.level is not None:
            rise = t90 - t10
            overshoot = jnp.maximum(y_max - 1.0, 0.0)
            last_t = c(sc.last_t_s) if sc.combined else c((n_steps - 1) * T)
            settling = jnp.where(t_out >= last_t, inf,
                                 jnp.maximum(t_out + c(T) - c(self.step_start), 0.0))
            if sc.combined:
                rise, overshoot, settling = (jnp.where(sc.step_row, m, nan)
                                             for m in (rise, overshoot, settling))
        else:
            rise, overshoot, settling = nan, nan, nan
        end_t = c(sc.end_t_s) if sc.combined else c(n_steps * T)
        x_l_end = xl_state if self.coupled else self.scenario.signals(end_t)[1]
        final_force = self.spring_force(x - x_l_end)

        flags = model.input_flags(plant, gains)
        if check_stability:
            radius = sampled_spectral_radius_one(plant, gains, self.controller, self.dtype)
            flags = flags | jnp.where((flags == 0) & ~(radius < 1.0),
                                      jnp.int32(STATUS_SAMPLED_UNSTABLE), jnp.int32(0))
        finite = jnp.isfinite(x) & jnp.isfinite(v) & jnp.isfinite(sum_e2) & jnp.isfinite(peak_f)
        flags = flags | jnp.where(finite, jnp.int32(0), jnp.int32(STATUS_DIVERGED))
        return RolloutMetrics(
            rise_time_s=rise,
            overshoot=overshoot,
            settling_time_s=settling,
            rms_error_N=jnp.sqrt(sum_e2 / self.n_win),
            max_error_N=max_e,
            amplitude_N=amplitude,
            phase_rad=phase,
            saturation_ratio_max=sat_ratio_win if self.limits.saturation else nan,
            peak_motor_force_N=peak_f,
            peak_motor_speed_m_per_s=peak_v,
            time_saturated_s=sat_n * c(T),
            spring_limit_hit=hit,
            final_force_N=final_force,
            status=flags,
        )


def rollout_one(plant: Plant, gains: Gains, scenario: Scenario, controller: Controller,
                friction: Friction = NO_FRICTION, sensor: Sensor = IDEAL_SENSOR,
                limits: Limits = DEFAULT_LIMITS, key: Array | None = None,
                keep_trajectory: bool = False, check_stability: bool = True,
                drivetrain: Drivetrain = LINEAR_SPRING,
                load: Load | None = None) -> tuple[RolloutMetrics, Trajectory | None]:
    """Roll out ONE candidate (scalar plant and gains) through `scenario`.

    The dtype follows plant.m_m (float32 or float64). `key` seeds the sensor noise (needed only
    when sensor.noise_std_N > 0). Returns the metrics and, with keep_trajectory, the per-sample
    trajectory. check_stability=False skips the sampled-loop spectral radius (and its status
    bit) for a caller that computes it once for several scenarios. `drivetrain`: backlash and
    a nonlinear spring (default: neither, the linear k_s); `load`: the load mass of a
    load-coupled scenario (LoadRelease, WallImpact; required there). Not jitted: vmap and jit
    it, or call `rollout`.
    """
    dtype = jnp.asarray(plant.m_m).dtype
    if not jnp.issubdtype(dtype, jnp.floating):
        dtype = jnp.result_type(float)
    kern = _Kernel(plant, gains, scenario, controller, friction, sensor, limits, key,
                   drivetrain, load, dtype)
    kern.keep_trajectory = keep_trajectory
    carry, traj = jax.lax.scan(kern.step, kern.initial_carry(), None, length=kern.n_steps)
    metrics = kern.finish(carry, plant, gains, check_stability)
    return metrics, (traj if keep_trajectory else None)


# ---------------------------------------------------------------------------------------------
# Batched entry points


@partial(jax.jit, static_argnames=("keep_trajectory",), compiler_options=CPU_COMPILER_OPTIONS)
def _rollout_batched(plant, gains, scenario, controller, friction, sensor, limits, keys,
                     keep_trajectory=False, drivetrain=LINEAR_SPRING, load=None):
    fn = lambda p, g, f, lim, k, dt, ld: rollout_one(  # noqa: E731
        p, g, scenario, controller, f, sensor, lim, k, keep_trajectory, drivetrain=dt, load=ld)
    return jax.vmap(fn)(plant, gains, friction, limits, keys, drivetrain, load)


def rollout(plant: Plant, gains: Gains, scenario: Scenario, controller: Controller,
            friction: Friction = NO_FRICTION, sensor: Sensor = IDEAL_SENSOR,
            limits: Limits = DEFAULT_LIMITS, seed: int = 0,
            keep_trajectory: bool = False, drivetrain: Drivetrain = LINEAR_SPRING,
            load: Load | None = None) -> tuple[RolloutMetrics, Trajectory | None]:
    """Roll out a batch of candidates (Plant and Gains fields 1-d, batch axis first).

    Friction, Limits, Load and Drivetrain fields may be scalars (shared) or batch arrays (a
    SpringTable: 1-d, shared, or 2-d with the batch first). The arithmetic dtype is
    plant.m_m's (float32 is the fast path). Candidate i's sensor noise is drawn from
    fold_in(key(seed), i): the same seed gives the same bytes whatever the batch holds around it.
    Returns batched RolloutMetrics and, with keep_trajectory (meant for a few candidates), a
    Trajectory with arrays of shape (batch, samples).
    """
    n = int(np.shape(plant.m_m)[0])
    dtype = np.asarray(plant.m_m).dtype if not isinstance(plant.m_m, jax.Array) else plant.m_m.dtype

    def batch(x, per=()):
        a = jnp.asarray(x, dtype)
        return jnp.broadcast_to(a, (n, *per)) if a.ndim == len(per) else a

    friction = dataclasses.replace(friction, coulomb_N=batch(friction.coulomb_N),
                                   stiction_N=batch(friction.stiction_N))
    limits = dataclasses.replace(limits, spring_travel_m=batch(limits.spring_travel_m))
    table = drivetrain.spring
    if table is not None:
        width = (np.shape(table.deflection_m)[-1],)
        table = SpringTable(batch(table.deflection_m, width), batch(table.force_N, width))
    drivetrain = Drivetrain(batch(drivetrain.backlash_m), table, drivetrain.has_backlash)
    if load is not None:
        load = Load(batch(load.mass_kg), batch(load.stiffness_N_per_m),
                    batch(load.damping_N_s_per_m))
    base = jax.random.key(seed)
    keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(n))
    return _rollout_batched(plant, gains, scenario, controller, friction, sensor, limits, keys,
                            keep_trajectory=keep_trajectory, drivetrain=drivetrain, load=load)
