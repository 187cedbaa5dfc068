"""Team-episode evaluation of a policy on a :class:`~training.vec_env.SwarmVecEnv`.

Why not ``stable_baselines3.common.evaluation.evaluate_policy``: it counts one episode per
VecEnv row that reports ``done``, and a ``SwarmVecEnv`` has N rows per env copy that end
together, so every team episode is counted N times (and its ``n_eval_episodes`` is reached
N times too early). :func:`evaluate_team` counts each copy's episode once, from the
``infos[r]["episode"]`` record the VecEnv puts on robot 0's row only.

Contract
--------
* ``model`` is anything with SB3's ``predict(obs, deterministic=..., action_masks=...)``: a
  ``MaskablePPO``, its policy, or :class:`~training.policy.PPOPolicy`'s ``.policy``. The masks
  of the current observations are always passed, so a masked policy never acts illegally.
* Episodes are spread evenly over the copies (copy ``i`` contributes
  ``(n_episodes + i) // k`` of them, SB3's scheme), so short episodes are not over-sampled;
  episodes a copy finishes beyond its share are ignored.
* Returns per-episode team returns (the sum of the shared reward), lengths in env steps, and
  whether each terminated (met its target), in copy order, then finishing order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from training.vec_env import SwarmVecEnv

__all__ = ["TeamEvaluation", "evaluate_team"]


@dataclass(frozen=True)
class TeamEvaluation:
    """The episodes :func:`evaluate_team` ran, one entry per team episode."""

    returns: np.ndarray
    """``(n_episodes,)`` float: each episode's team return."""
    lengths: np.ndarray
    """``(n_episodes,)`` int: each episode's length in env steps."""
    successes: np.ndarray
    """``(n_episodes,)`` bool: the episode terminated (its target was met)."""

    @property
    def mean_return(self) -> float:
        return float(self.returns.mean())

    @property
    def std_return(self) -> float:
        return float(self.returns.std())


def evaluate_team(
    model: Any,
    venv: SwarmVecEnv,
    n_episodes: int = 10,
    *,
    deterministic: bool = True,
    max_steps: int = 1_000_000,
) -> TeamEvaluation:
    """Run ``model`` on ``venv`` until ``n_episodes`` team episodes have ended.

    Parameters
    ----------
    model
        Has ``predict(obs, deterministic=..., action_masks=...)`` (see the module docstring).
    venv : SwarmVecEnv
        Reset here (seed it beforehand with ``venv.seed(s)`` for reproducible episodes).
    n_episodes : int
        Team episodes to collect, ``>= 1``.
    deterministic : bool
        Most probable actions (default) or sampled ones.
    max_steps : int
        A bound on vectorised steps, so a policy that never ends an episode cannot hang.

    Raises
    ------
    TypeError
        ``venv`` is not a :class:`SwarmVecEnv`.
    ValueError
        ``n_episodes < 1``.
    RuntimeError
        ``max_steps`` passed before every copy finished its share.
    """
    if not isinstance(venv, SwarmVecEnv):
        raise TypeError(f"venv must be a SwarmVecEnv, got {type(venv).__name__}")
    if isinstance(n_episodes, bool) or int(n_episodes) != n_episodes or n_episodes < 1:
        raise ValueError(f"n_episodes = {n_episodes!r} is invalid: must be an integer >= 1")
    k, first = venv.n_copies, venv.first_rows.tolist()  # a copy's episode is on its first row
    share = np.array([(n_episodes + i) // k for i in range(k)], dtype=np.int64)
    got: list[list[tuple[float, int, bool]]] = [[] for _ in range(k)]
    obs = venv.reset()
    for _ in range(max_steps):
        if all(len(got[c]) >= share[c] for c in range(k)):
            break
        masks = venv.action_masks()
        actions, _ = model.predict(obs, deterministic=deterministic, action_masks=masks)
        obs, _, dones, infos = venv.step(actions)
        for c in range(k):
            info = infos[first[c]]
            if dones[first[c]] and "episode" in info and len(got[c]) < share[c]:
                ep = info["episode"]
                got[c].append((float(ep["r"]), int(ep["l"]), bool(info.get("is_success", False))))
    else:
        raise RuntimeError(
            f"evaluate_team: {sum(map(len, got))} of {n_episodes} episodes after max_steps = "
            f"{max_steps} vectorised steps"
        )
    flat = [e for per_copy in got for e in per_copy]
    return TeamEvaluation(
        returns=np.array([e[0] for e in flat], dtype=np.float64),
        lengths=np.array([e[1] for e in flat], dtype=np.int64),
        successes=np.array([e[2] for e in flat], dtype=bool),
    )
