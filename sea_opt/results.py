"""What a finished study reports (`StudySummary`), the hash that names its resolved config, the
package versions a result records, and JSON-safe values (inf and nan as text)."""

from __future__ import annotations

import hashlib
import json
import math
import sys
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path


@dataclass(frozen=True)
class StudySummary:
    """What a finished study reports: the results folder and a few closing lines to print."""

    out_dir: Path
    lines: list[str]


def config_hash(config: dict) -> str:
    """SHA-256 of the resolved config in canonical JSON: the same config, the same hash."""
    blob = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def versions() -> dict[str, str]:
    """Python's and the installed sea-opt, jax, numpy, matplotlib, pyarrow and pymoo versions."""
    out = {"python": sys.version.split()[0]}
    for pkg in ("sea-opt", "jax", "numpy", "matplotlib", "pyarrow", "pymoo"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def json_safe(x):
    """`x` with every non-finite float as "inf", "-inf" or "nan" (nested dicts and lists)."""
    if isinstance(x, float) and not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    return x
