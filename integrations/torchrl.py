"""TorchRL adapter: the env as a TorchRL ``EnvBase``, a masked MAPPO / IPPO actor-critic, a loop.

Keys (``G = "robot"``, the one agent group; ``N`` robots, ``D`` observation features, ``A``
actions; batch dims of a collector or a vectorised env come first):

================================  ======================  ======================================
key                               shape, dtype            what it is
================================  ======================  ======================================
``OBS_KEY``                       ``(N, D)`` float32      ``("robot", "observation",
                                                          "observation")``: each robot's
                                                          observation (TorchRL keeps the env's
                                                          dict nesting)
``MASK_KEY``                      ``(N, A)`` bool         ``("robot", "action_mask")``: legal
                                                          actions now (lifted out of the obs)
``ACTION_KEY``                    ``(N,)`` int64          ``("robot", "action")``
``REWARD_KEY``                    ``(N, 1)`` float32      ``("robot", "reward")``, under
                                                          ``"next"``: the team reward, repeated
``("robot", "done")`` etc.        ``(N, 1)`` bool         per-robot done / terminated / truncated
``"done"`` etc.                   ``(1,)`` bool           the env's done (all robots end together)
``STATE_KEY``                     ``(S,)`` float32        ``"state"``: ``env.state()``, the global
                                                          vector for centralised critics
``("robot", "info", name)``       ``(N,)`` float32        the env's scalar infos, e.g.
                                                          ``ILLEGAL_KEY`` (this step's masked-out
                                                          requests, a team count)
================================  ======================  ======================================

``("robot", "mask")`` is TorchRL's agent-alive mask (always true here: robots never leave).

Contract
--------
* :func:`make_env` builds ``PettingZooWrapper(swarm_env.topology_v2.parallel_env(**options),
  use_mask=True, categorical_actions=True, return_state=True)``;
  ``torchrl.envs.utils.check_env_specs`` passes on it.
* :func:`make_actor` is a ``ProbabilisticActor`` with a ``MaskedCategorical`` over
  ``MASK_KEY``: it samples only legal actions, and writes ``LOG_PROB_KEY``.
* :func:`make_critic` is a per-robot value head: ``centralised=True`` (MAPPO) reads every
  robot's observation, ``False`` (IPPO) only the robot's own.
* :func:`train_ppo` runs a few PPO iterations (``Collector``, GAE, ``ClipPPOLoss``) and
  returns one :class:`IterationStats` per iteration; it is a compact reference loop, not a
  tuned trainer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss, ValueEstimators

import swarm_env

__all__ = [
    "ACTION_KEY",
    "GROUP",
    "ILLEGAL_KEY",
    "LOG_PROB_KEY",
    "MASK_KEY",
    "OBS_KEY",
    "REWARD_KEY",
    "STATE_KEY",
    "IterationStats",
    "illegal_actions",
    "make_actor",
    "make_critic",
    "make_env",
    "train_ppo",
]

GROUP = "robot"
OBS_KEY = (GROUP, "observation", "observation")
MASK_KEY = (GROUP, "action_mask")
ACTION_KEY = (GROUP, "action")
REWARD_KEY = (GROUP, "reward")
LOG_PROB_KEY = (GROUP, "sample_log_prob")
VALUE_KEY = (GROUP, "state_value")
STATE_KEY = "state"
ILLEGAL_KEY = (GROUP, "info", "ops_illegal")


def make_env(seed: int | None = None, **options: Any) -> PettingZooWrapper:
    """The env with ``options`` (:class:`~swarm_env.SwarmConfig` fields) as a TorchRL env."""
    return PettingZooWrapper(
        swarm_env.topology_v2.parallel_env(**options),
        use_mask=True,
        categorical_actions=True,
        return_state=True,
        seed=seed,
    )


def _sizes(env: PettingZooWrapper) -> tuple[int, int, int]:
    n, d = env.full_observation_spec[OBS_KEY].shape[-2:]
    a = env.full_action_spec[ACTION_KEY].space.n
    return int(n), int(d), int(a)


def make_actor(
    env: PettingZooWrapper, hidden: int = 64, depth: int = 2, share_params: bool = True
) -> ProbabilisticActor:
    """A decentralised masked policy: logits from the robot's own observation, masked by
    ``MASK_KEY`` (one network shared by every robot unless ``share_params=False``)."""
    n, d, a = _sizes(env)
    net = MultiAgentMLP(
        n_agent_inputs=d,
        n_agent_outputs=a,
        n_agents=n,
        centralized=False,
        share_params=share_params,
        depth=depth,
        num_cells=hidden,
        activation_class=nn.Tanh,
    )
    module = TensorDictModule(net, in_keys=[OBS_KEY], out_keys=[(GROUP, "logits")])
    return ProbabilisticActor(
        module,
        in_keys={"logits": (GROUP, "logits"), "mask": MASK_KEY},
        out_keys=[ACTION_KEY],
        spec=env.full_action_spec[ACTION_KEY],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
        log_prob_key=LOG_PROB_KEY,
    )


def make_critic(
    env: PettingZooWrapper, centralised: bool = True, hidden: int = 64, depth: int = 2
) -> TensorDictModule:
    """Per-robot state values at ``(robot, state_value)``: MAPPO's centralised critic (every
    robot's observation in, ``centralised=True``) or IPPO's independent one."""
    n, d, _ = _sizes(env)
    net = MultiAgentMLP(
        n_agent_inputs=d,
        n_agent_outputs=1,
        n_agents=n,
        centralized=centralised,
        share_params=True,
        depth=depth,
        num_cells=hidden,
        activation_class=nn.Tanh,
    )
    return TensorDictModule(net, in_keys=[OBS_KEY], out_keys=[VALUE_KEY])


@dataclass(frozen=True)
class IterationStats:
    """One PPO iteration: frames collected so far, the mean loss terms of the last epoch, the
    mean step reward and the masked-out requests the env counted in this batch."""

    frames: int
    loss_objective: float
    loss_critic: float
    loss_entropy: float
    mean_reward: float
    illegal: int


def illegal_actions(batch: Any) -> int:
    """Masked-out requests the env counted in a collected batch (``ops_illegal`` is a team
    count, repeated for every robot, so one robot's column is summed)."""
    return int(batch.get(("next", *ILLEGAL_KEY))[..., 0].sum().item())


def train_ppo(
    env: PettingZooWrapper,
    iterations: int = 3,
    frames_per_batch: int = 200,
    centralised: bool = True,
    epochs: int = 2,
    minibatch: int = 50,
    lr: float = 3e-4,
    seed: int = 0,
) -> tuple[ProbabilisticActor, list[IterationStats]]:
    """Train a masked actor with MAPPO (``centralised=True``) or IPPO; return it and the stats.

    A batch holds ``frames_per_batch`` env steps (each with every robot's transition);
    minibatches are drawn from it ``epochs`` times per iteration.
    """
    torch.manual_seed(seed)
    actor = make_actor(env)
    critic = make_critic(env, centralised=centralised)
    collector = Collector(
        env,
        actor,
        frames_per_batch=frames_per_batch,
        total_frames=frames_per_batch * iterations,
        # the MLP policy needs no InitTracker (no recurrent state to reset)
        auto_register_policy_transforms=False,
    )
    loss = ClipPPOLoss(actor, critic, entropy_coeff=0.01, normalize_advantage=False)
    loss.set_keys(
        reward=REWARD_KEY,
        action=ACTION_KEY,
        sample_log_prob=LOG_PROB_KEY,
        value=VALUE_KEY,
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), lr=lr)

    stats: list[IterationStats] = []
    frames = 0
    for batch in collector:
        frames += batch.numel()
        with torch.no_grad():
            loss.value_estimator(
                batch,
                params=loss.critic_network_params,
                target_params=loss.target_critic_network_params,
            )
        flat = batch.reshape(-1)
        for _ in range(epochs):
            terms = []
            for idx in torch.randperm(flat.numel()).split(minibatch):
                out = loss(flat[idx])
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                optim.zero_grad()
                total.backward()
                nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
                terms.append(torch.stack([out[k].detach() for k in _LOSS_TERMS]))
        mean = torch.stack(terms).mean(0)
        stats.append(
            IterationStats(
                frames=frames,
                loss_objective=float(mean[0]),
                loss_critic=float(mean[1]),
                loss_entropy=float(mean[2]),
                mean_reward=float(batch.get(("next", *REWARD_KEY)).mean()),
                illegal=illegal_actions(batch),
            )
        )
        collector.update_policy_weights_()
    collector.shutdown()
    return actor, stats


_LOSS_TERMS = ("loss_objective", "loss_critic", "loss_entropy")
