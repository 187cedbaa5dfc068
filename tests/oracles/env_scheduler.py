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
    """``(any ready or timed out, state)``: operation ``p`` is ready (1) when every added edge
    ``e`` with ``owner[e] == p`` has squared length ``<= limit2``, else due (2) when
    ``tick - start[p] >= timeout``, else kept (0)."""
    d = positions[added[:, 0]] - positions[added[:, 1]]
    too_long = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] > limit2
    ready = np.array([not too_long[owner == p].any() for p in range(len(start))], bool)
    state = np.where(ready, 1, np.where(tick - start >= timeout, 2, 0)).astype(np.int64)
    return bool((state != 0).any()), state


def keep_rows(
    state: np.ndarray, rows: np.ndarray, owner: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows whose operation is kept (``state == 0``), in order, each owner renumbered to
    its operation's rank among the kept ones; then the rows of the committed ones (1)."""
    keep = state == 0
    kept_ops = np.flatnonzero(keep)
    sel = keep[owner]
    renumbered = np.searchsorted(kept_ops, owner[sel]).astype(np.int64)
    return rows[sel].reshape(-1, 2), renumbered, rows[state[owner] == 1].reshape(-1, 2)
