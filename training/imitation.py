"""Behaviour cloning from a teacher policy: demonstrations and a warm start for MaskablePPO.

Contract
--------
* A **teacher** is any object with ``reset(seed)`` and ``act(observations) -> {agent: action}``
  over the env's dict observations (the rule baselines' interface), built from an env by
  ``Class.for_env(env)``. :func:`load_teacher` resolves ``"module:Class"`` (an entry point, as
  in gymnasium's registry); ``training`` never imports ``baselines`` itself (DESIGN §2), the
  config names the class.
* :func:`collect_demonstrations` runs the teacher in fresh envs built from the same
  :class:`~swarm_env.env.config.SwarmConfig` fields as training, episode ``e`` seeded
  ``seed_base + e`` (env and teacher alike), until at least ``frames`` frames (one robot's
  step each) are recorded, always whole episodes. It records, per frame, the robot's
  observation vector, its action mask and the teacher's action, and the discounted return
  ``G_t = r_t + γ G_{t+1}`` of the team reward from that step to the episode's end (no
  bootstrap at a time limit: a warm start, not an estimate PPO relies on). A teacher action
  the mask forbids raises ``ValueError`` (the env would refuse it too).
* :func:`pretrain` fits a ``MaskablePPO`` model's policy to the demonstrations: the actor by
  cross-entropy of the teacher's action under the masked distribution, the critic by squared
  error to ``G_t`` (weight ``vf_coef``), with its own Adam (the model's optimizer is left as
  it was). Mini-batches are drawn from ``np.random.default_rng(seed)``, so equal inputs and
  torch seeds give equal weights. It returns the masked argmax agreement with the teacher
  before and after (on all frames and on the teacher's operations), and the losses per epoch.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "Demonstrations",
    "PretrainReport",
    "agreement",
    "collect_demonstrations",
    "load_teacher",
    "pretrain",
]


@dataclass(frozen=True)
class Demonstrations:
    """Frames recorded from a teacher (row ``i`` is one robot at one step).

    Attributes
    ----------
    obs : (F, D) float32
        Observation vectors (the env's ``"observation"``).
    masks : (F, A) bool
        Action masks.
    actions : (F,) int64
        The teacher's actions.
    returns : (F,) float32
        Discounted team return from that step on.
    episodes : int
        Whole episodes recorded.
    episode_returns : (episodes,) float64
        Undiscounted team return of each episode.
    wall_s : float
        Time taken to record them.
    """

    obs: np.ndarray
    masks: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    episodes: int
    episode_returns: np.ndarray
    wall_s: float

    @property
    def frames(self) -> int:
        """Number of recorded frames."""
        return int(self.actions.shape[0])


@dataclass(frozen=True)
class PretrainReport:
    """What :func:`pretrain` did: agreement with the teacher, losses, time."""

    agreement_before: float  #: all frames
    agreement_after: float
    operations_agreement_before: float  #: frames where the teacher operated
    operations_agreement_after: float
    policy_loss: list[float] = field(default_factory=list)  #: per epoch, mean cross-entropy
    value_loss: list[float] = field(default_factory=list)  #: per epoch, mean squared error
    wall_s: float = 0.0


def load_teacher(entry_point: str) -> type:
    """The class named by ``"module:Class"`` (e.g. ``"baselines.line:LinePolicy"``).

    Raises
    ------
    ValueError
        If the string is not ``module:Class``, the module cannot be imported, it has no such
        attribute, or the class has no ``for_env`` constructor.
    """
    if not isinstance(entry_point, str) or entry_point.count(":") != 1:
        raise ValueError(f"teacher must be 'module:Class', got {entry_point!r}")
    mod_name, cls_name = entry_point.split(":")
    if not mod_name or not cls_name:
        raise ValueError(f"teacher must be 'module:Class', got {entry_point!r}")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as e:
        raise ValueError(f"teacher {entry_point!r}: cannot import {mod_name!r} ({e})") from None
    cls = getattr(mod, cls_name, None)
    if cls is None:
        raise ValueError(f"teacher {entry_point!r}: module {mod_name!r} has no {cls_name!r}")
    if not callable(getattr(cls, "for_env", None)):
        raise ValueError(f"teacher {entry_point!r} has no for_env(env) constructor")
    return cls


def collect_demonstrations(
    teacher: type,
    env_kwargs: Mapping[str, Any],
    frames: int,
    *,
    gamma: float,
    seed_base: int,
    **teacher_kwargs: Any,
) -> Demonstrations:
    """Run ``teacher`` for at least ``frames`` frames of whole episodes (see module doc)."""
    from swarm_env.topology_v2 import parallel_env

    if isinstance(frames, bool) or not isinstance(frames, int | np.integer) or frames < 1:
        raise ValueError(f"frames must be an integer >= 1, got {frames!r}")
    if not 0 < gamma <= 1:
        raise ValueError(f"gamma = {gamma!r} is invalid: must be in (0, 1]")
    t0 = time.perf_counter()
    env = parallel_env(**dict(env_kwargs))
    policy = teacher.for_env(env, **teacher_kwargs)
    obs_rows: list[np.ndarray] = []
    mask_rows: list[np.ndarray] = []
    act_rows: list[np.ndarray] = []
    ret_rows: list[np.ndarray] = []
    ep_returns: list[float] = []
    total = 0
    episode = 0
    try:
        while total < frames:
            seed = seed_base + episode
            observations, _ = env.reset(seed=seed)
            policy.reset(seed)
            step_sizes: list[int] = []
            rewards: list[float] = []
            while env.agents:
                agents = list(env.agents)
                actions = policy.act(observations)
                o = np.stack([observations[a]["observation"] for a in agents])
                m = np.stack([observations[a]["action_mask"] for a in agents]).astype(bool)
                act = np.array([actions[a] for a in agents], dtype=np.int64)
                bad = ~m[np.arange(len(agents)), act]
                if bad.any():
                    i = int(np.flatnonzero(bad)[0])
                    raise ValueError(
                        f"teacher {teacher.__name__} chose action {int(act[i])} for {agents[i]}, "
                        f"which its action mask forbids (episode seed {seed})"
                    )
                observations, rew, _, _, _ = env.step(actions)
                obs_rows.append(o.astype(np.float32, copy=False))
                mask_rows.append(m)
                act_rows.append(act)
                step_sizes.append(len(agents))
                rewards.append(float(rew[agents[0]]))  # the team reward: every robot's
            g = 0.0
            disc = np.empty(len(rewards), dtype=np.float64)
            for t in range(len(rewards) - 1, -1, -1):
                g = rewards[t] + gamma * g
                disc[t] = g
            ret_rows.append(np.repeat(disc, step_sizes).astype(np.float32))
            ep_returns.append(float(sum(rewards)))
            total += int(sum(step_sizes))
            episode += 1
    finally:
        env.close()
    return Demonstrations(
        obs=np.concatenate(obs_rows),
        masks=np.concatenate(mask_rows),
        actions=np.concatenate(act_rows),
        returns=np.concatenate(ret_rows),
        episodes=episode,
        episode_returns=np.asarray(ep_returns),
        wall_s=time.perf_counter() - t0,
    )


def agreement(model: Any, demos: Demonstrations, batch_size: int = 8192) -> tuple[float, float]:
    """Where the model's deterministic (masked argmax) action is the teacher's: the fraction
    of all frames, and of the frames where the teacher operated (action ``!= 0``, no-op; NaN if
    it never did). Rules mostly wait, so the second is the informative one."""
    import torch

    policy = model.policy
    hit = np.empty(demos.frames, dtype=bool)
    with torch.no_grad():
        for lo in range(0, demos.frames, batch_size):
            sl = slice(lo, lo + batch_size)
            obs = torch.as_tensor(demos.obs[sl], device=policy.device)
            dist = policy.get_distribution(obs, action_masks=demos.masks[sl])
            pred = dist.get_actions(deterministic=True).cpu().numpy()
            hit[sl] = pred == demos.actions[sl]
    active = demos.actions != 0
    return float(hit.mean()), float(hit[active].mean()) if active.any() else float("nan")


def pretrain(
    model: Any,
    demos: Demonstrations,
    *,
    epochs: int,
    batch_size: int,
    learning_rate: float,
    vf_coef: float,
    seed: int,
) -> PretrainReport:
    """Fit ``model.policy`` (a MaskablePPO policy) to ``demos`` (see module doc)."""
    import torch

    for name, v, lo in (("epochs", epochs, 1), ("batch_size", batch_size, 1)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    t0 = time.perf_counter()
    policy = model.policy
    before, ops_before = agreement(model, demos)
    opt = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    rng = np.random.default_rng(seed)
    obs_all = torch.as_tensor(demos.obs, device=policy.device)
    act_all = torch.as_tensor(demos.actions, device=policy.device)
    ret_all = torch.as_tensor(demos.returns, device=policy.device)
    pol_losses: list[float] = []
    val_losses: list[float] = []
    policy.set_training_mode(True)
    for _ in range(epochs):
        order = rng.permutation(demos.frames)
        p_sum = v_sum = 0.0
        for lo in range(0, demos.frames, batch_size):
            idx = order[lo : lo + batch_size]
            idx_t = torch.as_tensor(idx, device=policy.device)
            values, log_prob, _ = policy.evaluate_actions(
                obs_all[idx_t], act_all[idx_t], action_masks=demos.masks[idx]
            )
            p_loss = -log_prob.mean()
            v_loss = torch.nn.functional.mse_loss(values.flatten(), ret_all[idx_t])
            loss = p_loss + vf_coef * v_loss
            opt.zero_grad()
            loss.backward()
            opt.step()
            p_sum += float(p_loss.detach()) * len(idx)
            v_sum += float(v_loss.detach()) * len(idx)
        pol_losses.append(p_sum / demos.frames)
        val_losses.append(v_sum / demos.frames)
    policy.set_training_mode(False)
    after, ops_after = agreement(model, demos)
    return PretrainReport(
        before, after, ops_before, ops_after, pol_losses, val_losses, time.perf_counter() - t0
    )
