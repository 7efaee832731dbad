"""sea-opt: design series elastic actuators with the Robinson et al. (1999) model.

The public API: the names in `__all__`, re-exported from the modules that own them (those
modules may move behind it). Units are SI and rad/s throughout (see `sea_opt._types`); rotary
designs read kg as kg m², N as N m, m as rad. Arrays are float64 unless a function takes a
`dtype` and is asked for float32 (`DesignProblem.from_space`, `Design.plant`); JAX runs in
float64 only with `jax.config.update("jax_enable_x64", True)`, which the CLI sets and a
library user sets before building arrays.

Names are imported on first use (PEP 562 `__getattr__`), so `import sea_opt` loads neither
JAX nor matplotlib (nor does `sea-opt --help`); `from sea_opt import run_study` imports what
run_study needs.

    components: Motor, Ballscrew, Gearbox, Spring, Actuator, Plant, lump
    model: Gains, Groups, Metrics, Requirements, groups, gains_for, metrics, open_loop,
        closed_loop, impedance, closed_loop_bandwidth, closed_loop_peak, impedance_maximum,
        large_force_bandwidth, stiction_error
    one design: Limits, DesignProblem, problem_from_parts, DesignEval, evaluate_design,
        evaluate_designs,
        Design, read_design_file, design_from_csv_row
    studies: run_study, load_config
    time domain: rollout (the module; rollout.rollout is the batched call), Controller,
        Friction, Sensor, RolloutLimits, Step, Sine, Ramp, Chirp, LoadMotion
    identification: fit, FitSettings
    errors: UserError, ConfigError
"""

from __future__ import annotations

import importlib

from ._version import __version__ as __version__
from .errors import ConfigError as ConfigError
from .errors import UserError as UserError

_EXPORTS = {
    "hardware": ("Actuator", "Ballscrew", "Gearbox", "Motor", "Plant", "Spring", "lump"),
    "model": ("Gains", "Groups", "Metrics", "Requirements", "closed_loop",
              "closed_loop_bandwidth", "closed_loop_peak", "gains_for", "groups", "impedance",
              "impedance_maximum", "large_force_bandwidth", "metrics", "open_loop",
              "stiction_error"),
    "constraints": ("Limits",),
    "kernel": ("DesignEval", "DesignProblem", "evaluate_design", "evaluate_designs",
               "problem_from_parts"),
    "design": ("Design", "design_from_csv_row", "read_design_file"),
    "study": ("load_config", "run_study"),
    "rollout": ("Controller", "Friction", "Sensor"),
    "scenarios": ("Chirp", "LoadMotion", "Ramp", "Sine", "Step"),
    "identify": ("FitSettings", "fit"),
}
_RENAMED = {"RolloutLimits": ("rollout", "Limits")}
_MODULES = ("rollout",)
"""Public modules: `sea_opt.rollout` (its `rollout(plant, gains, scenario, controller, ...)`
rolls a batch out; a function of the same name could not be re-exported here, because
importing the submodule binds the package attribute `rollout` to the module)."""
_WHERE = ({name: (mod, name) for mod, names in _EXPORTS.items() for name in names}
          | _RENAMED | {m: (m, None) for m in _MODULES})

__all__ = sorted([*_WHERE, "ConfigError", "UserError", "__version__"])


def __getattr__(name: str):
    """The public names, imported from their modules on first use."""
    if name not in _WHERE:
        raise AttributeError(f"module 'sea_opt' has no attribute {name!r}")
    module, attr = _WHERE[name]
    value = importlib.import_module(f"{__name__}.{module}")
    value = value if attr is None else getattr(value, attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
