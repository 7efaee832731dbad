"""A stand-in figure for tests/test_drawing.py: importable by the drawing process (module
level), it records which process drew it."""

from __future__ import annotations

import os
import time
from pathlib import Path


def record(log: Path, name: str, seconds: float = 0.05) -> None:
    """Append `name` and this process's id to `log` (one line, one write), after `seconds`
    (a figure's drawing time)."""
    time.sleep(seconds)
    fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, f"{name} {os.getpid()}\n".encode())
    finally:
        os.close(fd)


def drawn_by(log: Path) -> dict[str, list[int]]:
    """name → the process ids that recorded it."""
    out: dict[str, list[int]] = {}
    for line in log.read_text().splitlines():
        name, pid = line.split()
        out.setdefault(name, []).append(int(pid))
    return out
