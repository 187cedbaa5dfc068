"""SIGTERM handled like Ctrl-C, for the long-running commands (training, the benchmark).

Contract
--------
* Inside ``with stop_on_signals():`` SIGTERM raises :class:`Stop` (a ``KeyboardInterrupt``
  carrying the signal's name), and SIGINT raises ``KeyboardInterrupt`` even when the process was
  started with it ignored (a background job of a shell script), so both take the command's
  Ctrl-C path (save what is done, then stop). On leaving the block the previous handlers are
  back, so a signal during a final save does not cut it short with an exception.
* A handler's exception is lost when the signal arrives while Python runs a finaliser
  (``__del__``, a weakref callback: Python prints "Exception ignored in ..." and goes on), and
  an interrupt raised inside numpy can come out as another exception; so each handled signal
  is also recorded, and :func:`raise_pending` raises it again at a safe point (training calls
  it every step, the benchmark after each episode and when an episode raised), so a stop is
  never lost. Entering and leaving the block clears the record.
* A signal that arrives while numba or llvmlite code is on the stack (numba loads a kernel from
  its cache, or compiles it, on the first call of each signature) is only recorded, not raised
  there: an exception in the middle of numba's loader leaves its state half-built, and the
  process then dies of a segfault or a double free, or a kernel returns "a result with an
  exception set" (seen about 1 run in 15 when SIGTERM came in the first step of training).
  The stop is raised at the next safe point instead.
* Outside the main thread signals are not ours to take: the block then changes nothing.
* No heavy imports (the benchmark uses it without torch).
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from typing import Any

__all__ = ["Stop", "raise_pending", "stop_on_signals"]

#: The signals taken inside the current block, in order (see the module docstring).
_pending: list[int] = []


class Stop(KeyboardInterrupt):
    """Raised in the main thread by SIGTERM, so that it takes the Ctrl-C path."""


def _interrupt(signum: int) -> KeyboardInterrupt:
    if signum == signal.SIGINT:
        return KeyboardInterrupt()
    return Stop(signal.Signals(signum).name)


#: Modules in which an exception must not be raised (see the module docstring).
_UNSAFE = ("numba", "llvmlite")


def _in_unsafe_code(frame: Any) -> bool:
    while frame is not None:
        name = frame.f_globals.get("__name__", "")
        if name.partition(".")[0] in _UNSAFE:
            return True
        frame = frame.f_back
    return False


def raise_pending() -> None:
    """Raise the interrupt of a signal taken inside the block whose exception was lost (module
    docstring); nothing if none was taken."""
    if _pending:
        raise _interrupt(_pending[-1])


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """See the module docstring."""

    def stop(signum: int, frame: Any) -> None:
        _pending.append(signum)
        if not _in_unsafe_code(frame):
            raise _interrupt(signum)

    try:
        old = {
            signal.SIGINT: signal.signal(signal.SIGINT, stop),
            signal.SIGTERM: signal.signal(signal.SIGTERM, stop),
        }
    except ValueError:  # not the main thread
        old = {}
    _pending.clear()
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        _pending.clear()
