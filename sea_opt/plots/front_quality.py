"""Front quality against effort: normalized hypervolume against evaluations (and wall-clock)
for the grid family, the gradient-refined front and NSGA-II. Everything drawn was computed by
benchmarks/bench_race.py (sea_opt.refine, sea_opt.quality); nothing is computed here.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

_STYLES = {"grid": ("#7f7f7f", "s-"), "refined effort": ("#ff7f0e", "D"),
           "refined": ("#d62728", "o-"), "NSGA-II, screened": ("#9467bd", "--"),
           "NSGA-II": ("#1f77b4", "-")}
"""Label prefix → (colour, line style); the first matching prefix wins."""


def _style(label: str) -> tuple[str, str]:
    for key, style in _STYLES.items():
        if label.startswith(key):
            return style
    return "#2ca02c", "-"


def _panel(ax, curves, xlabel: str, title: str, ylim, reference_label: str | None = None):
    """One hypervolume panel: the curves, the reference (100 %) and 99.5 % lines, log x axis
    (the lines are labelled only where `reference_label` is given: one legend serves all)."""
    _draw(ax, curves)
    ax.axhline(100.0, color="k", linewidth=0.8, linestyle="--", label=reference_label)
    ax.axhline(99.5, color="k", linewidth=0.6, linestyle=":",
               label="99.5 % target" if reference_label else None)
    ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("hypervolume [% of the reference front's]")
    ax.set_title(title, fontsize=10)
    ax.set_ylim(*ylim)
    ax.grid(True, which="both", alpha=0.3)


def _draw(ax, curves: dict, scale: float = 100.0) -> None:
    for label, (x, y) in curves.items():
        color, style = _style(label)
        marker = any(m in style for m in "osD")
        ax.plot(x, [scale * v for v in y], style, color=color, label=label,
                markersize=(6 if "D" in style else 4) if marker else 0, linewidth=1.6)


def hypervolume_figure(path: Path, study: str, curves: dict[str, tuple[list, list]],
                       reference_hv: float, reference_evaluations: int,
                       seconds: dict[str, tuple[list, list]] | None = None) -> None:
    """curves: label → (evaluations, hypervolume as a fraction of the reference's);
    seconds (optional third panel): label → (wall-clock [s], hypervolume fraction)."""
    n = 3 if seconds else 2
    fig, axes = plt.subplots(1, n, figsize=(6.2 * n, 5.6), constrained_layout=True)
    lo = min(min(y) for _, y in curves.values() if y)
    hi = max(max(y) for _, y in curves.values() if y)
    zoom = (96.0, max(100.8, 100.0 * hi + 0.2))
    for ax, ylim, title in ((axes[0], (max(0.0, 100.0 * lo - 2.0), zoom[1]), "whole range"),
                            (axes[1], zoom, "zoom: 96 % and above")):
        _panel(ax, curves, "candidate evaluations (log scale)",
               f"{study}: hypervolume against evaluations ({title})", ylim,
               reference_label=f"reference grid ({reference_evaluations:.3g} evaluations, "
                               f"HV {reference_hv:.4f})")
    if seconds:
        _panel(axes[2], seconds, "wall-clock [s] (log scale; refined: warm, start grid included)",
               f"{study}: hypervolume against wall-clock (zoom)", zoom)
    handles, labels = axes[1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
