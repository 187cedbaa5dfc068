"""Oracle for :mod:`swarm_env.topology.spectral`: the dense Laplacian spectrum by ``eigvalsh``.

Slow (O(n³)) and obviously correct; its own error is about ``ε ‖L‖ / λ2`` relative, so tests
compare the kernel with it at a stated tolerance and check the small-λ2 end on closed forms.
"""

from __future__ import annotations

import numpy as np

from swarm_env.topology.tree import Tree


def laplacian(t: Tree) -> np.ndarray:
    """Dense ``L = D - A`` of a tree."""
    lap = np.zeros((t.n, t.n))
    for u, v in t.edges():
        lap[u, v] = lap[v, u] = -1.0
    lap[np.diag_indices(t.n)] = t.degrees()
    return lap


def spectrum(t: Tree) -> np.ndarray:
    """The Laplacian eigenvalues, ascending; ``spectrum(t)[1]`` is λ2."""
    return np.linalg.eigvalsh(laplacian(t))


def inertia(t: Tree, x: float, tol: float) -> tuple[int, int, int]:
    """``(#eig < x, #eig == x, #eig > x)``, eigenvalues within ``tol`` of ``x`` counted as equal."""
    ev = spectrum(t)
    below = int(np.count_nonzero(ev < x - tol))
    at = int(np.count_nonzero(np.abs(ev - x) <= tol))
    return below, at, t.n - below - at
