"""The rollout's per-sample sensor noise and its packed plant state (one candidate, pure JAX).

- Noise: a counter-based hash of (candidate seed, sample index), then Box-Muller, with the
  angle's cosine and sine from polynomials (vectorizable on CPU, unlike `jnp.sin`).
- State: x_m, v_m and the sticky hard-stop flag carried as one complex number, so XLA's CPU
  backend runs the sub-step chain as one loop.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from ._types import Array

# ---------------------------------------------------------------------------------------------
# Sensor noise: a counter-based hash of (candidate seed, sample index), then Box-Muller


def noise_seed(key: Array) -> Array:
    """Two 32-bit words per candidate, drawn once from its jax.random key."""
    return jax.random.bits(key, (2,), jnp.uint32)


def mix32(x: Array) -> Array:
    """A 32-bit integer finalizer (xor-shift-multiply); a bijection with full avalanche."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def sincos_turns(u: Array) -> tuple[Array, Array]:
    """(cos 2πu, sin 2πu) by quadrant reduction and Taylor polynomials on [−π/4, π/4].

    Plain multiplies and adds, so they vectorize: XLA's CPU backend lowers `jnp.sin`/`jnp.cos`
    of a vector to one scalar library call per element. Truncation below the dtype's rounding
    (float32: 5 terms each, error < 2e-9; float64: 9-10 terms, error < 1e-19).
    """
    w = 4.0 * u
    nearest = jnp.round(w)
    phi = (w - nearest) * (math.pi / 2.0)
    quadrant = nearest.astype(jnp.int32) & 3
    z = phi * phi
    terms = 5 if jnp.dtype(u.dtype) == jnp.dtype(jnp.float32) else 10
    sin_poly = jnp.zeros_like(z)
    for k in range(terms - 1, -1, -1):
        sin_poly = sin_poly * z + (-1.0) ** k / math.factorial(2 * k + 1)
    cos_poly = jnp.zeros_like(z)
    for k in range(terms, -1, -1):
        cos_poly = cos_poly * z + (-1.0) ** k / math.factorial(2 * k)
    sin_phi, cos_phi = phi * sin_poly, cos_poly
    cos_t = jnp.where(quadrant == 0, cos_phi, jnp.where(
        quadrant == 1, -sin_phi, jnp.where(quadrant == 2, -cos_phi, sin_phi)))
    sin_t = jnp.where(quadrant == 0, sin_phi, jnp.where(
        quadrant == 1, cos_phi, jnp.where(quadrant == 2, -sin_phi, -cos_phi)))
    return cos_t, sin_t


def gaussian_pair(seed: Array, j: Array, dtype) -> Array:
    """Standard normal draws for samples 2j (real part) and 2j+1 (imaginary part): both outputs
    of one Box-Muller transform of two hashed uniforms in (0, 1), as one complex number (one
    array, so one fused loop computes both).

    jax.random draws cost more than the whole plant step on a CPU, so the per-sample noise is
    hashed from the counter and a seed that jax.random gives each candidate once.
    """
    kk = mix32(j.astype(jnp.uint32) * jnp.uint32(0x9E3779B9))
    a = mix32(kk ^ seed[0])
    b = mix32(kk ^ seed[1])
    scale = 1.0 / 4294967296.0
    u1 = (a.astype(dtype) + 0.5) * scale
    u2 = (b.astype(dtype) + 0.5) * scale
    r = jnp.sqrt(-2.0 * jnp.log(u1))
    cos_t, sin_t = sincos_turns(u2)
    return jax.lax.complex(r * cos_t, r * sin_t)


# ---------------------------------------------------------------------------------------------
# The plant state between control samples: one complex number per candidate
#
# XLA's CPU backend emits one loop per output of a fusion: with x_m, v_m and the hard-stop flag
# carried as three arrays, the unrolled sub-step chain would be computed three times per
# control period. Carried as ONE array, z = x_m + i v_m, with the sticky hard-stop flag in the
# least significant mantissa bit of v_m, the chain is one loop. Storing the flag rounds v_m to
# nearest-even on a grid one bit coarser, once per control period (float32: 6e-8 relative;
# float64: 1e-16), which is below the rounding of the sub-step arithmetic itself.

_UINT = {jnp.dtype(jnp.float32): jnp.uint32, jnp.dtype(jnp.float64): jnp.uint64}


def pack_state(x: Array, v: Array, flag: Array) -> Array:
    """z = x + i v with `flag` (bool) stored in v's lowest mantissa bit."""
    uint = _UINT[jnp.dtype(v.dtype)]
    bits = jax.lax.bitcast_convert_type(v, uint)
    one = jnp.asarray(1, uint)
    rounded = (bits + (bits & (bits >> 1) & one)) & ~one  # the last bit to nearest even
    # A NaN's payload could carry into the sign bit: non-finite values keep their bits.
    bits = jnp.where(jnp.isfinite(v), rounded, bits & ~one) | flag.astype(uint)
    return jax.lax.complex(x, jax.lax.bitcast_convert_type(bits, v.dtype))


def unpack_state(z: Array) -> tuple[Array, Array, Array]:
    """(x, v, flag) from `pack_state`'s z; v with the flag bit cleared, so a mass at rest
    reads exactly v = 0 whatever the flag."""
    bits = jax.lax.bitcast_convert_type(jnp.imag(z), _UINT[jnp.dtype(jnp.real(z).dtype)])
    one = jnp.ones((), bits.dtype)
    v = jax.lax.bitcast_convert_type(bits & ~one, jnp.real(z).dtype)
    return jnp.real(z), v, (bits & one) != 0
