"""SIGTERM handled like Ctrl-C, for the long-running commands (training, the benchmark).

Contract
--------
* Inside ``with stop_on_signals():`` SIGTERM raises :class:`Stop` (a ``KeyboardInterrupt``
  carrying the signal's name), and SIGINT raises ``KeyboardInterrupt`` even when the process was
  started with it ignored (a background job of a shell script), so both take the command's
  Ctrl-C path (save what is done, then stop). On leaving the block the previous handlers are
  back, so a signal during a final save does not cut it short with an exception.
* Outside the main thread signals are not ours to take: the block then changes nothing.
* No heavy imports (the benchmark uses it without torch).
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from typing import Any

__all__ = ["Stop", "stop_on_signals"]


class Stop(KeyboardInterrupt):
    """Raised in the main thread by SIGTERM, so that it takes the Ctrl-C path."""


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """See the module docstring."""

    def stop(signum: int, frame: Any) -> None:
        raise Stop(signal.Signals(signum).name)

    try:
        old = {
            signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
            signal.SIGTERM: signal.signal(signal.SIGTERM, stop),
        }
    except ValueError:  # not the main thread
        old = {}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
