"""Figures drawn by a second process while this one goes on.

Drawing a PNG is matplotlib's text layout and rasterizing, pure Python under one GIL: a
study's six figures take 2.5-3 s on one core. On a machine with two or more usable cores,
`start` launches one drawing process (once per interpreter, early in a study, so its imports
overlap the sweep); a `Batch` queues a results folder's figures to it, and `Batch.finish`
draws here whatever the process has not yet taken (newest first) and waits for the rest.
The process takes one figure at a time, so a figure is drawn by exactly one of the two.

A job is a module-level figure function of sea_opt.plots with plain arguments (paths,
arrays, lists, dicts), pickled when it is queued, with this process's working folder and
the matplotlib settings it has changed since import (none, unless the caller changed them);
whoever draws a figure draws it with those, so the bytes do not depend on who drew it. The
drawing process is a fresh interpreter on this one's module path that runs this module's
`serve` (never the caller's main script), in its own process group (a Ctrl-C reaches the
study, which stops after the figure being drawn), and ends when this interpreter closes its
pipe. Answers come back on a pipe of their own. With one core, on Windows or in a frozen
application, or when the process cannot be started, answers nonsense or dies, every figure
is drawn here.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import os
import pickle
import subprocess
import sys
import threading
import traceback
from collections import deque
from collections.abc import Callable, Iterator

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

_LOST = "lost"
"""The drawing process's answer for a job it could not even read: drawn here."""


def _rc_changes() -> dict:
    """matplotlib settings that differ from those loaded at import (the backend aside)."""
    orig = matplotlib.rcParamsOrig
    return {k: v for k, v in matplotlib.rcParams.items()
            if k != "backend" and (k not in orig or orig[k] != v)}


@contextlib.contextmanager
def _settings(rc: dict) -> Iterator[None]:
    """matplotlib's settings as loaded at import, with `rc` on top, for one figure."""
    with matplotlib.rc_context():
        if rc or _rc_changes():
            matplotlib.rcParams.update({k: v for k, v in matplotlib.rcParamsOrig.items()
                                        if k != "backend"})
            matplotlib.rcParams.update(rc)
        yield


class _Job:
    def __init__(self, fn: Callable[..., object], args: tuple, kwargs: dict) -> None:
        self.fn, self.args, self.kwargs = fn, args, kwargs
        self.rc = _rc_changes()
        self.cwd = os.getcwd()
        self.payload: bytes | None = None
        self.done = threading.Event()
        self.error: BaseException | None = None
        self.lost = False  # the process could not draw it (died, could not read it)

    def pack(self) -> bool:
        """Pickle the job for the drawing process; False when it cannot travel."""
        try:
            self.payload = pickle.dumps((self.fn, self.args, self.kwargs, self.rc, self.cwd),
                                        protocol=5)
        except Exception:  # noqa: BLE001  (drawn here instead)
            return False
        return True

    def run_here(self) -> None:
        with _settings(self.rc):
            self.fn(*self.args, **self.kwargs)


class _DrawingProcess:
    """The process, the jobs not yet sent to it and the one it draws."""

    def __init__(self) -> None:
        code = (f"import sys; sys.path[:] = {sys.path!r}; "
                "from sea_opt.plots.drawing import serve; serve(int(sys.argv[1]))")
        answers_r, answers_w = os.pipe()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", code, str(answers_w)], stdin=subprocess.PIPE,
                stdout=sys.__stderr__.fileno() if sys.__stderr__ else subprocess.DEVNULL,
                pass_fds=(answers_w,), process_group=0)
        except BaseException:
            os.close(answers_r)
            raise
        finally:
            os.close(answers_w)
        self._answers = os.fdopen(answers_r, "rb")
        self._cv = threading.Condition()
        self._waiting: deque[_Job] = deque()
        self._busy: _Job | None = None
        self.alive = True
        self._reader = threading.Thread(target=self._read, name="sea-opt-drawing", daemon=True)
        self._reader.start()

    def submit(self, job: _Job) -> None:
        with self._cv:
            self._waiting.append(job)
            job = self._next()
        if job is not None:  # sent from a thread of its own: the process may still be
            # starting up, and the caller goes on (finish waits at most FINISH_TIMEOUT_S)
            threading.Thread(target=self._send, args=(job,), name="sea-opt-drawing-send",
                             daemon=True).start()

    def take_back(self) -> _Job | None:
        """The newest job not yet sent to the process, removed from its queue (None when
        there is none)."""
        with self._cv:
            return self._waiting.pop() if self._waiting else None

    def drop(self, jobs: list[_Job]) -> list[_Job]:
        """Remove these jobs from the queue; the ones sent to the process (or done)."""
        with self._cv:
            dropped = [j for j in self._waiting if j in jobs]
            keep = [j for j in self._waiting if j not in jobs]
            self._waiting.clear()
            self._waiting.extend(keep)
        return [j for j in jobs if j not in dropped]

    def _next(self) -> _Job | None:  # with self._cv held: the job to send now, marked busy
        if self._busy is not None or not self._waiting or not self.alive:
            return None
        self._busy = self._waiting.popleft()
        return self._busy

    def _send(self, job: _Job) -> None:
        """Write the busy job to the process (outside the lock: the write waits until the
        process reads)."""
        try:
            self._proc.stdin.write(len(job.payload).to_bytes(8, "little") + job.payload)
            self._proc.stdin.flush()
        except (OSError, ValueError):  # no pipe, or a partial frame: the process is done for
            with self._cv:
                self._die()

    def _read(self) -> None:
        while True:
            try:
                n = int.from_bytes(_read_exactly(self._answers, 8), "little")
                answer = pickle.loads(_read_exactly(self._answers, n))
            except Exception:  # noqa: BLE001  (EOF, or something that is not an answer)
                with self._cv:
                    if self.alive:  # not closed by `close`: the process failed
                        self._die()
                return
            with self._cv:
                job, self._busy = self._busy, None
                if job is not None:
                    if isinstance(answer, str) and answer == _LOST:
                        job.lost = True
                    else:
                        job.error = answer
                    job.done.set()
                job = self._next()
            if job is not None:
                self._send(job)

    def _die(self) -> None:  # with self._cv held
        global _failed
        self.alive = False
        for job in [self._busy, *self._waiting]:
            if job is not None:
                job.lost = True
                job.done.set()
        self._busy = None
        self._waiting.clear()
        _failed = True
        self._stop(kill=True)

    def _stop(self, kill: bool) -> None:
        """End the process (kill it, or close its pipe and give it 5 s) and reap it."""
        with contextlib.suppress(OSError, ValueError):
            if kill:
                self._proc.kill()
            else:
                self._proc.stdin.close()
        try:
            self._proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()

    def close(self) -> None:
        with self._cv:
            self.alive = False
            self._waiting.clear()
        self._stop(kill=False)
        if self._reader is not threading.current_thread():
            self._reader.join(timeout=5)
        with contextlib.suppress(OSError, ValueError):
            self._answers.close()


def _read_exactly(stream, n: int) -> bytes:
    data = stream.read(n)
    if data is None or len(data) < n:
        raise EOFError
    return data


def start() -> None:
    """Launch the drawing process unless it runs, failed before, only one core is usable,
    or this is Windows or a frozen application. Returns at once (the process imports
    matplotlib meanwhile)."""
    global _process, _failed
    with _lock:
        if _process is not None or _failed or usable_cores() < 2 or os.name == "nt" \
                or getattr(sys, "frozen", False):
            return
        try:
            _process = _DrawingProcess()
        except (OSError, ValueError):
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
        if proc is None or not proc.alive or not job.pack():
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
        """Drop the queued figures, wait for the one being drawn (stop the process if this
        wait is interrupted too)."""
        proc = _process
        try:
            sent = proc.drop(self._jobs) if proc is not None else self._jobs
            for job in sent:
                if not job.done.wait(FINISH_TIMEOUT_S):
                    _give_up()
                    break
        except BaseException:
            _give_up()
            raise
        finally:
            self._jobs = []


def _give_up() -> None:
    """The drawing process did not answer in time: stop it (and reap it), draw here."""
    global _failed
    with _lock:
        proc = _process
        _failed = True
    if proc is not None:
        with proc._cv:
            proc._die()


# ---------------------------------------------------------------------------------------------
# The drawing process


def serve(answers_fd: int) -> None:
    """The drawing process's loop: read a pickled (figure function, args, kwargs, matplotlib
    settings, working folder) from stdin, draw it, write None or the error raised to the
    answer pipe, until stdin closes or this process's parent is gone."""
    answers = os.fdopen(answers_fd, "wb")
    _warm_up()
    stdin = sys.stdin.buffer
    while True:
        try:
            n = int.from_bytes(_read_exactly(stdin, 8), "little")
        except EOFError:
            return
        try:
            fn, args, kwargs, rc, cwd = pickle.loads(_read_exactly(stdin, n))
        except EOFError:
            return
        except Exception:  # noqa: BLE001  (a job this process cannot read: drawn there)
            answer = _LOST
        else:
            try:
                if os.getcwd() != cwd:
                    os.chdir(cwd)
                with _settings(rc):
                    fn(*args, **kwargs)
                answer = None
            except Exception as e:  # noqa: BLE001  (sent back, raised by the study)
                e.add_note("in sea-opt's drawing process:\n" + traceback.format_exc())
                answer = e
        payload = _answer_bytes(answer)
        try:
            answers.write(len(payload).to_bytes(8, "little") + payload)
            answers.flush()
        except (BrokenPipeError, OSError):  # the study is gone
            return


def _answer_bytes(answer: object) -> bytes:
    """The pickled answer, or the error's text where it would not unpickle as itself."""
    try:
        payload = pickle.dumps(answer)
        pickle.loads(payload)
        return payload
    except Exception:  # noqa: BLE001
        return pickle.dumps(RuntimeError(
            f"in sea-opt's drawing process: {answer!r}\n" + "".join(
                traceback.format_exception(answer) if isinstance(answer, BaseException)
                else [])))


def _warm_up() -> None:
    """Draw one small figure (fonts loaded) before the first job arrives."""
    fig, ax = plt.subplots(figsize=(2, 1))
    ax.set_title("warm-up 0123456789", fontsize=8)
    ax.text(0.5, 0.5, "k_s [N/m]", fontsize=7, family="monospace")
    fig.savefig(io.BytesIO(), format="png", dpi=110)
    plt.close(fig)
