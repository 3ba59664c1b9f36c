"""Progress you can watch: a bar with rate and ETA on a terminal, one line at the end otherwise.

    from quadfo_mav.progress import progress

    with progress(total=1000, unit="flight", desc="campaign") as bar:
        for shard in done_shards():
            bar.update(len(shard))          # n finished items
            bar.note("ptfsmc 3/8")          # optional: what is being worked on now

On a terminal (``stream.isatty()``) this is a tqdm bar (count, rate, elapsed, ETA). When the stream is not a
terminal (CI, a pipe, a log file) nothing is written while it runs and one line is written when the block
ends, with the count, the wall time and the rate, so that logs stay short but still say what happened.
``initial`` counts work done before (a resumed campaign): it shows in the count, not in the rate.

Used by campaigns (:mod:`quadfo_mav.batch`), ``quadfo-mav sim``, ``quadfo-mav bench`` and ``tune``.
"""
from __future__ import annotations

import sys
import time
from typing import TextIO


def _rate(n: float, seconds: float, unit: str) -> str:
    if seconds <= 0 or n <= 0:
        return f"- {unit}/s"
    r = n / seconds
    return f"{r:.3g} {unit}/s" if r >= 1 else f"{seconds / n:.3g} s/{unit}"


class Progress:
    """One progress display; use it as a context manager (see the module doc)."""

    def __init__(self, total: float | None, unit: str = "it", desc: str = "", stream: TextIO | None = None,
                 initial: float = 0):
        self.total, self.unit, self.desc = total, unit, desc
        self.stream = sys.stderr if stream is None else stream
        self.initial = initial
        self.n = initial
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._note = ""
        self._bar = None
        self._t0 = time.perf_counter()
        self._closed = False

    def __enter__(self) -> "Progress":
        self._t0 = time.perf_counter()
        if self.tty:
            from tqdm import tqdm

            counts = "{n:.4g}/{total:.4g}" if self.total is not None else "{n:.4g}"
            self._bar = tqdm(total=self.total, unit=" " + self.unit, desc=self.desc or None, file=self.stream,
                             initial=self.initial, dynamic_ncols=True, smoothing=0.1, leave=True,
                             bar_format="{l_bar}{bar}| " + counts + "{unit} [{elapsed}<{remaining}, {rate_fmt}{postfix}]")
        return self

    def update(self, n: float = 1) -> None:
        """``n`` more items are done."""
        self.n += n
        if self._bar is not None:
            self._bar.update(n)

    def note(self, text: str) -> None:
        """What is running now (shown after the bar on a terminal; the last note ends the quiet line)."""
        self._note = text
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    @property
    def elapsed_s(self) -> float:
        return time.perf_counter() - self._t0

    def summary(self) -> str:
        """The one line written at the end when the stream is not a terminal."""
        done = self.n - self.initial
        count = f"{self.n:g}" + (f"/{self.total:g}" if self.total is not None else "")
        resumed = f" ({self.initial:g} done before)" if self.initial else ""
        text = (f"{self.desc + ': ' if self.desc else ''}{count} {self.unit}{resumed} in {self.elapsed_s:.1f} s, "
                f"{_rate(done, self.elapsed_s, self.unit)}")
        return text + (f"; {self._note}" if self._note else "")

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        else:
            self.stream.write(self.summary() + "\n")
            self.stream.flush()

    def __exit__(self, *exc) -> None:
        self.close()


def progress(total: float | None, unit: str = "it", desc: str = "", stream: TextIO | None = None,
             initial: float = 0) -> Progress:
    """A :class:`Progress` over ``total`` items of ``unit`` written to ``stream`` (default stderr)."""
    return Progress(total, unit, desc, stream, initial)
