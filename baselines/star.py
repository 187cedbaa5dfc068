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

An idle internal robot ``j`` (``deg(j) >= 2``, not locked) requests, if the mask allows it:

1. the leafization ``L(j, k)`` onto the best (largest key) visible internal neighbour ``k``
   that beats it, if there is one;
2. otherwise ``L(j, k)`` onto a visible internal neighbour ``k`` with ``deg(k) > K`` that
   might not see ``j``, since ``k`` may be unable to address ``j``. The test is the env's
   visibility rule read backwards: ``j`` is at least as far from ``k`` as every robot ``k``
   lists in its slots, and (with ``slot_visibility="internal_first"``) all of them are
   internal; both hold whenever ``j`` is among ``k``'s hidden neighbours;
3. only with ``slot_visibility="nearest"`` (the v0 env): otherwise, if it has hidden
   neighbours, sees only leaves and its degree has not changed for ``probe_after`` steps, a
   *relocation* ``L(j, t)`` onto its nearest leaf ``t`` (below).

Two waiting rules keep parallel leafizations from fighting over a chain (they only delay
requests, so the counts below are unchanged): a robot does not request a leafization that
would move a robot with a locked neighbour besides itself (``calm``: that neighbour may be
drawn the other way), and after its own operation aborts it waits a random ``1..backoff``
steps from its own seeded generator before asking again.

Leaves never act. Many robots request in the same step; the env accepts those whose involved
robots are disjoint, so leafizations run in parallel.

Why it forms a star, with ``internal_nodes - 1`` committed operations
--------------------------------------------------------------------
Let ``I`` be the set of internal robots (``n >= 3``); the tree is a star iff ``|I| = 1``.

* **Every rule-1/2 commit lowers** ``|I|`` **by exactly one.** Only ``L(j, k)`` with ``j`` and
  ``k`` internal is requested. While it is pending ``j``, ``k`` and ``N_j`` are locked, so no
  other operation changes their links and it is still such a leafization when it commits. Its
  effect: ``j`` keeps only ``k`` (becomes a leaf); ``k`` gains ``deg(j) - 1`` neighbours and
  stays internal; every moved ``p`` trades ``j`` for ``k`` and keeps its degree. Aborts change
  nothing. So with no relocation the commits number exactly ``|I_0| - 1``: the lower bound
  ``internal_nodes - 1``, since any operation lowers only its initiator's degree (L, LT, SLT) or
  none below 2 (SL), and so removes at most one internal robot. A relocation leaves ``|I|``
  unchanged (``j`` becomes a leaf, ``t`` internal): ``committed = internal_nodes - 1 +
  relocations``.
* **It never stops early when an internal edge is visible from one side.** Removing the
  leaves of a tree leaves a tree, so ``I`` induces a connected subtree with an edge when
  ``|I| >= 2``. Take an internal edge ``(j, k)``, ``k`` beating ``j``: ``j`` requests if it sees
  ``k`` (rule 1; always so when ``deg(j) <= K``, and ``deg(j) > K`` forces ``deg(k) > K`` by the
  degree-first key); if ``k`` is hidden from ``j`` but ``k`` sees ``j``, then ``j`` lists only
  robots that rank before ``k`` and ``k`` requests by rule 2. Requests are refused only while
  robots are locked, and locks end (commit or abort) within ``op_timeout``.
* **With ``slot_visibility="internal_first"`` such an edge always exists.** The subtree on
  ``I`` has a leaf ``j``: an internal robot with exactly one internal neighbour ``k``, which
  ``j`` sees because internal neighbours are shown first. So rules 1-2 alone reach the star,
  with exactly ``internal_nodes - 1`` commits (tested up to ``N = 120``).
* **The invisible edge (``slot_visibility="nearest"``, the v0 env).** There a robot with
  more than ``K`` neighbours sees only its ``K`` nearest. Two adjacent hubs of degree ``> K``,
  each with ``K`` leaves nearer than the other, cannot see their common edge, and no robot's
  observation shows it: such a hub is indistinguishable from the centre of a star with hidden
  leaves. Rules 1-2 then stall; this is common from ``N = 30`` with ``K = 8`` (hubs grow in
  parallel and meet). Rule 3 is the way out: a relocation drags every neighbour of ``j``, the
  hidden hub included, toward ``j`` and hands them to a robot that sees them differently;
  repeated, it often makes the edge visible, at one extra operation each, but it fails at
  ``N = 120`` (``docs/baselines.md``). It never fires in an episode that terminates at the
  star (the star is met the moment it forms); in an env that does not terminate there, the
  centre relocates every ``probe_after`` quiet steps.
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
        forever, random back-off breaks the tie (measured on brooms and spiders,
        ``docs/structured_trees.md``). Default 10.
    calm : bool
        If true (default), a robot does not request a leafization that would move a robot with
        a locked neighbour besides itself (:meth:`tugged`): it waits for the other operation.

    Examples
    --------
    >>> from swarm_env.env.parallel_env import parallel_env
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
            f"slot_visibility={self.slot_visibility!r})"
        )

    def new_memory(self, agent: str) -> dict[str, Any]:
        return {"rng": self.robot_rng(agent)}

    def act_one(self, observation: Observation, memory: dict[str, Any]) -> int:
        v = self.view(observation)
        same_degree = memory.get("deg") == v.degree
        memory["deg"] = v.degree
        # Back-off: locked right after a request means it was (almost surely) accepted; freed
        # with the degree unchanged means it aborted (a commit makes the initiator a leaf).
        if v.locked:
            memory["mine"] = memory.get("mine", False) or memory.get("asked", False)
        else:
            if memory.get("mine", False) and same_degree and self.backoff:
                memory["wait"] = int(memory["rng"].integers(1, self.backoff + 1))
            memory["mine"] = False
        memory["asked"] = False
        if memory.get("wait", 0) > 0:
            memory["wait"] -= 1
            return 0
        slot = self.choose(v)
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

    def choose(self, v: LocalView) -> int | None:
        """The neighbour slot to leafize onto by rules 1-2, or ``None``."""
        if v.locked or v.degree < 2:
            return None
        internal = np.flatnonzero(v.present & (v.nbr_degree >= 2))
        if len(internal) == 0:
            return None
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
