"""Oracles for the scheduler's compiled per-tick loops (:mod:`swarm_env.env.scheduler`)."""

from __future__ import annotations

import numpy as np


def commit_check(
    positions: np.ndarray,
    added: np.ndarray,
    owner: np.ndarray,
    start: np.ndarray,
    tick: int,
    timeout: int,
    limit2: float,
) -> tuple[bool, np.ndarray]:
    """``(any ready or timed out, ready)``: operation ``p`` is ready when every added edge
    ``e`` with ``owner[e] == p`` has squared length ``<= limit2``."""
    d = positions[added[:, 0]] - positions[added[:, 1]]
    too_long = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] > limit2
    ready = np.array([not too_long[owner == p].any() for p in range(len(start))], bool)
    return bool(ready.any() or ((tick - start) >= timeout).any()), ready


def drop_rows(
    keep: np.ndarray, rows: np.ndarray, owner: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The rows whose operation is kept, in order, each owner renumbered to its operation's
    rank among the kept ones."""
    kept_ops = np.flatnonzero(keep)
    sel = keep[owner]
    return rows[sel].reshape(-1, 2), np.searchsorted(kept_ops, owner[sel]).astype(np.int64)
