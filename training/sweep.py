"""``python -m training.sweep``: training runs as Ray Tune trials (seeds x a grid).

Usage
-----
::

    python -m training.sweep --config training/configs/star.toml --seeds 0 1 2 \\
        [--grid ppo.learning_rate=3e-4,1e-4 ...] [--set section.key=value ...] \\
        [--timesteps N] [--out runs/sweeps] [--name NAME] [--ray ADDRESS] [--max-concurrent K]

Contract
--------
* The trials are every combination of the ``--grid`` values (``KEY=V1,V2,...``, each value a
  TOML value as in ``--set``) with every ``--seeds`` seed, in that order (grid keys in the
  order given, seeds innermost). Each trial is one :func:`training.train.train` run of the
  config with ``--set``, then its grid values, then ``seed`` applied; the whole sweep's config
  of every trial is validated before Ray starts (exit status 2 and the message on a fault,
  nothing written).
* A sweep folder ``<out>/<name>-<UTC time>/`` receives ``runs/`` (each trial's run folder of
  :func:`training.train.train`: model, checkpoints, logs, ``episodes.csv``,
  ``summary.json``), ``tune/`` (Ray Tune's experiment folder, with the checkpoint each trial
  reported: its final ``model.zip``), and ``summary.csv`` / ``summary.md``, one row per trial
  (:data:`SUMMARY_FIELDS`), also printed. A trial that failed has its ``error`` set; the
  command then exits with status 1.
* Ray: a private local instance by default (``--max-concurrent`` trials at once, default the
  CPU count, one CPU each), or the cluster at ``--ray ADDRESS``. Ray is imported only inside
  :func:`run_sweep`'s run (it lives in ``.venv-ray``; ``scripts/setup_ray.sh``).
* Every trial trains with one torch thread and no progress bar (the trials share the CPUs).
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import itertools
import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from training.config import ConfigError, load_config, parse_override

__all__ = ["SUMMARY_FIELDS", "SweepResult", "Trial", "main", "plan_trials", "run_sweep"]

#: Columns of summary.csv (grid keys come after ``seed``).
SUMMARY_FIELDS = (
    "trial",
    "seed",
    "frames",
    "episodes",
    "return_first",
    "return_last",
    "success_last",
    "wall_s",
    "frames_per_s",
    "run_dir",
    "checkpoint",
    "error",
)
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
#: Episodes averaged at each end of a trial's learning curve (``return_first/last``).
CURVE_WINDOW = 10


@dataclass(frozen=True)
class Trial:
    """One training run of the sweep: its name, seed, grid values and config overrides."""

    name: str
    seed: int
    grid: tuple[tuple[str, Any], ...]
    overrides: tuple[str, ...]


def parse_grid(text: str) -> tuple[str, list[Any]]:
    """``"ppo.learning_rate=3e-4,1e-4"`` -> ``("ppo.learning_rate", [0.0003, 0.0001])``."""
    key, sep, values = text.partition("=")
    if not sep or not key.strip() or not values.strip():
        raise ConfigError(f"--grid {text!r} must look like section.key=V1,V2,...")
    parsed = [parse_override(f"{key.strip()}={v}")[1] for v in values.split(",")]
    if len(set(map(repr, parsed))) != len(parsed):
        raise ConfigError(f"--grid {text!r} repeats a value")
    return key.strip(), parsed


def plan_trials(
    config: str | Path,
    seeds: Sequence[int],
    grid: Sequence[str] = (),
    overrides: Sequence[str] = (),
    runs_dir: str | Path = "runs",
) -> list[Trial]:
    """The trials of a sweep (see the module doc), each config validated.

    Raises
    ------
    ConfigError
        On no or duplicate seeds, a malformed or repeated grid key, or a trial's config that
        :func:`training.config.load_config` refuses (the message names the trial).
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ConfigError("give at least one seed (--seeds 0 1 2)")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"duplicate seed in --seeds {seeds}: each trial runs once")
    axes = [parse_grid(g) for g in grid]
    keys = [k for k, _ in axes]
    if len(set(keys)) != len(keys):
        raise ConfigError(f"--grid names a key twice: {keys}")
    trials = []
    for combo in itertools.product(*(v for _, v in axes)):
        pairs = tuple(zip(keys, combo, strict=True))
        for seed in seeds:
            label = "-".join(f"{k.split('.')[-1]}={v}" for k, v in pairs)
            name = f"{label}-seed{seed}" if label else f"seed{seed}"
            name = name.replace("/", "_")
            trial_overrides = (
                *overrides,
                *(f"{k}={json.dumps(v)}" for k, v in pairs),
                f"seed={seed}",
                f"run.out={json.dumps(str(Path(runs_dir).resolve()))}",
                f"run.name={json.dumps(name)}",
                "run.progress_bar=false",
                "run.torch_threads=1",
            )
            try:
                load_config(config, trial_overrides)
            except ConfigError as e:
                raise ConfigError(f"trial {name}: {e}") from None
            trials.append(Trial(name, seed, pairs, trial_overrides))
    return trials


def _curve(run_dir: Path) -> dict[str, float]:
    """Episode count and mean return / success of the first and last episodes of a run."""
    path = run_dir / "episodes.csv"
    rows = list(csv.DictReader(path.open(newline=""))) if path.is_file() else []
    ret = [float(r["reward"]) for r in rows]
    succ = [float(r["success"]) for r in rows if r["success"] not in ("", "nan")]
    w = CURVE_WINDOW

    def mean(x: list[float]) -> float:
        return sum(x) / len(x) if x else math.nan

    return {
        "episodes": len(rows),
        "return_first": mean(ret[:w]),
        "return_last": mean(ret[-w:]),
        "success_last": mean(succ[-w:]),
    }


def _trainable(params: Mapping[str, Any], *, trials: Mapping[str, Trial], config: str) -> None:
    """A Tune function trainable: one :func:`training.train.train` run, reported once."""
    from ray import tune

    from training.train import train

    trial = trials[params["trial"]]
    cfg = load_config(config, trial.overrides)
    res = train(cfg, config_source=config)
    summary = json.loads((res.run_dir / "summary.json").read_text())
    metrics = {
        "frames": res.timesteps,
        "wall_s": res.wall_s,
        "frames_per_s": res.fps,
        "interrupted": res.interrupted,
        "run_dir": str(res.run_dir),
        "env_share": summary.get("env_share"),
        **_curve(res.run_dir),
    }
    ckpt_dir = res.run_dir / "final"
    ckpt_dir.mkdir(exist_ok=True)
    (ckpt_dir / "model.zip").write_bytes(res.model_path.read_bytes())
    tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(str(ckpt_dir)))


@dataclass
class SweepResult:
    """What :func:`run_sweep` produced: one summary row per trial, in trial order."""

    sweep_dir: Path
    rows: list[dict[str, Any]]
    csv_path: Path
    md_path: Path
    table: str

    @property
    def failed(self) -> int:
        return sum(1 for r in self.rows if r["error"])


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def _markdown(rows: Sequence[Mapping[str, Any]], fields: Sequence[str]) -> str:
    shown = [f for f in fields if f not in ("run_dir", "checkpoint")]
    lines = ["| " + " | ".join(shown) + " |", "|" + "---|" * len(shown)]
    lines += ["| " + " | ".join(_fmt(r.get(f, "")) for f in shown) + " |" for r in rows]
    return "\n".join(lines)


def run_sweep(
    config: str | Path,
    seeds: Sequence[int],
    grid: Sequence[str] = (),
    overrides: Sequence[str] = (),
    *,
    out: str | Path = "runs/sweeps",
    name: str | None = None,
    address: str = "",
    max_concurrent: int | None = None,
) -> SweepResult:
    """Run the sweep (see the module doc) and write its summary.

    ``address`` ``""`` starts a private local Ray of ``max_concurrent`` CPUs (default the
    CPU count) and stops it after; any other value joins that cluster (left running).

    Raises
    ------
    ConfigError
        See :func:`plan_trials`; also a ``max_concurrent`` < 1 or a missing Ray (before
        anything is written).
    """
    if max_concurrent is not None and max_concurrent < 1:
        raise ConfigError(f"--max-concurrent must be >= 1, got {max_concurrent}")
    config = str(Path(config).resolve())
    name = name or Path(config).stem
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%d-%H%M%S")
    sweep_dir = Path(out).resolve() / f"{name}-{stamp}"
    trials = plan_trials(config, seeds, grid, overrides, sweep_dir / "runs")
    try:
        import ray
        from ray import tune
    except ImportError as e:
        raise ConfigError(
            f"training.sweep needs Ray, which {sys.executable} cannot import ({e}): create "
            ".venv-ray with 'bash scripts/setup_ray.sh' and run with .venv-ray/bin/python"
        ) from None

    sweep_dir.mkdir(parents=True)
    started = not ray.is_initialized()
    if started:
        # One thread per trial for BLAS / numba too (torch's is set by the config).
        env_vars = {v: os.environ.get(v, "1") for v in _THREAD_VARS}
        kwargs: dict[str, Any] = {"runtime_env": {"env_vars": env_vars}, "include_dashboard": False}
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(address="local", num_cpus=max_concurrent or os.cpu_count() or 1, **kwargs)
    try:
        by_trial = {t.name: t for t in trials}
        tuner = tune.Tuner(
            tune.with_resources(
                tune.with_parameters(_trainable, trials=by_trial, config=config), {"cpu": 1}
            ),
            # Trials are named by their grid values and seed, and so are their Tune folders:
            # a trial that failed before reporting has no config to tell it by.
            param_space={"trial": tune.grid_search([t.name for t in trials])},
            tune_config=tune.TuneConfig(
                max_concurrent_trials=max_concurrent,
                trial_name_creator=lambda t: t.config["trial"],
                trial_dirname_creator=lambda t: t.config["trial"],
            ),
            run_config=tune.RunConfig(
                name="tune", storage_path=str(sweep_dir), verbose=1, log_to_file=True
            ),
        )
        grid_results = tuner.fit()
    finally:
        if started:
            ray.shutdown()

    by_name: dict[str, Any] = {}
    for r in grid_results:
        by_name[Path(r.path).name] = r
    keys = [k for k, _ in trials[0].grid] if trials else []
    rows = []
    for t in trials:
        r = by_name.get(t.name)
        m = dict(r.metrics or {}) if r is not None else {}
        err = ""
        if r is None:
            err = "trial did not run"
        elif r.error is not None:
            err = str(r.error).strip().splitlines()[-1] if str(r.error).strip() else "error"
        elif m.get("interrupted"):
            err = "interrupted"
        row: dict[str, Any] = {"trial": t.name, "seed": t.seed, **dict(t.grid)}
        for f in SUMMARY_FIELDS[2:]:
            row[f] = m.get(f, "")
        row["checkpoint"] = r.checkpoint.path if r is not None and r.checkpoint else ""
        row["error"] = err
        rows.append(row)
    fields = ["trial", "seed", *keys, *SUMMARY_FIELDS[2:]]
    csv_path = sweep_dir / "summary.csv"
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    table = _markdown(rows, fields)
    md_path = sweep_dir / "summary.md"
    md_path.write_text(
        f"Sweep {name}: {len(trials)} trial(s) of {config} "
        f"(grid {list(grid) or 'none'}, seeds {list(seeds)}); return_first / return_last: mean "
        f"team return of the first / last {CURVE_WINDOW} episodes.\n\n{table}\n"
    )
    return SweepResult(sweep_dir, rows, csv_path, md_path, table)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m training.sweep",
        description="Training runs (seeds x grid) as Ray Tune trials, with a summary table.",
    )
    p.add_argument("--config", required=True, help="TOML or JSON config of training.train")
    p.add_argument("--seeds", nargs="+", type=int, required=True, help="run seeds (0 1 2)")
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="SECTION.KEY=V1,V2",
        help="values of one config key to sweep (TOML values; repeatable: the product)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a config value for every trial (repeatable)",
    )
    p.add_argument("--timesteps", type=int, help="total training frames of every trial")
    p.add_argument("--out", default="runs/sweeps", help="parent of sweep folders (runs/sweeps)")
    p.add_argument("--name", help="sweep name (default: the config file's stem)")
    p.add_argument(
        "--ray", default="", metavar="ADDRESS", help="Ray cluster address (default: local Ray)"
    )
    p.add_argument(
        "--max-concurrent", type=int, default=None, help="trials at once (local: CPU count)"
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point: 0, 1 if a trial failed, 2 on a bad argument or config."""
    args = _parser().parse_args(argv)
    overrides = list(args.overrides)
    if args.timesteps is not None:
        overrides.append(f"timesteps={args.timesteps}")
    try:
        res = run_sweep(
            args.config,
            args.seeds,
            args.grid,
            overrides,
            out=args.out,
            name=args.name,
            address=args.ray,
            max_concurrent=args.max_concurrent,
        )
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        return 2
    print(res.table)
    print(f"\nsweep folder: {res.sweep_dir}\nsummary: {res.csv_path}, {res.md_path}")
    if res.failed:
        print(f"{res.failed} trial(s) failed", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
