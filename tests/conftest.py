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


SLOW_FILES = ("test_report_browser.py", "test_refine_study.py", "test_refine.py",
              "test_rollout_drivetrain.py", "test_identify_real.py", "test_identify.py",
              "test_verify.py", "test_sweep_devices.py", "test_rollout.py", "test_coupled.py",
              "test_spring_rollout.py", "test_rollout_load.py", "test_confirm.py",
              "test_verify_drivetrain.py")
"""The files that take longest (pytest --durations on a 2-core machine), slowest first."""


def pytest_collection_modifyitems(config, items):
    """The slowest files first, so the test workers (pytest-xdist, a file per worker) finish
    together instead of one waiting on a long file started last; the order within a file
    and of the other files is kept."""
    rank = {name: i for i, name in enumerate(SLOW_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(SLOW_FILES)))
