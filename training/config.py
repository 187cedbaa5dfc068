"""Training configuration: TOML/JSON files, ``section.key=value`` overrides, validation.

Contract
--------
* A config file is TOML (read with :mod:`tomllib`, which cannot execute anything) or JSON
  (what a run folder's resolved ``config.json`` is). Its top level holds ``seed`` and
  ``timesteps`` and the tables ``[env]`` (fields of
  :class:`~swarm_env.env.config.SwarmConfig`), ``[vec_env]`` (:class:`VecConfig`), ``[ppo]``
  (:class:`PPOConfig`), ``[run]`` (:class:`RunConfig`) and ``[imitation]``
  (:class:`ImitationConfig`, an optional behaviour-cloning warm start), and optionally an array
  of tables ``[[curriculum]]`` (stages, see :class:`TrainConfig`). Every key is optional; a
  missing key takes the documented default.
* Swarm sizes. ``[env] n_robots`` with ``[vec_env] n_copies`` gives ``n_copies`` copies of one
  size; ``[vec_env] sizes = [8, 15, 30, 60]`` gives one copy per entry (**mixed N**; then
  ``env.n_robots`` must be unset). The *rows* (SB3 envs) are the sum of the copies' sizes.
* Overrides ``"section.key=value"`` (``--set`` on the command line) are applied to the raw
  mapping before validation. The value is parsed as a TOML value (``3e-4``, ``true``,
  ``[64, 64]``, ``"max"``); text that is not valid TOML is taken as a bare string
  (``env.target=min``). ``none`` / ``null`` set an optional key to ``None``.
* :func:`load_config` returns a frozen, fully validated :class:`TrainConfig`. Any fault raises
  :class:`ConfigError` (a ``ValueError``) naming the key path (``ppo.batch_size``), the value
  and the rule, with a suggestion for a misspelt key. Nothing is clamped or dropped silently.
* ``TrainConfig.to_dict()`` is the resolved config as plain JSON-able data;
  ``TrainConfig.from_dict(d)`` validates and rebuilds it (round trip).
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarm_env.env.config import SwarmConfig

__all__ = [
    "ConfigError",
    "Stage",
    "ImitationConfig",
    "PPOConfig",
    "RunConfig",
    "TrainConfig",
    "VecConfig",
    "apply_overrides",
    "load_config",
    "parse_override",
    "read_config_file",
]

_ACTIVATIONS = ("tanh", "relu")
_POLICIES = ("mlp", "slots")  # [ppo] policy: the MLPs, or training.slot_policy
_DEVICES = ("cpu", "cuda", "auto")
_START_METHODS = ("fork", "forkserver", "spawn")
_NONE_WORDS = ("none", "null")


class ConfigError(ValueError):
    """A configuration value, key or file is invalid; the message names it."""


# ---------------------------------------------------------------------- value checks
def _int(path: str, v: Any, minimum: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(f"{path} must be an integer, got {v!r}")
    if minimum is not None and v < minimum:
        raise ConfigError(f"{path} = {v} is invalid: must be >= {minimum}")
    return v


def _real(
    path: str,
    v: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(f"{path} must be a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ConfigError(f"{path} = {v!r} is invalid: must be finite")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise ConfigError(f"{path} = {v!r} is invalid: must be {'>' if lo_open else '>='} {lo}")
    if hi is not None and (x > hi or (hi_open and x == hi)):
        raise ConfigError(f"{path} = {v!r} is invalid: must be {'<' if hi_open else '<='} {hi}")
    return x


def _bool(path: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ConfigError(f"{path} must be true or false, got {v!r}")
    return v


def _choice(path: str, v: Any, options: Sequence[Any]) -> Any:
    if isinstance(v, bool) or v not in options:
        raise ConfigError(f"{path} = {v!r} is invalid: must be one of {list(options)}")
    return v


def _layers(path: str, v: Any) -> tuple[int, ...]:
    if isinstance(v, str) or not isinstance(v, Sequence):
        raise ConfigError(f"{path} must be a list of layer widths, got {v!r}")
    return tuple(_int(f"{path}[{i}]", w, 1) for i, w in enumerate(v))


def _sizes(path: str, v: Any) -> tuple[int, ...]:
    """A non-empty list of swarm sizes (each >= 2, the env's minimum)."""
    if isinstance(v, str) or not isinstance(v, Sequence) or not v:
        raise ConfigError(f"{path} must be a non-empty list of swarm sizes, got {v!r}")
    return tuple(_int(f"{path}[{i}]", n, 2) for i, n in enumerate(v))


def _layout(sizes: Sequence[int]) -> str:
    """``"8 x 15"`` for uniform sizes, else the list: how a stage's rows come about."""
    if len(set(sizes)) == 1:
        return f"{len(sizes)} x {sizes[0]}"
    return f"sizes {list(sizes)}"


def _unknown(path: str, keys: Sequence[str], valid: Sequence[str]) -> None:
    bad = [k for k in keys if k not in valid]
    if bad:
        k = bad[0]
        near = difflib.get_close_matches(k, list(valid), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        where = f"{path}.{k}" if path else k
        raise ConfigError(f"unknown config key {where!r}{hint}; valid keys: {sorted(valid)}")


# ---------------------------------------------------------------------- sections
@dataclass(frozen=True)
class PPOConfig:
    """MaskablePPO hyper-parameters (sb3-contrib names; see SB3's PPO documentation).

    Defaults are tuned for a 2-core CPU with one torch thread: large rollouts and mini-batches
    (SB3's default batch of 64 spends its time in Python overhead) and a small MLP.

    Parameters
    ----------
    learning_rate : float
        Adam step size, > 0 (3e-4).
    n_steps : int
        Steps per SB3 env (robot row) per rollout, >= 1 (128). A rollout holds
        ``n_steps * n_copies * n_robots`` frames.
    batch_size : int
        Mini-batch size, >= 2 and <= the rollout size (2048).
    n_epochs : int
        Passes over each rollout, >= 1 (5).
    gamma, gae_lambda : float
        Discount in (0, 1] (0.99) and GAE parameter in [0, 1] (0.95).
    clip_range : float
        PPO ratio clip, > 0 (0.2).
    ent_coef, vf_coef : float
        Entropy (0.01) and value-loss (0.5) weights, >= 0.
    max_grad_norm : float
        Gradient clip, > 0 (0.5).
    target_kl : float or None
        Stop an update's epochs early above this KL, > 0, or ``None`` (never).
    normalize_advantage : bool
        Normalise advantages per mini-batch (true).
    net_arch : list of int, or {"pi": [...], "vf": [...]}
        Hidden layers of the actor and critic MLPs, separate networks (``[128, 128]`` for both).
    activation : {"tanh", "relu"}
        Hidden activation ("tanh").
    policy : {"mlp", "slots"}
        The network: ``"mlp"`` (the MLPs above) or ``"slots"``, the slot-equivariant network
        of :mod:`training.slot_policy` (which ignores ``net_arch``).
    slot_dim, heads, layers : int
        The slot network's token width (>= 2, divisible by ``heads``; 32), attention heads
        (>= 1; 4) and attention blocks (>= 0; 2). Unused by the MLP.
    """

    learning_rate: float = 3e-4
    n_steps: int = 128
    batch_size: int = 2048
    n_epochs: int = 5
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    normalize_advantage: bool = True
    net_arch: Any = (128, 128)
    activation: str = "tanh"
    policy: str = "mlp"
    slot_dim: int = 32
    heads: int = 4
    layers: int = 2

    def __post_init__(self) -> None:
        p = "ppo."
        put = object.__setattr__
        put(
            self,
            "learning_rate",
            _real(p + "learning_rate", self.learning_rate, lo=0, lo_open=True),
        )
        put(self, "n_steps", _int(p + "n_steps", self.n_steps, 1))
        put(self, "batch_size", _int(p + "batch_size", self.batch_size, 2))
        put(self, "n_epochs", _int(p + "n_epochs", self.n_epochs, 1))
        put(self, "gamma", _real(p + "gamma", self.gamma, lo=0, hi=1, lo_open=True))
        put(self, "gae_lambda", _real(p + "gae_lambda", self.gae_lambda, lo=0, hi=1))
        put(self, "clip_range", _real(p + "clip_range", self.clip_range, lo=0, lo_open=True))
        put(self, "ent_coef", _real(p + "ent_coef", self.ent_coef, lo=0))
        put(self, "vf_coef", _real(p + "vf_coef", self.vf_coef, lo=0))
        put(
            self,
            "max_grad_norm",
            _real(p + "max_grad_norm", self.max_grad_norm, lo=0, lo_open=True),
        )
        if self.target_kl is not None:
            put(self, "target_kl", _real(p + "target_kl", self.target_kl, lo=0, lo_open=True))
        put(self, "normalize_advantage", _bool(p + "normalize_advantage", self.normalize_advantage))
        arch = self.net_arch
        if isinstance(arch, Mapping):
            _unknown(p + "net_arch", list(arch), ["pi", "vf"])
            if set(arch) != {"pi", "vf"}:
                raise ConfigError(f"{p}net_arch as a table needs both 'pi' and 'vf', got {arch!r}")
            arch = {k: _layers(f"{p}net_arch.{k}", arch[k]) for k in ("pi", "vf")}
            put(self, "net_arch", arch)
        else:
            put(self, "net_arch", _layers(p + "net_arch", arch))
        put(self, "activation", _choice(p + "activation", self.activation, _ACTIVATIONS))
        put(self, "policy", _choice(p + "policy", self.policy, _POLICIES))
        put(self, "slot_dim", _int(p + "slot_dim", self.slot_dim, 2))
        put(self, "heads", _int(p + "heads", self.heads, 1))
        put(self, "layers", _int(p + "layers", self.layers, 0))
        if self.slot_dim % self.heads:
            raise ConfigError(
                f"{p}slot_dim = {self.slot_dim} is invalid: must be divisible by "
                f"{p}heads = {self.heads}"
            )

    def policy_kwargs(self) -> dict[str, Any]:
        """``policy_kwargs`` for ``MaskablePPO``: separate actor/critic MLPs of ``net_arch``."""
        import torch.nn as nn

        arch = self.net_arch
        if isinstance(arch, Mapping):
            net = {"pi": list(arch["pi"]), "vf": list(arch["vf"])}
        else:
            net = {"pi": list(arch), "vf": list(arch)}
        act = {"tanh": nn.Tanh, "relu": nn.ReLU}[self.activation]
        return {"net_arch": net, "activation_fn": act}

    def algo_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``MaskablePPO(...)`` (everything but the policy kwargs)."""
        out = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in ("net_arch", "activation", "policy", "slot_dim", "heads", "layers")
        }
        return out


@dataclass(frozen=True)
class VecConfig:
    """How the env copies run (:class:`~training.vec_env.SwarmVecEnv`).

    Parameters
    ----------
    n_copies : int
        Env copies ``k >= 1``; SB3 sees ``k * n_robots`` envs (8; with ``sizes``: their
        number, and if given it must equal it).
    sizes : list of int or None
        Mixed N: one copy per entry, of that many robots (each ``>= 2``; repeat a size for
        more copies of it), e.g. ``[8, 15, 30, 60]``; SB3 sees ``sum(sizes)`` envs. ``None``
        (default): ``n_copies`` copies of ``env.n_robots`` robots.
    n_workers : int
        ``0``: copies step in the training process (default, best on 2 cores); ``w``: in ``w``
        subprocesses, ``0 <= w <= n_copies``.
    start_method : {"fork", "forkserver", "spawn"} or None
        Worker start method; ``None``: forkserver where available.
    """

    n_copies: int | None = None
    sizes: tuple[int, ...] | None = None
    n_workers: int = 0
    start_method: str | None = None

    def __post_init__(self) -> None:
        p = "vec_env."
        if self.n_copies is not None:
            _int(p + "n_copies", self.n_copies, 1)
        if self.sizes is None:
            object.__setattr__(self, "n_copies", 8 if self.n_copies is None else self.n_copies)
        else:
            sizes = _sizes(p + "sizes", self.sizes)
            object.__setattr__(self, "sizes", sizes)
            if self.n_copies is not None and self.n_copies != len(sizes):
                raise ConfigError(
                    f"{p}n_copies = {self.n_copies} contradicts {p}sizes, which gives "
                    f"{len(sizes)} copies: leave n_copies out (--set {p}n_copies=none)"
                )
            object.__setattr__(self, "n_copies", len(sizes))
        _int(p + "n_workers", self.n_workers, 0)
        if self.n_workers > self.n_copies:
            raise ConfigError(
                f"{p}n_workers = {self.n_workers} is invalid: must be <= vec_env.n_copies "
                f"({self.n_copies})"
            )
        if self.start_method is not None:
            _choice(p + "start_method", self.start_method, _START_METHODS)


@dataclass(frozen=True)
class RunConfig:
    """Where and how a run is recorded.

    Parameters
    ----------
    out : str
        Parent folder of run folders ("runs").
    name : str or None
        Run name; the folder is ``<out>/<name>-<UTC timestamp>``. ``None``: the config file's
        stem (or "run").
    checkpoint_freq : int
        Save a checkpoint every this many timesteps (frames), rounded to whole vec steps;
        ``0`` disables periodic checkpoints (the final model and a Ctrl-C checkpoint are always
        saved) (250000).
    log_interval : int
        Log every this many rollouts, >= 1 (1).
    progress_bar : bool
        Show SB3's progress bar (tqdm + rich) (true).
    torch_threads : int
        ``torch.set_num_threads`` (1: one core for the net, the env in the same thread).
    device : {"cpu", "cuda", "auto"}
        Torch device ("cpu": the nets are too small for a GPU to help).
    """

    out: str = "runs"
    name: str | None = None
    checkpoint_freq: int = 250_000
    log_interval: int = 1
    progress_bar: bool = True
    torch_threads: int = 1
    device: str = "cpu"

    def __post_init__(self) -> None:
        p = "run."
        if not isinstance(self.out, str) or not self.out:
            raise ConfigError(f"{p}out must be a non-empty path string, got {self.out!r}")
        if self.name is not None:
            if not isinstance(self.name, str) or not self.name or "/" in self.name:
                raise ConfigError(
                    f"{p}name must be a non-empty string without '/', got {self.name!r}"
                )
        _int(p + "checkpoint_freq", self.checkpoint_freq, 0)
        _int(p + "log_interval", self.log_interval, 1)
        _bool(p + "progress_bar", self.progress_bar)
        _int(p + "torch_threads", self.torch_threads, 1)
        _choice(p + "device", self.device, _DEVICES)


@dataclass(frozen=True)
class ImitationConfig:
    """Optional warm start: behaviour cloning from a teacher before PPO (:mod:`training.imitation`).

    Runs only when ``teacher`` is set and the run does not ``--resume``. The demonstrations'
    frames are not PPO frames: they do not count toward ``timesteps``.

    Parameters
    ----------
    teacher : str or None
        ``"module:Class"`` of a policy with ``for_env(env)``, ``reset(seed)`` and ``act(obs)``,
        e.g. ``"baselines.line:LinePolicy"``; ``None`` (default): no warm start.
    frames : int
        Demonstration frames to record (whole episodes, at least this many), >= 1 (150000).
    epochs : int
        Passes over the demonstrations, >= 1 (10).
    batch_size : int
        Mini-batch size, >= 1 (2048).
    learning_rate : float
        Adam step size of the cloning, > 0 (1e-3).
    seed_base : int
        Demonstration episode ``e`` is seeded ``seed_base + e``, >= 0 (1000000: apart from the
        training copies' seeds and the benchmark's held-out 10000+).
    """

    teacher: str | None = None
    frames: int = 150_000
    epochs: int = 10
    batch_size: int = 2048
    learning_rate: float = 1e-3
    seed_base: int = 1_000_000

    def __post_init__(self) -> None:
        p = "imitation."
        if self.teacher is not None and (
            not isinstance(self.teacher, str) or self.teacher.count(":") != 1
        ):
            raise ConfigError(
                f"{p}teacher must be 'module:Class' (e.g. 'baselines.line:LinePolicy'), "
                f"got {self.teacher!r}"
            )
        _int(p + "frames", self.frames, 1)
        _int(p + "epochs", self.epochs, 1)
        _int(p + "batch_size", self.batch_size, 1)
        object.__setattr__(
            self,
            "learning_rate",
            _real(p + "learning_rate", self.learning_rate, lo=0, lo_open=True),
        )
        _int(p + "seed_base", self.seed_base, 0)


_SECTIONS: dict[str, type] = {
    "vec_env": VecConfig,
    "ppo": PPOConfig,
    "run": RunConfig,
    "imitation": ImitationConfig,
}
_TOP = ("seed", "timesteps", "env", "vec_env", "ppo", "run", "imitation", "curriculum")
_STAGE_KEYS = ("until", "n_robots", "sizes")
_ENV_FIELDS = tuple(f.name for f in dataclasses.fields(SwarmConfig))


@dataclass(frozen=True)
class Stage:
    """One resolved stage of a run (:attr:`TrainConfig.stages`).

    Attributes
    ----------
    index : int
        Position in the curriculum (0 without one).
    start, end : int
        The stage trains while the model's frame count is in ``[start, end)``; ``end`` is the
        stage's ``until`` (the run's ``timesteps`` for the last stage). PPO collects whole
        rollouts, so a stage ends at the first rollout boundary at or past ``end``.
    sizes : tuple of int
        The copies' swarm sizes (their sum is the run's row count).
    """

    index: int
    start: int
    end: int
    sizes: tuple[int, ...]


@dataclass(frozen=True)
class TrainConfig:
    """A validated training configuration.

    Parameters
    ----------
    seed : int
        Seed of the run, >= 0: torch, numpy and the env copies (copy ``i`` gets ``seed + i``).
    timesteps : int
        Total training frames (SB3 timesteps: one robot's step is one frame), >= 1.
    env : mapping
        :class:`SwarmConfig` fields for every copy (validated by building one per size).
        Unset ``n_robots`` with ``vec_env.sizes``.
    vec_env, ppo, run, imitation : VecConfig, PPOConfig, RunConfig, ImitationConfig
    curriculum : list of tables
        Optional stages (``[[curriculum]]`` in TOML), run in order on one model. PPO's rollout
        buffer holds ``n_steps`` x rows frames, so **every stage has the rows of the
        [vec_env] layout** (``n_copies * env.n_robots``, or ``sum(vec_env.sizes)``). A stage's
        keys: ``until`` (frames): the stage trains until the model has this many frames in
        total, strictly increasing, below ``timesteps``; required on every stage but the last,
        which runs to ``timesteps`` and must not have it. Its copies: ``n_robots = n``
        (``rows / n`` copies of ``n`` robots; ``n`` must divide the rows), or ``sizes = [...]``
        (one copy per entry, summing to the rows), or neither (the [vec_env] layout). A stage
        whose rows differ is refused, giving both row counts. Empty (default): one stage, the
        [vec_env] layout.
    """

    seed: int = 0
    timesteps: int = 1_000_000
    env: Mapping[str, Any] = field(default_factory=dict)
    vec_env: VecConfig = field(default_factory=VecConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    run: RunConfig = field(default_factory=RunConfig)
    imitation: ImitationConfig = field(default_factory=ImitationConfig)
    curriculum: tuple[Mapping[str, Any], ...] = ()

    def __post_init__(self) -> None:
        _int("seed", self.seed, 0)
        _int("timesteps", self.timesteps, 1)
        if not isinstance(self.env, Mapping):
            raise ConfigError(f"env must be a table of SwarmConfig fields, got {self.env!r}")
        _unknown("env", list(self.env), _ENV_FIELDS)
        try:
            swarm = SwarmConfig(**self.env)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"env: {e}") from None
        if swarm.render_mode is not None:
            raise ConfigError(
                f"env.render_mode = {swarm.render_mode!r} is invalid for training: must be unset"
            )
        object.__setattr__(self, "env", dict(self.env))
        if self.vec_env.sizes is not None and "n_robots" in self.env:
            raise ConfigError(
                f"env.n_robots = {self.env['n_robots']!r} and vec_env.sizes = "
                f"{list(self.vec_env.sizes)} both give the swarm size: unset env.n_robots "
                "(--set env.n_robots=none)"
            )
        object.__setattr__(self, "curriculum", self._check_curriculum())
        for st in self.stages:
            if self.vec_env.n_workers > len(st.sizes):
                raise ConfigError(
                    f"vec_env.n_workers = {self.vec_env.n_workers} is invalid: curriculum"
                    f"[{st.index}] has only {len(st.sizes)} copies (n_workers <= copies)"
                )
        for n in sorted({n for st in self.stages for n in st.sizes} - {swarm.n_robots}):
            try:
                SwarmConfig(**{**self.env, "n_robots": n})
            except (TypeError, ValueError) as e:
                raise ConfigError(f"env with n_robots = {n}: {e}") from None
        rollout = self.ppo.n_steps * self.n_envs
        if self.ppo.batch_size > rollout:
            if self.vec_env.sizes is None:
                how = (
                    f"ppo.n_steps * vec_env.n_copies * env.n_robots = {self.ppo.n_steps} * "
                    f"{self.vec_env.n_copies} * {swarm.n_robots} = {rollout}"
                )
            else:
                how = (
                    f"ppo.n_steps * sum(vec_env.sizes) = {self.ppo.n_steps} * {self.n_envs} "
                    f"= {rollout}"
                )
            raise ConfigError(
                f"ppo.batch_size = {self.ppo.batch_size} is invalid: must be <= the rollout size "
                + how
            )

    def _check_curriculum(self) -> tuple[dict[str, Any], ...]:
        """The validated stages, as given (lists for sizes); see the class doc."""
        cur = self.curriculum
        if isinstance(cur, str | Mapping) or not isinstance(cur, Sequence):
            raise ConfigError(
                f"curriculum must be a list of tables ([[curriculum]] in TOML), got {cur!r}"
            )
        rows = self.n_envs
        base = self.copy_sizes
        out: list[dict[str, Any]] = []
        last_until = 0
        for i, stage in enumerate(cur):
            p = f"curriculum[{i}]"
            if not isinstance(stage, Mapping):
                raise ConfigError(f"{p} must be a table, got {stage!r}")
            _unknown(p, list(stage), _STAGE_KEYS)
            st: dict[str, Any] = {}
            if i < len(cur) - 1:
                if stage.get("until") is None:
                    raise ConfigError(
                        f"{p}.until is missing: every stage but the last needs the frame count "
                        "it runs until"
                    )
                until = _int(f"{p}.until", stage["until"], 1)
                if until <= last_until:
                    raise ConfigError(
                        f"{p}.until = {until} is invalid: must be > the previous stage's "
                        f"until ({last_until})"
                    )
                if until >= self.timesteps:
                    raise ConfigError(
                        f"{p}.until = {until} is invalid: must be < timesteps "
                        f"({self.timesteps}), which the last stage runs to"
                    )
                st["until"] = last_until = until
            elif stage.get("until") is not None:
                raise ConfigError(
                    f"{p}.until = {stage['until']!r}: the last stage runs to timesteps "
                    f"({self.timesteps}); leave its until out"
                )
            if "n_robots" in stage and "sizes" in stage:
                raise ConfigError(f"{p}: give n_robots or sizes, not both")
            if "n_robots" in stage:
                n = _int(f"{p}.n_robots", stage["n_robots"], 2)
                if rows % n:
                    raise ConfigError(
                        f"{p}.n_robots = {n} does not divide the {rows} rows of the [vec_env] "
                        f"layout ({_layout(base)}), which every stage must keep (PPO's rollout "
                        f"buffer is ppo.n_steps x rows); give sizes = [...] summing to {rows}"
                    )
                st["n_robots"] = n
            elif "sizes" in stage:
                sizes = _sizes(f"{p}.sizes", stage["sizes"])
                if sum(sizes) != rows:
                    raise ConfigError(
                        f"{p}.sizes = {list(sizes)} has {sum(sizes)} rows, the [vec_env] layout "
                        f"({_layout(base)}) has {rows}: every stage must keep them (PPO's "
                        "rollout buffer is ppo.n_steps x rows)"
                    )
                st["sizes"] = list(sizes)
            out.append(st)
        return tuple(out)

    @property
    def copy_sizes(self) -> tuple[int, ...]:
        """The [vec_env] layout: each copy's swarm size (``vec_env.sizes``, else
        ``n_copies`` times ``env.n_robots``)."""
        if self.vec_env.sizes is not None:
            return tuple(self.vec_env.sizes)
        return (self.swarm_config.n_robots,) * self.vec_env.n_copies

    @property
    def stages(self) -> tuple[Stage, ...]:
        """The stages to run, resolved (one, the [vec_env] layout, without a curriculum)."""
        if not self.curriculum:
            return (Stage(0, 0, self.timesteps, self.copy_sizes),)
        rows = self.n_envs
        out, start = [], 0
        for i, st in enumerate(self.curriculum):
            if "sizes" in st:
                sizes = tuple(st["sizes"])
            elif "n_robots" in st:
                sizes = (st["n_robots"],) * (rows // st["n_robots"])
            else:
                sizes = self.copy_sizes
            end = st.get("until", self.timesteps)
            out.append(Stage(i, start, end, sizes))
            start = end
        return tuple(out)

    @property
    def trained_sizes(self) -> list[int]:
        """Every swarm size the run trains at (all stages), ascending."""
        return sorted({n for st in self.stages for n in st.sizes})

    def stage_at(self, frames: int) -> Stage:
        """The stage a model with ``frames`` frames trains in (the last one from its end)."""
        for st in self.stages:
            if frames < st.end:
                return st
        return self.stages[-1]

    @property
    def swarm_config(self) -> SwarmConfig:
        """The env configuration every copy is built with (each with its own ``n_robots`` under
        ``vec_env.sizes`` or a curriculum)."""
        return SwarmConfig(**self.env)

    @property
    def n_envs(self) -> int:
        """SB3 envs (rows): ``n_copies * n_robots``, or ``sum(vec_env.sizes)``; the same in
        every stage."""
        return sum(self.copy_sizes)

    @property
    def rollout_size(self) -> int:
        """Frames per rollout: ``n_steps * n_envs``."""
        return self.ppo.n_steps * self.n_envs

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able data (tuples become lists)."""
        return json.loads(json.dumps(dataclasses.asdict(self), default=_jsonable))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainConfig:
        """Validate ``data`` (the file's structure) and build a :class:`TrainConfig`."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"a config must be a table, got {type(data).__name__}")
        _unknown("", list(data), _TOP)
        kwargs: dict[str, Any] = {}
        for key in ("seed", "timesteps"):
            if key in data:
                kwargs[key] = data[key]
        if "env" in data:
            kwargs["env"] = data["env"]
        if "curriculum" in data:
            kwargs["curriculum"] = data["curriculum"]
        for name, klass in _SECTIONS.items():
            if name not in data:
                continue
            sec = data[name]
            if not isinstance(sec, Mapping):
                raise ConfigError(f"{name} must be a table, got {sec!r}")
            valid = [f.name for f in dataclasses.fields(klass)]
            _unknown(name, list(sec), valid)
            kwargs[name] = klass(**sec)
        return cls(**kwargs)


def _jsonable(o: Any) -> Any:
    if isinstance(o, tuple):
        return list(o)
    if isinstance(o, Mapping):
        return dict(o)
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"cannot write {o!r} as JSON")


# ---------------------------------------------------------------------- files and overrides
def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a ``.toml`` or ``.json`` config file, or the ``"config"`` of a model card ``.md``
    (:mod:`training.model_card`), into a plain mapping (not yet validated)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file {str(p)!r} does not exist")
    suffix = p.suffix.lower()
    try:
        if suffix == ".toml":
            with p.open("rb") as f:
                return tomllib.load(f)
        if suffix == ".json":
            with p.open() as f:
                data = json.load(f)
            if not isinstance(data, dict):
                raise ConfigError(f"{p}: the top level of a JSON config must be an object")
            return data
        if suffix == ".md":  # a model card (training.model_card): the config its run resolved
            from training.model_card import read_card

            data = read_card(p).get("config")
            if not isinstance(data, dict):
                raise ConfigError(f'model card {str(p)!r} has no "config" object')
            return data
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: invalid TOML: {e}") from None
    except json.JSONDecodeError as e:
        raise ConfigError(f"{p}: invalid JSON: {e}") from None
    except ValueError as e:  # a model card's CardError names the file and the fault
        raise ConfigError(str(e)) from None
    raise ConfigError(
        f"config file {str(p)!r}: unsupported format {suffix!r} (use .toml, .json or a model "
        "card .md)"
    )


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"ppo.n_steps=256"`` -> ``(["ppo", "n_steps"], 256)`` (value parsed as TOML)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} must look like section.key=value")
    key, raw = text.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ConfigError(f"override {text!r}: bad key {key!r}")
    raw = raw.strip()
    if raw.lower() in _NONE_WORDS:
        return parts, None
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word such as  env.target=min
    return parts, value


def apply_overrides(data: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """A deep copy of ``data`` with ``section.key=value`` overrides applied in order.

    A ``None`` value removes the key (its default, ``None`` for optional keys, applies).
    """
    out = json.loads(json.dumps(data, default=_jsonable))
    for text in overrides:
        parts, value = parse_override(text)
        if parts[0] not in _TOP:
            _unknown("", [parts[0]], _TOP)
        node = out
        for i, part in enumerate(parts[:-1]):
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ConfigError(
                    f"override {text!r}: {'.'.join(parts[: i + 1])} is a value, not a table"
                )
            node = nxt
        if value is None:
            node.pop(parts[-1], None)
        else:
            node[parts[-1]] = value
    return out


def load_config(
    path: str | Path | None = None,
    overrides: Sequence[str] = (),
    *,
    data: Mapping[str, Any] | None = None,
) -> TrainConfig:
    """Read ``path`` (or take ``data``), apply ``overrides``, validate.

    Raises
    ------
    ConfigError
        Naming the file, key or value at fault.
    """
    if path is not None and data is not None:
        raise ValueError("give a config path or data, not both")
    raw = read_config_file(path) if path is not None else dict(data or {})
    try:
        return TrainConfig.from_dict(apply_overrides(raw, overrides))
    except TypeError as e:
        # e.g. a section constructor called with a wrong argument shape
        raise ConfigError(str(e)) from None
