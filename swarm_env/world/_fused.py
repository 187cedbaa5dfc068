"""The ``"fused"`` physics: several whole ticks in one compiled call.

Contract
--------
:func:`run_ticks` advances the world by up to ``max_ticks`` ticks of the same control law as
:meth:`swarm_env.world.controller.TreeController.command` followed by the tentative integration
``z + v * dt`` (per real component), entirely in numba, with no Python between ticks. It exists
for speed (training): the reference physics spends most of a small swarm's tick in the overhead
of a few dozen numpy calls.

**Not bit-identical to the reference physics.** The complex modulus, ``atan2`` and complex
products here are numba's (libm and plain multiply-adds), which differ in the last bit from the
numpy versions the reference computes them with (see :mod:`swarm_env.world._kernels`). A fused
trajectory therefore agrees with the reference to rounding over a tick and drifts apart over
long horizons, as a run on another CPU would; it is deterministic on a given machine. Everything
else is the reference's -- the terms, the bearing sort
(:func:`swarm_env.world._kernels.tree_terms` itself), the attraction and repulsion factors, the
two clips -- so the dynamics are the same; only sums may be associated differently.

Safety is never left to these numbers alone. A tick is kept only if every tree edge ends at most
``R_range * (1 - SAFETY_MARGIN)`` long and no candidate pair ends closer than ``r_collision * (1 +
SAFETY_MARGIN)``; the margin is far above the rounding difference of two moduli, so the world's
own check (numpy's modulus) passes on every kept tick. Otherwise the kernel stops *before* moving
(status ``FILTER``) with the commanded velocities in ``vel``, and the caller runs the reference
safety filter on them. The kernel also stops, having moved nothing more, when the bearing sort has
a tie (``TIE``: the caller runs one reference tick) and when the Verlet pair list must be rebuilt
(``REBUILD``); it stops after a tick in which a *watched* group of edges has become short enough
(``READY``: the environment commits an operation there). ``DONE``: all ``max_ticks`` ran.

Watched groups: edges ``watch[e] = (u, v)`` with group ``owner[e]`` in ``0 .. n_groups - 1``; a
group is ready when all its edges have ``dx * dx + dy * dy <= limit2`` -- the scheduler's commit
test, the same IEEE operations, so the kernel stops exactly where the scheduler will find the
operation ready.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from swarm_env.world import _kernels

__all__ = ["DONE", "FILTER", "READY", "REBUILD", "SAFETY_MARGIN", "TIE", "run_ticks", "watch_ready"]

#: Every ``max_ticks`` ticks ran.
DONE = 0
#: Stopped after a tick in which some watched group became ready.
READY = 1
#: Stopped before a tick: the pair list must be rebuilt first.
REBUILD = 2
#: Stopped before a tick: the bearing sort has a tie (run one reference tick).
TIE = 3
#: Stopped before moving: the tentative step needs the safety filter (velocities in ``vel``).
FILTER = 4

#: Relative margin of the kernel's own safety test (see the module docstring).
SAFETY_MARGIN = 1e-9


@njit(cache=True)
def _clip(out: NDArray[np.complex128], vmax: float) -> float:
    """Scale each entry down to modulus ``<= vmax`` (as the reference ``_clip``); return the
    largest modulus before clipping, capped at ``vmax``."""
    top = 0.0
    for i in range(out.size):
        s = math.hypot(out[i].real, out[i].imag)
        if s > top or s != s:
            top = s
        if s > vmax:
            out[i] = out[i] * (vmax / s)
    return min(top, vmax)


@njit(cache=True)
def run_ticks(
    z: NDArray[np.complex128],
    vel: NDArray[np.complex128],
    travel: NDArray[np.float64],
    max_ticks: int,
    hcat: NDArray[np.intp],
    h: int,
    hc: NDArray[np.intp],
    key_off: NDArray[np.float64],
    gbounds: NDArray[np.intp],
    prevnext: NDArray[np.intp],
    shift2: NDArray[np.float64],
    kw: NDArray[np.float64],
    twin: NDArray[np.intp],
    kt: NDArray[np.float64],
    floor: NDArray[np.float64],
    use_floor: bool,
    ha: NDArray[np.intp],
    au_off: NDArray[np.intp],
    acat: NDArray[np.intp],
    consts: NDArray[np.float64],
    pcat: NDArray[np.intp],
    ecat: NDArray[np.intp],
    vmax: float,
    dt: float,
    r_edge: float,
    r_pair: float,
    half_skin: float,
    watch: NDArray[np.int64],
    owner: NDArray[np.int64],
    n_groups: int,
    limit2: float,
    speed: NDArray[np.float64],
) -> tuple[int, int]:
    """Up to ``max_ticks`` ticks in place on ``z``; returns ``(status, ticks run)``.

    ``r_edge`` and ``r_pair`` are the margined bounds of the safety test, ``travel`` (one entry)
    the pair list's travel bound, ``speed[0]`` receives the last commanded top speed. See the
    module docstring for the statuses; the table arguments are the controller's.
    """
    n = z.size
    ma = au_off.size
    c = pcat.size // 2
    k_all = h + ma + c
    dist = np.empty(k_all)
    diff = np.empty(k_all, dtype=np.complex128)
    theta = np.empty(h)
    coef_f = np.empty(2 * h)
    berr = np.empty(h)
    order = np.empty(h, dtype=np.intp)
    keys = np.empty(h)
    frep = np.empty(c)
    new = np.empty(n, dtype=np.complex128)
    bad = np.empty(n_groups, dtype=np.bool_)
    e = ecat.size // 2
    zf = z.view(np.float64)
    ran = 0
    while ran < max_ticks:
        if travel[0] > half_skin:
            return REBUILD, ran
        # Offsets, as the reference's one gather: half-edges, attraction, pairs.
        for k in range(h):
            d = z[hcat[k]] - z[hcat[h + k]]
            diff[k] = d
            dist[k] = math.hypot(d.real, d.imag)
            theta[k] = math.atan2(d.imag, d.real)
        for t in range(ma):
            d = z[acat[t]] - z[au_off[t]]
            diff[h + t] = d
            dist[h + t] = math.hypot(d.real, d.imag)
        for j in range(c):
            d = z[pcat[j]] - z[pcat[c + j]]
            diff[h + ma + j] = d
            dist[h + ma + j] = math.hypot(d.real, d.imag)
        state = _kernels.tree_terms(
            dist, theta, key_off, gbounds, prevnext, shift2, kw, twin, kt, floor, use_floor,
            ha, h, ma, consts, coef_f, berr, order, keys, frep, False,
        )  # fmt: skip
        if state == _kernels.TIE:
            return TIE, ran
        for i in range(n):
            vel[i] = 0.0
        # Per-centre sums in half-edge order (the reference sums a group in the same order).
        for k in range(h):
            vel[hc[k]] += complex(coef_f[2 * k], coef_f[2 * k + 1]) * diff[k]
        for t in range(ma):
            vel[au_off[t]] += diff[h + t] * dist[h + t]
        if state & _kernels.REPULSION:
            _clip(vel, vmax)
            for j in range(c):
                dz = diff[h + ma + j] * frep[j]
                vel[pcat[j]] += dz
                vel[pcat[c + j]] -= dz
        top = _clip(vel, vmax)
        speed[0] = top
        # Tentative step and the margined safety test.
        for i in range(n):
            new[i] = complex(zf[2 * i] + vel[i].real * dt, zf[2 * i + 1] + vel[i].imag * dt)
        for q in range(e):
            d = new[ecat[q]] - new[ecat[e + q]]
            if not math.hypot(d.real, d.imag) <= r_edge:
                return FILTER, ran
        for j in range(c):
            d = new[pcat[j]] - new[pcat[c + j]]
            if not math.hypot(d.real, d.imag) >= r_pair:
                return FILTER, ran
        for i in range(n):
            z[i] = new[i]
        travel[0] += top * dt
        ran += 1
        if n_groups:
            for g in range(n_groups):
                bad[g] = False
            for w in range(watch.shape[0]):
                dx = zf[2 * watch[w, 0]] - zf[2 * watch[w, 1]]
                dy = zf[2 * watch[w, 0] + 1] - zf[2 * watch[w, 1] + 1]
                if dx * dx + dy * dy > limit2:
                    bad[owner[w]] = True
            for g in range(n_groups):
                if not bad[g]:
                    return READY, ran
    return DONE, ran


def watch_ready(
    positions: NDArray[np.float64],
    watch: NDArray[np.int64],
    owner: NDArray[np.int64],
    n_groups: int,
    limit2: float,
) -> bool:
    """Whether some watched group is ready at ``positions`` (``(N, 2)``), as the kernel tests."""
    if not n_groups:
        return False
    d = positions[watch[:, 0]] - positions[watch[:, 1]]
    too_long = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] > limit2
    return bool((np.bincount(owner[too_long], minlength=n_groups) == 0).any())

