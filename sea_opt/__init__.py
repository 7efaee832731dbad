"""sea-opt: design series elastic actuators with the Robinson et al. (1999) model.

The public API, re-exported. Units are SI and rad/s throughout (see `sea_opt._types`).
"""

from ._version import __version__
from .errors import ConfigError, UserError
from .hardware import Actuator, Ballscrew, Gearbox, Motor, Plant, Spring, lump
from .model import (
    Gains,
    Groups,
    Metrics,
    Requirements,
    closed_loop,
    closed_loop_bandwidth,
    closed_loop_peak,
    gains_for,
    groups,
    impedance,
    impedance_maximum,
    large_force_bandwidth,
    metrics,
    open_loop,
    stiction_error,
)

__all__ = [
    "Actuator", "Ballscrew", "ConfigError", "Gains", "Gearbox", "Groups", "Metrics", "Motor",
    "Plant", "Requirements", "Spring", "UserError", "closed_loop", "closed_loop_bandwidth",
    "closed_loop_peak", "gains_for", "groups", "impedance", "impedance_maximum",
    "large_force_bandwidth", "lump", "metrics", "open_loop", "stiction_error", "__version__",
]
