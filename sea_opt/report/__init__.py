"""The interactive study report: one self-contained report.html per design-sweep results
folder (docs/report.md). `build(folder)` reads the folder's files; nothing is re-evaluated."""

from __future__ import annotations

from .page import REPORT_FILE, build

__all__ = ["REPORT_FILE", "build"]
