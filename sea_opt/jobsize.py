"""Job-size estimates made before anything is allocated: refuse what cannot fit in memory,
warn before what will take very long.

Every check names the config key or flag that sets the size, the size it implies and the
limit. Memory: the estimate must stay under half of the memory the machine has available
now (MemAvailable on Linux, else the physical memory), so the rest of the job and the
system keep room. Time: a note on stderr when the estimate exceeds `LONG_JOB_S`; the job
still runs (`--quiet` silences the note).

The per-unit costs below are measured on a 2-core x86 machine (float64 closed forms,
float32 rollouts); they are order-of-magnitude figures for a warning, not a promise.
"""

from __future__ import annotations

import os
import sys

from .errors import UserError

LONG_JOB_S = 120.0
"""A job estimated to take longer than this gets a note on stderr before it starts [s]."""

MEMORY_FRACTION = 0.5
"""Share of the available memory one allocation may claim."""

CLOSED_FORM_PER_S = 7e5
"""Closed-form candidates per second through a whole sweep (kernel, constraints, streamed
front): 10^7 candidates in 14-15 s on an idle 2-core machine (docs/study-config.md, Scale)."""

SUBSTEP_TRACE_BYTES = 500_000
"""Memory the compiler needs per unrolled plant sub-step of a rollout (the sub-steps are
unrolled into the compiled program: compile time and memory grow with them)."""

MAX_SUBSTEPS = 1000
"""Plant sub-steps per control period a rollout accepts (unrolled: compile time grows about
linearly, measured 15 s at 10 and 64 s at 100 on a loaded 2-core machine, and memory by about
0.7 MB per sub-step). The plant maps are exact per sub-step, so more buys no accuracy for a
linear plant; a sample rate that needs more is better raised."""

ROLLOUT_SUBSTEPS_PER_S = 2e7
"""Plant sub-steps per second summed over a batch of float32 rollouts."""


def available_memory_bytes() -> int:
    """Memory available to this process now [bytes]: MemAvailable, a cgroup limit if lower,
    else the physical memory; 8 GiB when the platform says nothing."""
    best = None
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    best = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    if best is None:
        try:
            best = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            best = 8 << 30
    for cg in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(cg, encoding="ascii") as fh:
                text = fh.read().strip()
            if text.isdigit():
                best = min(best, int(text))
        except OSError:
            continue
    return int(best)


def human_bytes(n: float) -> str:
    """1.5 GiB style."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.3g} EiB"


def human_seconds(s: float) -> str:
    """Seconds as s, min, h or days."""
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 3 * 86400:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.3g} days"


def check_memory(what: str, nbytes: float, detail: str,
                 advice: str = "use a smaller value") -> None:
    """UserError when `nbytes` exceeds MEMORY_FRACTION of the available memory.

    what: the key or flag ('spring.k_s_count = 1000000000'); detail: how the size follows."""
    avail = available_memory_bytes()
    limit = MEMORY_FRACTION * avail
    if nbytes > limit:
        raise UserError(f"{what}: needs about {human_bytes(nbytes)} of memory ({detail}); the "
                        f"limit is {human_bytes(limit)} (half of the {human_bytes(avail)} "
                        f"available); {advice}")


def note_if_long(what: str, seconds: float, quiet: bool = False) -> None:
    """A note on stderr before a job estimated to exceed LONG_JOB_S."""
    if seconds > LONG_JOB_S and not quiet:
        print(f"note: {what}: estimated {human_seconds(seconds)} on this kind of machine "
              "(Ctrl-C stops it)", file=sys.stderr, flush=True)


def _setting(where: str, value: int) -> str:
    """'--flag 5' for a flag, 'section.key = 5' for a config key."""
    return f"{where} {value}" if where.startswith("--") else f"{where} = {value}"


def check_substeps(where: str, substeps: int) -> None:
    """Refuse a sub-step count the rollout cannot compile."""
    check_memory(_setting(where, substeps), substeps * SUBSTEP_TRACE_BYTES,
                 f"the {substeps} plant sub-steps per control period are unrolled into the "
                 f"compiled rollout, about {human_bytes(SUBSTEP_TRACE_BYTES)} each")
    if substeps > MAX_SUBSTEPS:
        raise UserError(f"{_setting(where, substeps)}: at most {MAX_SUBSTEPS} plant sub-steps per "
                        "control period (they are unrolled into the compiled rollout; "
                        "compile time grows with them); raise the sample rate instead")


def check_delay(where: str, delay_samples: int, batch: int) -> None:
    """Refuse a delay whose sampled-loop eigenproblem ((4 + d)² per design, `batch` designs
    at once) cannot fit in memory."""
    n = 4 + delay_samples
    nbytes = 4.0 * 8.0 * n * n * max(batch, 1)  # matrix, eigen workspace and copies, float64
    check_memory(_setting(where, delay_samples), nbytes,
                 f"the sampled-loop stability check solves a {n} x {n} eigenproblem per "
                 f"design, {max(batch, 1)} at a time")


def eigen_seconds(delay_samples: int, designs: int) -> float:
    """Rough time of the sampled-loop eigenproblems: ~10 n³ flops each at 1e9 flop/s."""
    n = 4 + delay_samples
    return 10.0 * n**3 * max(designs, 1) / 1e9
