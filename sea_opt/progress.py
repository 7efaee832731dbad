"""Progress reports for the stages of a command (sweep, time domain, post-processing, plots,
fit), on stderr.

On a terminal: one line redrawn in place (at most 10 times a second). Elsewhere (a pipe, a CI
log): a plain line once a stage has run `first_line_s` (2 s), then every `every_s` (10 s),
and a closing line; a stage that ends sooner prints nothing. `quiet` silences everything.
The ETA is measured from the first completed unit of work on, so the time spent compiling
the first chunk does not inflate it: until then the line says "compiling / starting".
"""

from __future__ import annotations

import sys
import threading
import time
import weakref
from typing import TextIO


def _clock(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s"
    minutes, sec = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes} min {sec:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def _tick_loop(ref: weakref.ref) -> None:
    while True:
        p = ref()
        if p is None or p.closed:
            return
        pause = 1.0 if p.tty else 2.0
        p._draw()
        del p
        time.sleep(pause)


class Progress:
    """Progress of one stage of `total` units (`total` = 0: a stage without a count)."""

    def __init__(self, desc: str, total: int = 0, unit: str = "", quiet: bool = False,
                 initial: int = 0, stream: TextIO | None = None, first_line_s: float = 2.0,
                 every_s: float = 10.0) -> None:
        self.desc, self.total, self.unit = desc, int(total), unit
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self.done = self.start_done = int(initial)
        self.t0 = time.perf_counter()
        self.t_first: float | None = None  # when the first unit of work completed
        self.first_done = self.done
        self.first_line_s, self.every_s = first_line_s, every_s
        self.last_draw = -1e9
        self.lines = 0
        self.closed = False
        self._lock = threading.Lock()
        self._ticker: threading.Thread | None = None
        if not quiet:
            if self.tty:
                self._draw(force=True)
            # A stage that reports rarely (compiling, one long call) still shows it is alive.
            # The thread holds only a weak reference: a stage abandoned by an exception
            # stops ticking once its Progress is collected.
            self._ticker = threading.Thread(target=_tick_loop, args=(weakref.ref(self),),
                                            daemon=True)
            self._ticker.start()

    # -- reporting -------------------------------------------------------------------------

    def _text(self) -> str:
        now = time.perf_counter()
        elapsed = now - self.t0
        head = f"{self.desc}: "
        if self.total:
            frac = self.done / self.total
            head += f"{100 * frac:3.0f}% ({self.done:,}/{self.total:,} {self.unit})".rstrip()
        else:
            head += "working"
        tail = f", {_clock(elapsed)} elapsed"
        if self.total and self.done < self.total:
            if self.t_first is None or self.done <= self.first_done:
                tail += ", compiling / starting"
            else:
                rate = (self.done - self.first_done) / max(now - self.t_first, 1e-9)
                tail += f", ETA {_clock((self.total - self.done) / rate)}"
        return head + tail

    def _draw(self, force: bool = False) -> None:
        with self._lock:
            self._draw_locked(force)

    def _draw_locked(self, force: bool) -> None:
        if self.quiet or self.closed:
            return
        now = time.perf_counter()
        if self.tty:
            if force or now - self.last_draw >= 0.1:
                self.stream.write("\r\x1b[2K" + self._text())
                self.stream.flush()
                self.last_draw = now
            return
        since_start = now - self.t0
        due = (self.first_line_s if self.lines == 0 else self.every_s)
        if since_start >= self.first_line_s and (force or now - self.last_draw >= due):
            print(self._text(), file=self.stream, flush=True)
            self.last_draw = now
            self.lines += 1

    def update(self, n: int = 1) -> None:
        """`n` more units done."""
        self.done += int(n)
        if self.t_first is None:
            self.t_first = time.perf_counter()
            self.first_done = self.done
        self._draw()

    def tick(self) -> None:
        """No unit finished, but say we are alive (a stage without a count)."""
        self._draw()

    def close(self, note: str = "") -> None:
        """End the stage: a final line on a terminal, and in a log if the stage took long
        enough to report; `note` (e.g. 'interrupted') replaces 'done'."""
        with self._lock:
            self._close_locked(note)

    def _close_locked(self, note: str) -> None:
        if self.closed:
            return
        if not self.quiet:
            took = _clock(time.perf_counter() - self.t0)
            text = f"{self.desc}: {note} after {took}" if note else f"{self.desc}: done in {took}"
            if self.tty:
                self.stream.write("\r\x1b[2K" + text + "\n")
                self.stream.flush()
            elif self.lines or time.perf_counter() - self.t0 >= self.first_line_s:
                print(text, file=self.stream, flush=True)
        self.closed = True

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        if exc[0] is None:
            self.close()
            return
        with self._lock:
            if not self.quiet and self.tty and not self.closed:
                self.stream.write("\n")  # keep the partial line; the error follows below it
            self.closed = True
