"""The optional numba accelerator, imported once for every module that has compiled kernels.

numba is an extra (``pip install swarmtopo[fast]``): every kernel also runs on numpy, and the
tests check that both paths agree. ``HAVE_NUMBA`` says whether numba imported; ``njit`` is
numba's decorator, or ``None`` without numba.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["HAVE_NUMBA", "njit", "resolve_backend"]

njit: Callable[..., Any] | None
try:
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is absent
    njit = None
    HAVE_NUMBA = False


def resolve_backend(backend: str, have_numba: bool) -> str:
    """``"auto"`` → ``"numba"`` if ``have_numba`` else ``"numpy"``; the others as given.

    ``have_numba`` is passed by the caller (its module's ``HAVE_NUMBA``), so a module can be
    run as if numba were absent.

    Raises
    ------
    RuntimeError
        ``"numba"`` requested while numba is not importable.
    ValueError
        Any other name.
    """
    if backend == "auto":
        return "numba" if have_numba else "numpy"
    if backend == "numba":
        if not have_numba:
            raise RuntimeError("backend='numba' requested but numba is not importable")
        return backend
    if backend == "numpy":
        return backend
    raise ValueError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
