"""``python -m training.train``: train one shared, masked policy with MaskablePPO.

Usage
-----
::

    python -m training.train --config training/configs/star.toml \\
        [--set section.key=value ...] [--timesteps N] [--seed S] [--out runs/] [--name NAME] \\
        [--resume RUN_DIR/checkpoints/model_X_steps.zip]

Contract
--------
* The configuration (:mod:`training.config`) is the file plus ``--set`` overrides, then the
  ``--timesteps`` / ``--seed`` / ``--out`` / ``--name`` shortcuts; it is validated before
  anything runs (exit status 2 and the message on a fault). ``--timesteps`` is the run's
  **total** in frames (one robot's step is one frame; SB3 counts ``n_copies * n_robots`` per
  vec step), including what a resumed checkpoint already did.
* A run folder ``<out>/<name>-<UTC time>/`` receives: ``config.json`` (the resolved config,
  loadable with ``--config``), ``meta.json`` (git revision and dirty flag, command line,
  versions, resume source), ``checkpoints/model_<frames>_steps.zip`` (every
  ``run.checkpoint_freq`` frames), ``model.zip`` (the final model), ``progress.csv`` and
  ``tb/`` (SB3's CSV and TensorBoard logs, also printed to stdout), ``episodes.csv`` (one row
  per finished episode of any copy: frames so far, copy, return, length, success, final tree
  λ2 and coverage, wall time, the copy's ``n_robots``), ``learning_curve.png`` and
  ``summary.json`` (frames, wall time, frames/s, the share of wall time spent in the env,
  whether it was interrupted, the swarm sizes and the stages trained), and last
  ``model_card.md`` (:mod:`training.model_card`: all of those JSON files in one record, the
  env and training in prose, and the held-out benchmark command, "not evaluated yet"). With an
  ``[imitation]`` teacher (and no ``--resume``), the policy is first behaviour-cloned
  (:mod:`training.imitation`): ``bc_model.zip`` is the cloned model before any PPO update and
  ``imitation.json`` (also under ``"imitation"`` in ``summary.json``) records the
  demonstrations, the agreement with the teacher and the time taken, which the PPO wall time
  and frames/s do not include.
* Mixed N and curricula (:class:`~training.config.TrainConfig`): the copies may have several
  sizes (``vec_env.sizes``), and ``[[curriculum]]`` stages run in order on one model, each
  with its own copies and the same row count. Between stages the VecEnv is swapped with
  ``model.set_env`` (same ``num_envs``, so PPO's ``n_steps x rows`` rollout buffer stays
  valid), the copies are re-seeded with ``seed + frames``, and learning continues with
  ``reset_num_timesteps=False``. Each checkpoint records its stage (``"stage"`` in the model's
  ``swarmtopo_task``), ``progress.csv`` logs ``curriculum/stage``, and ``summary.json`` lists
  the stages this run trained; ``--resume`` starts in the checkpoint's stage.
* Episode statistics count each copy's episode once (not once per robot; see
  :mod:`training.vec_env`): ``rollout/ep_rew_mean`` is the mean team return per episode.
  ``time/env_share`` is the wall-time fraction spent stepping/resetting the env copies.
* Ctrl-C (``KeyboardInterrupt``) stops training cleanly: a checkpoint
  ``checkpoints/model_<frames>_steps_interrupted.zip`` and ``model.zip`` are saved, the logs and
  the curve are written, and the exit status is 0. While the model learns, SIGTERM takes the
  same path, and SIGINT does even if the process was started with it ignored (a background job
  of a shell script); stderr names the signal.
* ``--resume CKPT`` rebuilds the model from the config and loads the checkpoint's weights,
  optimizer state and frame count **without unpickling** (``torch.load(weights_only=True)``
  and ``data``'s JSON: :func:`training.policy.load_checkpoint_state`; the pickled last
  observations and episode buffer are not read, so rollouts and rolling means start afresh),
  then trains on to the total in a **new** run folder; without ``--config`` the checkpoint's
  run folder's ``config.json`` is used (``CKPT`` must then lie in ``RUN_DIR/checkpoints/``).
  The config's hyper-parameters apply on resume (the network architecture must match the
  checkpoint's); the copies are re-seeded with ``seed + frames`` so they do not replay the
  start. Episodes of the source run up to the checkpoint are copied into the new
  ``episodes.csv``, so its learning curve is continuous. The checkpoint is checked
  (:func:`check_checkpoint`) and loaded before the run folder is made: a missing, truncated
  or damaged file, one whose pickles name other code, one whose network does not fit the
  config, or one that records another env version or other env options than the config's,
  is a :class:`~training.config.ConfigError` (exit status 2) that leaves no run folder.
* One torch thread by default (``run.torch_threads``): on this 2-core machine the env and the
  net share a core better than they fight over two.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime as _dt
import gc
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from training.config import ConfigError, Stage, TrainConfig, load_config, read_config_file
from training.policy import (
    _first_line,
    load_checkpoint_state,
    network_record,
    read_model_zip,
    task_record,
)
from training.signals import Stop, raise_pending, stop_on_signals

__all__ = [
    "EpisodeLog",
    "TrainResult",
    "check_checkpoint",
    "main",
    "make_run_dir",
    "plot_learning_curve",
    "train",
]

_REPO = Path(__file__).resolve().parent.parent
_EPISODE_FIELDS = (
    "timesteps",
    "copy",
    "reward",
    "length",
    "success",
    "lambda2_tree",
    "coverage",
    "wall_s",
    "n_robots",
)


@dataclasses.dataclass(frozen=True)
class TrainResult:
    """What :func:`train` did.

    Attributes
    ----------
    run_dir : Path
        The run folder.
    model_path : Path
        The final model (``run_dir / "model.zip"``).
    timesteps : int
        The model's total frames at the end (including a resumed checkpoint's).
    frames : int
        Frames trained in this call.
    wall_s : float
        Wall time of the training loop (s).
    env_share : float
        Fraction of ``wall_s`` spent in the env copies.
    interrupted : bool
        Stopped by ``KeyboardInterrupt``.
    """

    run_dir: Path
    model_path: Path
    timesteps: int
    frames: int
    wall_s: float
    env_share: float
    interrupted: bool

    @property
    def fps(self) -> float:
        """Frames per second of this call."""
        return self.frames / self.wall_s if self.wall_s > 0 else float("nan")


# ---------------------------------------------------------------------- run folder
def _git_revision() -> dict[str, Any]:
    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(
                ["git", *args], cwd=_REPO, capture_output=True, text=True, timeout=20, check=True
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip()

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": None if status is None else bool(status)}


def make_run_dir(out: str | Path, name: str) -> Path:
    """Create and return a fresh ``out/name-<UTC time>`` folder (suffixed if it exists)."""
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%d-%H%M%S")
    base = Path(out) / f"{name}-{stamp}"
    path, i = base, 1
    while True:
        try:
            path.mkdir(parents=True, exist_ok=False)
            return path
        except FileExistsError:
            i += 1
            path = base.with_name(f"{base.name}-{i}")


def _versions() -> dict[str, str]:
    import gymnasium
    import pettingzoo
    import sb3_contrib
    import stable_baselines3
    import torch

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "sb3_contrib": sb3_contrib.__version__,
        "gymnasium": gymnasium.__version__,
        "pettingzoo": pettingzoo.__version__,
    }


def _write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")


# ---------------------------------------------------------------------- callbacks
class EpisodeLog(BaseCallback):
    """Append finished episodes to ``episodes.csv``; log env share and final metrics."""

    def __init__(self, path: Path, t_start: float) -> None:
        super().__init__()
        self.path = path
        self.t_start = t_start
        self._file = None
        self._writer: Any = None
        self._lambda2: list[float] = []
        self._coverage: list[float] = []
        self._env0 = 0.0
        #: The curriculum stage being trained (logged as ``curriculum/stage``), or ``None``.
        self.stage: int | None = None

    def _on_training_start(self) -> None:
        new = not self.path.exists()
        self._file = self.path.open("a", newline="")
        self._writer = csv.writer(self._file)
        if new:
            self._writer.writerow(_EPISODE_FIELDS)
        self._env0 = self.training_env.env_seconds
        self._t0 = time.perf_counter()
        # (Re)read per learn() call: a curriculum stage brings another VecEnv.
        self._first_rows = self.training_env.first_rows.tolist()
        self._sizes = list(self.training_env.sizes)

    def _on_step(self) -> bool:
        raise_pending()  # a SIGTERM / SIGINT whose exception a finaliser swallowed
        infos = self.locals["infos"]
        # Only a copy's first row carries "episode" (one record per copy episode).
        for c, r in enumerate(self._first_rows):
            ep = infos[r].get("episode")
            if ep is None:
                continue
            l2 = float(infos[r].get("lambda2_tree", float("nan")))
            cov = float(infos[r].get("coverage", float("nan")))
            self._lambda2.append(l2)
            self._coverage.append(cov)
            self._writer.writerow(
                (
                    self.num_timesteps,
                    c,
                    f"{ep['r']:.6g}",
                    ep["l"],
                    int(bool(infos[r].get("is_success", False))),
                    f"{l2:.6g}",
                    f"{cov:.6g}",
                    f"{time.perf_counter() - self.t_start:.3f}",
                    self._sizes[c],
                )
            )
        return True

    def _on_rollout_end(self) -> None:
        wall = time.perf_counter() - self._t0
        if wall > 0:
            self.logger.record(
                "time/env_share", (self.training_env.env_seconds - self._env0) / wall
            )
        if self._lambda2:
            self.logger.record("rollout/ep_final_lambda2", float(np.nanmean(self._lambda2)))
        if self.stage is not None:
            self.logger.record("curriculum/stage", self.stage)
        if self._coverage and not np.all(np.isnan(self._coverage)):
            self.logger.record("rollout/ep_final_coverage", float(np.nanmean(self._coverage)))
        self._lambda2.clear()
        self._coverage.clear()
        if self._file is not None:
            self._file.flush()

    def _on_training_end(self) -> None:
        self.close()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


# ---------------------------------------------------------------------- learning curve
def _read_episodes(path: Path) -> dict[str, np.ndarray]:
    cols: dict[str, list[float]] = {k: [] for k in _EPISODE_FIELDS}
    if path.exists():
        with path.open(newline="") as f:
            for row in csv.DictReader(f):
                for k in _EPISODE_FIELDS:
                    cols[k].append(float(row.get(k) or "nan"))  # (older runs lack n_robots)
    return {k: np.asarray(v, float) for k, v in cols.items()}


def _rolling(y: np.ndarray, w: int) -> np.ndarray:
    if len(y) == 0:
        return y
    w = max(1, min(w, len(y)))
    c = np.cumsum(np.insert(y, 0, 0.0))
    out = np.empty_like(y)
    out[w - 1 :] = (c[w:] - c[:-w]) / w
    out[: w - 1] = c[1:w] / np.arange(1, w)
    return out


def plot_learning_curve(run_dir: str | Path, path: str | Path | None = None) -> Path:
    """Draw episode return, episode length, and success rate (λ2 tasks) or final coverage
    against frames from ``episodes.csv``; write ``learning_curve.png`` (or ``path``)."""
    from matplotlib.figure import Figure

    run_dir = Path(run_dir)
    ep = _read_episodes(run_dir / "episodes.csv")
    out = Path(path) if path is not None else run_dir / "learning_curve.png"
    fig = Figure(figsize=(8, 8), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    x = ep["timesteps"]
    w = max(1, len(x) // 50)
    if len(x):
        for ax, key, color in ((ax1, "reward", "tab:blue"), (ax2, "length", "tab:purple")):
            ax.scatter(x, ep[key], s=3, alpha=0.25, color=color, label="episode")
            ax.plot(x, _rolling(ep[key], w), color=color, label=f"mean of {w}")
        cov = ep["coverage"]
        if np.all(np.isnan(cov)):
            ax3.plot(x, _rolling(ep["success"], w), color="tab:green")
            ax3.set_ylabel(f"success rate (mean of {w})")
            ax3.set_ylim(-0.02, 1.02)
        else:
            ax3.scatter(x, cov, s=3, alpha=0.25, color="tab:orange")
            ax3.plot(x, _rolling(np.nan_to_num(cov), w), color="tab:orange")
            ax3.set_ylabel("final coverage (m²)")
        ax1.legend(loc="lower right")
    else:
        ax1.text(0.5, 0.5, "no finished episode yet", ha="center", transform=ax1.transAxes)
    ax1.set_ylabel("episode team return")
    ax2.set_ylabel("episode length (steps)")
    ax3.set_xlabel("frames (robot steps)")
    ax1.set_title(run_dir.name)
    fig.savefig(out, dpi=100)
    return out


# ---------------------------------------------------------------------- training
# SIGTERM as Ctrl-C: one implementation for both commands.
_Stop = Stop
_stop_on_signals = stop_on_signals


def check_checkpoint(path: str | Path) -> None:
    """Raise :class:`ConfigError` naming ``path`` and the fault unless it is an intact SB3
    model zip (exists, is a zip, every member reads back intact, has ``data`` and
    ``policy.pth``). Cheap (no torch); :func:`train` then loads it before it makes a run
    folder, which finds a ``policy.pth`` that is not a torch file, or a mismatched network."""
    from training.policy import read_model_zip

    try:
        read_model_zip(path)
    except FileNotFoundError:
        raise ConfigError(f"--resume checkpoint {str(path)!r} does not exist") from None
    except ValueError as e:
        raise ConfigError(f"--resume checkpoint: {e}") from None


def _check_resumed_env(path: Path, cfg: TrainConfig) -> None:
    """Raise :class:`ConfigError` if a checkpoint that records its env (format 2) was trained
    in another env version or with other :data:`~training.policy.MATCH_OPTIONS` than the
    config's env (one without a record is checked by its network's shapes alone)."""
    from swarm_env.env.config import SwarmConfig
    from training.policy import (
        check_env_version,
        env_mismatch,
        mismatch_message,
        model_record,
        toml_value,
    )

    try:
        record = model_record(path)
    except ValueError:
        return
    try:
        check_env_version(str(path), record)
    except ValueError as e:
        raise ConfigError(f"--resume checkpoint: {e}") from None
    wrong = env_mismatch(record["env"], SwarmConfig(**cfg.env))
    if wrong:
        msg = mismatch_message(str(path), wrong).split("; run the episode")[0]
        fix = " ".join(f"--set 'env.{k}={toml_value(v)}'" for k, (v, _) in wrong.items())
        raise ConfigError(f"--resume checkpoint: {msg}; the config differs (e.g. {fix})")


def _copy_episodes(src: Path, dst: Path, upto: int) -> None:
    """Copy ``src`` episode rows with ``timesteps <= upto`` into a new ``dst``, in this
    version's columns (a column an older run lacks, ``n_robots``, is ``nan``)."""
    if not src.exists():
        return
    with src.open(newline="") as f, dst.open("w", newline="") as g:
        reader = csv.DictReader(f)
        writer = csv.writer(g)
        writer.writerow(_EPISODE_FIELDS)
        for row in reader:
            if int(row["timesteps"]) <= upto:
                writer.writerow([row.get(k) or "nan" for k in _EPISODE_FIELDS])


def _warm_start(model: Any, teacher: type, cfg: TrainConfig, run_dir: Path) -> dict[str, Any]:
    """Behaviour-clone ``teacher`` into ``model`` (``cfg.imitation``); save ``bc_model.zip``."""
    from training.imitation import collect_demonstrations, pretrain

    im = cfg.imitation
    # At the first copy's size (one size only: the demonstrations are whole episodes).
    env = {**cfg.env, "n_robots": cfg.stages[0].sizes[0]}
    demos = collect_demonstrations(
        teacher, env, im.frames, gamma=cfg.ppo.gamma, seed_base=im.seed_base
    )
    rep = pretrain(
        model,
        demos,
        epochs=im.epochs,
        batch_size=im.batch_size,
        learning_rate=im.learning_rate,
        vf_coef=cfg.ppo.vf_coef,
        seed=cfg.seed,
    )
    model.save(run_dir / "bc_model.zip")
    out = {
        "teacher": im.teacher,
        "frames": demos.frames,
        "episodes": demos.episodes,
        "teacher_mean_return": round(float(demos.episode_returns.mean()), 6),
        "demonstrations_s": round(demos.wall_s, 3),
        "pretrain_s": round(rep.wall_s, 3),
        "agreement_before": round(rep.agreement_before, 6),
        "agreement_after": round(rep.agreement_after, 6),
        "operations_agreement_before": round(rep.operations_agreement_before, 6),
        "operations_agreement_after": round(rep.operations_agreement_after, 6),
        "policy_loss": [round(x, 6) for x in rep.policy_loss],
        "value_loss": [round(x, 6) for x in rep.value_loss],
    }
    _write_json(run_dir / "imitation.json", out)
    print(
        f"warm start from {im.teacher}: {demos.frames} frames ({demos.episodes} episodes) in "
        f"{demos.wall_s:.0f} s, cloned in {rep.wall_s:.0f} s; agreement "
        f"{rep.agreement_before:.1%} -> {rep.agreement_after:.1%} (on the teacher's operations "
        f"{rep.operations_agreement_before:.1%} -> {rep.operations_agreement_after:.1%})",
        file=sys.stderr,
    )
    return out


def train(
    cfg: TrainConfig,
    *,
    resume: str | Path | None = None,
    callbacks: Sequence[Any] = (),
    config_source: str | None = None,
    argv: Sequence[str] | None = None,
) -> TrainResult:
    """Train per ``cfg`` (optionally from the checkpoint ``resume``); see the module doc.

    ``callbacks`` are extra SB3 callbacks (run after the built-in ones).
    """
    import torch
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.callbacks import (
        CallbackList,
        CheckpointCallback,
        ProgressBarCallback,
    )
    from stable_baselines3.common.logger import Logger, make_output_format

    from training.vec_env import SwarmVecEnv

    teacher = None
    if cfg.imitation.teacher is not None and resume is None:
        from training.imitation import load_teacher

        try:
            teacher = load_teacher(cfg.imitation.teacher)
        except ValueError as e:
            raise ConfigError(f"imitation.{e}") from None

    torch.set_num_threads(cfg.run.torch_threads)
    # torch.distributions re-validates the logits of every Categorical the masked policy
    # builds (several per mini-batch); the logits come from our own network, so skip it.
    torch.distributions.Distribution.set_default_validate_args(False)
    if cfg.run.name:
        name = cfg.run.name
    elif resume is not None and Path(resume).parent.name == "checkpoints":
        name = Path(resume).resolve().parent.parent.name
    else:
        name = Path(config_source).stem if config_source else "run"
    if resume is not None:
        name = f"{name}-resume"
        resume = Path(resume)
        check_checkpoint(resume)  # before anything is built or written

    def make_venv(stage: Stage) -> SwarmVecEnv:
        return SwarmVecEnv(
            env_kwargs=cfg.env,
            sizes=stage.sizes,
            n_workers=cfg.vec_env.n_workers,
            start_method=cfg.vec_env.start_method,
        )

    # A resumed run starts in the stage of its checkpoint's frame count (the count is checked
    # again when the checkpoint is loaded).
    frames0 = read_model_zip(resume).get("num_timesteps", 0) if resume is not None else 0
    stage = cfg.stage_at(frames0 if type(frames0) is int else 0)
    venv = make_venv(stage)
    interrupted = False
    stages_run: list[dict[str, Any]] = []
    env_used = cpu_used = 0.0  # env time of the stages' VecEnvs already closed
    imitation: dict[str, Any] | None = None
    wall = cpu = 0.0
    frames = 0
    env_cpu_share = float("nan")
    env_share = float("nan")
    episode_log = None
    progress: Any = None
    try:
        ppo = cfg.ppo
        policy: Any = "MlpPolicy"
        policy_kwargs = ppo.policy_kwargs()
        if ppo.policy == "slots":  # training.slot_policy, built from its model record's entry
            from training.slot_policy import from_record

            policy, policy_kwargs = from_record(network_record(cfg))
        model = MaskablePPO(
            policy,
            venv,
            policy_kwargs=policy_kwargs,
            seed=cfg.seed,
            device=cfg.run.device,
            verbose=0,
            **ppo.algo_kwargs(),
        )
        if resume is not None:
            # The safe path: the model is rebuilt from the config and the checkpoint's weights,
            # optimizer state and counters are read without unpickling anything.
            try:
                load_checkpoint_state(model, resume)
            except Exception as e:  # a damaged member, or a net or spaces that do not match
                raise ConfigError(
                    f"--resume checkpoint {str(resume)!r} cannot be loaded for this config: "
                    f"{type(e).__name__}: {_first_line(e)}"
                ) from None
            _check_resumed_env(resume, cfg)
            model.set_random_seed(cfg.seed + model.num_timesteps)
        # Only now, with the model built, is there a run to record.
        run_dir = make_run_dir(cfg.run.out, name)
        _write_json(run_dir / "config.json", cfg.to_dict())
        _write_json(
            run_dir / "meta.json",
            {
                "git": _git_revision(),
                "argv": list(argv) if argv is not None else None,
                "config_source": config_source,
                "resumed_from": str(resume) if resume is not None else None,
                "started_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                "host": {"cpus": os.cpu_count(), "platform": platform.platform()},
                "versions": _versions(),
            },
        )
        if resume is not None:
            src_episodes = resume.parent.parent / "episodes.csv"
            _copy_episodes(src_episodes, run_dir / "episodes.csv", model.num_timesteps)
        # Saved with every checkpoint (SB3 stores JSON-able attributes in the zip's "data"):
        # the env version and options, network, config and command (training.policy loads
        # and checks the model from this record, never from the zip's pickles).
        record = task_record(cfg, argv)
        model.swarmtopo_task = record
        if teacher is not None:  # set only for a new run
            imitation = _warm_start(model, teacher, cfg, run_dir)
        # TensorBoard events go to tb/, the CSV (progress.csv) into the run folder.
        logger = Logger(
            str(run_dir),
            [
                make_output_format("stdout", str(run_dir)),
                make_output_format("csv", str(run_dir)),
                make_output_format("tensorboard", str(run_dir / "tb")),
            ],
        )
        model.set_logger(logger)
        start_steps = model.num_timesteps
        remaining = cfg.timesteps - start_steps
        # torch, SB3 and the model leave ~230k tracked objects that live for the whole run;
        # frozen (before the clock starts), they are not traversed by every full collection,
        # which otherwise stalls whichever env or gradient step it falls in (docs/training.md).
        gc.collect()
        gc.freeze()
        t_start, cpu_start = time.perf_counter(), time.process_time()
        episode_log = EpisodeLog(run_dir / "episodes.csv", t_start)
        cbs: list[Any] = [episode_log]
        if cfg.run.checkpoint_freq > 0:
            cbs.append(
                CheckpointCallback(
                    save_freq=max(1, cfg.run.checkpoint_freq // venv.num_envs),
                    save_path=str(run_dir / "checkpoints"),
                    name_prefix="model",
                )
            )
        if cfg.run.progress_bar:
            progress = ProgressBarCallback()
            cbs.append(progress)
        cbs.extend(callbacks)
        env0, env_cpu0 = venv.env_seconds, venv.env_cpu_seconds
        curriculum = bool(cfg.curriculum)
        if remaining > 0:
            try:
                with _stop_on_signals():
                    first_learn = True
                    for st in cfg.stages:
                        if model.num_timesteps >= st.end:
                            continue  # done before the checkpoint this run resumed from
                        if st.index != stage.index:
                            # The next stage: its copies, the same rows, so PPO's rollout
                            # buffer (n_steps x rows) stays valid; set_env makes the next
                            # learn() reset the new copies, seeded apart from earlier ones.
                            new = make_venv(st)
                            model.set_env(new, force_reset=True)
                            env_used += venv.env_seconds - env0
                            cpu_used += venv.env_cpu_seconds - env_cpu0
                            venv.close()
                            venv, stage = new, st
                            env0, env_cpu0 = 0.0, 0.0
                            model.set_random_seed(cfg.seed + model.num_timesteps)
                        if curriculum:
                            # Saved with every checkpoint of the stage (and the final model).
                            model.swarmtopo_task = record | {
                                "stage": {
                                    "index": st.index,
                                    "of": len(cfg.stages),
                                    "sizes": list(st.sizes),
                                    "until": st.end,
                                }
                            }
                            episode_log.stage = st.index
                            print(
                                f"curriculum stage {st.index} of {len(cfg.stages)}: copies "
                                f"{list(st.sizes)} from {model.num_timesteps} to {st.end} frames",
                                file=sys.stderr,
                            )
                        entry = {
                            "stage": st.index,
                            "sizes": list(st.sizes),
                            "start_timesteps": int(model.num_timesteps),
                            "end_timesteps": None,
                            "wall_s": None,
                        }
                        stages_run.append(entry)
                        t_stage = time.perf_counter()
                        try:
                            model.learn(
                                total_timesteps=st.end - model.num_timesteps,
                                callback=CallbackList(cbs),
                                log_interval=cfg.run.log_interval,
                                reset_num_timesteps=first_learn and resume is None,
                                progress_bar=False,
                            )
                        finally:
                            entry["end_timesteps"] = int(model.num_timesteps)
                            entry["wall_s"] = round(time.perf_counter() - t_stage, 3)
                        first_learn = False
            except KeyboardInterrupt as e:
                interrupted = True
                if progress is not None and hasattr(progress, "pbar"):
                    progress.pbar.close()
                by = e.args[0] if isinstance(e, _Stop) else "SIGINT"
                print(
                    f"\ninterrupted ({by}) at {model.num_timesteps} frames; saving a checkpoint",
                    file=sys.stderr,
                )
        else:
            print(
                f"the checkpoint already has {start_steps} >= {cfg.timesteps} frames; "
                "nothing to train",
                file=sys.stderr,
            )
        wall = time.perf_counter() - t_start
        frames = model.num_timesteps - start_steps
        cpu = time.process_time() - cpu_start
        env_s = env_used + venv.env_seconds - env0
        env_cpu_s = cpu_used + venv.env_cpu_seconds - env_cpu0
        env_share = env_s / wall if wall > 0 else float("nan")
        env_cpu_share = env_cpu_s / cpu if cpu > 0 else float("nan")
        ckpt_dir = run_dir / "checkpoints"
        if interrupted:
            ckpt_dir.mkdir(exist_ok=True)
            model.save(ckpt_dir / f"model_{model.num_timesteps}_steps_interrupted.zip")
        model.save(run_dir / "model.zip")
        logger.close()
    finally:
        gc.unfreeze()  # a later run in this process must not inherit this one's objects
        if episode_log is not None:
            episode_log.close()
        venv.close()

    result = TrainResult(
        run_dir=run_dir,
        model_path=run_dir / "model.zip",
        timesteps=int(model.num_timesteps),
        frames=int(frames),
        wall_s=wall,
        env_share=env_share,
        interrupted=interrupted,
    )
    _write_json(
        run_dir / "summary.json",
        {
            "timesteps": result.timesteps,
            "frames_this_run": result.frames,
            "wall_s": round(result.wall_s, 3),
            "frames_per_s": round(result.fps, 1),
            "env_share": round(result.env_share, 4),
            # CPU time of the training process: not inflated by other jobs on the machine
            # (with vec_env.n_workers > 0 it misses the workers' env time).
            "cpu_s": round(cpu, 3),
            "frames_per_cpu_s": round(result.frames / cpu, 1) if cpu > 0 else None,
            "env_cpu_share": round(env_cpu_share, 4),
            "interrupted": result.interrupted,
            # The swarm sizes trained at, and each stage this run trained (one without a
            # curriculum): its copies' sizes and the frame counts it ran from and to.
            "sizes": cfg.trained_sizes,
            "stages": stages_run,
            "imitation": imitation,
            "finished_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        },
    )
    plot_learning_curve(run_dir)
    _write_model_card(run_dir, model.swarmtopo_task)  # the final model's record (its stage)
    return result


def _write_model_card(run_dir: Path, record: Mapping[str, Any]) -> Path:
    """``model_card.md`` beside ``model.zip`` (:mod:`training.model_card`): the record of the
    run's JSON files, sections saying the model is not evaluated yet and how to evaluate it.
    The run's JSON files stay: the card is what ``models/NAME.md`` becomes when shipped."""
    from training.model_card import default_sections, run_card_record, write_card

    card = run_card_record(run_dir, record)
    model = str(run_dir / "model.zip")
    return write_card(
        run_dir / "model_card.md",
        card,
        default_sections(card, model, curves=["learning_curve.png"]),
        title=f"Model card: {run_dir.name}/model.zip",
    )


# ---------------------------------------------------------------------- CLI
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m training.train",
        description="Train one shared, masked MaskablePPO policy for every robot.",
    )
    p.add_argument("--config", help="TOML or JSON config (default with --resume: the run's)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a config value (TOML syntax; repeatable), e.g. --set ppo.n_steps=256",
    )
    p.add_argument("--timesteps", type=int, help="total training frames (robot steps)")
    p.add_argument("--seed", type=int, help="run seed")
    p.add_argument("--out", help="parent folder of run folders (default: run.out, 'runs')")
    p.add_argument("--name", help="run name (default: the config file's stem)")
    p.add_argument("--resume", help="checkpoint .zip to continue from")
    return p


def _resolve_config(args: argparse.Namespace) -> tuple[TrainConfig, str | None]:
    overrides = list(args.overrides)
    for key, value in (
        ("timesteps", args.timesteps),
        ("seed", args.seed),
        ("run.out", args.out),
        ("run.name", args.name),
    ):
        if value is not None:
            overrides.append(f"{key}={json.dumps(value)}")
    if args.resume is not None:
        check_checkpoint(args.resume)
    source = args.config
    if source is None:
        if args.resume is None:
            raise ConfigError("give --config (or --resume with a checkpoint in a run folder)")
        ckpt = Path(args.resume)
        if ckpt.parent.name != "checkpoints" or not (ckpt.parent.parent / "config.json").is_file():
            raise ConfigError(
                f"--resume {str(ckpt)!r} is not in RUN_DIR/checkpoints/ next to a config.json; "
                "give --config"
            )
        source = str(ckpt.parent.parent / "config.json")
        raw = read_config_file(source)
        # A resumed run keeps the source run's name unless one is given.
        cfg = load_config(data=raw, overrides=overrides)
        return cfg, source
    return load_config(source, overrides), source


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        cfg, source = _resolve_config(args)
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        return 2
    try:
        result = train(
            cfg,
            resume=args.resume,
            config_source=source,
            argv=list(sys.argv if argv is None else argv),
        )
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        return 2
    print(
        f"run folder {result.run_dir}: {result.timesteps} frames "
        f"({result.frames} here, {result.fps:.0f} frames/s, env {result.env_share:.0%} of "
        f"the wall time){' -- interrupted' if result.interrupted else ''}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
