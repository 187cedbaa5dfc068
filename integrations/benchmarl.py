"""BenchMARL adapter: the env as a BenchMARL task (``SwarmTask.TOPOLOGY``), MAPPO / IPPO on it.

BenchMARL knows only its own task families; a new env needs a ``TaskClass`` (how to build the
TorchRL env and which of its specs are observation, action mask, state, info) and a ``Task``
enum naming it. This module is that pair, plus :func:`make_experiment` with settings that fit a
laptop (no video: BenchMARL's renderer needs a working torchvision, see below).

What BenchMARL sees (one group ``"robot"``; the env is TorchRL's ``PettingZooWrapper``, as in
:mod:`integrations.torchrl`):

* observation: ``("robot", "observation", "observation")``, ``(N, D)`` float32;
* action mask: ``("robot", "action_mask")``, ``(N, A)`` bool -- BenchMARL's discrete
  policies sample from a ``MaskedCategorical`` over it;
* action: ``("robot", "action")``, ``(N,)`` int64 (categorical);
* state (for MAPPO's critic, QMIX, ...): ``"state"``, ``(S,)`` float32, ``env.state()``;
* info: ``("robot", "info", name)``, ``(N,)`` float32: the env's infos (``ops_illegal`` ...);
* reward: ``("robot", "reward")``, ``(N, 1)``: the team reward repeated.

Contract
--------
* ``SwarmTask.TOPOLOGY.get_task(config)``: ``config`` holds :class:`~swarm_env.SwarmConfig`
  fields (``n_robots``, ``max_steps``, ``objective``, ``target``, ...); ``max_steps`` is
  required (BenchMARL needs the episode limit). The env is
  ``swarm_env.topology_v2.parallel_env(**config)``.
* The task supports discrete actions only.
* :func:`make_experiment` builds a ``benchmarl.experiment.Experiment`` for ``"mappo"`` or
  ``"ippo"`` with BenchMARL's yaml defaults, CPU devices, no loggers, no evaluation or video,
  and the sizes given, with an :class:`IterationRecorder` attached; ``experiment.run()``
  trains.

BenchMARL 1.5 needs torchrl < 0.12 (so it has a venv of its own, ``.venv-benchmarl``) and
declares torchvision, whose PyPI build for torch 2.13 links CUDA torch libraries: it is
installed but cannot be imported next to the CPU torch. Nothing here imports it; BenchMARL's
video rendering (``ExperimentConfig.render``) would, so it stays off.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from benchmarl.algorithms import IppoConfig, MappoConfig
from benchmarl.environments.common import Task, TaskClass
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.experiment.callback import Callback
from benchmarl.models.mlp import MlpConfig
from torchrl.data import Composite
from torchrl.envs import EnvBase
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

import swarm_env

__all__ = ["GROUP", "IterationRecorder", "SwarmTask", "SwarmTaskClass", "make_experiment"]

GROUP = "robot"
_ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig}


def _only(spec: Composite, group: str, keep: str) -> Composite:
    """``spec`` with ``group`` reduced to its ``keep`` entry and the state dropped."""
    spec = spec.clone()
    for key in list(spec[group].keys()):
        if key != keep:
            del spec[group][key]
    if "state" in spec.keys():
        del spec["state"]
    return spec


class SwarmTaskClass(TaskClass):
    """How BenchMARL builds and reads swarmtopo's env (see the module docstring)."""

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        if continuous_actions:
            raise ValueError("SwarmTask has discrete actions only; got continuous_actions=True")
        if "max_steps" not in self.config:
            raise ValueError("SwarmTask config needs max_steps (BenchMARL needs the episode limit)")
        config = copy.deepcopy(dict(self.config))
        return lambda: PettingZooWrapper(
            swarm_env.topology_v2.parallel_env(**config),
            use_mask=True,
            categorical_actions=True,
            return_state=True,
            seed=seed,
            device=device,
        )

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(self.config["max_steps"])

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        return _only(env.observation_spec, GROUP, "observation")

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return _only(env.observation_spec, GROUP, "action_mask")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return _only(env.observation_spec, GROUP, "info")

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    @staticmethod
    def env_name() -> str:
        return "swarmtopo"


class SwarmTask(Task):
    """BenchMARL's name for the task: ``SwarmTask.TOPOLOGY.get_task({...SwarmConfig fields})``."""

    TOPOLOGY = None

    @staticmethod
    def associated_class() -> type[TaskClass]:
        return SwarmTaskClass


@dataclass
class IterationRecorder(Callback):
    """A BenchMARL callback that records, per iteration, the frames collected, the masked-out
    actions (counted by the env, ``ops_illegal``, and by comparing actions with the masks) and
    the mean of each loss term over the iteration's minibatches."""

    frames: list[int] = field(default_factory=list)
    illegal_env: list[int] = field(default_factory=list)
    illegal_vs_mask: list[int] = field(default_factory=list)
    losses: list[dict[str, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        super().__init__()

    def on_batch_collected(self, batch: Any) -> None:
        done = self.frames[-1] if self.frames else 0
        self.frames.append(done + batch.numel())
        # ops_illegal is a team count, repeated for every robot: one robot's column
        illegal = batch.get(("next", GROUP, "info", "ops_illegal"))[..., 0]
        self.illegal_env.append(int(illegal.sum()))
        mask = batch.get((GROUP, "action_mask"))
        act = batch.get((GROUP, "action")).unsqueeze(-1)
        self.illegal_vs_mask.append(int((~torch.gather(mask, -1, act)).sum()))

    def on_train_end(self, training_td: Any, group: str) -> None:
        self.losses.append(
            {k: float(v.float().mean()) for k, v in training_td.items() if k.startswith("loss_")}
        )

    def losses_finite(self) -> bool:
        return bool(self.losses) and all(
            math.isfinite(v) for terms in self.losses for v in terms.values()
        )


def make_experiment(
    algorithm: str = "mappo",
    n_robots: int = 6,
    max_steps: int = 50,
    iterations: int = 10,
    frames_per_batch: int = 600,
    minibatch_size: int = 100,
    minibatch_iters: int = 4,
    save_folder: str | Path | None = None,
    seed: int = 0,
    **options: Any,
) -> tuple[Experiment, IterationRecorder]:
    """A BenchMARL experiment of ``algorithm`` (``"mappo"`` / ``"ippo"``) on :class:`SwarmTask`.

    ``frames_per_batch`` env steps are collected per iteration (one env), and
    ``minibatch_iters`` minibatches of ``minibatch_size`` are drawn from them; ``options`` are
    further :class:`~swarm_env.SwarmConfig` fields. Checkpoints and outputs go under
    ``save_folder`` (BenchMARL's default: the working directory). Returns the experiment and
    the :class:`IterationRecorder` attached to it (filled by ``experiment.run()``).
    """
    try:
        algo = _ALGORITHMS[algorithm]
    except KeyError:
        raise ValueError(
            f"algorithm must be one of {sorted(_ALGORITHMS)}, got {algorithm!r}"
        ) from None
    task = SwarmTask.TOPOLOGY.get_task(
        config={"n_robots": n_robots, "max_steps": max_steps, **options}
    )
    config = ExperimentConfig.get_from_yaml()
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.max_n_iters = iterations
    config.max_n_frames = None
    config.on_policy_collected_frames_per_batch = frames_per_batch
    config.on_policy_n_envs_per_worker = 1
    config.on_policy_minibatch_size = minibatch_size
    config.on_policy_n_minibatch_iters = minibatch_iters
    config.lr = 3e-4
    config.evaluation = False
    config.render = False
    config.loggers = []
    config.create_json = False
    config.checkpoint_interval = 0
    config.checkpoint_at_end = False
    if save_folder is not None:
        config.save_folder = str(save_folder)
    recorder = IterationRecorder()
    experiment = Experiment(
        task=task,
        algorithm_config=algo.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=seed,
        config=config,
        callbacks=[recorder],
    )
    return experiment, recorder
