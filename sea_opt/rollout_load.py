"""The rollout's load-coupled plant: motor mass and load mass joined by the spring, the load
tied to its environment (sea_opt.scenarios.LoadRelease, WallImpact). The exact 4-state maps,
and the sub-step and control-period steps `sea_opt.rollout`'s kernel takes from here (it
provides the spring pieces, the motor limit, the friction and the constants these use).
Units: SI (rotary: kg m², N m, rad).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._types import Array
from .sampled import expm_small

UNROLL_MAX = 8
"""Sub-steps per control period written out in the compiled program; more run in a loop."""


def coupled_maps(m_m: Array, b_m: Array, k: Array, c0: Array, m_l: Array, k_e: Array,
                 b_e: Array, wall: Array, h: float, dtype) -> tuple[Array, Array, Array]:
    """Exact maps over h [s] of the motor mass and a load mass joined by a spring piece
    F = k δ + c0 (δ = x_m − x_l), the load tied to its environment by k_e (x_l − wall) and b_e:
    state (x_m, v_m, x_l, v_l). Returns Φ (4×4), Γ_m (4,) for a held motor force [N] and Γ_c
    (4,), the response to the constant terms (c0, k_e · wall) over h."""
    zero = jnp.zeros((), dtype)
    one = jnp.ones((), dtype)
    rows = [
        [zero, one, zero, zero, zero, zero],
        [-k / m_m, -b_m / m_m, k / m_m, zero, one / m_m, -c0 / m_m],
        [zero, zero, zero, one, zero, zero],
        [k / m_l, zero, -(k + k_e) / m_l, -b_e / m_l, zero, (c0 + k_e * wall) / m_l],
        [zero] * 6,
        [zero] * 6,
    ]
    e = expm_small(jnp.stack([jnp.stack(r) for r in rows]) * jnp.asarray(h, dtype))
    return e[:4, :4], e[:4, 4], e[:4, 5]


class LoadCouplingSteps:
    """The load-coupled steps of the rollout kernel (a base of sea_opt.rollout's)."""

    def substep_coupled(self, x, v, xl, vl, cmd):
        """One sub-step of motor and load mass: the exact map of the spring piece and the
        environment mode at the sub-step's start, saturation, implicit dry friction at the
        motor (its impulse moves every state along Γ_m), the stop (inelastic: both masses
        take their common velocity)."""
        at_rest = self.at_rest(v)
        f_m = self.motor_force(v, cmd)
        i = self.seg.index(x - xl)
        mode = (xl > self.wall).astype(jnp.int32) if self.scenario.wall else 1
        phi, gm, gc = (m[i, mode] for m in self.cmaps)
        s = (x, v, xl, vl)
        free = [sum(phi[r, j] * s[j] for j in range(4)) + gm[r] * f_m + gc[r]
                for r in range(4)]
        hold = jnp.where(at_rest, gm[1] * self.F_s, gm[1] * self.F_c)
        v_new = free[1] - jnp.clip(free[1], -hold, hold)
        f_fric = (free[1] - v_new) / gm[1]
        stuck = at_rest & (v_new == 0.0)
        x_new = jnp.where(stuck, x, free[0] - gm[0] * f_fric)
        xl_new, vl_new = free[2] - gm[2] * f_fric, free[3] - gm[3] * f_fric
        defl = x_new - xl_new
        over = jnp.abs(defl) > self.travel_eff
        x_new = jnp.where(over, xl_new + jnp.clip(defl, -self.travel_eff, self.travel_eff),
                          x_new)
        closing = over & ((v_new - vl_new) * defl > 0)
        common = (self.m_m * v_new + self.m_l * vl_new) / (self.m_m + self.m_l)
        return (x_new, jnp.where(closing, common, v_new), xl_new,
                jnp.where(closing, common, vl_new), over)

    def advance_coupled(self, x, v, xl, vl, hit, t, cmd):
        """The plant with a load mass over one control period: clamped (x_l = v_l = 0, the
        fixed-load pieces) while the scenario holds it, else motor and load together."""
        zero = jnp.zeros((), self.dtype)

        def held(state):
            xs, vs_, _, _, hs = state
            xs, vs_, over = self.substep_pieces(xs, vs_, cmd, zero, zero, zero)
            return xs, vs_, zero, zero, hs | over

        def free(state):
            xs, vs_, xls, vls, hs = state
            xs, vs_, xls, vls, over = self.substep_coupled(xs, vs_, xls, vls, cmd)
            return xs, vs_, xls, vls, hs | over

        is_held = self.scenario.held(t)

        def one(_j, state):
            return jax.lax.cond(is_held, held, free, state)

        state = (x, v, xl, vl, hit)
        if self.n_sub <= UNROLL_MAX:
            for j in range(self.n_sub):
                state = one(j, state)
            return state
        return jax.lax.fori_loop(0, self.n_sub, one, state)
