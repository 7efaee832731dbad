"""Every matplotlib figure sea-opt draws, one module per result kind.

Plot functions take result objects or arrays computed elsewhere and compute nothing new.
They use the non-interactive Agg backend and write PNG files.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")


def draw_now(fn, *args, **kwargs) -> None:
    """Draw one figure now, in this process: the default `draw` of the figure sets
    (sea_opt.plots.drawing.Batch.add queues a figure for the drawing process instead)."""
    fn(*args, **kwargs)
