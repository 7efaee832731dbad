"""sea-opt: design series elastic actuators with the Robinson et al. (1999) model.

The public API, re-exported. Units are SI and rad/s throughout (see `sea_opt._types`).
Names are imported on first use (PEP 562), so `import sea_opt` and `sea-opt --help` do not
import JAX.
"""

from __future__ import annotations

import importlib
from typing import Any

from .errors import ConfigError, UserError

__version__ = "0.1.0"

_LAZY = {
    "hardware": ("Actuator", "Ballscrew", "Gearbox", "Motor", "Plant", "Spring", "lump"),
    "model": ("Gains", "Groups", "Metrics", "Requirements", "closed_loop",
              "closed_loop_bandwidth", "closed_loop_peak", "gains_for", "groups", "impedance",
              "impedance_maximum", "large_force_bandwidth", "metrics", "open_loop",
              "stiction_error"),
}
_MODULE_OF = {name: module for module, names in _LAZY.items() for name in names}

__all__ = [
    "Actuator", "Ballscrew", "ConfigError", "Gains", "Gearbox", "Groups", "Metrics", "Motor",
    "Plant", "Requirements", "Spring", "UserError", "closed_loop", "closed_loop_bandwidth",
    "closed_loop_peak", "gains_for", "groups", "impedance", "impedance_maximum",
    "large_force_bandwidth", "lump", "metrics", "open_loop", "stiction_error", "__version__",
]


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
