"""A trained MaskablePPO model as a decentralised policy for evaluation: :class:`PPOPolicy`.

Contract
--------
* Follows the baselines' policy protocol: ``reset(seed)``, ``act(observations) -> actions``,
  ``name``, ``centralised``. ``observations`` is what the env returns (``{agent:
  {"observation", "action_mask"}}``); ``actions`` maps every agent given to an ``int``.
* Each robot acts on **its own observation only** (with its own mask): the observations are
  stacked into one batch purely for speed, and the network treats rows independently. The
  policy is deterministic (the most probable legal action) and keeps no state, so ``reset``
  only records the seed.
* The observation is local and fixed-size (it does not grow with N), so a model trained at one
  swarm size runs zero-shot at any other with the same ``max_neighbors``; a size mismatch of
  the observation or action vectors raises ``ValueError`` naming both sizes.
* ``name`` is ``"ppo:<path>"`` -- the spec :func:`from_spec` (and the evaluation CLI) accepts.
  ``centralised`` is ``False``.
* A model saved by ``python -m training.train`` carries the env fields it was trained with
  (attribute ``swarmtopo_task`` in the zip's ``data``). :attr:`PPOPolicy.env_kwargs` exposes
  them and :func:`target_kind` reads, without loading torch, the target the evaluation harness
  should measure it against: ``"star"`` (λ2 max), ``"path"`` (λ2 min) or ``None`` (coverage).
* :meth:`PPOPolicy.load` raises ``FileNotFoundError`` for a missing file and ``ValueError``
  naming the path for one that is not an intact model zip or that SB3 cannot load;
  :func:`read_model_zip` makes the zip checks alone, without torch.
* :func:`load_cached` shares one loaded policy per file (stateless, so sharing is safe), for
  harnesses that build a policy per episode.
"""

from __future__ import annotations

import functools
import json
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "PPOPolicy",
    "SAMPLED_PREFIX",
    "SPEC_PREFIX",
    "SampledPPOPolicy",
    "TASK_ATTRIBUTE",
    "from_spec",
    "load_cached",
    "OBSERVATION_OPTIONS",
    "observation_options",
    "read_model_zip",
    "target_kind",
    "target_kind_of_env",
    "training_env",
]

#: Model attribute (saved in the zip's ``data``) holding ``{"format": 1, "env": {...}}``.
TASK_ATTRIBUTE = "swarmtopo_task"

SPEC_PREFIX = "ppo:"
SAMPLED_PREFIX = "ppo-sampled:"


class PPOPolicy:
    """Deterministic, decentralised policy from a MaskablePPO model.

    Parameters
    ----------
    model : sb3_contrib.MaskablePPO
        A trained model whose observation space is the env's ``"observation"`` Box and whose
        action space is the env's per-robot ``Discrete``.
    name : str, optional
        Display name (default ``"ppo"``; :meth:`load` uses ``"ppo:<path>"``).

    Examples
    --------
    >>> policy = PPOPolicy.load("models/star.zip")  # doctest: +SKIP
    >>> obs, _ = env.reset(seed=0)  # doctest: +SKIP
    >>> policy.reset(0); actions = policy.act(obs)  # doctest: +SKIP
    """

    centralised: bool = False

    def __init__(self, model: Any, name: str = "ppo") -> None:
        from gymnasium import spaces

        obs_space, act_space = model.observation_space, model.action_space
        if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1:
            raise ValueError(f"model observation space must be a 1-D Box, got {obs_space}")
        if not isinstance(act_space, spaces.Discrete):
            raise ValueError(f"model action space must be Discrete, got {act_space}")
        self.model = model
        self.name = name
        self.obs_dim = int(obs_space.shape[0])
        self.n_actions = int(act_space.n)
        self.seed: int | None = None
        task = getattr(model, TASK_ATTRIBUTE, None)
        self.env_kwargs: dict[str, Any] | None = (
            dict(task["env"]) if isinstance(task, Mapping) and "env" in task else None
        )

    @property
    def target_kind(self) -> str | None:
        """``"star"``, ``"path"`` or ``None`` (coverage) from the training env; see
        :func:`target_kind_of_env`. Raises ``ValueError`` for a model without that record."""
        if self.env_kwargs is None:
            raise ValueError(f"{self.name}: the model does not record its training env")
        return target_kind_of_env(self.env_kwargs)

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu") -> PPOPolicy:
        """Load a MaskablePPO ``.zip`` (as saved by ``python -m training.train``).

        Raises ``FileNotFoundError`` if there is no such file and ``ValueError`` naming the
        path if it cannot be loaded (see :func:`read_model_zip`)."""
        from sb3_contrib import MaskablePPO

        p = Path(path)
        read_model_zip(p)  # FileNotFoundError / ValueError naming the fault, before torch
        try:
            model = MaskablePPO.load(p, device=device)
        except Exception as e:  # whatever torch or SB3 raise on a damaged member
            raise ValueError(
                f"cannot load the PPO model {str(p)!r}: {type(e).__name__}: {_first_line(e)}"
            ) from None
        return cls(model, name=f"{SPEC_PREFIX}{path}")

    def reset(self, seed: int | None = None) -> None:
        """Start an episode (the policy is deterministic and stateless; the seed is kept)."""
        self.seed = seed

    def act(self, observations: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, int]:
        """The most probable legal action of every robot, from its own observation and mask."""
        if not observations:
            return {}
        agents, obs, masks = self.batch(observations)
        actions, _ = self.model.predict(obs, action_masks=masks, deterministic=True)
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
        self.name = base.name.replace(SPEC_PREFIX, SAMPLED_PREFIX, 1)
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
        agents, obs, masks = self.base.batch(observations)
        policy = self.base.model.policy
        with torch.no_grad():
            dist = policy.get_distribution(
                torch.as_tensor(obs, device=policy.device), action_masks=masks
            )
            probs = dist.distribution.probs.cpu()
            actions = torch.multinomial(probs, 1, generator=self._gen).reshape(-1)
        return dict(zip(agents, actions.tolist(), strict=True))

    def __repr__(self) -> str:
        return f"SampledPPOPolicy(name={self.name!r})"


def target_kind_of_env(env_kwargs: Mapping[str, Any]) -> str | None:
    """The evaluation target of a training env: ``"star"`` for ``lambda2``/``"max"``,
    ``"path"`` for ``lambda2``/``"min"``, ``None`` for ``coverage`` (no topology target).

    Raises ``ValueError`` for a float λ2 target (no benchmark target matches it).
    """
    objective = env_kwargs.get("objective", "lambda2")
    target = env_kwargs.get("target", "max")
    if objective == "coverage":
        return None
    if objective == "lambda2" and target == "max":
        return "star"
    if objective == "lambda2" and target == "min":
        return "path"
    raise ValueError(
        f"no evaluation target for objective {objective!r} with target {target!r} "
        "(only λ2 'max' / 'min' and coverage)"
    )


#: Training-env options that shape what a robot observes (``r_sense`` is a task feature): an
#: evaluation env must match those a model recorded (:func:`observation_options`).
OBSERVATION_OPTIONS = ("max_neighbors", "r_sense", "slot_visibility", "degree_encoding")


def observation_options(path: str | Path) -> dict[str, Any]:
    """The :data:`OBSERVATION_OPTIONS` a saved model's training config set explicitly.

    Options the config left at their default are not recorded, so they are not returned."""
    env = training_env(path)
    return {k: env[k] for k in OBSERVATION_OPTIONS if k in env}


def target_kind(path: str | Path) -> str | None:
    """:func:`target_kind_of_env` of a saved model's training env, read from the zip alone."""
    return target_kind_of_env(training_env(path))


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
    """The env options a model saved by ``training.train`` was trained with (from the zip
    alone, without torch; the file is checked as :func:`read_model_zip` does)."""
    p = Path(path)
    task = read_model_zip(p).get(TASK_ATTRIBUTE)
    if not isinstance(task, Mapping) or "env" not in task:
        raise ValueError(
            f"{str(p)!r} does not record its training env (not saved by training.train)"
        )
    return dict(task["env"])


@functools.lru_cache(maxsize=16)
def _load_cached(path: str, mtime_ns: int, device: str) -> PPOPolicy:
    return PPOPolicy.load(path, device=device)


def load_cached(path: str | Path, device: str = "cpu") -> PPOPolicy:
    """:meth:`PPOPolicy.load`, shared per (file, modification time, device)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no PPO model at {str(p)!r}")
    return _load_cached(str(path), p.stat().st_mtime_ns, device)


def from_spec(spec: str, device: str = "cpu") -> PPOPolicy:
    """``"ppo:PATH"`` -> ``PPOPolicy.load(PATH)``; any other spec raises ``ValueError``."""
    if not spec.startswith(SPEC_PREFIX) or len(spec) == len(SPEC_PREFIX):
        raise ValueError(f"policy spec {spec!r} is not of the form 'ppo:PATH'")
    return PPOPolicy.load(spec[len(SPEC_PREFIX) :], device=device)
