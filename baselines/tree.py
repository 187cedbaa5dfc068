"""TreePolicy: a decentralised executor that builds any target tree, top-down.

What each robot knows and uses
------------------------------
* **The target, once.** Before the episode every robot is told the same rooted target tree
  (a one-time broadcast: a :class:`~swarm_env.topology.tree.Tree` or Prüfer sequence plus the
  root; default root: the target's centre, lowest label on ties). A robot reads from it its
  own target parent and, for routing, target paths (below). The target is static knowledge,
  not a view of the current tree.
* **Its own label and its own memory.** Robot ``robot_i`` has label ``i`` and one bit of
  memory that matters, ``settled`` (below).
* **Its 2-hop observation**, as the env gives it (degrees, locks, relative positions, mask).
* **The one extra piece of communication: a 1-hop beacon.** Observations carry no ids, so a
  robot cannot tell which robot sits in which neighbour slot. Every step every robot
  broadcasts a beacon ``(label, settled)``; a robot hears the beacons of the robots within
  ``R_range`` together with their relative positions (a range-and-bearing sensor, as ARGoS's
  ``range_and_bearing`` device gives real robots) and matches each of its visible slots to the
  beacon heard at that slot's observed relative position. So a robot knows the label and the
  ``settled`` bit of each of its *visible tree neighbours* and nothing about 2-hop robots
  besides what the observation already shows.

  The beacon is simulated by :class:`BeaconChannel`, the only place where the policy touches
  the env: it reads the robots' world positions (``env.positions``) and ``R_range`` to produce,
  for each robot, the beacons it hears and their relative positions -- what the sensor would
  measure. The slot-to-label match is done from the *observation's* relative positions
  (:func:`match_slots`); the env's tree, slots, locks and pending operations are never read.
  Through the :class:`~baselines.base.Policy` protocol alone (observations only) it cannot be
  done: a robot hidden behind a hub's ``K`` slots is absent from the hub's observation, so an
  echo of relative positions between observations would leave that link unlabelled, while a
  radio beacon is heard regardless of slot visibility.

The rule (robot ``x``; ``par*`` the target parent, ``r`` the root)
----------------------------------------------------------------
**Settled.** ``r`` is settled from the start; any other robot becomes settled the step it sees
``par*(x)`` in a slot with the ``settled`` bit set in its beacon, and stays settled. Let ``S``
be the settled robots. Nothing below ever removes an edge ``(x, par*(x))`` of a settled ``x``
(checked per rule), so ``S`` only grows, a settled robot really is joined to ``r`` by target
edges, ``S`` induces a subtree of both the current and the target tree, and two adjacent
settled robots are target-adjacent (another edge would close a cycle through ``S``). A
neighbour ``w`` of a settled ``u`` that is neither ``par*(u)`` nor a target child of ``u`` is
*wrong* at ``u``; it is unsettled.

A free robot requests at most one action, only if the mask allows it:

1. **Route (settled ``u``).** For a visible wrong *leaf* ``w``, let ``h`` be the next robot
   after ``u`` on the target path from ``u`` to ``par*(w)``. ``h`` is ``par*(u)`` (always
   adjacent and settled) or a target child of ``u``, which is usable only if it is a visible
   neighbour (then it is settled). ``u`` requests ``LT(w, u, h)``; if ``h`` is a child of ``u``
   not yet adjacent, ``w`` is *parked* at ``u`` and waits. Wrong neighbours that are not leaves
   are left to rule 2.
2. **Peel (unsettled ``w`` with a settled neighbour ``u``, ``deg(w) >= 2``).** ``w`` requests
   ``L(w, u)``: every other neighbour of ``w`` (with its branch) is re-attached to ``u`` and
   ``w`` becomes a leaf of ``u``. (If ``par*(w) = u``, ``w`` is settled and does not peel.)
   ``u`` is unique: two settled neighbours would close a cycle through ``S``.
3. Everyone else (unsettled robots without a settled neighbour, settled robots with nothing
   to route) does nothing; the target, once reached, is left alone.

Only ``L`` and ``LT`` are used. Edges removed: ``L(w, u)`` removes ``(w, p)`` for ``p != u``,
``LT(w, u, h)`` removes ``(w, u)``, all with an unsettled endpoint (``p`` is unsettled: a
settled ``p`` beside ``w`` and ``u`` would close a cycle through ``S``), so no settled edge.

Why it reaches the target (progress and liveness)
-------------------------------------------------
*Progress.* For an unsettled ``x`` let ``d(x) >= 1`` be its tree distance to ``S`` and, for an
unsettled leaf ``w`` of a settled ``u``, ``ψ(w)`` the target distance from ``u`` to ``a(w)``,
the deepest settled robot on the target path from ``r`` to ``par*(w)`` (the target path from
``u`` to ``a(w)`` runs inside ``S``, so routing can follow it hop by hop). A committed peel
lowers ``D = Σ d`` by at least one (every robot beyond ``w`` comes one hop nearer ``S``; ``w``
stays at distance 1) and ``|S|`` does not fall; a committed route keeps ``D`` and lowers
``Ψ = Σ ψ`` by one. So every commit strictly decreases ``(-|S|, D, Ψ)`` lexicographically,
which is bounded below: there are finitely many commits. Aborted or refused requests change no
link (the env's locks keep an accepted request the same operation until it commits, so the
case analysis above holds when it commits).

*Liveness.* Suppose the tree is not the target, so ``S != V`` (all settled means every robot
is adjacent to its target parent: ``N - 1`` target edges, the target). If an unsettled robot
with a settled neighbour is internal, it peels. Otherwise every unsettled robot is a leaf of a
settled one (an unsettled robot farther away would sit in a branch whose first robot is
internal). Take an unsettled ``x`` of least target depth: ``par*(x)`` is settled, so
``a(x) = par*(x)``; if ``x`` were parked it would hang off ``par*(x)`` and be settled. So some
leaf is routable. Requests are refused only while robots are locked, and every lock ends (commit
or abort) within ``op_timeout``; a robot whose operation aborts waits a random ``1..backoff``
steps (its own seeded generator) before asking again, which breaks lock-step repeats. The
argument needs the robots named to be visible: a robot with more than ``K`` neighbours sees
only ``K`` (internal ones first); the sweep in ``docs/baselines.md`` measures whether that
bites (a settled hub with parked leaves can hide a routable leaf until its degree falls).

Cost: at most one peel per robot beyond the settled part per layer it is peeled through, and
one route hop per target edge on a robot's way; the settled robots route in parallel.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from baselines.base import DecentralisedPolicy, Observation
from swarm_env.topology.prufer import tree_from_prufer
from swarm_env.topology.tree import Tree

__all__ = ["BeaconChannel", "TargetRouting", "TreePolicy", "match_slots"]

#: Largest mismatch (units of R_range) between a slot's observed relative position and the
#: sensed one of the beacon it is matched to: the observation is rounded once to float32
#: (relative error 6e-8 on values <= 1), robots never come closer than their collision distance.
_MATCH_TOL = 1e-5


def resolve_rooted_target(target: Any, root: int | None) -> tuple[Tree, int]:
    """``(tree, root)`` of a target given as a Tree or a Prüfer sequence; ``root`` defaults to
    the centre of the tree (lowest label on ties)."""
    if isinstance(target, Tree):
        tree = target
    elif isinstance(target, Sequence | np.ndarray) and not isinstance(target, str):
        tree = tree_from_prufer(list(target))
    else:
        raise TypeError(
            f"target must be a Tree or a Prüfer sequence, got {type(target).__name__}"
        )
    if root is None:
        return tree, centre(tree)
    if isinstance(root, bool) or not isinstance(root, int | np.integer) or not 0 <= root < tree.n:
        raise ValueError(f"root = {root!r} is invalid: must be a robot label in 0..{tree.n - 1}")
    return tree, int(root)


def centre(tree: Tree) -> int:
    """A centre of ``tree`` (a robot of least eccentricity; the lower label of two)."""
    n = tree.n
    deg = [tree.degree(i) for i in range(n)]
    layer = [i for i in range(n) if deg[i] <= 1]
    left = n
    while left > 2:
        left -= len(layer)
        nxt = []
        for u in layer:
            for w in tree.neighbors(u):
                deg[w] -= 1
                if deg[w] == 1:
                    nxt.append(w)
        layer = nxt
    return min(layer)


class TargetRouting:
    """The rooted target as every robot holds it: parents, depths and next hops.

    Attributes
    ----------
    tree : Tree
    root : int
    parent : list[int]
        ``parent[root] == -1``.
    """

    def __init__(self, tree: Tree, root: int) -> None:
        n = tree.n
        self.tree, self.root, self.n = tree, root, n
        parent = [-1] * n
        depth = [0] * n
        order = [root]
        seen = [False] * n
        seen[root] = True
        for u in order:
            for w in tree.neighbors(u):
                if not seen[w]:
                    seen[w] = True
                    parent[w] = u
                    depth[w] = depth[u] + 1
                    order.append(w)
        self.parent, self.depth = parent, depth

    def is_ancestor(self, u: int, z: int) -> bool:
        """Whether ``u`` is a proper target ancestor of ``z``."""
        x = z
        while self.depth[x] > self.depth[u]:
            x = self.parent[x]
        return x == u and u != z

    def next_hop(self, u: int, z: int) -> int:
        """The robot after ``u`` on the target path from ``u`` to ``z != u``."""
        du = self.depth[u]
        x = z
        while self.depth[x] > du + 1:
            x = self.parent[x]
        if self.depth[x] == du + 1 and self.parent[x] == u:
            return x
        return self.parent[u]


class BeaconChannel:
    """The 1-hop beacon (module docstring): who hears whom, at which relative position.

    Built from an env, it reads only ``env.positions`` (each call) and ``env.config.R_range``:
    the physics of a range-and-bearing sensor, not the tree.
    """

    def __init__(self, env: Any) -> None:
        base = getattr(env, "unwrapped", env)
        self._env = base
        self.R_range = float(base.config.R_range)

    def heard(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rel, in_range)``: ``rel[j, k] = (p_k - p_j) / R_range`` and whether ``j`` hears
        ``k`` (within ``R_range``, ``k != j``)."""
        p = np.asarray(self._env.positions, dtype=np.float64)
        rel = (p[None, :, :] - p[:, None, :]) / self.R_range
        dist = np.hypot(rel[..., 0], rel[..., 1])
        in_range = dist <= 1.0 + 1e-9
        np.fill_diagonal(in_range, False)
        return rel, in_range


def match_slots(
    present: np.ndarray, rel_obs: np.ndarray, rel_heard: np.ndarray, heard: np.ndarray
) -> np.ndarray:
    """Sender of the beacon heard at each visible slot's observed relative position.

    ``present (K,)`` and ``rel_obs (K, 2)`` come from one robot's observation; ``rel_heard
    (N, 2)`` and ``heard (N,)`` are what that robot's sensor measures. Returns ``(K,)`` labels,
    ``-1`` for an empty slot or where no single beacon lies within ``_MATCH_TOL``.
    """
    out = np.full(len(present), -1, np.int64)
    idx = np.flatnonzero(heard)
    if len(idx) == 0:
        return out
    cand = rel_heard[idx]
    for s in np.flatnonzero(present):
        err = np.abs(cand - rel_obs[s]).max(axis=1)
        close = np.flatnonzero(err <= _MATCH_TOL)
        if len(close) == 1:
            out[s] = idx[close[0]]
    return out


class TreePolicy(DecentralisedPolicy):
    """Decentralised construction of a rooted target tree (see the module).

    Parameters
    ----------
    max_neighbors : int
        ``K`` of the env.
    target : Tree or Prüfer sequence
        The target tree, broadcast once to every robot.
    root : int, optional
        The target's root (default: its centre).
    channel : BeaconChannel
        The simulated 1-hop beacon (:meth:`for_env` builds it from the env).
    layout : ObservationLayout, optional
    backoff : int
        After its own operation aborts, a robot waits a random ``1..backoff`` steps; ``>= 0``.
    """

    name = "tree"

    def __init__(
        self,
        max_neighbors: int,
        target: Any,
        channel: BeaconChannel,
        root: int | None = None,
        backoff: int = 6,
        **kwargs: Any,
    ) -> None:
        super().__init__(max_neighbors, **kwargs)
        if isinstance(backoff, bool) or not isinstance(backoff, int) or backoff < 0:
            raise ValueError(f"backoff must be an integer >= 0, got {backoff!r}")
        if not hasattr(channel, "heard"):
            raise TypeError(f"channel must be a BeaconChannel, got {type(channel).__name__}")
        tree, root = resolve_rooted_target(target, root)
        self.target = tree
        self.routing = TargetRouting(tree, root)
        self.channel = channel
        self.backoff = backoff

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> TreePolicy:
        """The policy for ``env``: its ``K`` and layout, and a :class:`BeaconChannel` on it
        (the only use of the env; ``target=`` is required)."""
        if "target" not in kwargs:
            raise TypeError("TreePolicy.for_env needs target= (a Tree or a Prüfer sequence)")
        kwargs.setdefault("channel", BeaconChannel(env))
        policy = super().for_env(env, **kwargs)
        n = len(getattr(env, "possible_agents", ()))
        if n != policy.target.n:
            raise ValueError(f"the target has {policy.target.n} nodes but the env has {n} robots")
        return policy

    def __repr__(self) -> str:
        return f"TreePolicy(max_neighbors={self.K}, n={self.target.n}, root={self.routing.root})"

    def new_memory(self, agent: str) -> dict[str, Any]:
        label = _label(agent)
        if not 0 <= label < self.target.n:
            raise ValueError(
                f"agent {agent!r} has label {label}, outside the target's 0..{self.target.n - 1}"
            )
        return {
            "label": label,
            "settled": label == self.routing.root,
            "rng": self.robot_rng(agent),
            "wait": 0,
            "asked": False,
            "mine": False,
            "nbrs": frozenset(),
            "kin": frozenset(),
            "attached": False,
        }

    # ------------------------------------------------------------------ the step
    def act(self, observations: Mapping[str, Observation]) -> dict[str, int]:
        """Deliver this step's beacons to every robot's memory, then run :meth:`act_one`."""
        rel, in_range = self.channel.heard()
        mems = {a: self.memory(a) for a in observations}
        n = self.target.n
        bits = np.zeros(n, bool)
        attached = np.zeros(n, bool)
        kin: list[frozenset[int]] = [frozenset()] * n
        for m in self._memory.values():
            bits[m["label"]] = m["settled"]
            attached[m["label"]] = m["attached"]
            kin[m["label"]] = m["kin"]
        lay = self.layout
        for a, obs in observations.items():
            m = mems[a]
            j = m["label"]
            vec = np.asarray(obs["observation"])
            present = lay.get(vec, "nbr_present") > 0.5
            rel_obs = lay.get(vec, "nbr_rel_pos").astype(np.float64)
            labels = match_slots(present, rel_obs, rel[j], in_range[j])
            safe = np.maximum(labels, 0)
            m["inbox"] = (
                labels,
                np.where(labels >= 0, bits[safe], False),
                [kin[x] if x >= 0 else frozenset() for x in labels.tolist()],
                np.where(labels >= 0, attached[safe], False),
            )
        return {a: int(self.act_one(o, mems[a])) for a, o in observations.items()}

    def act_one(self, observation: Observation, memory: dict[str, Any]) -> int:
        v = self.view(observation)
        labels, bits, kin, attached = memory["inbox"]
        me = memory["label"]
        par = self.routing.parent
        if not memory["settled"]:
            memory["settled"] = bool(np.any((labels == par[me]) & bits))
        memory["attached"] = not memory["settled"] and bool(np.any(bits))
        if memory["settled"]:
            # Relayed in the next beacon: my target neighbours in my slots (all settled).
            memory["kin"] = frozenset(
                x for x in labels.tolist() if x >= 0 and (x == par[me] or par[x] == me)
            )
        # Back-off after an abort: locked after a request means accepted; freed with the same
        # degree and neighbours means it aborted (a commit changes the initiator's neighbours).
        nbrs = frozenset(labels.tolist())
        if v.locked:
            memory["mine"] = memory["mine"] or memory["asked"]
        else:
            if memory["mine"] and memory["nbrs"] == nbrs and self.backoff:
                memory["wait"] = int(memory["rng"].integers(1, self.backoff + 1))
            memory["mine"] = False
        memory["asked"] = False
        memory["nbrs"] = nbrs
        if v.locked:
            return 0
        if memory["wait"] > 0:
            memory["wait"] -= 1
            return 0
        for action in self._candidates(v, me, labels, bits, kin, attached, memory["settled"]):
            if v.mask[action]:
                memory["asked"] = True
                return action
        return 0

    def _transfer(self, v: Any, s: int, t: int) -> int:
        """``T(slot s, me, slot t)``: ``LT`` for a leaf, ``SLT`` for a branch."""
        return self.codec.encode("LT" if v.nbr_degree[s] == 1 else "SLT", s, t)

    def _candidates(
        self,
        v: Any,
        me: int,
        labels: np.ndarray,
        bits: np.ndarray,
        kin: list[frozenset[int]],
        attached: np.ndarray,
        settled: bool,
    ) -> list[int]:
        """The actions robot ``me`` would take, best first (rules A, B, E, C of the module)."""
        par = self.routing.parent
        seen = [(s, int(x)) for s, x in enumerate(labels.tolist()) if x >= 0]
        where = {x: s for s, x in seen}
        out: list[int] = []
        # A. hand-over: two neighbours x, y with par*(x) = y are joined, over a non-target edge.
        for s, x in seen:
            t = where.get(par[x])
            if t is None:
                continue
            y = par[x]
            if par[me] != x:
                out.append(self._transfer(v, s, t))  # (x, me) is not a target edge
            elif par[y] != me and par[me] != y:
                out.append(self._transfer(v, t, s))  # move y onto x instead
        if out:
            return out

        def target_edge(x: int) -> bool:
            return par[x] == me or par[me] == x

        wrong = [(s, x) for s, x in seen if not target_edge(x)]
        if settled:
            # B. route a wrong neighbour (with its branch) one hop toward its target place.
            waiting: dict[int, list[int]] = {}
            for s, w in wrong:
                h = self.routing.next_hop(me, w)
                t = where.get(h)
                if t is not None:
                    out.append(self._transfer(v, s, t))
                else:
                    waiting.setdefault(h, []).append(s)
            if v.hidden and not out:
                # S. a hub that cannot see all its neighbours stacks a waiting robot on another
                # one (waiting for the same child first), to bring a hidden neighbour into view.
                flat = [s for group in waiting.values() for s in group]
                for group in waiting.values():
                    for s in sorted(group, key=lambda s: int(v.nbr_degree[s])):
                        same = [t for t in group if t != s]
                        other = [t for t in flat if t != s and t not in group]
                        out.extend(self._transfer(v, s, t) for t in same + other)
            return out
        up = where.get(par[me]) if par[me] >= 0 else None
        if up is not None:
            # E. lift: hand every non-target neighbour to my target parent.
            return [self._transfer(v, s, up) for s, _x in wrong]
        if not bits.any():
            # P. pull: a piece top beside an attached robot (a neighbour of a settled one) hands
            # it its other non-target neighbours, toward the settled part.
            for t in np.flatnonzero(attached).tolist():
                return [self._transfer(v, s, t) for s, _x in wrong if s != t]
            return out
        # C. peel: a piece top beside a settled target ancestor u hands it the neighbours u can
        # route at once, and branches while u has room; waiting leaves stay with me.
        for t in np.flatnonzero(bits).tolist():
            u = int(labels[t])
            if not self.routing.is_ancestor(u, me):
                continue
            room = int(v.nbr_degree[t]) < self.K
            for s, x in wrong:
                if x == u:
                    continue
                h = self.routing.next_hop(u, x)
                if h == par[u] or h in kin[t] or (room and v.nbr_degree[s] >= 2):
                    out.append(self._transfer(v, s, t))
            return out
        return out


def _label(agent: str) -> int:
    prefix, _, index = agent.rpartition("_")
    if prefix != "robot" or not index.isdigit():
        raise ValueError(f"agent name {agent!r} is not of the form 'robot_<label>'")
    return int(index)
