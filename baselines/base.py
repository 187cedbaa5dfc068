"""The policy protocol every baseline implements, and the decentralised base class.

Contract
--------
A **policy** maps one step's observations to one step's actions, over the env's own dicts::

    policy.reset(seed=None)               # after every env.reset
    actions = policy.act(observations)    # {agent: obs dict} -> {agent: action index}

and carries two attributes: ``name`` (a short label for tables) and ``centralised`` (``True``
only for a policy that reads the global state of the env, such as
:class:`~baselines.planner.PlannerPolicy`). Every action a baseline returns is unmasked
(``observations[agent]["action_mask"][action] == 1``); the no-op ``0`` is always unmasked.

A **decentralised** policy (:class:`DecentralisedPolicy`) is built from one per-robot decision,
:meth:`DecentralisedPolicy.act_one`, which receives exactly one robot's observation dict and that
robot's own memory (a ``dict`` the robot alone reads and writes, emptied by ``reset``). ``act`` is
nothing but ``act_one`` mapped over the agents, so a robot's action is a function of its own
observation history only: locality is structural, not a promise. Such a policy is built from
static facts about the spaces (``K = max_neighbors`` and the observation layout), never from the
env object itself; ``for_env(env)`` reads exactly those facts.

:class:`LocalView` decodes one observation by field name (through
:class:`~swarm_env.env.observations.ObservationLayout`) into integer degrees and slot arrays, so no
rule depends on magic indices.
"""

from __future__ import annotations

import zlib
from abc import ABC, abstractmethod
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from swarm_env.env.actions import ActionCodec
from swarm_env.env.observations import ObservationLayout
from swarm_env.tasks import TASK_DIM

__all__ = ["DecentralisedPolicy", "LocalView", "Observation", "Policy", "robot_seed_sequence"]

#: One robot's observation dict, as the env returns it.
Observation = Mapping[str, np.ndarray]


@runtime_checkable
class Policy(Protocol):
    """What the evaluation harness needs from a policy."""

    name: str
    centralised: bool

    def reset(self, seed: int | None = None) -> None:
        """Forget everything about the previous episode (call after every ``env.reset``)."""
        ...

    def act(self, observations: Mapping[str, Observation]) -> dict[str, int]:
        """One action per agent present in ``observations``."""
        ...


@dataclass(frozen=True, slots=True)
class LocalView:
    """One robot's observation, decoded by field name.

    Degrees are integers (decoded with ``layout.decode_degree``); positions are relative to the
    robot, in the world frame, in units of ``R_range``. Slot ``s`` is empty where
    ``present[s]`` is ``False`` (its other entries are then zero).

    Attributes
    ----------
    degree : int
    locked : bool
    hidden : int
        Neighbours beyond the ``K`` slots (counted, not addressable).
    present, rel, nbr_degree, nbr_locked : arrays over the ``K`` neighbour slots
        ``(K,) bool``, ``(K, 2) float``, ``(K,) int``, ``(K,) bool``.
    hop2_present, hop2_rel, hop2_degree, hop2_locked : arrays over the 2-hop slots
        ``(K, K-1) bool``, ``(K, K-1, 2) float``, ``(K, K-1) int``, ``(K, K-1) bool``.
    mask : (A,) int8
        The action mask.
    """

    degree: int
    locked: bool
    hidden: int
    present: np.ndarray
    rel: np.ndarray
    nbr_degree: np.ndarray
    nbr_locked: np.ndarray
    hop2_present: np.ndarray
    hop2_rel: np.ndarray
    hop2_degree: np.ndarray
    hop2_locked: np.ndarray
    mask: np.ndarray

    @classmethod
    def decode(cls, observation: Observation, layout: ObservationLayout) -> LocalView:
        """Decode ``{"observation": vector, "action_mask": mask}`` with ``layout``."""
        return cls.decode_many([observation], layout)[0]

    @classmethod
    def decode_many(
        cls, observations: Sequence[Observation], layout: ObservationLayout
    ) -> list[LocalView]:
        """Decode several robots' observations in one vectorised pass.

        View ``i`` depends on ``observations[i]`` alone (each row is decoded on its own, as by
        :meth:`decode`); the batch only shares the array work. Raises ``TypeError`` or
        ``ValueError`` naming the first malformed observation.
        """
        vecs = []
        for i, observation in enumerate(observations):
            if not isinstance(observation, Mapping) or not {"observation", "action_mask"} <= set(
                observation
            ):
                raise TypeError(
                    "an observation must be a dict with keys 'observation' and 'action_mask', "
                    f"got {type(observation).__name__} (observation {i})"
                )
            vec = np.asarray(observation["observation"])
            if vec.shape != (layout.size,):
                raise ValueError(
                    f"observation vector has shape {vec.shape}, the layout expects "
                    f"({layout.size},) (observation {i})"
                )
            vecs.append(vec)
        if not vecs:
            return []
        batch = np.stack(vecs)
        get = layout.get
        degree, hidden, nbr_degree, hop2_degree = layout.degrees(batch)
        locked = (get(batch, "self_locked") > 0.5).tolist()
        present = get(batch, "nbr_present") > 0.5
        rel = get(batch, "nbr_rel_pos").astype(np.float64)
        nbr_locked = get(batch, "nbr_locked") > 0.5
        hop2_present = get(batch, "hop2_present") > 0.5
        hop2_rel = get(batch, "hop2_rel_pos").astype(np.float64)
        hop2_locked = get(batch, "hop2_locked") > 0.5
        return [
            cls(
                degree=d,
                locked=lk,
                hidden=h,
                present=present[i],
                rel=rel[i],
                nbr_degree=nbr_degree[i],
                nbr_locked=nbr_locked[i],
                hop2_present=hop2_present[i],
                hop2_rel=hop2_rel[i],
                hop2_degree=hop2_degree[i],
                hop2_locked=hop2_locked[i],
                mask=np.asarray(o["action_mask"]),
            )
            for i, (o, d, h, lk) in enumerate(
                zip(observations, degree.tolist(), hidden.tolist(), locked, strict=True)
            )
        ]


class _Decoded(Mapping):
    """One robot's observation dict together with its :class:`LocalView`, decoded in a batch by
    :meth:`DecentralisedPolicy.act`; it reads as the dict itself."""

    __slots__ = ("_obs", "view")

    def __init__(self, observation: Observation, view: LocalView) -> None:
        self._obs = observation
        self.view = view

    def __getitem__(self, key: str) -> np.ndarray:
        return self._obs[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._obs)

    def __len__(self) -> int:
        return len(self._obs)


class DecentralisedPolicy(ABC):
    """A policy that is one per-robot rule, :meth:`act_one`, applied to every robot.

    Parameters
    ----------
    max_neighbors : int
        ``K``, the env's number of neighbour slots.
    layout : ObservationLayout, optional
        The env's observation layout (``env.layout``); default ``ObservationLayout(K, task_dim)``.
    task_dim : int
        Length of the task features (default the env's ``TASK_DIM``), used only to build the
        default layout.
    """

    name: str = "decentralised"
    centralised: bool = False

    def __init__(
        self, max_neighbors: int, layout: ObservationLayout | None = None, task_dim: int = TASK_DIM
    ) -> None:
        self.codec = ActionCodec(max_neighbors)
        self.K = self.codec.K
        if layout is None:
            layout = ObservationLayout(self.K, task_dim)
        if not isinstance(layout, ObservationLayout):
            raise TypeError(f"layout must be an ObservationLayout, got {type(layout).__name__}")
        if layout.K != self.K:
            raise ValueError(f"layout has K = {layout.K}, but max_neighbors = {self.K}")
        self.layout = layout
        self._memory: dict[str, dict[str, Any]] = {}
        self._seed: int | None = None
        self._root = np.random.SeedSequence()

    @classmethod
    def for_env(cls, env: Any, **kwargs: Any) -> DecentralisedPolicy:
        """Build the policy from the env's space facts (``env.K`` and ``env.layout``) only."""
        return cls(max_neighbors=env.K, layout=env.layout, **kwargs)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(max_neighbors={self.K})"

    def reset(self, seed: int | None = None) -> None:
        """Empty every robot's memory; ``seed`` seeds policies that draw random numbers."""
        self._memory = {}
        self._seed = seed
        self._root = np.random.SeedSequence(seed)

    def robot_rng(self, agent: str) -> np.random.Generator:
        """A generator for robot ``agent`` from the :meth:`reset` seed
        (:func:`robot_seed_sequence`): reproducible, and independent of the other robots."""
        return np.random.default_rng(robot_seed_sequence(self._root, agent))

    def memory(self, agent: str) -> dict[str, Any]:
        """The memory of robot ``agent`` (created empty on first use)."""
        mem = self._memory.get(agent)
        if mem is None:
            mem = self._memory[agent] = self.new_memory(agent)
        return mem

    def new_memory(self, agent: str) -> dict[str, Any]:
        """A fresh memory for ``agent``; subclasses may seed per-robot state here."""
        return {}

    def act(self, observations: Mapping[str, Observation]) -> dict[str, int]:
        """``{agent: act_one(observations[agent], memory(agent))}`` for every agent given."""
        return self.act_each(observations, {a: self.memory(a) for a in observations})

    def act_each(
        self, observations: Mapping[str, Observation], memories: Mapping[str, dict[str, Any]]
    ) -> dict[str, int]:
        """``act_one`` over every agent, with the views decoded in one batch first
        (:meth:`LocalView.decode_many`); each robot's call still sees its own observation
        and memory only."""
        agents = list(observations)
        obs = [observations[a] for a in agents]
        views = LocalView.decode_many(obs, self.layout)
        return {
            a: int(self.act_one(_Decoded(o, v), memories[a]))
            for a, o, v in zip(agents, obs, views, strict=True)
        }

    @abstractmethod
    def act_one(self, observation: Observation, memory: dict[str, Any]) -> int:
        """One robot's action from its own observation dict and its own memory."""

    def view(self, observation: Observation) -> LocalView:
        """Decode one observation with this policy's layout (already decoded when ``act``
        passed it)."""
        if isinstance(observation, _Decoded):
            return observation.view
        return LocalView.decode(observation, self.layout)


def robot_seed_sequence(root: np.random.SeedSequence, agent: str) -> np.random.SeedSequence:
    """Robot ``agent``'s seed sequence: child ``i`` of ``root`` for ``robot_i`` (other names are
    keyed by their CRC-32), so a robot's random stream does not depend on the other robots."""
    prefix, _, index = agent.rpartition("_")
    key = int(index) if prefix == "robot" and index.isdigit() else zlib.crc32(agent.encode())
    # spawn_key makes child `key` of `root` directly, without spawning the ones before it.
    return np.random.SeedSequence(root.entropy, spawn_key=(key,))
