"""Figures drawn by a second process while this one goes on.

Drawing a PNG is matplotlib's text layout and rasterizing, pure Python under one GIL: a
study's six figures take 2.5-3 s on one core. On a machine with two or more usable cores,
`start` launches one drawing process (once per interpreter, early in a study, so its imports
overlap the sweep); a `Batch` queues a results folder's figures to it, and `Batch.finish`
draws here whatever the process has not yet taken (newest first) and waits for the rest.
The process takes one figure at a time, so a figure is drawn by exactly one of the two.

A job is a module-level figure function of sea_opt.plots with plain arguments (paths,
arrays, lists, dicts), sent pickled over a pipe with the matplotlib settings this process
has changed since import (none, unless the caller changed them), which the drawing process
applies for that figure: whichever process draws a figure writes the same bytes. The
drawing process is a
fresh interpreter running this module's `serve` (never the caller's main script), ignores
Ctrl-C (the study stops after the figure being drawn) and ends when this interpreter closes
its pipe. With one core, or when the process cannot be started or dies, every figure is
drawn here, in order.
"""

from __future__ import annotations

import atexit
import io
import os
import pickle
import signal
import subprocess
import sys
import threading
import traceback
from collections import deque
from collections.abc import Callable
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt

from ..parallel import usable_cores
from . import study, task  # noqa: F401  (the drawing process's figures: imported at its start)

_lock = threading.Lock()
_process: _DrawingProcess | None = None
_failed = False  # the process could not be started, or died: draw here from now on

FINISH_TIMEOUT_S = 120.0
"""How long `Batch` waits for the drawing process's current figure before giving up on the
process (and drawing that figure here)."""


def _rc_changes() -> dict:
    """matplotlib settings that differ from those loaded at import (the backend aside)."""
    orig = matplotlib.rcParamsOrig
    return {k: v for k, v in matplotlib.rcParams.items()
            if k != "backend" and (k not in orig or orig[k] != v)}


class _Job:
    def __init__(self, fn: Callable[..., object], args: tuple, kwargs: dict) -> None:
        self.fn, self.args, self.kwargs = fn, args, kwargs
        self.rc = _rc_changes()
        self.done = threading.Event()
        self.error: BaseException | None = None
        self.lost = False  # the process died while it held this job

    def run_here(self) -> None:
        self.fn(*self.args, **self.kwargs)


class _DrawingProcess:
    """The process, the jobs not yet sent to it and the one it draws."""

    def __init__(self) -> None:
        root = str(Path(__file__).resolve().parents[2])  # the folder holding sea_opt/
        code = (f"import sys; sys.path[0] = {root!r}; "
                "from sea_opt.plots.drawing import serve; serve()")
        self._proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE)
        self._cv = threading.Condition()
        self._waiting: deque[_Job] = deque()
        self._busy: _Job | None = None
        self.alive = True
        threading.Thread(target=self._read, name="sea-opt-drawing", daemon=True).start()

    def submit(self, job: _Job) -> None:
        with self._cv:
            self._waiting.append(job)
            self._dispatch()

    def take_back(self) -> _Job | None:
        """The newest job not yet sent to the process, removed from its queue (None when
        there is none)."""
        with self._cv:
            return self._waiting.pop() if self._waiting else None

    def drop(self, jobs: list[_Job]) -> list[_Job]:
        """Remove these jobs from the queue; the ones sent to the process (or done)."""
        with self._cv:
            keep = [j for j in self._waiting if j not in jobs]
            dropped = [j for j in self._waiting if j in jobs]
            self._waiting.clear()
            self._waiting.extend(keep)
        return [j for j in jobs if j not in dropped]

    def _dispatch(self) -> None:  # with self._cv held
        if self._busy is not None or not self._waiting or not self.alive:
            return
        job = self._waiting.popleft()
        try:
            payload = pickle.dumps((job.fn, job.args, job.kwargs, job.rc), protocol=5)
        except Exception:  # noqa: BLE001  (an argument that cannot travel: drawn here)
            job.lost = True
            job.done.set()
            self._dispatch()
            return
        self._busy = job
        try:
            self._proc.stdin.write(len(payload).to_bytes(8, "little") + payload)
            self._proc.stdin.flush()
        except OSError:
            self._die()

    def _read(self) -> None:
        out = self._proc.stdout
        while True:
            try:
                n = int.from_bytes(_read_exactly(out, 8), "little")
                error = pickle.loads(_read_exactly(out, n))
            except (EOFError, OSError, pickle.UnpicklingError):
                with self._cv:
                    self._die()
                return
            with self._cv:
                job, self._busy = self._busy, None
                if job is not None:
                    job.error = error
                    job.done.set()
                self._dispatch()

    def _die(self) -> None:  # with self._cv held
        self.alive = False
        for job in [self._busy, *self._waiting]:
            if job is not None:
                job.lost = True
                job.done.set()
        self._busy = None
        self._waiting.clear()
        global _failed
        _failed = True

    def close(self) -> None:
        try:
            self._proc.stdin.close()
            self._proc.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            self._proc.kill()


def _read_exactly(stream, n: int) -> bytes:
    data = stream.read(n)
    if data is None or len(data) < n:
        raise EOFError
    return data


def start() -> None:
    """Launch the drawing process unless it runs, failed before, or only one core is
    usable. Returns at once (the process imports matplotlib meanwhile)."""
    global _process, _failed
    with _lock:
        if _process is not None or _failed or usable_cores() < 2:
            return
        try:
            _process = _DrawingProcess()
        except OSError:
            _failed = True
            return
        atexit.register(_process.close)


class Batch:
    """The figures of one results folder. `add` queues one for the drawing process (or draws
    it here when there is none); `finish` draws here the ones the process has not taken and
    waits for the others, re-raising a figure's error. As a context manager, a batch left by
    an error drops its queued figures and waits for the one being drawn (nothing is written
    into a folder being removed)."""

    def __init__(self) -> None:
        self._jobs: list[_Job] = []

    def add(self, fn: Callable[..., object], *args, **kwargs) -> None:
        proc = _process
        job = _Job(fn, args, kwargs)
        if proc is None or not proc.alive:
            job.run_here()
            return
        self._jobs.append(job)
        proc.submit(job)

    def finish(self) -> None:
        proc = _process
        if proc is not None:
            while (job := proc.take_back()) is not None:
                try:
                    job.run_here()
                finally:
                    job.done.set()
        while self._jobs:  # a job stays listed until done, for __exit__ to wait on
            job = self._jobs[0]
            if not job.done.wait(FINISH_TIMEOUT_S):
                _give_up()
            self._jobs.pop(0)
            if job.lost or not job.done.is_set():
                job.run_here()
            elif job.error is not None:
                raise job.error

    def __enter__(self) -> Batch:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            try:
                self.finish()
            except BaseException:
                self._abandon()
                raise
        else:
            self._abandon()

    def _abandon(self) -> None:
        """Drop the queued figures, wait for the one being drawn."""
        proc = _process
        sent = proc.drop(self._jobs) if proc is not None else self._jobs
        for job in sent:
            if not job.done.wait(FINISH_TIMEOUT_S):
                _give_up()
                break
        self._jobs = []


def _give_up() -> None:
    """The drawing process did not answer in FINISH_TIMEOUT_S: stop it, draw here."""
    global _failed
    with _lock:
        if _process is not None:
            _process._proc.kill()
        _failed = True


# ---------------------------------------------------------------------------------------------
# The drawing process


def serve() -> None:
    """The drawing process's loop: read a pickled (figure function, args, kwargs, matplotlib
    settings) from stdin, draw it, answer with None or the error raised, until stdin
    closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    channel = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything the figure code prints goes to stderr, not into the channel
    sys.stdout = sys.stderr
    _warm_up()
    stdin = sys.stdin.buffer
    while True:
        try:
            n = int.from_bytes(_read_exactly(stdin, 8), "little")
            fn, args, kwargs, rc = pickle.loads(_read_exactly(stdin, n))
        except EOFError:
            return
        try:
            with matplotlib.rc_context(rc):
                fn(*args, **kwargs)
            answer = None
        except Exception as e:  # noqa: BLE001  (sent back, raised by the study)
            e.add_note("in sea-opt's drawing process:\n" + traceback.format_exc())
            answer = e
        try:
            payload = pickle.dumps(answer)
        except Exception:  # noqa: BLE001  (an error that cannot be pickled: its text)
            payload = pickle.dumps(RuntimeError(traceback.format_exc()))
        channel.write(len(payload).to_bytes(8, "little") + payload)
        channel.flush()


def _warm_up() -> None:
    """Import the figure modules and draw one small figure (fonts loaded) before the first
    job arrives."""
    fig, ax = plt.subplots(figsize=(2, 1))
    ax.set_title("warm-up 0123456789", fontsize=8)
    ax.text(0.5, 0.5, "k_s [N/m]", fontsize=7, family="monospace")
    fig.savefig(io.BytesIO(), format="png", dpi=110)
    plt.close(fig)
