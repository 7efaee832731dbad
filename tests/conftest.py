"""Test-wide settings: float64 arithmetic, strict rank promotion (no implicit broadcasting),
and the command line's persistent compilation cache (sea_opt.commands.enable_x64), so the
test workers and the commands they run share compiled programs; results never depend on it
(SEA_OPT_CACHE_DIR=off turns it off)."""

import jax
import pytest

from sea_opt.commands import enable_x64

enable_x64()
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(20261213)
