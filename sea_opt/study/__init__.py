"""Studies: a config file in, a results folder out.

config (TOML and --set overrides) → keys, stage_keys, schema (the design-sweep schema) →
parts, setup (the design space, requirements and limits) → the stages of a design sweep:
the streaming sweep (sea_opt.sweep), the time-domain stage (sea_opt.verify), refinement
merged into the front (merge), k_s intervals, chosen designs, [task] outputs → outputs and
figures → pipeline (`run_sweep_study`, the stages in order); paper (the paper reproduced);
run (`run_study`, dispatch on `[study] kind`).

`load_config`, `apply_override`, `reject_unrepresentable_numbers` and `run_study` are
imported from their modules on first use (PEP 562), so reading a config loads no JAX.
"""

from __future__ import annotations

import importlib

_WHERE = {"load_config": "config", "apply_override": "config",
          "reject_unrepresentable_numbers": "config", "run_study": "run"}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    """The names above, imported from their modules on first use."""
    if name not in _WHERE:
        raise AttributeError(f"module 'sea_opt.study' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
