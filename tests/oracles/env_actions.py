"""Oracle for :meth:`swarm_env.env.actions.ActionCodec.masks`: the legality rule by brute force.

Each action is turned into its topology operation and asked: ``Operation.check`` passes, every
robot of ``Operation.involved`` is free, and (the action space's own rule) SLT moves a branch of
at least two nodes, since LT moves leaves.
"""

from __future__ import annotations

import numpy as np

from swarm_env.env.actions import SLT, ActionCodec
from swarm_env.topology.errors import InvalidOperationError
from swarm_env.topology.tree import Tree


def masks(codec: ActionCodec, tree: Tree, slots: np.ndarray, locked: np.ndarray) -> np.ndarray:
    """``(N, n_actions)`` int8: 1 where robot ``j``'s action would be accepted on ``tree``."""
    n = tree.n
    out = np.zeros((n, codec.n_actions), np.int8)
    for j in range(n):
        out[j, 0] = 1
        for a in range(1, codec.n_actions):
            try:
                op = codec.to_operation(j, a, slots[j], n)
            except ValueError:  # empty slot
                continue
            try:
                op.check(tree)
            except InvalidOperationError:
                continue
            if codec.kind[a] == SLT and tree.degree(op.l) < 2:
                continue
            if not any(locked[x] for x in op.involved(tree)):
                out[j, a] = 1
    return out
