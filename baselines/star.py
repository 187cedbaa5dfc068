"""StarPolicy: decentralised star formation by leafizations, with no root chosen in advance.

Rule (robot ``j``, from its own observation and memory only)
------------------------------------------------------------
Order the robots by the key ``key(v) = (deg(v), x_v, y_v)``, lexicographically. ``j`` never
sees positions, only relative ones, but ``key(k) > key(j)`` for a neighbour ``k`` is decided
by ``(deg_k, rel_x, rel_y) > (deg_j, 0, 0)`` with ``rel = p_k - p_j`` as observed; ``k``
observes exactly ``-rel`` (IEEE subtraction and the float32 rounding of the observation are
both sign-symmetric), so the two robots always agree: "``k`` beats ``j``" is antisymmetric, and
since it compares the instantaneous global keys it is even a total order on the robots,
evaluated locally (tested). No ids are used.

Call ``j`` an **end** when it is internal (``deg(j) >= 2``) and has exactly one internal
neighbour ``k``: a leaf of the subtree of internal robots. With ``slot_visibility=
"internal_first"`` (env v1) ``j`` knows whether it is one, since internal neighbours are shown
first: if it has no hidden neighbour or lists a leaf, it sees all of its internal ones.

**Peeling** (the default with ``"internal_first"``). An idle end ``j`` requests, if the mask
allows it, ``L(j, k)`` onto its internal neighbour ``k``, except on the last internal edge
(``k`` lists no other internal neighbour, so ``k`` is an end too), where only the end that ``k``
beats requests -- and after every two aborts there the roles swap, so that the other crowd
moves. Both ends count those aborts alike: they enter the last-edge state in the same step
(the commit that makes it is seen by both), and every operation there locks and frees both.
Every other robot waits. The robots an end's leafization re-attaches are its leaves, so no moved
robot has a link outside the operation.

**Winner rules** (``peel=False``; the only rules with ``slot_visibility="nearest"``, env v0,
where a robot with hidden neighbours cannot tell whether it is an end). An idle internal robot
``j`` requests, if the mask allows it:

1. ``L(j, k)`` onto the best (largest key) visible internal neighbour ``k`` that beats it, if
   there is one;
2. otherwise ``L(j, k)`` onto a visible internal neighbour ``k`` with ``deg(k) > K`` that
   might not see ``j``, since ``k`` may be unable to address ``j``. The test is the env's
   visibility rule read backwards: ``j`` is at least as far from ``k`` as every robot ``k``
   lists in its slots, and (with ``slot_visibility="internal_first"``) all of them are
   internal; both hold whenever ``j`` is among ``k``'s hidden neighbours;
3. only with ``slot_visibility="nearest"``: otherwise, if it has hidden neighbours, sees only
   leaves and its degree has not changed for ``probe_after`` steps, a *relocation* ``L(j, t)``
   onto its nearest leaf ``t`` (below).

Two waiting rules keep parallel leafizations from fighting over a chain (they only delay
requests, so the counts below are unchanged): a robot does not request a leafization that
would move a robot with a locked neighbour besides itself (``calm``: that neighbour may be
drawn the other way; a peeling request never does, its moved robots are leaves), and after its
own operation aborts it waits a random ``1..backoff`` steps from its own seeded generator before
asking again.

Leaves never act. Many robots request in the same step; the env accepts those whose involved
robots are disjoint, so leafizations run in parallel.

Why peeling, not the winner rules: the livelock it removes
----------------------------------------------------------
Under rule 1 a robot ``j`` with two or more internal neighbours re-attaches an internal robot
``p`` to ``k``; ``p`` keeps its links to robots outside the operation, which must follow it. On
uniformly random labelled trees at ``N = 120`` (default distances) this happens between two
hubs of 50 leaves joined by a chain ``H1 - a - p - b - H2``: ``a`` leafizes onto ``H1`` (moving
``p`` toward ``H1``), ``b`` onto ``H2`` (moving ``p`` toward ``H2``). Pending, ``p`` is drawn at
``v_max`` while its outside neighbour (``b``, resp. ``a``) follows more slowly, held by its hub;
their link is at ``R_range``, so the safety filter, which shrinks both endpoints of a stretching
link alike, halves and then zeroes the moves of ``p``, of that neighbour and of ``a`` for the
whole timeout. The operation aborts, the other one starts and freezes the same way, and they
alternate (``docs/baselines.md`` has the measurements); the hubs creep together only by what
the frozen chain drags them between aborts.

Peeling never moves a robot that has a link outside its operation: the moved robots are leaves
of ``j``, attached to nothing else. ``j`` and ``k`` are drawn together; ``k`` may be held by its
other links, and is then frozen, but the commit needs only the moved leaves within range of
``k``, and a leaf's straight path to ``k`` stays within ``R_range`` of ``j``'s start (both ends
are within ``R_range`` of it, and the disk is convex). So the chain freeze cannot occur. Aborts
that remain are crowding: the last merges of a large swarm at the default distances move a crowd
of leaves into the disk of ``k`` already full of ``k``'s own (``docs/baselines.md``).

Why it forms a star, with ``internal_nodes - 1`` committed operations
--------------------------------------------------------------------
Let ``I`` be the set of internal robots (``n >= 3``); the tree is a star iff ``|I| = 1``.

* **Every peeling or rule-1/2 commit lowers** ``|I|`` **by exactly one.** Only ``L(j, k)`` with
  ``j`` and ``k`` internal is requested. While it is pending ``j``, ``k`` and ``N_j`` are locked,
  so no other operation changes their links and it is still such a leafization when it commits.
  Its effect: ``j`` keeps only ``k`` (becomes a leaf); ``k`` gains ``deg(j) - 1`` neighbours and
  stays internal; every moved ``p`` trades ``j`` for ``k`` and keeps its degree. Aborts change
  nothing. So with no relocation the commits number exactly ``|I_0| - 1``: the lower bound
  ``internal_nodes - 1``, since any operation lowers only its initiator's degree (L, LT, SLT) or
  none below 2 (SL), and so removes at most one internal robot. A relocation leaves ``|I|``
  unchanged (``j`` becomes a leaf, ``t`` internal): ``committed = internal_nodes - 1 +
  relocations``.
* **Peeling always has a request to make while the tree is not a star.** Removing the leaves of
  a tree leaves a tree, so ``I`` induces a subtree, which has at least two leaves -- ends --
  when ``|I| >= 2``. If ``|I| >= 3`` an end's neighbour ``k`` has another internal neighbour,
  which ``k`` lists (internal first), so the end requests. If ``|I| = 2`` the two internal
  robots are ends of each other, exactly one of them is beaten, and since both hold the same
  abort count exactly one of them requests (the beaten one, or the other after a swap). A request is
  refused only while robots are locked, and is delayed only by the back-off; locks end
  (commit or abort) within ``op_timeout``. So the star forms unless the requests keep aborting,
  and an abort of a peeling request is not the chain freeze above (previous section).
* **The winner rules never stop early when an internal edge is visible from one side.** Take
  an internal edge ``(j, k)``, ``k`` beating ``j``: ``j`` requests if it sees ``k`` (rule 1;
  always so when ``deg(j) <= K``, and ``deg(j) > K`` forces ``deg(k) > K`` by the degree-first
  key); if ``k`` is hidden from ``j`` but ``k`` sees ``j``, then ``j`` lists only robots that rank
  before ``k`` and ``k`` requests by rule 2. With ``"internal_first"`` such an edge always
  exists: an end sees its internal neighbour.
* **The invisible edge (``slot_visibility="nearest"``, the v0 env).** There a robot with
  more than ``K`` neighbours sees only its ``K`` nearest. Two adjacent hubs of degree ``> K``,
  each with ``K`` leaves nearer than the other, cannot see their common edge, and no robot's
  observation shows it: such a hub is indistinguishable from the centre of a star with hidden
  leaves. Rules 1-2 then stall (hubs grow in parallel and meet). Rule 3 is the way out: a
  relocation drags every neighbour of ``j``, the hidden hub included, toward ``j`` and hands
  them to a robot that sees them differently; repeated, it often makes the edge visible, at one
  extra operation each, but not reliably in large swarms (``docs/baselines.md``). It never
  fires in an episode that terminates at the star (the star is met the moment it forms); in an
  env that does not terminate there, the centre relocates every ``probe_after`` quiet steps.
* **It stops at the star.** The centre of a star has only leaves as neighbours and leaves never
  act, so nothing is pending and the ``lambda2``/``max`` objective terminates the episode.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.base import DecentralisedPolicy, LocalView, Observation

__all__ = ["StarPolicy", "beats"]

#: Relative slack of the "might not see me" distance test (rule 2): generous on purpose, since a
#: needless rule-2 request only competes with the neighbour's own request.
_HIDDEN_SLACK = 1e-6


def beats(deg_k: int, rel_k: np.ndarray, deg_j: int) -> bool:
    """Whether neighbour ``k`` (degree ``deg_k``, at ``rel_k = p_k - p_j``) beats robot ``j``.

    ``(deg_k, rel_x, rel_y) > (deg_j, 0, 0)`` lexicographically; antisymmetric because ``k``
    evaluates the same test with ``-rel_k``.
    """
    if deg_k != deg_j:
        return deg_k > deg_j
    x, y = float(rel_k[0]), float(rel_k[1])
    return x > 0.0 or (x == 0.0 and y > 0.0)


class StarPolicy(DecentralisedPolicy):
    """Decentralised star formation by leafizations onto a locally winning internal neighbour.

    Parameters
    ----------
    max_neighbors : int
        ``K`` of the env.
    layout : ObservationLayout, optional
        The env's observation layout (``env.layout``).
    probe_after : int
        Quiet steps before a hub that sees only leaves but has hidden neighbours relocates
        (rule 3); ``>= 1``.
    slot_visibility : {"internal_first", "nearest"}
        The env's ``slot_visibility`` (a fact about the observation, like ``K``):
        :meth:`for_env` reads it from the env's config.
    backoff : int
        After its own operation aborts, a robot waits a random ``1..backoff`` steps (from its
        own generator, seeded by :meth:`reset`) before requesting again; ``0`` retries at once.
        Parallel leafizations along a chain pull its robots apart in opposite directions until
        the links are taut and every one of them times out; retrying in lock-step repeats that
        forever, random back-off breaks the tie (brooms and spiders,
        ``docs/structured_trees.md``). Default 10.
    calm : bool
        If true (default), a robot does not request a leafization that would move a robot with
        a locked neighbour besides itself (:meth:`tugged`): it waits for the other operation.
    peel : bool, optional
        Peeling (only ends act, module docstring) if true; the winner rules 1-3 if false.
        Default: peeling with ``slot_visibility="internal_first"``, where a robot knows whether
        it is an end, the winner rules with ``"nearest"``. Peeling needs ``"internal_first"``.

    Examples
    --------
    >>> from swarm_env.topology_v2 import parallel_env
    >>> env = parallel_env(n_robots=8, target="max", max_steps=400)
    >>> obs, _ = env.reset(seed=3)
    >>> policy = StarPolicy.for_env(env)
    >>> policy.reset()
    >>> while env.agents:
    ...     obs, *_ = env.step(policy.act(obs))
    >>> int(env.tree.degrees().max())
    7
    """

    name = "star"

    def __init__(
        self,
        *args: Any,
        probe_after: int = 10,
        slot_visibility: str = "internal_first",
        backoff: int = 10,
        calm: bool = True,
        peel: bool | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        if isinstance(probe_after, bool) or not isinstance(probe_after, int) or probe_after < 1:
            raise ValueError(f"probe_after must be an integer >= 1, got {probe_after!r}")
        if isinstance(backoff, bool) or not isinstance(backoff, int) or backoff < 0:
            raise ValueError(f"backoff must be an integer >= 0, got {backoff!r}")
        self.backoff = backoff
        self.calm = bool(calm)
        if slot_visibility not in ("internal_first", "nearest"):
            raise ValueError(
                f"slot_visibility must be 'internal_first' or 'nearest', got {slot_visibility!r}"
            )
        self.probe_after = probe_after
        self.slot_visibility = slot_visibility
        if peel is None:
            peel = slot_visibility == "internal_first"
        if not isinstance(peel, bool):
            raise ValueError(f"peel must be True, False or None, got {peel!r}")
        if peel and slot_visibility != "internal_first":
            raise ValueError(
                "peel=True needs slot_visibility='internal_first': with 'nearest' a robot with "
                "hidden neighbours cannot tell whether it is an end"
            )
        self.peel = peel

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> StarPolicy:
        """Build the policy from the env's space facts: ``K``, layout and visibility rule."""
        config = getattr(getattr(env, "unwrapped", env), "config", None)
        if config is None:
            raise TypeError(
                f"StarPolicy.for_env needs the swarm env (with .config), got {type(env).__name__};"
                " pass slot_visibility= explicitly to the constructor instead"
            )
        kwargs.setdefault("slot_visibility", config.slot_visibility)
        return super().for_env(env, **kwargs)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(max_neighbors={self.K}, "
            f"slot_visibility={self.slot_visibility!r}, peel={self.peel})"
        )

    def new_memory(self, agent: str) -> dict[str, Any]:
        return {"rng": self.robot_rng(agent)}

    def act_one(self, observation: Observation, memory: dict[str, Any]) -> int:
        v = self.view(observation)
        same_degree = memory.get("deg") == v.degree
        memory["deg"] = v.degree
        released = memory.get("locked", False) and not v.locked
        memory["locked"] = v.locked
        # Back-off: locked right after a request means it was (almost surely) accepted; freed
        # with the degree unchanged means it aborted (a commit makes the initiator a leaf).
        if v.locked:
            memory["mine"] = memory.get("mine", False) or memory.get("asked", False)
        else:
            if memory.get("mine", False) and same_degree and self.backoff:
                memory["wait"] = int(memory["rng"].integers(1, self.backoff + 1))
            memory["mine"] = False
        memory["asked"] = False
        if self.peel:
            # Aborts on the last internal edge, counted alike by both of its ends: they enter
            # that state in the same step, and every operation there locks and frees both.
            if self.last_edge(v) is None:
                memory["last_aborts"] = 0
            elif released and same_degree:
                memory["last_aborts"] = memory.get("last_aborts", 0) + 1
        if memory.get("wait", 0) > 0:
            memory["wait"] -= 1
            return 0
        slot = self.choose(v, memory.get("last_aborts", 0))
        if slot is not None:
            memory["quiet"] = 0
            if self.calm and self.tugged(v, slot):
                return 0
            action = self.codec.encode("L", slot)
            if v.mask[action]:
                memory["asked"] = True
                return action
            return 0
        # Rule 3: an idle hub with hidden neighbours that sees only leaves, unchanged for
        # `probe_after` steps, may have a hidden hub beside it; relocate to shuffle visibility.
        stuck = (
            self.slot_visibility == "nearest"
            and not v.locked
            and v.degree >= 2
            and v.hidden > 0
            and same_degree
            and not np.any(v.present & (v.nbr_degree >= 2))
        )
        memory["quiet"] = memory.get("quiet", 0) + 1 if stuck else 0
        if memory["quiet"] >= self.probe_after:
            probe = self.probe_slot(v)
            if probe is not None:
                action = self.codec.encode("L", probe)
                if v.mask[action]:
                    memory["quiet"] = 0
                    memory["asked"] = True
                    return action
        return 0

    def choose(self, v: LocalView, last_aborts: int = 0) -> int | None:
        """The neighbour slot to leafize onto by peeling or rules 1-2, or ``None``.

        ``last_aborts``: consecutive aborts on the last internal edge (peeling only).
        """
        if v.locked or v.degree < 2:
            return None
        internal = np.flatnonzero(v.present & (v.nbr_degree >= 2))
        if len(internal) == 0:
            return None
        if self.peel:
            return self.peel_slot(v, last_aborts)
        winners = [int(s) for s in internal if beats(int(v.nbr_degree[s]), v.rel[s], v.degree)]
        if winners:
            return self._best(v, winners)
        K = self.K
        suspects = []
        for s in internal:
            if v.nbr_degree[s] <= K or not v.hop2_present[s].all():
                continue
            if self.slot_visibility == "internal_first" and np.any(v.hop2_degree[s] < 2):
                continue  # k lists a leaf, so every internal neighbour of k, j too, is visible
            mine = float(np.hypot(*v.rel[s]))
            listed = np.hypot(*(v.hop2_rel[s] - v.rel[s]).T)
            if mine >= float(listed.max()) * (1.0 - _HIDDEN_SLACK):
                suspects.append(int(s))
        return self._best(v, suspects) if suspects else None

    @staticmethod
    def end_slot(v: LocalView) -> int | None:
        """Slot of ``j``'s only internal neighbour if ``j`` is an end, else ``None``.

        With internal neighbours listed first, ``j`` sees all of them once it has no hidden
        neighbour or lists a leaf.
        """
        if v.degree < 2:
            return None
        internal = np.flatnonzero(v.present & (v.nbr_degree >= 2))
        sees_all = v.hidden == 0 or bool(np.any(v.present & (v.nbr_degree == 1)))
        return int(internal[0]) if len(internal) == 1 and sees_all else None

    @classmethod
    def last_edge(cls, v: LocalView) -> int | None:
        """Slot of ``k`` if ``(j, k)`` is the last internal edge (both ends), else ``None``.

        ``k`` lists another internal neighbour iff it has one (internal first).
        """
        s = cls.end_slot(v)
        if s is None or np.any(v.hop2_present[s] & (v.hop2_degree[s] >= 2)):
            return None
        return s

    @classmethod
    def peel_slot(cls, v: LocalView, last_aborts: int = 0) -> int | None:
        """Slot of ``k`` if ``j`` is an end whose peeling ``L(j, k)`` is due, else ``None``.

        On the last internal edge the end that the other beats leafizes, and the roles swap
        after every two aborts there (``last_aborts``), so the other crowd moves instead.
        """
        s = cls.end_slot(v)
        if s is None:
            return None
        if cls.last_edge(v) is None:
            return s
        beaten = beats(int(v.nbr_degree[s]), v.rel[s], v.degree)
        return s if beaten != ((last_aborts // 2) % 2 == 1) else None

    @staticmethod
    def tugged(v: LocalView, slot: int) -> bool:
        """Whether ``L(j, slot)`` would move a robot that has a locked neighbour besides ``j``.

        That neighbour belongs to another pending operation, which may draw it away while this
        one draws the moved robot to ``k``: the link between them goes taut and both time out.
        """
        moved = v.present.copy()
        moved[slot] = False
        return bool(np.any(v.hop2_locked[moved] & v.hop2_present[moved]))

    @staticmethod
    def probe_slot(v: LocalView) -> int | None:
        """Slot of the nearest visible leaf (the relocation target of rule 3), or ``None``."""
        leaves = np.flatnonzero(v.present & (v.nbr_degree == 1))
        if len(leaves) == 0:
            return None
        return int(leaves[np.argmin(np.hypot(v.rel[leaves, 0], v.rel[leaves, 1]))])

    @staticmethod
    def _best(v: LocalView, slots: list[int]) -> int:
        """Slot of the largest key ``(degree, rel_x, rel_y)`` among ``slots``."""
        return max(
            slots, key=lambda s: (int(v.nbr_degree[s]), float(v.rel[s, 0]), float(v.rel[s, 1]))
        )
