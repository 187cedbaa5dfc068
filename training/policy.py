"""A trained MaskablePPO model as a decentralised policy for evaluation: :class:`PPOPolicy`.

Contract
--------
* Follows the baselines' policy protocol: ``reset(seed)``, ``act(observations) -> actions``,
  ``name``, ``centralised``. ``observations`` is what the env returns (``{agent:
  {"observation", "action_mask"}}``); ``actions`` maps every agent given to an ``int``.
* Each robot acts on **its own observation only** (with its own mask): the observations are
  stacked into one batch purely for speed, and the network treats rows independently. The
  policy is deterministic (the most probable legal action) and keeps no state, so ``reset``
  only records the seed. :class:`UnwaitPPOPolicy` (spec ``ppo-unwait:PATH``) is the same
  argmax with a seeded way out of the waits it can end in (its docstring; ``docs/training.md``,
  "Deterministic waits").
* The observation is local and fixed-size (it does not grow with N), so a model trained at one
  swarm size runs zero-shot at any other with the same ``max_neighbors``; a size mismatch of
  the observation or action vectors raises ``ValueError`` naming both sizes.
* ``name`` is ``"ppo:<path>"`` -- the spec :func:`from_spec` (and the evaluation CLI) accepts.
  ``centralised`` is ``False``.

Safe loading (the default)
--------------------------
An SB3 zip's ``data`` holds cloudpickles (base64 under ``":serialized:"`` keys): unpickling
them runs whatever code they name. :meth:`PPOPolicy.load` never unpickles. It reads ``data``
as JSON, leaves every ``:serialized:`` entry undecoded as a pickle (it only lists the globals
each would import, with :mod:`pickletools`, which executes nothing, and refuses a file whose
pickles name anything beyond numpy, gymnasium spaces, torch activations and SB3 classes),
rebuilds the ``MaskableActorCriticPolicy`` from the project's own record (:func:`model_record`:
``net_arch``, ``activation``, or :mod:`training.slot_policy`'s entry; the spaces from the
recorded env) and loads ``policy.pth`` with ``torch.load(..., weights_only=True)``.
``trust_pickles=True`` (spec ``ppo-unsafe:PATH``) is the opt-in for a trusted file:
``MaskablePPO.load``, which unpickles everything.

Models carry their env
----------------------
A model saved by ``python -m training.train`` records (attribute ``swarmtopo_task`` in the
zip's ``data``, format 2) the env version (``SwarmEnv.metadata["name"]``), every
:data:`RECORD_OPTIONS` value it was trained with, defaults included, its network, and the
training config and command. (Format 1 models, the shipped ones, recorded only the env options
their config set; the rest is in their model card ``NAME.md`` (:mod:`training.model_card`),
key ``"model_record"``, or for a model converted before cards, ``NAME_meta.json``, same key.)
:func:`env_mismatch` compares a record with an env's config on :data:`MATCH_OPTIONS`, those
that change what a robot observes, what its actions do or how the world moves; a policy loaded
for an env (``PPOPolicy.load(path, env=env)`` or :meth:`PPOPolicy.check_env`) raises
``ValueError`` naming each differing option and the benchmark's ``--env`` flags that match.
A model trained at ``target = "random"`` of a goal-conditioned task is not compared on
``target`` (:func:`match_options`). ``n_robots`` is recorded but never compared (models run at
any N; a model trained at several sizes records the largest, and every size under
``"sizes"``); the reward's costs and
scale, ``lambda2_tol``, ``max_steps`` and ``illegal_action`` are recorded only:
they do not change what a trained policy does, and the harness measures its own metrics.

* :attr:`PPOPolicy.env_kwargs` is the recorded env; :func:`target_kind` reads, without
  torch, the target the evaluation harness should measure it against: ``"star"`` (λ2 max),
  ``"path"`` (λ2 min) or ``None`` (coverage).
* :meth:`PPOPolicy.load` raises ``FileNotFoundError`` for a missing file and ``ValueError``
  naming the path for one that is not an intact model zip, that lacks its record, whose
  pickles name other code, or whose weights do not load; :func:`read_model_zip` makes the zip
  checks alone, without torch.
* :func:`load_cached` shares one loaded policy per file (stateless, so sharing is safe), for
  harnesses that build a policy per episode.
"""

from __future__ import annotations

import base64
import binascii
import functools
import io
import json
import pickletools
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from training.model_card import CardError, card_path, read_card

__all__ = [
    "MATCH_OPTIONS",
    "PPOPolicy",
    "RECORD_FORMAT",
    "RECORD_OPTIONS",
    "SAMPLED_PREFIX",
    "SLOT_RECORD_KEYS",
    "SPEC_PREFIX",
    "SampledPPOPolicy",
    "TASK_ATTRIBUTE",
    "UNSAFE_PREFIX",
    "UNWAIT_BACKOFF_PREFIX",
    "UNWAIT_PREFIX",
    "UnwaitPPOPolicy",
    "check_env_version",
    "check_pickles",
    "env_mismatch",
    "env_record",
    "from_spec",
    "load_cached",
    "load_checkpoint_state",
    "match_options",
    "mismatch_message",
    "model_record",
    "network_record",
    "observation_options",
    "pickle_globals",
    "read_model_zip",
    "target_kind",
    "target_kind_of_env",
    "task_record",
    "toml_value",
    "training_env",
]

#: Model attribute (saved in the zip's ``data``) holding the model's record (see module doc).
TASK_ATTRIBUTE = "swarmtopo_task"
#: Format of the record :func:`task_record` writes (1: the explicitly set env options only).
RECORD_FORMAT = 2

SPEC_PREFIX = "ppo:"
SAMPLED_PREFIX = "ppo-sampled:"
UNWAIT_PREFIX = "ppo-unwait:"
UNWAIT_BACKOFF_PREFIX = "ppo-unwait-backoff:"
#: ``ppo-unsafe:PATH``: the opt-in that unpickles the whole zip (trusted files only).
UNSAFE_PREFIX = "ppo-unsafe:"

#: ``SwarmConfig`` options a model records, defaults included. Left out: ``initial_tree`` and
#: ``positions`` (an episode's start, not the env), ``render_mode`` and ``info_metrics``
#: (output only).
RECORD_OPTIONS: tuple[str, ...] = (
    "n_robots",
    "R_range",
    "R_mission",
    "R_transfer",
    "v_max",
    "dt",
    "ticks_per_step",
    "max_neighbors",
    "slot_visibility",
    "degree_encoding",
    "op_timeout",
    "max_steps",
    "objective",
    "target",
    "lambda2_tol",
    "r_sense",
    "illegal_action",
    "op_cost",
    "reject_cost",
    "illegal_cost",
    "abort_cost",
    "potential_scale",
    "world_options",
)
#: The recorded options an env must match (see module doc). ``r_sense`` only for a coverage
#: model: it is a coverage task feature and enters nothing else a λ2 robot sees.
MATCH_OPTIONS: tuple[str, ...] = (
    "R_range",
    "R_mission",
    "R_transfer",
    "v_max",
    "dt",
    "ticks_per_step",
    "max_neighbors",
    "slot_visibility",
    "degree_encoding",
    "op_timeout",
    "objective",
    "target",
    "r_sense",
    "world_options",
)
#: Kept for callers of the format-1 API: the options that shape what a robot observes.
OBSERVATION_OPTIONS = ("max_neighbors", "r_sense", "slot_visibility", "degree_encoding")

_ACTIVATIONS = ("tanh", "relu")


class PPOPolicy:
    """Deterministic, decentralised policy from a MaskablePPO network.

    Parameters
    ----------
    model : sb3_contrib MaskableActorCriticPolicy, or a MaskablePPO model
        The network (or a model holding it as ``.policy``) whose observation space is the
        env's ``"observation"`` Box and whose action space is the env's per-robot
        ``Discrete``.
    name : str, optional
        Display name (default ``"ppo"``; :meth:`load` uses ``"ppo:<path>"``).
    record : mapping, optional
        The model's record (:func:`model_record`); ``None`` if unknown.

    Examples
    --------
    >>> policy = PPOPolicy.load("models/star.zip")  # doctest: +SKIP
    >>> obs, _ = env.reset(seed=0)  # doctest: +SKIP
    >>> policy.reset(0); actions = policy.act(obs)  # doctest: +SKIP
    """

    centralised: bool = False

    def __init__(
        self, model: Any, name: str = "ppo", record: Mapping[str, Any] | None = None
    ) -> None:
        from gymnasium import spaces

        obs_space, act_space = model.observation_space, model.action_space
        if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError(f"model observation space must be a 1-D Box, got {obs_space}")
        if not isinstance(act_space, spaces.Discrete):
            raise ValueError(f"model action space must be Discrete, got {act_space}")
        self.model = model
        self.policy = getattr(model, "policy", model)
        self.name = name
        self.obs_dim = int(obs_space.shape[0])
        self.n_actions = int(act_space.n)
        self.seed: int | None = None
        if record is None:
            task = getattr(model, TASK_ATTRIBUTE, None)
            record = task if isinstance(task, Mapping) and "env" in task else None
        self.record: dict[str, Any] | None = dict(record) if record is not None else None
        self.env_kwargs: dict[str, Any] | None = (
            dict(self.record["env"]) if self.record is not None else None
        )

    @property
    def target_kind(self) -> str | None:
        """``"star"``, ``"path"`` or ``None`` (coverage) from the training env; see
        :func:`target_kind_of_env`. Raises ``ValueError`` for a model without that record."""
        if self.env_kwargs is None:
            raise ValueError(f"{self.name}: the model does not record its training env")
        return target_kind_of_env(self.env_kwargs)

    @classmethod
    def load(
        cls,
        path: str | Path,
        device: str = "cpu",
        *,
        env: Any = None,
        trust_pickles: bool = False,
    ) -> PPOPolicy:
        """Load a model ``.zip`` saved by ``python -m training.train``, without unpickling.

        ``env`` (a ``SwarmEnv``, optional): check that it is the env the model was trained in
        (:meth:`check_env`). ``trust_pickles=True``: load with ``MaskablePPO.load``, which
        unpickles the zip's ``data`` and so runs any code it carries -- for trusted files only.

        Raises ``FileNotFoundError`` if there is no such file and ``ValueError`` naming the
        path if it cannot be loaded (see the module doc)."""
        p = Path(path)
        record = model_record(p)  # FileNotFoundError / ValueError naming the fault, no torch
        if trust_pickles:
            from sb3_contrib import MaskablePPO

            try:
                model: Any = MaskablePPO.load(p, device=device)
            except Exception as e:  # whatever torch or SB3 raise on a damaged member
                raise ValueError(
                    f"cannot load the PPO model {str(p)!r}: {type(e).__name__}: {_first_line(e)}"
                ) from None
            name = f"{UNSAFE_PREFIX}{path}"
        else:
            check_pickles(p)
            model = _build_policy(p, record, device)
            name = f"{SPEC_PREFIX}{path}"
        policy = cls(model, name=name, record=record)
        if env is not None:
            policy.check_env(env)
        return policy

    def check_env(self, env: Any) -> None:
        """Raise ``ValueError`` unless ``env`` (a ``SwarmEnv``) is the model's env version
        with the recorded :data:`MATCH_OPTIONS` (the message names each difference and the
        ``--env`` flags that match)."""
        if self.record is None:
            raise ValueError(f"{self.name}: the model does not record its training env")
        version = env.metadata.get("name")
        trained = self.record.get("env_version")
        if trained != version:
            raise ValueError(_version_message(self.name, trained, version))
        wrong = env_mismatch(self.record["env"], env.config)
        if wrong:
            raise ValueError(mismatch_message(self.name, wrong))

    def reset(self, seed: int | None = None) -> None:
        """Start an episode (the policy is deterministic and stateless; the seed is kept)."""
        self.seed = seed

    def act(self, observations: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, int]:
        """The most probable legal action of every robot, from its own observation and mask."""
        if not observations:
            return {}
        agents, obs, masks = self.batch(observations)
        actions, _ = self.policy.predict(obs, action_masks=masks, deterministic=True)
        return dict(zip(agents, np.asarray(actions).reshape(-1).tolist(), strict=True))

    def batch(
        self, observations: Mapping[str, Mapping[str, np.ndarray]]
    ) -> tuple[list[str], np.ndarray, np.ndarray]:
        """``(agents, observations (R, D) float32, masks (R, A) bool)``, checked against the
        model's sizes (``ValueError`` naming the mismatch)."""
        agents = list(observations)
        try:
            obs = np.stack([observations[a]["observation"] for a in agents]).astype(
                np.float32, copy=False
            )
            masks = np.stack([observations[a]["action_mask"] for a in agents]).astype(bool)
        except KeyError as e:
            raise ValueError(
                f"observations must be {{agent: {{'observation', 'action_mask'}}}}; missing {e}"
            ) from None
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(
                f"observation size {obs.shape[1:]} does not match the model's ({self.obs_dim},) "
                "(a different max_neighbors or task-feature layout?)"
            )
        if masks.shape[1] != self.n_actions:
            raise ValueError(
                f"action mask size {masks.shape[1]} does not match the model's {self.n_actions} "
                "actions (a different max_neighbors?)"
            )
        return agents, obs, masks

    def probabilities(
        self, observations: Mapping[str, Mapping[str, np.ndarray]]
    ) -> tuple[list[str], np.ndarray, np.ndarray, Any]:
        """``(agents, observations, masks, probs)``: :meth:`batch` plus every robot's masked
        action distribution, ``probs`` an ``(R, A)`` CPU torch tensor."""
        import torch

        agents, obs, masks = self.batch(observations)
        with torch.no_grad():
            dist = self.policy.get_distribution(
                torch.as_tensor(obs, device=self.policy.device), action_masks=masks
            )
            probs = dist.distribution.probs.cpu()
        return agents, obs, masks, probs

    def __repr__(self) -> str:
        return f"PPOPolicy(name={self.name!r}, obs_dim={self.obs_dim}, n_actions={self.n_actions})"


class SampledPPOPolicy:
    """A diagnostic, not the benchmark's protocol: the model's action for each robot is *drawn*
    from its masked distribution instead of taken as the most probable one.

    The draws come from a ``torch.Generator`` seeded by :meth:`reset` (``None``: from OS
    entropy), so an episode is reproducible from its seed and the global torch RNG is left
    alone. It shows whether a deterministic policy's failures are symmetric waits that chance
    breaks (``docs/results.md``). Spec ``"ppo-sampled:PATH"``.
    """

    centralised: bool = False

    def __init__(self, base: PPOPolicy) -> None:
        import torch

        self.base = base
        prefix = UNSAFE_PREFIX if base.name.startswith(UNSAFE_PREFIX) else SPEC_PREFIX
        self.name = base.name.replace(prefix, SAMPLED_PREFIX, 1)
        self._gen = torch.Generator()
        self.seed: int | None = None

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: seed the generator."""
        self.seed = seed
        if seed is None:
            self._gen.seed()
        else:
            self._gen.manual_seed(int(seed))

    def act(self, observations: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, int]:
        """One draw per robot from its masked action distribution."""
        import torch

        if not observations:
            return {}
        agents, _, _, probs = self.base.probabilities(observations)
        actions = torch.multinomial(probs, 1, generator=self._gen).reshape(-1)
        return dict(zip(agents, actions.tolist(), strict=True))

    def __repr__(self) -> str:
        return f"SampledPPOPolicy(name={self.name!r})"


class UnwaitPPOPolicy:
    """:class:`PPOPolicy`'s most probable actions, with a seeded way out of team-wide waits.

    A deterministic policy can end in a state where every robot's most probable action is the
    no-op although operations are legal (two hubs each waiting for the other to leafize):
    it then waits forever. This wrapper counts the consecutive steps in which the team is
    **idle**: no robot is locked in a pending operation (each robot's ``self_locked``), every
    robot's most probable legal action is the no-op, and some robot has a legal operation.
    From the ``wait``-th such step on, each robot with a legal operation takes its most
    probable operation (the no-op excluded) with probability ``p``, and the no-op otherwise,
    until the team is no longer idle.

    * The idle test is a **global signal** ("nobody is busy and nobody wants to move"), the
      one non-local input: the actions themselves are each robot's own, from its own
      observation, mask and coin. A real swarm would need a flooded or timed "quiet" signal.
    * The coins come from a ``numpy`` generator seeded by :meth:`reset` (``None``: OS
      entropy), one draw per robot and idle step in the order of the observations, so an
      episode is reproducible from its seed. Until the ``wait``-th idle step the actions are
      exactly :class:`PPOPolicy`'s.
    * Spec ``"ppo-unwait:PATH"`` (``wait`` and ``p`` their defaults).

    **Back-off after an abort** (``backoff > 0``; spec ``"ppo-unwait-backoff:PATH"``, backoff
    10): a memoryless policy whose operation aborted (its robots could not close in before
    ``op_timeout``) requests the same operation again at once, and can do so forever. With
    ``backoff = B`` each robot remembers its own last request: the value of its
    ``self_degree`` feature when it requested, and whether it has since been seen locked. When
    it is next seen free with the same feature value after having been locked, the operation
    aborted (every commit changes the initiator's degree), and the robot plays the no-op for a
    number of steps drawn uniformly from ``1..B`` -- the star rule's back-off. It reads only
    the robot's own observations (a robot moved as part of a neighbour's operation while its
    own request was refused can count as an abort; that only delays it). The draws come from
    a second generator seeded by :meth:`reset`, so ``backoff = 0`` acts exactly as before.
    """

    centralised: bool = False

    def __init__(self, base: PPOPolicy, wait: int = 3, p: float = 0.5, backoff: int = 0) -> None:
        from swarm_env.env.observations import ObservationLayout

        if isinstance(wait, bool) or not isinstance(wait, int) or wait < 1:
            raise ValueError(f"wait must be an int >= 1, got {wait!r}")
        if not 0.0 < p <= 1.0:
            raise ValueError(f"p must be in (0, 1], got {p!r}")
        if isinstance(backoff, bool) or not isinstance(backoff, int) or backoff < 0:
            raise ValueError(f"backoff must be an int >= 0, got {backoff!r}")
        self.base = base
        prefix = UNSAFE_PREFIX if base.name.startswith(UNSAFE_PREFIX) else SPEC_PREFIX
        self.name = base.name.replace(
            prefix, UNWAIT_BACKOFF_PREFIX if backoff else UNWAIT_PREFIX, 1
        )
        self.wait, self.p, self.backoff = wait, float(p), backoff
        self.seed: int | None = None
        self.idle_steps = 0  # consecutive idle steps so far
        self.unwaits = 0  # steps in which the rule replaced some robot's no-op
        self.backoffs = 0  # aborts after which a robot backed off
        self._rng = np.random.default_rng()
        self._backoff_rng = np.random.default_rng()
        # agent -> [self_degree feature at its request (or None), seen locked since, steps left]
        self._requests: dict[str, list[Any]] = {}
        # The own scalars come first, so the index depends on neither K nor the task features.
        own = ObservationLayout(2, 0)
        self._locked = own.slice("self_locked").start
        self._degree = own.slice("self_degree").start

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: seed the coins, clear the idle count and the robots' requests."""
        self.seed = seed
        self._rng = np.random.default_rng(seed)
        self._backoff_rng = np.random.default_rng(None if seed is None else [seed, 0xB0FF])
        self.idle_steps = self.unwaits = self.backoffs = 0
        self._requests = {}

    def act(self, observations: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, int]:
        """Every robot's most probable legal action, or (after ``wait`` idle steps) with
        probability ``p`` its most probable operation."""
        if not observations:
            return {}
        agents, obs, masks, probs = self.base.probabilities(observations)
        probs = probs.numpy()
        # The argmax of the masked distribution: what PPOPolicy (SB3's mode()) returns.
        actions = probs.argmax(axis=1)
        can_operate = masks[:, 1:].any(axis=1)
        idle = (
            not (obs[:, self._locked] > 0.5).any() and not actions.any() and bool(can_operate.any())
        )
        self.idle_steps = self.idle_steps + 1 if idle else 0
        if self.idle_steps >= self.wait:
            coins = self._rng.random(len(agents)) < self.p
            movers = can_operate & coins
            if movers.any():
                ops = np.where(masks[:, 1:], probs[:, 1:], -1.0).argmax(axis=1) + 1
                actions = np.where(movers, ops, actions)
                self.unwaits += 1
        out = actions.tolist()
        if self.backoff:
            for i, agent in enumerate(agents):
                out[i] = self._back_off(agent, obs[i], out[i])
        return dict(zip(agents, out, strict=True))

    def _back_off(self, agent: str, vec: np.ndarray, action: int) -> int:
        """One robot's back-off (class doc): its action after its own request history."""
        req = self._requests.setdefault(agent, [None, False, 0])
        degree, locked = float(vec[self._degree]), bool(vec[self._locked] > 0.5)
        if req[0] is not None:
            if locked:
                req[1] = True
            else:
                if req[1] and degree == req[0]:  # locked, then free with the same degree
                    req[2] = int(self._backoff_rng.integers(1, self.backoff + 1))
                    self.backoffs += 1
                req[0], req[1] = None, False
        if req[2] > 0:
            req[2] -= 1
            return 0
        if action and not locked:
            req[0], req[1] = degree, False
        return action

    def __repr__(self) -> str:
        return (
            f"UnwaitPPOPolicy(name={self.name!r}, wait={self.wait}, p={self.p}, "
            f"backoff={self.backoff})"
        )


def target_kind_of_env(env_kwargs: Mapping[str, Any]) -> str | None:
    """The evaluation target of a training env: ``"star"`` for ``lambda2``/``"max"``,
    ``"path"`` for ``lambda2``/``"min"``, ``None`` for ``coverage`` (no topology target).

    The kind of the task's goal for the target (``Task.goal_for``), ``None`` for a task without
    goals. Raises ``ValueError`` for a float λ2 target (no benchmark target matches it).
    """
    from swarm_env.env.config import SwarmConfig
    from swarm_env.tasks import get_task

    task = get_task(env_kwargs.get("objective", SwarmConfig.objective))
    goal = task.goal_for(env_kwargs.get("target", SwarmConfig.target))
    return None if goal is None else goal.kind


# ---------------------------------------------------------------------- records
def env_record(config: Any) -> dict[str, Any]:
    """The :data:`RECORD_OPTIONS` of a ``SwarmConfig`` as plain JSON values."""
    out = {k: getattr(config, k) for k in RECORD_OPTIONS}
    out["world_options"] = dict(out["world_options"])
    return out


def task_record(cfg: Any, argv: Any = None) -> dict[str, Any]:
    """The record ``training.train`` saves with a model of the ``TrainConfig`` ``cfg``: format,
    env version, the full env (:func:`env_record`), the swarm sizes it trains at
    (``"sizes"``, ascending), the network, the config and the command.

    A model trained at several sizes (``vec_env.sizes``, a curriculum) records the largest as
    the env's ``n_robots`` (the env's spaces are the same at every size up to
    ``MAX_SUPPORTED_ROBOTS``, and ``n_robots`` is never compared) and all of them in
    ``"sizes"``."""
    from swarm_env.env.config import SwarmConfig
    from swarm_env.env.parallel_env import SwarmEnv

    data = cfg.to_dict()
    sizes = list(cfg.trained_sizes)
    return {
        "format": RECORD_FORMAT,
        "env_version": SwarmEnv.metadata["name"],
        "env": env_record(SwarmConfig(**{**cfg.env, "n_robots": max(sizes)})),
        "sizes": sizes,
        "policy": network_record(cfg),
        "config": data,
        "command": list(argv) if argv is not None else None,
    }


def network_record(cfg: Any) -> dict[str, Any]:
    """The record's ``"policy"`` entry of the ``TrainConfig`` ``cfg``: ``{"net_arch",
    "activation"}`` for the MLP; for ``[ppo] policy = "slots"`` (:mod:`training.slot_policy`)
    ``{"kind": "slots"}`` and that network's keyword arguments (:data:`SLOT_RECORD_KEYS`)."""
    ppo = cfg.to_dict()["ppo"]
    if ppo.get("policy", "mlp") != "slots":
        return {"net_arch": ppo["net_arch"], "activation": ppo["activation"]}
    from swarm_env.env.config import SwarmConfig
    from swarm_env.tasks import TASK_DIM

    net = {k: ppo[k] for k in ("slot_dim", "heads", "layers", "activation")}
    return {
        "kind": "slots",
        "max_neighbors": SwarmConfig(**cfg.env).max_neighbors,
        "task_dim": TASK_DIM,
        **net,
    }


#: The keys of a slot network's ``"policy"`` record, besides ``"kind": "slots"``, and the least
#: value of each integer one.
SLOT_RECORD_KEYS: dict[str, int | None] = {
    "max_neighbors": 2,
    "task_dim": 0,
    "slot_dim": 2,
    "heads": 1,
    "layers": 0,
    "activation": None,
}


def _slot_record_fault(net: Mapping[str, Any]) -> str | None:
    """What is wrong with a ``"kind": "slots"`` policy record, or ``None``."""
    keys = set(net) - {"kind"}
    if keys != set(SLOT_RECORD_KEYS):
        return f"needs exactly the keys {sorted(SLOT_RECORD_KEYS)}, has {sorted(keys)}"
    for key, least in SLOT_RECORD_KEYS.items():
        v = net[key]
        if least is None:
            if v not in _ACTIVATIONS:
                return f"{key} = {v!r} is not one of {_ACTIVATIONS}"
        elif type(v) is not int or v < least:
            return f"{key} = {v!r} is not an integer >= {least}"
    if net["slot_dim"] % net["heads"]:
        return f"slot_dim = {net['slot_dim']} is not divisible by heads = {net['heads']}"
    return None


def _side_file(p: Path) -> Path:
    """Where a format-1 zip's record lives: its card ``NAME.md`` (:mod:`training.model_card`),
    else, for a model converted before cards existed, its old side file ``NAME_meta.json``."""
    card = card_path(p)
    return card if card.is_file() else p.with_name(f"{p.stem}_meta.json")


def _side_record(side: Path) -> dict[str, Any]:
    """The ``"model_record"`` of a card or an old ``_meta.json`` (both hold it under that key;
    ``FileNotFoundError``, :class:`~training.model_card.CardError`, ``KeyError`` or
    ``TypeError`` for a file that does not hold one)."""
    data = read_card(side) if side.suffix == ".md" else json.loads(side.read_text())
    return dict(data["model_record"])


def model_record(path: str | Path) -> dict[str, Any]:
    """A model's record, from the zip's JSON (and, for a format-1 model, its card ``NAME.md``
    under ``"model_record"``, or where it has none the older side file ``NAME_meta.json``,
    same key), without torch and without unpickling anything.

    Returns ``{"format", "env_version", "env": {every RECORD_OPTIONS value}, "policy":
    {"net_arch", "activation"} (or a slot network's entry, :func:`network_record`), ...}``.
    Raises ``FileNotFoundError`` for a missing file and ``ValueError`` naming the path and what
    is missing or contradictory."""
    p = Path(path)
    task = read_model_zip(p).get(TASK_ATTRIBUTE)
    if not isinstance(task, Mapping) or not isinstance(task.get("env"), Mapping):
        raise ValueError(
            f"{str(p)!r} does not record its training env (not saved by training.train)"
        )
    if task.get("format", 1) >= RECORD_FORMAT:
        record = dict(task)
        where = "its record"
    else:
        side = _side_file(p)
        try:
            record = _side_record(side)
        except (OSError, KeyError, TypeError, ValueError) as e:
            why = f" ({e})" if isinstance(e, CardError) else ""
            raise ValueError(
                f"{str(p)!r} records only the env options its config set (format 1), not its "
                f'env version and defaults, and {str(side)!r} has no "model_record"{why} '
                "(docs/training.md, 'Loading models safely')"
            ) from None
        where = repr(str(side))
        given = {k: v for k, v in task["env"].items() if k in RECORD_OPTIONS}
        side_env = record.get("env") if isinstance(record.get("env"), Mapping) else {}
        wrong = sorted(k for k, v in given.items() if side_env.get(k, object()) != v)
        if wrong:
            raise ValueError(f"{where} contradicts the options {str(p)!r} records: {wrong}")
    env = record.get("env")
    if isinstance(env, Mapping):  # options an older env version had (e.g. "physics") are dropped
        record["env"] = env = {k: v for k, v in env.items() if k in RECORD_OPTIONS}
    missing = [k for k in RECORD_OPTIONS if not isinstance(env, Mapping) or k not in env]
    if not isinstance(record.get("env_version"), str):
        missing.insert(0, "env_version")
    if missing:
        raise ValueError(f"{where} of {str(p)!r} lacks {missing}")
    net = record.get("policy")
    if isinstance(net, Mapping) and "kind" in net:
        fault = "kind must be 'slots'" if net["kind"] != "slots" else _slot_record_fault(net)
        if fault is not None:
            raise ValueError(f"{where} of {str(p)!r} does not give the slot network: {fault}")
        return record
    if (
        not isinstance(net, Mapping)
        or net.get("activation") not in _ACTIVATIONS
        or not _is_net_arch(net.get("net_arch"))
    ):
        raise ValueError(
            f"{where} of {str(p)!r} does not give the network: needs 'policy': "
            f"{{'net_arch': [sizes] or {{'pi', 'vf'}}, 'activation': one of {_ACTIVATIONS}}}"
        )
    return record


def _is_net_arch(arch: Any) -> bool:
    def sizes(x: Any) -> bool:
        return isinstance(x, list) and all(type(n) is int and n > 0 for n in x)

    if isinstance(arch, Mapping):
        return set(arch) == {"pi", "vf"} and sizes(arch["pi"]) and sizes(arch["vf"])
    return sizes(arch)


def _task_of(env: Mapping[str, Any]) -> Any:
    from swarm_env.env.config import SwarmConfig
    from swarm_env.tasks import get_task

    try:
        return get_task(env.get("objective", SwarmConfig.objective))
    except (KeyError, ValueError):
        return None


def match_options(env: Mapping[str, Any]) -> dict[str, Any]:
    """The recorded options an evaluation env must match (:data:`MATCH_OPTIONS`; ``r_sense``
    only for a model of a task that reads coverage; no ``target`` for a model trained at
    ``target = "random"`` of a goal-conditioned task
    (:attr:`~swarm_env.tasks.base.Task.goal_conditioned`: the target is drawn per episode and
    shown in the task features, so the model serves every target of its task)."""
    task = _task_of(env)
    covers = task is not None and "coverage" in task.metrics
    any_target = task is not None and task.goal_conditioned and env.get("target") == "random"
    keys = [
        k for k in MATCH_OPTIONS if (k != "r_sense" or covers) and (k != "target" or not any_target)
    ]
    return {k: env[k] for k in keys if k in env}


def env_mismatch(env: Mapping[str, Any], config: Any) -> dict[str, tuple[Any, Any]]:
    """``{option: (recorded, config's)}`` for each :func:`match_options` entry of a recorded
    env that a ``SwarmConfig`` differs in."""
    out = {}
    for k, v in match_options(env).items():
        got = getattr(config, k)
        if isinstance(got, Mapping):
            got = dict(got)
        if got != v:
            out[k] = (v, got)
    return out


def toml_value(v: Any) -> str:
    """``v`` as the TOML value ``--env KEY=VALUE`` parses back to it (strings double-quoted,
    mappings as inline tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string of printable text is a TOML basic string
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    return repr(v)


def mismatch_message(name: str, wrong: Mapping[str, tuple[Any, Any]]) -> str:
    """``"policy NAME was trained with K = v (episode: e), ...; ... (benchmark: --env ...)"``."""
    detail = ", ".join(f"{k} = {v!r} (episode: {e!r})" for k, (v, e) in wrong.items())
    hint = " ".join(f"--env '{k}={toml_value(v)}'" for k, (v, _) in wrong.items())
    return (
        f"policy {name!r} was trained with {detail}; run the episode with the same "
        f"options (benchmark: {hint})"
    )


def _version_message(name: str, trained: str | None, current: str | None) -> str:
    return (
        f"policy {name!r} was trained in env {trained!r}, not {current!r}: its spaces, "
        "dynamics or rewards differ and no --env option restores them (retrain it, or run it "
        "with the code of its version: swarm_topology_v0 is commit eb71e65, swarm_topology_v1 "
        "is commit 66409c7, docs/CHANGELOG.md)"
    )


def check_env_version(name: str, record: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` unless ``record`` was made in this ``SwarmEnv`` version."""
    from swarm_env.env.parallel_env import SwarmEnv

    current = SwarmEnv.metadata["name"]
    if record["env_version"] != current:
        raise ValueError(_version_message(name, record["env_version"], current))


def observation_options(path: str | Path) -> dict[str, Any]:
    """The :data:`OBSERVATION_OPTIONS` a saved model's record holds (defaults included)."""
    env = model_record(path)["env"]
    return {k: env[k] for k in OBSERVATION_OPTIONS}


def target_kind(path: str | Path) -> str | None:
    """:func:`target_kind_of_env` of a saved model's training env, read from the zip alone."""
    return target_kind_of_env(training_env(path))


# ---------------------------------------------------------------------- safe loading
#: Globals a ``:serialized:`` entry of a shipped model imports (module -> names; ``None``:
#: any name). A pickle naming anything else is refused unread (:func:`check_pickles`).
_ALLOWED_GLOBALS: dict[str, frozenset[str] | None] = {
    "collections": frozenset({"deque", "OrderedDict"}),
    "numpy": frozenset({"dtype", "ndarray"}),
    "numpy._core.multiarray": frozenset({"scalar", "_reconstruct"}),
    "numpy.core.multiarray": frozenset({"scalar", "_reconstruct"}),
    "numpy._core.numeric": frozenset({"_frombuffer"}),
    "numpy.core.numeric": frozenset({"_frombuffer"}),
    "numpy.random._pickle": frozenset({"__bit_generator_ctor", "__generator_ctor"}),
    "numpy.random._pcg64": frozenset({"PCG64"}),
    "numpy.random.bit_generator": frozenset({"SeedSequence", "__pyx_unpickle_SeedSequence"}),
    "gymnasium.spaces.box": frozenset({"Box"}),
    "gymnasium.spaces.discrete": frozenset({"Discrete"}),
    "gymnasium.spaces.dict": frozenset({"Dict"}),
    "torch.nn.modules.activation": frozenset({"Tanh", "ReLU"}),
    "sb3_contrib.common.maskable.policies": frozenset({"MaskableActorCriticPolicy"}),
    "training.slot_policy": frozenset({"SlotActorCriticPolicy"}),  # named, never unpickled
    "sb3_contrib.common.maskable.buffers": frozenset({"MaskableRolloutBuffer"}),
    "stable_baselines3.common.utils": frozenset(
        {"ConstantSchedule", "FloatSchedule", "LinearSchedule"}
    ),
}
_STRING_OPS = frozenset(
    {"SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE", "SHORT_BINSTRING",
     "BINSTRING", "STRING"}
)  # fmt: skip


def pickle_globals(payload: bytes) -> list[str]:
    """The ``module.name`` globals a pickle would import, read with :mod:`pickletools` (which
    executes nothing). A ``STACK_GLOBAL`` whose operands are not plain strings yields
    ``"<unknown>"``. Raises ``ValueError`` if ``payload`` is not a well-formed pickle."""
    out: list[str] = []
    pushed: list[Any] = []  # the last values pushed, strings or None (anything else)
    memo: dict[int, Any] = {}
    try:
        for op, arg, _ in pickletools.genops(payload):
            if op.name in _STRING_OPS:
                pushed.append(arg)
            elif op.name == "MEMOIZE":
                memo[len(memo)] = pushed[-1] if pushed else None
            elif op.name in ("BINPUT", "LONG_BINPUT", "PUT"):
                memo[int(arg)] = pushed[-1] if pushed else None
            elif op.name in ("BINGET", "LONG_BINGET", "GET"):
                pushed.append(memo.get(int(arg)))
            elif op.name == "GLOBAL" or op.name == "INST":
                out.append(".".join(str(arg).split(" ", 1)))
            elif op.name == "STACK_GLOBAL":
                mod, name = (pushed[-2], pushed[-1]) if len(pushed) >= 2 else (None, None)
                ok = isinstance(mod, str) and isinstance(name, str)
                out.append(f"{mod}.{name}" if ok else "<unknown>")
                pushed.append(None)
            else:
                pushed.append(None)
    except Exception as e:  # pickletools raises ValueError, but also others on garbage
        raise ValueError(f"not a well-formed pickle: {_first_line(e)}") from None
    return out


def _allowed(qualname: str) -> bool:
    mod, _, name = qualname.rpartition(".")
    names = _ALLOWED_GLOBALS.get(mod, frozenset())
    return names is None or name in names


def check_pickles(path: str | Path) -> None:
    """Raise ``ValueError`` naming the entry and the global if any ``:serialized:`` entry of a
    model zip's ``data`` would import something besides the numpy, gymnasium, torch and SB3
    names a MaskablePPO zip holds. Nothing is unpickled: a file carrying other code is
    refused, not loaded without it."""
    p = Path(path)
    for key, value in read_model_zip(p).items():
        if not (isinstance(value, Mapping) and ":serialized:" in value):
            continue
        try:
            payload = base64.b64decode(value[":serialized:"], validate=True)
            names = pickle_globals(payload)
        except (binascii.Error, ValueError, TypeError) as e:
            raise ValueError(
                f"{str(p)!r} is refused: data entry {key!r} is not a base64 pickle ({e})"
            ) from None
        bad = [g for g in names if not _allowed(g)]
        if bad:
            raise ValueError(
                f"{str(p)!r} is refused: data entry {key!r} is a pickle that would import "
                f"{bad[0]} (loading it would run that code); safe loading never unpickles. "
                f"Only if you trust the file: '{UNSAFE_PREFIX}PATH' / trust_pickles=True"
            )


def _spaces(env_options: Mapping[str, Any]) -> tuple[Any, Any]:
    """The per-robot observation Box and action space of the env a record describes."""
    from swarm_env.topology_v2 import parallel_env

    env = parallel_env(**env_options)
    try:
        agent = env.possible_agents[0]
        return env.observation_space(agent)["observation"], env.action_space(agent)
    finally:
        env.close()


def _policy_kwargs(net: Mapping[str, Any]) -> dict[str, Any]:
    import torch.nn as nn

    arch = net["net_arch"]
    pi, vf = (arch["pi"], arch["vf"]) if isinstance(arch, Mapping) else (arch, arch)
    act = {"tanh": nn.Tanh, "relu": nn.ReLU}[net["activation"]]
    return {"net_arch": {"pi": list(pi), "vf": list(vf)}, "activation_fn": act}


def _read_weights(p: Path, member: str, device: str) -> Any:
    """``torch.load(member, weights_only=True)``: tensors and plain containers only."""
    import torch

    with zipfile.ZipFile(p) as z:
        raw = z.read(member)
    return torch.load(io.BytesIO(raw), map_location=device, weights_only=True)


def _build_policy(p: Path, record: Mapping[str, Any], device: str) -> Any:
    """The ``MaskableActorCriticPolicy`` of ``record``'s network and env, with the zip's
    ``policy.pth`` weights (``ValueError`` naming the path if they do not load or fit)."""
    from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy

    obs_space, act_space = _spaces(record["env"])
    net = record["policy"]
    try:
        if net.get("kind") == "slots":
            from training.slot_policy import from_record

            cls, kwargs = from_record(net)
        else:
            cls, kwargs = MaskableActorCriticPolicy, _policy_kwargs(net)
        policy = cls(obs_space, act_space, lr_schedule=lambda _: 0.0, **kwargs)
    except ValueError as e:  # a slot record whose layout is not the recorded env's spaces
        raise ValueError(f"cannot build the network of {str(p)!r}: {e}") from None
    try:
        state = _read_weights(p, "policy.pth", device)
        policy.load_state_dict(state)
    except Exception as e:  # torch's UnpicklingError, a shape mismatch, a missing key
        raise ValueError(
            f"cannot load the PPO model {str(p)!r}: {type(e).__name__}: {_first_line(e)}"
        ) from None
    policy.to(device)
    policy.set_training_mode(False)
    return policy


def load_checkpoint_state(model: Any, path: str | Path) -> None:
    """Continue ``model`` (a MaskablePPO built from the run's config) from a checkpoint zip,
    without unpickling: the weights (``policy.pth``) and, if present, the optimizer state
    (``policy.optimizer.pth``) with ``weights_only=True``, and the counters ``num_timesteps``,
    ``_n_updates`` and ``_episode_num`` from ``data``'s JSON. Left behind (pickled in the zip):
    the last observations and the episode-info buffer, so a resume starts new rollouts and
    fresh rolling means. Raises whatever torch raises on a damaged or mismatched member."""
    p = Path(path)
    check_pickles(p)
    data = read_model_zip(p)
    device = str(model.device)
    model.policy.load_state_dict(_read_weights(p, "policy.pth", device))
    with zipfile.ZipFile(p) as z:
        has_optimizer = "policy.optimizer.pth" in z.namelist()
    if has_optimizer:
        model.policy.optimizer.load_state_dict(_read_weights(p, "policy.optimizer.pth", device))
    for key in ("num_timesteps", "_n_updates", "_episode_num"):
        value = data.get(key)
        if value is not None:
            if type(value) is not int or value < 0:
                raise ValueError(f"{str(p)!r}: data[{key!r}] = {value!r} is not a count")
            setattr(model, key, value)


def _first_line(e: BaseException, limit: int = 160) -> str:
    """The first line of an exception's message, cut to ``limit`` characters (torch's run to
    paragraphs)."""
    text = str(e).strip().splitlines()[0] if str(e).strip() else ""
    return text if len(text) <= limit else text[: limit - 3] + "..."


#: Members every SB3 model zip has (``data``: the JSON attributes; ``policy.pth``: the weights).
_MODEL_MEMBERS = ("data", "policy.pth")


def read_model_zip(path: str | Path) -> dict[str, Any]:
    """The ``data`` record of an SB3 model zip, after checking the file without torch.

    Raises
    ------
    FileNotFoundError
        If ``path`` is not a file.
    ValueError
        Naming the path and the fault, if it is not a zip (random bytes, truncated), a member
        fails its CRC or decompression check (damaged), ``data`` or ``policy.pth`` is missing,
        or ``data`` is not JSON. (A ``policy.pth`` that is intact as a zip member but not a
        torch file is found only by loading it: :meth:`PPOPolicy.load`.)
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no PPO model at {str(p)!r}")
    try:
        with zipfile.ZipFile(p) as z:
            for info in z.infolist():
                try:
                    with z.open(info) as f:
                        while f.read(1 << 20):
                            pass
                except (zipfile.BadZipFile, zlib.error, EOFError):
                    raise ValueError(
                        f"{str(p)!r} is damaged: member {info.filename!r} fails its CRC or "
                        "decompression check"
                    ) from None
            missing = [m for m in _MODEL_MEMBERS if m not in z.namelist()]
            if missing:
                raise ValueError(f"{str(p)!r} is not an SB3 model zip: it lacks {missing}")
            return json.loads(z.read("data"))
    except (zipfile.BadZipFile, EOFError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{str(p)!r} is not an SB3 model zip: {e}") from None


def training_env(path: str | Path) -> dict[str, Any]:
    """The env options a model saved by ``training.train`` was trained with, defaults
    included (:func:`model_record`; from the zip and its card, without torch)."""
    return dict(model_record(path)["env"])


@functools.lru_cache(maxsize=16)
def _load_cached(path: str, mtime_ns: int, device: str, trust_pickles: bool) -> PPOPolicy:
    return PPOPolicy.load(path, device=device, trust_pickles=trust_pickles)


def load_cached(path: str | Path, device: str = "cpu", *, trust_pickles: bool = False) -> PPOPolicy:
    """:meth:`PPOPolicy.load`, shared per (file, modification time, device, opt-in)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no PPO model at {str(p)!r}")
    return _load_cached(str(path), p.stat().st_mtime_ns, device, bool(trust_pickles))


def from_spec(spec: str, device: str = "cpu") -> PPOPolicy:
    """``"ppo:PATH"`` -> ``PPOPolicy.load(PATH)``; ``"ppo-unsafe:PATH"`` -> the same with
    ``trust_pickles=True``; any other spec raises ``ValueError``."""
    for prefix, trust in ((SPEC_PREFIX, False), (UNSAFE_PREFIX, True)):
        if spec.startswith(prefix) and len(spec) > len(prefix):
            return PPOPolicy.load(spec[len(prefix) :], device=device, trust_pickles=trust)
    raise ValueError(f"policy spec {spec!r} is not of the form 'ppo:PATH' (or 'ppo-unsafe:PATH')")
