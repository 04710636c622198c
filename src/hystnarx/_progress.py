"""A dependency-free progress display for long pipelines (``hystnarx reproduce``).

Usage::

    with Progress(3) as progress:
        progress.step("identifying NARX …")
        ...
        progress.step("analysing the bounding structure …")
        ...
        with progress.step("closed-loop runs …"):   # a step may also be a context manager
            ...
    print(progress.summary())

Each step is shown as ``[2/3] analysing the bounding structure … (2.1 s)``. On a terminal
(a TTY stream) the line of the running step is rewritten in place when it finishes; on any
other stream (a log file, CI output) the label is written when the step starts and its time
appended when it ends, so each step is exactly one line. A step ends when the next one starts,
when its ``with`` block exits, or when the ``Progress`` context exits. A step interrupted by
an exception is marked ``failed after 2.1 s``.

Nothing is written when ``enabled=False``; timings are recorded all the same.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from types import TracebackType
from typing import TextIO

from .errors import InputError

__all__ = ["Progress", "format_duration"]


def format_duration(seconds: float) -> str:
    """Human-readable duration: ``"0.04 s"``, ``"2.1 s"``, ``"3 min 05 s"``."""
    if seconds < 1.0:
        return f"{seconds:.2f} s"
    if seconds < 60.0:
        return f"{seconds:.1f} s"
    minutes, rest = divmod(round(seconds), 60)
    return f"{minutes} min {rest:02d} s"


class _StepHandle:
    """Returned by :meth:`Progress.step`; as a context manager it ends the step on exit."""

    def __init__(self, progress: Progress, index: int):
        self._progress = progress
        self._index = index

    def __enter__(self) -> _StepHandle:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._progress._finish(self._index, failed=exc_type is not None)


class Progress:
    """Step counter with per-step wall-clock timing.

    Parameters
    ----------
    total_steps : int
        Number of steps the run will take (≥ 1); shown as the denominator of ``[k/n]``.
    enabled : bool, default True
        Write to ``stream``. When False nothing is written but timings are still kept.
    stream : text stream, optional
        Where to write; defaults to ``sys.stderr`` (looked up when the object is created).
    clock : callable, optional
        Monotonic clock in seconds (default ``time.perf_counter``); injectable for tests.

    Attributes
    ----------
    timings : list of (str, float)
        ``(label, seconds)`` of every finished step, in order.
    """

    def __init__(
        self,
        total_steps: int,
        *,
        enabled: bool = True,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ):
        if isinstance(total_steps, bool) or not isinstance(total_steps, int) or total_steps < 1:
            raise InputError("total_steps", f"must be a positive integer, got {total_steps!r}")
        self.total_steps = total_steps
        self.enabled = bool(enabled)
        self.stream = sys.stderr if stream is None else stream
        self._clock = clock
        self._tty = self._is_tty(self.stream)
        self._width = len(str(total_steps))
        self.timings: list[tuple[str, float]] = []
        self._failed: set[int] = set()
        self._current: tuple[int, str, float] | None = None  # (index, label, start time)
        self._count = 0
        self._t0: float | None = None
        self._t_end: float | None = None

    @staticmethod
    def _is_tty(stream: TextIO) -> bool:
        isatty = getattr(stream, "isatty", None)
        try:
            return bool(isatty()) if callable(isatty) else False
        except (OSError, ValueError):
            return False

    # -- context manager --------------------------------------------------------------
    def __enter__(self) -> Progress:
        if self._t0 is None:
            self._t0 = self._clock()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(failed=exc_type is not None)

    # -- public API ---------------------------------------------------------------------
    def step(self, label: str) -> _StepHandle:
        """Finish the running step (if any) and start a new one called ``label``.

        Returns a handle that can be used as a context manager to end the step on exit.
        Raises ``InputError`` when more than ``total_steps`` steps are started.
        """
        if not isinstance(label, str) or not label.strip():
            raise InputError("label", "must be a non-empty string")
        if self._current is not None:
            self._finish(self._current[0], failed=False)
        if self._count >= self.total_steps:
            raise InputError(
                "total_steps",
                f"is {self.total_steps}, but step {self._count + 1} ({label!r}) was started",
            )
        now = self._clock()
        if self._t0 is None:
            self._t0 = now
        self._count += 1
        self._current = (self._count, label, now)
        self._t_end = None
        self._write(self._prefix(self._count) + label + " ")
        return _StepHandle(self, self._count)

    def close(self, *, failed: bool = False) -> None:
        """End the running step (marked failed when ``failed``); idempotent."""
        if self._current is not None:
            self._finish(self._current[0], failed=failed)
        if self._t_end is None and self._t0 is not None:
            self._t_end = self._clock()

    @property
    def total_seconds(self) -> float:
        """Wall-clock seconds from the first step (or ``__enter__``) to the end so far."""
        if self._t0 is None:
            return 0.0
        end = self._t_end if self._t_end is not None else self._clock()
        return end - self._t0

    def summary(self) -> str:
        """A small plain-text table of step timings, ending with the total."""
        if not self.timings:
            return "no steps run"
        labels = [label.rstrip(" .…") for label, _ in self.timings]
        times = [format_duration(s) for _, s in self.timings]
        for i in self._failed:
            times[i - 1] += " (failed)"
        lw = max(max(len(s) for s in labels), len("total"))
        tw = max(len(s) for s in times)
        lines = []
        for k, (label, t) in enumerate(zip(labels, times), start=1):
            lines.append(f"[{k:>{self._width}d}] {label:<{lw}}  {t:>{tw}}")
        total = format_duration(self.total_seconds)
        lines.append(f"{'':>{self._width + 2}} {'total':<{lw}}  {total:>{tw}}")
        return "\n".join(lines)

    # -- internals ------------------------------------------------------------------------
    def _prefix(self, index: int) -> str:
        return f"[{index:>{self._width}d}/{self.total_steps}] "

    def _finish(self, index: int, *, failed: bool) -> None:
        if self._current is None or self._current[0] != index:
            return  # already finished (e.g. ended by the next step())
        _, label, start = self._current
        seconds = self._clock() - start
        self._current = None
        self.timings.append((label, seconds))
        if failed:
            self._failed.add(index)
        if self._count == self.total_steps or failed:
            self._t_end = self._clock()
        when = format_duration(seconds)
        tail = f"failed after {when}" if failed else f"({when})"
        if self._tty:
            self._write("\r\x1b[K" + self._prefix(index) + label + " " + tail + "\n")
        else:
            self._write(tail + "\n")

    def _write(self, text: str) -> None:
        if not self.enabled:
            return
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # closed pipe / stream: progress is best effort
            self.enabled = False
