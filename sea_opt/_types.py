"""Array aliases and unit conventions.

Inside sea-opt every quantity is SI (kg, m, s, N) and every angular frequency is rad/s.
Linear and rotary actuators share the mathematics: for a rotary SEA read kg as kg·m²,
N as N·m, m as rad and N/m as N·m/rad. Where a person reads or writes a value (CSV columns,
config keys, CLI flags) the unit is in the name (`lead_mm`, `frequency_hz`, `k_s_N_per_m`).

Kernels are written for one candidate: their arguments are scalars (0-d arrays) and a batch is
made with one `jax.vmap` at the public entry point, batch axis first.
"""

from __future__ import annotations

import importlib.abc
import math
import sys
from typing import TYPE_CHECKING, Any, TypeAlias

if TYPE_CHECKING:
    import jax
    import numpy as np

    Array: TypeAlias = jax.Array
    """A JAX array; in kernels a 0-d scalar of float32 or float64."""

    Scalar: TypeAlias = jax.Array | float
    """A scalar that may be a Python float or a 0-d JAX array (possibly traced)."""

    NDArray: TypeAlias = np.ndarray

TWO_PI = 2.0 * math.pi


def __getattr__(name: str) -> Any:
    """Array, Scalar, NDArray on first use, so that importing this module (and the records
    built on it) does not import JAX: `sea-opt --help` and `sea-opt catalog` stay fast."""
    if name in ("Array", "Scalar"):
        import jax

        return jax.Array if name == "Array" else jax.Array | float
    if name == "NDArray":
        import numpy as np

        return np.ndarray
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_PENDING_PYTREES: list[type] = []


def pytree_dataclass(cls: type) -> type:
    """`jax.tree_util.register_dataclass`, applied now if JAX is imported, else the moment it
    is (an import hook), so a record module need not import JAX itself."""
    if "jax" in sys.modules and hasattr(sys.modules["jax"], "tree_util"):
        sys.modules["jax"].tree_util.register_dataclass(cls)
    else:
        _PENDING_PYTREES.append(cls)
        _JaxImportHook.install()
    return cls


def _register_pending(jax_module) -> None:
    while _PENDING_PYTREES:
        jax_module.tree_util.register_dataclass(_PENDING_PYTREES.pop(0))


class _JaxImportHook(importlib.abc.MetaPathFinder):
    """Runs `_register_pending` right after the `jax` package has been executed."""

    installed = False

    @classmethod
    def install(cls) -> None:
        if not cls.installed:
            sys.meta_path.insert(0, cls())
            cls.installed = True

    def find_spec(self, fullname, path, target=None):  # noqa: D102
        if fullname != "jax":
            return None
        sys.meta_path.remove(self)  # find the real spec without recursing into this hook
        type(self).installed = False
        import importlib.util

        spec = importlib.util.find_spec("jax")
        if spec is None or spec.loader is None:
            return spec
        loader = spec.loader
        original = loader.exec_module

        def exec_module(module, _original=original):
            _original(module)
            _register_pending(module)

        loader.exec_module = exec_module
        return spec
