"""What a finished study reports (`StudySummary`) and the hash that names its resolved config."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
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
