"""`sea-opt run STUDY.toml`: run a study config; results under results/<study>/."""

from __future__ import annotations

import argparse
import textwrap

from . import enable_x64, non_negative_int, positive_int

HELP = "run a study config (studies/*.toml); results under results/<study>/"

EPILOG = textwrap.dedent("""\
    example:
      sea-opt run studies/robinson1999.toml
      sea-opt run studies/robinson1999.toml --set requirements.operational_bandwidth_hz=10
      sea-opt run studies/robinson1999-paper.toml --out /tmp/paper
      sea-opt run studies/robinson1999.toml --resume    # continue after a crash or kill

    A design sweep checkpoints to <out>.checkpoint.npz every outputs.checkpoint_interval_s
    (default 10 s); --resume continues from it, and the results are byte-identical to an
    uninterrupted run. Chunks are split over every JAX device (docs/scaling.md).
    """)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help=HELP, description=HELP, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", metavar="STUDY.toml", help="study config")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="results folder (default results/<study name>); replaced atomically, "
                        "and only if it is empty or sea-opt wrote it")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set requirements.force_required_N=800")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument("--resume", action="store_true",
                   help="continue a design sweep from <out>.checkpoint.npz when there is one "
                        "(written for the same config and design space, else an error)")
    p.add_argument("--distributed", action="store_true",
                   help="call jax.distributed.initialize() first (multi-host: run the same "
                        "command on every host; docs/scaling.md)")
    p.add_argument("--coordinator", metavar="HOST:PORT", default=None,
                   help="with --distributed and no cluster launcher: the coordinator "
                        "(process 0's host) address")
    p.add_argument("--num-processes", type=positive_int, default=None,
                   help="with --coordinator: how many processes take part")
    p.add_argument("--process-id", type=non_negative_int, default=None,
                   help="with --coordinator: this process's rank, 0 ... N-1")
    p.set_defaults(func=run)


def _limit_malloc_arenas() -> None:
    """Cap glibc's per-thread malloc arenas at 2 (Linux only; a no-op elsewhere).

    XLA evaluates chunks on a thread pool; with one arena per thread the resident memory of a
    long sweep creeps up with the chunk count. Two arenas keep it set by the chunk size.
    """
    import ctypes
    import ctypes.util
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.mallopt(-8, 2)  # M_ARENA_MAX = -8 in glibc's malloc.h
    except (OSError, AttributeError):
        return


def _initialize_distributed(args: argparse.Namespace) -> None:
    """jax.distributed.initialize() with the cluster's own settings (SLURM, Open MPI, TPU
    pods, Kubernetes are detected by JAX), or with --coordinator, --num-processes and
    --process-id given; CPU processes exchange arrays through gloo collectives. A failure is
    a UserError naming the flag."""
    import jax

    from ..errors import UserError

    explicit = (args.coordinator, args.num_processes, args.process_id)
    if any(v is not None for v in explicit) and not all(v is not None for v in explicit):
        raise UserError("--coordinator, --num-processes and --process-id go together")
    if any(v is not None for v in explicit) and not args.distributed:
        raise UserError("--coordinator, --num-processes and --process-id need --distributed")
    if args.process_id is not None and args.process_id >= args.num_processes:
        raise UserError(f"--process-id {args.process_id} must be below --num-processes "
                        f"{args.num_processes}")
    if not args.distributed:
        return
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(coordinator_address=args.coordinator,
                                   num_processes=args.num_processes,
                                   process_id=args.process_id)
    except (RuntimeError, ValueError) as exc:
        raise UserError(f"--distributed: jax.distributed.initialize() failed ({exc}); "
                        "run it under a cluster launcher or set the coordinator address "
                        "(docs/scaling.md)") from None


def run(args: argparse.Namespace) -> int:
    _limit_malloc_arenas()
    enable_x64()
    _initialize_distributed(args)
    from ..study import run_study

    summary = run_study(args.study, out_dir=args.out, overrides=args.overrides,
                        quiet=args.quiet, resume=args.resume)
    if not args.quiet:
        for line in summary.lines:
            print(line)
    return 0
