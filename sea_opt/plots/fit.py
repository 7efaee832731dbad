"""Measured vs simulated spring force for every log of a fit, residuals beneath (sea-opt fit)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ..identify import UNITS

_PNG = {"dpi": 110, "metadata": {"Software": None}}


def _window(t: np.ndarray, command: np.ndarray) -> tuple[float, float, bool]:
    """Time span to draw [s]: around the command changes when they occupy a small part of a
    long log (rest before and after carries nothing to see), else the whole log."""
    changes = np.flatnonzero(np.diff(command) != 0)
    total = float(t[-1] - t[0])
    if changes.size == 0:
        return float(t[0]), float(t[-1]), False
    first, last = float(t[changes[0] + 1]), float(t[changes[-1] + 1])
    if last - first > 0.2 * total:
        return float(t[0]), float(t[-1]), False
    width = min(0.3, 0.1 * total)
    return max(float(t[0]), first - 0.1 * width), min(float(t[-1]), last + 0.9 * width), True


def plot_fit(result, path: str | Path, max_columns: int = 4) -> None:
    """Draw every log of `result` (a sea_opt.identify.FitResult) into one PNG at `path`.

    Each log gets a panel of measured and simulated F_l with the command, and a residual
    panel beneath; fit logs and validation logs are told apart in the titles.
    """
    unit = UNITS[result.units]["force"]
    logs = result.logs
    n = len(logs)
    cols = min(max_columns, n)
    rows = math.ceil(n / cols)
    fig = plt.figure(figsize=(4.0 * cols, 3.9 * rows + 0.5), layout="constrained")
    grid = fig.add_gridspec(2 * rows, cols, height_ratios=[3, 1.3] * rows)
    for k, g in enumerate(logs):
        r, c = divmod(k, cols)
        ax = fig.add_subplot(grid[2 * r, c])
        axr = fig.add_subplot(grid[2 * r + 1, c], sharex=ax)
        lo, hi, zoomed = _window(g.t, g.command)
        m = (g.t >= lo) & (g.t <= hi)
        ax.step(g.t[m], g.command[m], where="post", color="0.55", lw=0.9, ls="--",
                label="command")
        ax.plot(g.t[m], g.measured[m], ".", ms=2.2, color="C0", label="measured")
        ax.plot(g.t[m], g.simulated[m], "-", lw=1.2, color="C3", label="simulated")
        role = "fitted" if g.role == "fit" else "held out (validation)"
        ax.set_title(f"{Path(g.file).name}\n{role}: fit {g.fit_percent:.1f} %", fontsize=8.5)
        ax.set_ylabel(f"spring force F_l [{unit}]", fontsize=8)
        ax.tick_params(labelsize=7, labelbottom=False)
        ax.grid(True, alpha=0.3)
        if k == 0:
            ax.legend(fontsize=7, loc="best")
        res = g.measured[m] - g.simulated[m]
        axr.plot(g.t[m], res, ".", ms=1.8, color="C2")
        axr.axhline(0.0, color="0.4", lw=0.7)
        axr.set_ylabel(f"residual [{unit}]", fontsize=8)
        axr.set_xlabel("time from log start [s]" + (" (around the steps)" if zoomed else ""),
                       fontsize=8)
        axr.tick_params(labelsize=7)
        axr.grid(True, alpha=0.3)
    fig.suptitle("sea-opt fit: measured vs simulated spring force (simulation mode), "
                 "residuals beneath", fontsize=10)
    fig.savefig(path, format="png", **_PNG)
    plt.close(fig)
