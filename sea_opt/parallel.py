"""Independent compiled calls on several CPU cores at once, with results in call order.

XLA's CPU backend runs a rollout program (a long serial scan) on one thread, and compiles a
program on one thread, so a stage made of several independent calls (scenarios, fixed-size
batches) uses one core of many. `ordered_map` runs such calls on a few Python threads (JAX
releases the GIL while a program compiles or runs) and returns their results in the order
of the inputs: every call computes exactly what it computes alone, so the numbers do not
depend on the number of threads. Two threads asking for the same program compile it once
(JAX waits for the compilation in flight).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

MAX_THREADS = 8
"""At most this many threads per `ordered_map` (each holds one batch's arrays)."""


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def ordered_map(fn: Callable[[T], R], items: Iterable[T], threads: int | None = None
                ) -> Iterator[R]:
    """fn(item) for every item, on up to `threads` threads (default: the usable cores, at
    most MAX_THREADS), yielded in the order of `items` as each becomes ready. With one
    thread or one item, plain calls in this thread."""
    items = list(items)
    n = min(len(items), threads or min(usable_cores(), MAX_THREADS))
    if n <= 1:
        for item in items:
            yield fn(item)
        return
    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="sea-opt") as pool:
        futures = [pool.submit(fn, item) for item in items]
        try:
            for f in futures:
                yield f.result()
        finally:
            for f in futures:
                f.cancel()


class Background:
    """Work started now on a daemon thread and joined later (`join`, and at the latest when
    the interpreter exits: never exit mid-compilation). Errors are kept for `join` to
    re-raise only when asked (`join(raise_errors=True)`): a program compiled ahead is
    compiled again, and its error reported, by the call that needs it."""

    _running: list[Background] = []
    _exit_hook = False

    def __init__(self, fn: Callable[[], object], name: str) -> None:
        self.error: BaseException | None = None

        def work():
            try:
                fn()
            except BaseException as e:  # noqa: BLE001  (kept for join)
                self.error = e

        self._thread = threading.Thread(target=work, name=name, daemon=True)
        if not Background._exit_hook:
            import atexit

            atexit.register(Background.join_all)
            Background._exit_hook = True
        Background._running.append(self)
        self._thread.start()

    def join(self, raise_errors: bool = False) -> None:
        self._thread.join()
        if self in Background._running:
            Background._running.remove(self)
        if raise_errors and self.error is not None:
            raise self.error

    @classmethod
    def join_all(cls) -> None:
        while cls._running:
            cls._running[-1].join()
