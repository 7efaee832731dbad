"""Hardware identification from logged step responses: m_m, b_m, F_c, F_sat, V_sat, delay,
gain (and, optionally, a command deadband), with intervals that hold from one log to the next.

simulator (one log, vmapped) -> convex (start values) -> lm (output error, grouped
Levenberg-Marquardt) -> fitting (fit(): joint fit, saturation profile, per-log fits,
consistency) -> report (results, JSON, plant TOML); consistency holds the data checks.
"""

from .consistency import random_effects, ringing_frequency_hz, sampling_gaps
from .convex import ConvexStart, convex_start, rest_offset
from .fitting import fit, fit_spring
from .lm import Layout, LMResult, levenberg_marquardt
from .report import FitResult, LogFit, ParameterEstimate, fit_percent, plant_toml, residual_checks
from .settings import EXPERIMENTS, PARAMETERS, REPORTED, UNITS, FitSettings
from .simulator import Grid, LogArrays, prepare, simulate_batch, simulate_log, simulate_logs

__all__ = [
    "EXPERIMENTS", "PARAMETERS", "REPORTED", "UNITS", "ConvexStart", "FitResult",
    "FitSettings", "Grid", "LMResult", "Layout", "LogArrays", "LogFit", "ParameterEstimate",
    "rest_offset", "convex_start", "fit", "fit_percent", "fit_spring", "levenberg_marquardt",
    "plant_toml", "prepare", "random_effects", "residual_checks", "ringing_frequency_hz",
    "sampling_gaps", "simulate_batch", "simulate_log", "simulate_logs",
]
