"""A permutation-equivariant policy over the neighbour slots: ``[ppo] policy = "slots"``.

Contract
--------
:class:`SlotNetwork` reads the flat observation through its :class:`ObservationLayout` (the
one source of field indices) and the action vector through its :class:`ActionCodec`:

* **Tokens.** The observer's own features (``self_*``, ``task``) make one *own* token; each
  neighbour slot ``k`` makes a *slot* token from its features (``nbr_*``) and a masked mean,
  over its ``K - 1`` 2-hop entries (``hop2_*`` row ``k``: slot ``k``'s own neighbours, see
  :mod:`swarm_env.env.observations`), of a shared per-entry embedding. The observation has no
  per-pair fields: a pair ``(l, k)`` is seen through its two slots' tokens.
* **Mixing.** ``layers`` pre-norm self-attention blocks (``heads`` heads, width ``slot_dim``)
  over the own token and the *occupied* slot tokens (``nbr_present``; empty slots are masked
  out as keys and their tokens are zeroed after every block, so nothing in an empty slot --
  features or 2-hop row -- reaches any output).
* **Heads, tied to the slots they address.** no-op from the pooled summary (own token and the
  masked mean of the slot tokens); ``L(k)`` from slot token ``k``; ``LT``, ``SL``, ``SLT`` of
  the ordered pair ``(l, k)`` from a pair embedding ``act(U e_l + V e_k + b)`` (one hidden
  layer of the concatenation, computed per slot and broadcast, so a pair costs ``slot_dim``
  additions). The value reads the pooled summary.

So a permutation ``π`` of the neighbour slots (with their 2-hop rows) permutes the ``L``
logits by ``π`` and the pair logits by ``(l, k) -> (π l, π k)`` and leaves the no-op logit and
the value unchanged (tested to 1e-5). Nothing depends on the swarm size N: the same weights
run at any N with the same ``max_neighbors``.

:class:`SlotActorCriticPolicy` is a ``MaskableActorCriticPolicy`` whose ``mlp_extractor`` is a
:class:`SlotNetwork` returning ``(logits, value latent)`` and whose ``action_net`` is the
identity: SB3's ``forward``, ``evaluate_actions``, ``get_distribution`` and
``predict_values`` run unchanged, and the action masks apply through ``MaskableCategorical``
as for the MLP. Its constructor arguments are plain values (``max_neighbors``, ``task_dim``,
``slot_dim``, ``heads``, ``layers``, ``activation``), the record
``training.policy.network_record``
writes and ``training.policy`` rebuilds from (:func:`from_record`), loading the weights with
``torch.load(weights_only=True)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from torch import nn

from swarm_env.env.actions import ActionCodec
from swarm_env.env.observations import ObservationLayout

__all__ = [
    "SLOT_POLICY",
    "SlotActorCriticPolicy",
    "SlotNetwork",
    "from_record",
]

#: The ``[ppo] policy`` value (and the record's ``"kind"``) that selects this network.
SLOT_POLICY = "slots"

_ACT = {"tanh": nn.Tanh, "relu": nn.ReLU}

# Per-entry input widths (see SlotNetwork._tokens): a 2-hop entry's degree, locked flag,
# position relative to the observer and to its neighbour; a slot's degree, locked and leaf
# flags, relative position and distance.
_HOP_IN = 6
_NBR_IN = 6


class _Block(nn.Module):
    """Pre-norm self-attention and feed-forward, both residual, over ``(B, T, d)`` tokens with
    a ``(B, T)`` bool key mask (``True`` = attend). Token order only enters through the mask,
    so the block is permutation-equivariant."""

    def __init__(self, d: int, heads: int, act: type[nn.Module]) -> None:
        super().__init__()
        self.heads = heads
        self.norm1 = nn.LayerNorm(d)
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)
        self.norm2 = nn.LayerNorm(d)
        self.ff = nn.Sequential(nn.Linear(d, 2 * d), act(), nn.Linear(2 * d, d))

    def forward(self, x: torch.Tensor, keys: torch.Tensor) -> torch.Tensor:
        B, T, d = x.shape
        qkv = self.qkv(self.norm1(x)).view(B, T, 3, self.heads, d // self.heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4)  # each (B, heads, T, d / heads)
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=keys[:, None, None, :])
        x = x + self.proj(a.transpose(1, 2).reshape(B, T, d))
        return x + self.ff(self.norm2(x))


class SlotNetwork(nn.Module):
    """Observation ``(B, layout.size)`` -> ``(logits (B, codec.n_actions), value latent (B,
    slot_dim))``, equivariant in the neighbour slots (module doc). ``ValueError`` for a
    ``slot_dim`` not divisible by ``heads`` or a layout and codec of different ``K``."""

    def __init__(
        self,
        layout: ObservationLayout,
        codec: ActionCodec,
        slot_dim: int = 32,
        heads: int = 4,
        layers: int = 2,
        activation: str = "relu",
    ) -> None:
        super().__init__()
        if layout.K != codec.K:
            raise ValueError(f"layout has K = {layout.K}, the action codec K = {codec.K}")
        if slot_dim % heads:
            raise ValueError(f"slot_dim = {slot_dim} must be divisible by heads = {heads}")
        if activation not in _ACT:
            raise ValueError(f"activation = {activation!r} must be one of {list(_ACT)}")
        self.layout, self.codec = layout, codec
        self.K = layout.K
        self.latent_dim_pi = codec.n_actions
        self.latent_dim_vf = slot_dim
        act = _ACT[activation]
        d = slot_dim
        own_in = 4 + layout.task_dim
        self.hop = nn.Sequential(nn.Linear(_HOP_IN, d), act())
        self.slot_in = nn.Sequential(nn.Linear(_NBR_IN + d, d), act(), nn.Linear(d, d))
        self.own_in = nn.Sequential(nn.Linear(own_in, d), act(), nn.Linear(d, d))
        self.blocks = nn.ModuleList(_Block(d, heads, act) for _ in range(layers))
        self.norm = nn.LayerNorm(d)
        self.summary = nn.Sequential(nn.Linear(2 * d, d), act())
        self.value = nn.Sequential(nn.Linear(2 * d, d), act())
        self.noop_head = nn.Linear(d, 1)
        self.l_head = nn.Sequential(nn.Linear(d, d), act(), nn.Linear(d, 1))
        self.pair_first = nn.Linear(d, d)
        self.pair_second = nn.Linear(d, d, bias=False)
        self.pair_act = act()
        self.pair_head = nn.Linear(d, 3)  # LT, SL, SLT: the codec's segment order
        self.register_buffer("_pf", torch.tensor(codec.pair_first), persistent=False)
        self.register_buffer("_ps", torch.tensor(codec.pair_second), persistent=False)

    def output_heads(self) -> list[nn.Module]:
        """The layers that emit logits (initialised with a small gain, as SB3's action net)."""
        return [self.noop_head, self.l_head[-1], self.pair_head]

    def _field(self, obs: torch.Tensor, name: str) -> torch.Tensor:
        s, shape = self.layout.fields[name]
        return obs[:, s].reshape((obs.shape[0], *shape))

    def _tokens(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(tokens (B, 1 + K, d), keys (B, 1 + K) bool)``: own token first, empty slots'
        tokens zero."""
        f = partial(self._field, obs)
        present = f("nbr_present") > 0.5  # (B, K)
        pm = present.unsqueeze(-1).to(obs.dtype)
        rel = f("nbr_rel_pos") * pm  # (B, K, 2)
        hop_p = (f("hop2_present") > 0.5).unsqueeze(-1).to(obs.dtype) * pm.unsqueeze(-1)
        hop_rel = f("hop2_rel_pos")
        hop_x = torch.cat(
            [
                f("hop2_degree").unsqueeze(-1),
                f("hop2_locked").unsqueeze(-1),
                hop_rel,
                hop_rel - rel.unsqueeze(2),
            ],
            dim=-1,
        )  # (B, K, K-1, 6)
        hop = (self.hop(hop_x) * hop_p).sum(2) / hop_p.sum(2).clamp(min=1.0)  # (B, K, d)
        nbr_x = torch.cat(
            [
                f("nbr_degree").unsqueeze(-1),
                f("nbr_locked").unsqueeze(-1),
                f("nbr_leaf").unsqueeze(-1),
                rel,
                rel.norm(dim=-1, keepdim=True),
            ],
            dim=-1,
        )  # (B, K, 6)
        slots = self.slot_in(torch.cat([nbr_x * pm, hop], dim=-1)) * pm
        own_names = ("self_degree", "self_locked", "self_leaf", "self_hidden", "task")
        own_x = torch.cat([f(n).reshape(obs.shape[0], -1) for n in own_names], dim=-1)
        own = self.own_in(own_x).unsqueeze(1)
        keys = torch.cat([torch.ones_like(present[:, :1]), present], dim=1)
        return torch.cat([own, slots], dim=1), keys

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x, keys = self._tokens(obs)
        zero_empty = keys.unsqueeze(-1).to(x.dtype)
        for block in self.blocks:
            x = block(x, keys) * zero_empty
        x = self.norm(x) * zero_empty
        own, slots = x[:, 0], x[:, 1:]
        pm = zero_empty[:, 1:]
        mean = slots.sum(1) / pm.sum(1).clamp(min=1.0)
        pooled = torch.cat([own, mean], dim=-1)
        noop = self.noop_head(self.summary(pooled))  # (B, 1)
        leaf = self.l_head(slots).squeeze(-1)  # (B, K)
        u, v = self.pair_first(slots), self.pair_second(slots)
        pair = self.pair_head(self.pair_act(u[:, self._pf] + v[:, self._ps]))  # (B, P, 3)
        logits = torch.cat([noop, leaf, pair.transpose(1, 2).reshape(obs.shape[0], -1)], dim=1)
        return logits, self.value(pooled)

    def forward_actor(self, obs: torch.Tensor) -> torch.Tensor:
        return self.forward(obs)[0]

    def forward_critic(self, obs: torch.Tensor) -> torch.Tensor:
        return self.forward(obs)[1]


class SlotActorCriticPolicy(MaskableActorCriticPolicy):
    """``MaskableActorCriticPolicy`` with a :class:`SlotNetwork` in place of the MLPs (module
    doc). ``max_neighbors`` and ``task_dim`` give the layout; ``ValueError`` if the spaces are
    not that layout's observation Box and action space."""

    def __init__(
        self,
        observation_space: Any,
        action_space: Any,
        lr_schedule: Any,
        *,
        max_neighbors: int,
        task_dim: int,
        slot_dim: int = 32,
        heads: int = 4,
        layers: int = 2,
        activation: str = "relu",
        **kwargs: Any,
    ) -> None:
        self.layout = ObservationLayout(max_neighbors, task_dim)
        self.codec = ActionCodec(max_neighbors)
        shape = tuple(observation_space.shape)
        if shape != (self.layout.size,):
            raise ValueError(
                f"observation space {shape} is not the layout's ({self.layout.size},) "
                f"(max_neighbors = {max_neighbors}, task_dim = {task_dim})"
            )
        if getattr(action_space, "n", None) != self.codec.n_actions:
            raise ValueError(
                f"action space {action_space} is not Discrete({self.codec.n_actions}) "
                f"(max_neighbors = {max_neighbors})"
            )
        self.slot_args = {
            "max_neighbors": int(max_neighbors),
            "task_dim": int(task_dim),
            "slot_dim": int(slot_dim),
            "heads": int(heads),
            "layers": int(layers),
            "activation": activation,
        }
        super().__init__(observation_space, action_space, lr_schedule, net_arch=[], **kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(self.slot_args)
        data.pop("net_arch", None)
        return data

    def _build_mlp_extractor(self) -> None:
        a = self.slot_args
        self.mlp_extractor = SlotNetwork(
            self.layout, self.codec, a["slot_dim"], a["heads"], a["layers"], a["activation"]
        ).to(self.device)

    def _build(self, lr_schedule: Any) -> None:
        # SB3's _build with the logits taken from the network: no Linear action net.
        self._build_mlp_extractor()
        self.action_net = nn.Identity()
        self.value_net = nn.Linear(self.mlp_extractor.latent_dim_vf, 1)
        if self.ortho_init:
            self.mlp_extractor.apply(partial(self.init_weights, gain=np.sqrt(2)))
            for head in self.mlp_extractor.output_heads():
                head.apply(partial(self.init_weights, gain=0.01))
            self.value_net.apply(partial(self.init_weights, gain=1.0))
        self.optimizer = self.optimizer_class(
            self.parameters(),
            lr=lr_schedule(1),  # type: ignore[call-arg]
            **self.optimizer_kwargs,
        )


def from_record(net: Mapping[str, Any]) -> tuple[type[SlotActorCriticPolicy], dict[str, Any]]:
    """``(policy class, policy_kwargs)`` of a model record's ``"policy"`` entry of kind
    ``"slots"`` (``training.policy.network_record``; checked by ``training.policy.model_record``):
    how ``training.train`` builds the network and the safe loader rebuilds it."""
    return SlotActorCriticPolicy, {k: v for k, v in net.items() if k != "kind"}
