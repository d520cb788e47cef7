"""Ctrl-C and SIGTERM on the command line: a run stops between two steps.

A ``KeyboardInterrupt`` raised by Python's own SIGINT handler lands wherever the
interpreter is, often inside a numba kernel or a callback into Python from one (the
pressure solve's), which numba then reports as a ``SystemError`` with the interrupt as
its context. The command line therefore installs :func:`handler` for SIGINT and SIGTERM:
while a step is running (:func:`stepping`), the first signal is noted and raised when the
step has ended, as ``KeyboardInterrupt`` (Ctrl-C) or :class:`Terminated` (SIGTERM); a
second one, or one outside a step, is raised at once. The runner holds the whole time loop
(steps and records) in :func:`stepping` and calls :func:`checkpoint` after each step and
each record: a handler that raises wherever the interpreter happens to be can be lost, as
7 of 130 SIGTERMs to a couette run were (the run went on stepping; 0 of 60 since): netCDF's
and numpy's C code run pending signal handlers themselves and may clear the error they
raise. The library itself
installs no handler: from Python, Ctrl-C behaves as Python's default does.
"""

from __future__ import annotations

import signal
from contextlib import contextmanager


class Terminated(KeyboardInterrupt):
    """SIGTERM (what a batch scheduler sends at its time limit), raised where Ctrl-C's
    interrupt would be, so that a run unwinds the same way: its history is consolidated
    and marked ``interrupted``."""


_steps = 0            # steps running (nested: a step inside a start-up step)
_pending = None       # the exception of a signal that came during a step


def handler(signum, frame):
    """The signal handler of the command line (see the module docstring)."""
    global _pending
    exc = Terminated if signum == signal.SIGTERM else KeyboardInterrupt
    if _steps > 0 and _pending is None:
        _pending = exc
        return
    _pending = None
    raise exc


@contextmanager
def stepping():
    """Mark a step: a signal that arrives during it is raised when it ends."""
    global _steps
    _steps += 1
    try:
        yield
    finally:
        _steps -= 1
        if _steps == 0:
            # also when the step failed: the interrupt is what the user asked for (the
            # failure stays in its context)
            checkpoint()


def interrupt_in(exc, depth=8):
    """The KeyboardInterrupt (or :class:`Terminated`) among ``exc`` and its causes and
    contexts, if any: numba hands an interrupt that lands inside it back wrapped in a
    ``SystemError``, maybe more than once."""
    seen = 0
    while exc is not None and seen < depth:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        exc = exc.__cause__ or exc.__context__
        seen += 1
    return None


def checkpoint():
    """Raise the signal noted since the last checkpoint, if any (a point between two steps
    where the run can unwind)."""
    global _pending
    if _pending is not None:
        exc, _pending = _pending, None
        raise exc
