"""The benchmark command: every policy × swarm size × seed, in parallel processes.

Usage
-----
::

    python -m evaluation.benchmark --policies star line planner random noop \\
        --sizes 15 30 60 --seeds 5 --out results/
    python -m evaluation.benchmark --quick          # the README's < 2 minute run
    python -m evaluation.benchmark --policies star line --initial-tree broom --stop-at topology
    python -m evaluation.benchmark --quick --ray                  # episodes as local Ray tasks
    python -m evaluation.benchmark --quick --ray 127.0.0.1:6379   # ... on a running cluster

Writes into ``--out``: ``results.csv`` (one row per episode: :meth:`EpisodeRecord.row`),
``summary.md`` (mean ± std per policy × size, :mod:`evaluation.summary`) and the PNG plots
of :mod:`evaluation.plots` under ``plots/``; prints the summary table and the plot paths.

Contract
--------
* Episodes are :class:`~evaluation.runner.EpisodeSpec` values run by
  :func:`~evaluation.runner.run_episode` in a ``spawn`` process pool (``--workers``, default
  the CPU count; ``1`` runs in this process). Seeds are ``seed_base .. seed_base + seeds - 1``;
  the same seed gives every policy the same initial positions and tree. Only the lowest seed's
  episodes keep their trajectories (for the pictures).
* ``--initial-tree`` (default ``random``: the env's seeded random tree, a spanning tree of the
  positions' disk graph) may be ``uniform`` (a uniformly random labelled tree per seed,
  :func:`~evaluation.runner.uniform_initial_tree`) or name a shape of
  :data:`swarm_env.topology.shapes.SHAPES`; every episode then starts from that tree on
  ``0..N-1`` (passed as the env's ``initial_tree``), placed in the plane from the seed. The
  name is the ``initial_tree`` column of ``results.csv`` and is named in the preamble of
  ``summary.md`` (one shape per run, so the table itself is unchanged).
* ``--ray [ADDRESS]`` (``ray_address``) runs the episodes as Ray tasks instead
  (:mod:`evaluation.ray_backend`; docs/ray.md): a private local Ray by default, a running
  cluster with an address. Every row is the same as the pool's (all but ``wall_time``, the
  only wall-clock column); journaling, interruption and exit statuses are the same. Ray is
  imported only then (it lives in ``.venv-ray``); ``--workers`` then caps the tasks in flight
  (and sizes the local instance). Without Ray installed the command exits 2 saying so.
* Worker processes get one BLAS / OpenMP / numba thread each (unless the caller set the
  variables), so ``workers`` processes use ``workers`` cores.
* Everything a user can get wrong is checked before any episode runs and before anything is
  written (exit status 2 with the message): counts out of range (at parse time), unknown or
  duplicate policies and sizes (refused, not merged), a ``ppo:PATH`` that is missing, empty or
  unloadable, env options, a learned policy's observation options
  (:func:`~evaluation.runner.check_spec`), an ``--out`` that cannot be a directory.
* Each finished episode's row is appended (flushed) to ``results.partial.csv`` as its result
  comes back; at the end -- also after Ctrl-C / SIGTERM or a crash of the sweep --
  ``results.csv`` and ``summary.md`` are written from the finished episodes in spec order and
  the partial file is removed, so no finished episode is lost.
* An episode that raises is reported on stderr with its traceback, gets a row with ``error``
  set, and makes the command exit with status 1 after writing everything else. Ctrl-C or
  SIGTERM (also a SIGINT the command was started with ignored) ends the running episodes,
  writes the finished ones (no plots) and exits with :data:`EXIT_INTERRUPTED` (130).
* :func:`run_benchmark` is the same as a function (returns the records and the paths; an
  interrupted run returns with ``interrupted`` set instead of raising).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from evaluation.metrics import ArrangementCriteria, EpisodeRecord
from evaluation.runner import (
    DISTANCES,
    PLANNER_TARGETS,
    STOP_AT,
    EpisodeSpec,
    check_spec,
    resolve_policy,
    run_episode,
    uniform_initial_tree,
)
from evaluation.summary import RowJournal, write_csv, write_summary
from swarm_env.topology.shapes import SHAPES, make_shape
from training.signals import Stop, raise_pending, stop_on_signals

__all__ = [
    "EXIT_INTERRUPTED",
    "INITIAL_TREES",
    "PARTIAL_CSV",
    "QUICK",
    "BenchmarkResult",
    "main",
    "run_benchmark",
]

DEFAULT_POLICIES = ("star", "line", "planner", "random", "noop")
DEFAULT_SIZES = (15, 30, 60)
#: What ``--quick`` sets (each only where the option was not given explicitly).
QUICK: dict[str, Any] = {"sizes": [8, 15], "seeds": 3}
#: What ``--initial-tree`` accepts: the env's random tree or a named structured shape.
INITIAL_TREES: tuple[str, ...] = ("random", "uniform", *SHAPES)
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


@dataclass
class BenchmarkResult:
    """What :func:`run_benchmark` produced."""

    records: list[EpisodeRecord]
    rows: list[dict[str, Any]]
    errors: list[tuple[EpisodeSpec, str]]
    csv_path: Path
    summary_path: Path
    table: str
    plot_paths: list[Path] = field(default_factory=list)
    wall_time: float = 0.0
    #: Episodes planned (``len(rows)`` of them finished).
    episodes: int = 0
    #: Stopped by Ctrl-C / SIGTERM (``KeyboardInterrupt``): ``rows`` are the finished episodes.
    interrupted: bool = False


def _job(spec: EpisodeSpec) -> tuple[EpisodeSpec, EpisodeRecord | None, str]:
    """Worker entry point (module level, so ``spawn`` can import it)."""
    try:
        return spec, run_episode(spec), ""
    except Exception:  # reported by the parent, which also writes an error row
        # An interrupt raised inside numpy (or a finaliser) can come out as another exception:
        # the signal's record says it was a stop, not a failed episode.
        raise_pending()
        return spec, None, traceback.format_exc()


class _Progress:
    """tqdm when importable, else a plain ``k/m`` counter on stderr."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.done, self.enabled = total, 0, enabled
        self._bar: Any = None
        if enabled:
            try:
                from tqdm import tqdm

                self._bar = tqdm(total=total, unit="episode", file=sys.stderr)
            except ImportError:
                self._bar = None

    def update(self, label: str) -> None:
        self.done += 1
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(1)
        else:
            print(f"[{self.done}/{self.total}] {label}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _ignore_sigint() -> None:
    """Pool worker initializer: Ctrl-C reaches the parent only, which stops the pool."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_all(
    specs: Sequence[EpisodeSpec],
    workers: int,
    on_done: Callable[[EpisodeSpec, EpisodeRecord | None, str], None],
    ray_address: str | None = None,
    workers_given: bool = False,
) -> None:
    if ray_address is not None:
        from evaluation.ray_backend import run_on_ray

        run_on_ray(
            specs,
            _job,
            on_done,
            address=ray_address,
            num_cpus=workers,
            max_in_flight=workers if workers_given else None,
        )
        return
    if workers == 1:
        for spec in specs:
            on_done(*_job(spec))
            raise_pending()
        return
    for var in _THREAD_VARS:
        os.environ.setdefault(var, "1")  # inherited by the spawned workers
    ctx = mp.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_ignore_sigint)
    try:
        futures = [pool.submit(_job, s) for s in specs]
        for fut in cf.as_completed(futures):
            on_done(*fut.result())
            raise_pending()
    except BaseException:
        # Interrupted (or broken): drop the queued episodes and end the running ones now,
        # rather than letting shutdown() wait for the whole sweep. The executor has no public
        # way to end its workers before Python 3.14 (terminate_workers).
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(5)
        raise
    pool.shutdown()


# SIGTERM as Ctrl-C: one implementation for both commands.
_Stop = Stop
_stop_on_signals = stop_on_signals


#: SwarmConfig fields the harness itself sets per episode (not settable with ``env_options``).
HARNESS_FIELDS = ("n_robots", "max_steps", "objective", "target", "initial_tree")


def _check_env_options(options: Mapping[str, Any] | None) -> tuple[tuple[str, Any], ...]:
    """``options`` as sorted ``(name, value)`` pairs, validated by building a SwarmConfig."""
    if not options:
        return ()
    from dataclasses import fields

    from swarm_env.env.config import SwarmConfig

    names = {f.name for f in fields(SwarmConfig)}
    for key in options:
        if key in HARNESS_FIELDS:
            raise ValueError(f"env option {key!r} is set by the benchmark itself")
        if key not in names:
            raise ValueError(f"env option {key!r} is not a SwarmConfig field")
    SwarmConfig(**dict(options))  # raises naming the field on a bad value
    return tuple(sorted(options.items()))


def _parse_env_option(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` with a TOML value (``r_sense=1.5``, ``slot_visibility="nearest"``)."""
    import tomllib

    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()  # a bare word: take it as a string
    return key.strip(), parsed


def add_env_option(parser: argparse.ArgumentParser) -> None:
    """The ``--env KEY=VALUE`` option (repeatable) into ``args.env_options``, as pairs."""
    parser.add_argument(
        "--env",
        dest="env_options",
        action="append",
        type=_parse_env_option,
        default=[],
        metavar="KEY=VALUE",
        help="extra SwarmConfig field for every episode, TOML value (repeatable), e.g. "
        "--env r_sense=1.5",
    )


def run_benchmark(
    policies: Sequence[str] = DEFAULT_POLICIES,
    sizes: Sequence[int] = DEFAULT_SIZES,
    seeds: int = 5,
    out: str | Path = "results",
    *,
    distances: str = "default",
    planner_target: str = "star",
    max_steps: int | None = None,
    workers: int | None = None,
    seed_base: int = 0,
    criteria: ArrangementCriteria | None = None,
    plots: bool = True,
    progress: bool = True,
    stop_at: str = "arrangement",
    initial_tree: str = "random",
    env_options: Mapping[str, Any] | None = None,
    ray_address: str | None = None,
) -> BenchmarkResult:
    """Run the benchmark and write ``results.csv``, ``summary.md`` and ``plots/*.png``.

    ``env_options`` are extra :class:`~swarm_env.env.config.SwarmConfig` fields for every
    episode's env (e.g. ``{"r_sense": 1.5}``); they override the distance preset, but not
    ``n_robots``, ``max_steps``, ``objective``, ``target`` or ``initial_tree``, which the
    harness sets.

    ``ray_address`` (``None``: the process pool) runs the episodes as Ray tasks: ``""`` on a
    private local Ray instance of ``workers`` CPUs, else on the cluster at that address
    (``ray.init(address=...)``), with at most ``workers`` (when given) in flight.

    Raises
    ------
    ValueError, KeyError
        On an unknown or duplicate policy or size, an unloadable ``ppo:`` model, a distance
        preset, planner target or initial tree that is unknown, a size < 2, a non-positive
        seed count, step cap or worker count, a negative ``seed_base``, an env option that is
        not a settable field or has an invalid value, or an ``out`` that cannot be a
        directory, or ``ray_address`` given without Ray installed (before anything runs or
        is written).

    A ``KeyboardInterrupt`` (Ctrl-C; the CLI turns SIGTERM into one) during the sweep is not
    raised: the finished episodes are written and returned with ``interrupted = True``.
    """
    extra = _check_env_options(env_options)
    # Only runs that set env options get the column, so default CSVs keep their columns.
    opt_col = {"env_options": repr(dict(extra))} if extra else {}
    if not policies or not sizes:
        raise ValueError("need at least one policy and one size")
    for what, values in (("policy", list(policies)), ("size", [int(n) for n in sizes])):
        dup = sorted({v for v in values if values.count(v) > 1}, key=values.index)
        if dup:
            raise ValueError(
                f"duplicate {what} {dup[0]!r} in {values}: each policy × size runs once per "
                "seed (for more episodes, raise seeds)"
            )
    for p in policies:
        resolve_policy(p)  # fail fast on an unknown name or an unreadable model
    if distances not in DISTANCES:
        raise ValueError(f"distances = {distances!r} is invalid: must be one of {DISTANCES}")
    if planner_target not in PLANNER_TARGETS:
        raise ValueError(
            f"planner_target = {planner_target!r} is invalid: must be one of {PLANNER_TARGETS}"
        )
    if any(int(n) < 2 for n in sizes):
        raise ValueError(f"sizes must be >= 2, got {list(sizes)}")
    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    if seed_base < 0:
        raise ValueError(f"seed_base must be >= 0, got {seed_base}")
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    if stop_at not in STOP_AT:
        raise ValueError(f"stop_at = {stop_at!r} is invalid: must be one of {STOP_AT}")
    if initial_tree not in INITIAL_TREES:
        raise ValueError(
            f"initial_tree = {initial_tree!r} is invalid: must be one of {INITIAL_TREES}"
        )
    workers_given = workers is not None
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    criteria = ArrangementCriteria() if criteria is None else criteria
    if ray_address is not None:
        from evaluation.ray_backend import import_ray

        import_ray()  # fails now, before anything is written, if Ray is missing

    def tree_options(n: int, seed: int) -> tuple[tuple[str, Any], ...]:
        # "random" passes nothing, so the env draws its own tree exactly as before the option.
        if initial_tree == "random":
            return ()
        if initial_tree == "uniform":
            return (("initial_tree", uniform_initial_tree(n, seed)),)
        return (("initial_tree", make_shape(initial_tree, n)),)

    specs = [
        EpisodeSpec(
            policy=p,
            n=int(n),
            seed=seed_base + s,
            distances=distances,
            max_steps=max_steps,
            planner_target=planner_target,
            criteria=criteria,
            record_trajectory=s == 0,
            stop_at=stop_at,
            env_options=extra + tree_options(int(n), seed_base + s),
        )
        for p in policies
        for n in sizes
        for s in range(seeds)
    ]
    for spec in specs[::seeds]:  # one per policy × size: what fails there fails for every seed
        check_spec(spec)
    out = Path(out)
    journal = _open_journal(out)
    order = {(s.policy, s.n, s.seed): i for i, s in enumerate(specs)}
    # Largest swarms first: the pool's tail is then short episodes.
    run_order = sorted(specs, key=lambda s: -s.n)
    workers = min(workers, len(specs))

    done: dict[int, tuple[EpisodeRecord | None, str]] = {}
    bar = _Progress(len(specs), progress)

    def row_of(spec: EpisodeSpec, rec: EpisodeRecord | None, err: str) -> dict[str, Any]:
        if rec is not None:
            return {**rec.row(), "initial_tree": initial_tree, **opt_col, "error": ""}
        return {
            "policy": spec.policy,
            "n": spec.n,
            "seed": spec.seed,
            "distances": spec.distances,
            "initial_tree": initial_tree,
            **opt_col,
            "error": err.strip().splitlines()[-1] if err else "error",
        }

    def on_done(spec: EpisodeSpec, rec: EpisodeRecord | None, err: str) -> None:
        done[order[(spec.policy, spec.n, spec.seed)]] = (rec, err)
        journal.append(row_of(spec, rec, err))
        if err:
            print(f"\nepisode {spec} failed:\n{err}", file=sys.stderr, flush=True)
        bar.update(f"{spec.policy} N={spec.n} seed={spec.seed}")

    interrupted = False
    t0 = time.perf_counter()
    try:
        _run_all(run_order, workers, on_done, ray_address, workers_given)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        wall = time.perf_counter() - t0
        where = (
            f"{workers} worker(s)"
            if ray_address is None
            else f"Ray ({ray_address or 'local'}"
            + (f", at most {workers} in flight)" if workers_given else ")")
        )
        # Also when the sweep itself crashed: what finished is written before the error goes on.
        journal.close()
        records: list[EpisodeRecord] = []
        rows: list[dict[str, Any]] = []
        errors: list[tuple[EpisodeSpec, str]] = []
        for i, spec in enumerate(specs):
            if i not in done:
                continue
            rec, err = done[i]
            rows.append(row_of(spec, rec, err))
            if rec is not None:
                records.append(rec)
            else:
                errors.append((spec, err))
        csv_path = out / "results.csv"
        write_csv(rows, csv_path)
        summary_path = out / "summary.md"
        preamble = (
            f"policies {' '.join(policies)}; sizes {' '.join(map(str, sizes))}; {seeds} seed(s) "
            f"from {seed_base}; initial tree {initial_tree}; distances {distances}; "
            + (f"env options {dict(extra)}; " if extra else "")
            + f"planner target {planner_target}; max steps "
            f"{max_steps if max_steps is not None else 'default (400 + 20 N)'}; "
            + (
                f"{len(specs)} episodes in {wall:.1f} s wall on {where}."
                if len(rows) == len(specs)
                else f"INCOMPLETE: {len(rows)} of {len(specs)} episodes finished in {wall:.1f} s "
                f"wall on {where}."
            )
        )
        table = write_summary(rows, summary_path, preamble=preamble)
        journal.path.unlink()
    plot_paths: list[Path] = []
    if plots and records and not interrupted:
        from evaluation.plots import make_plots

        plot_paths = make_plots(records, out / "plots")
    return BenchmarkResult(
        records,
        rows,
        errors,
        csv_path,
        summary_path,
        table,
        plot_paths,
        wall_time=wall,
        episodes=len(specs),
        interrupted=interrupted,
    )


#: The file the rows go to as episodes finish (finish order), until results.csv is written.
PARTIAL_CSV = "results.partial.csv"


def _open_journal(out: Path) -> RowJournal:
    """Create ``out`` and the journal in it, or raise ``ValueError`` naming the path."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"output directory {str(out)!r} is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        return RowJournal(out / PARTIAL_CSV)
    except OSError as e:
        where = f" ({e.filename})" if e.filename not in (None, str(out)) else ""
        raise ValueError(
            f"output directory {str(out)!r} cannot be created or written: {e.strerror or e}{where}"
        ) from None


def _int_at_least(lo: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``lo`` (so a bad count is refused at parse time)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {v}")
        return v

    parse.__name__ = f"integer >= {lo}"
    return parse


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m evaluation.benchmark",
        description="Run policies × swarm sizes × seeds in the swarm env; write results.csv, "
        "summary.md and plots.",
    )
    ap.add_argument(
        "--policies",
        nargs="+",
        default=list(DEFAULT_POLICIES),
        help="policy names (star line planner random noop, or ppo:PATH for a trained model)",
    )
    ap.add_argument(
        "--sizes", nargs="+", type=_int_at_least(2), default=None, help="swarm sizes (15 30 60)"
    )
    ap.add_argument(
        "--seeds", type=_int_at_least(1), default=None, help="seeds per policy × size (5)"
    )
    ap.add_argument("--seed-base", type=_int_at_least(0), default=0, help="first seed (0)")
    ap.add_argument("--out", default="results", help="output directory (results)")
    ap.add_argument(
        "--distances",
        choices=DISTANCES,
        default="default",
        help="default: 2.5/1.5/1.0 m at every size; paper: scaled by N/15",
    )
    ap.add_argument("--planner-target", choices=PLANNER_TARGETS, default="star")
    ap.add_argument(
        "--max-steps",
        type=_int_at_least(1),
        default=None,
        help="episode cap in env steps (400 + 20 N)",
    )
    ap.add_argument("--workers", type=_int_at_least(1), default=None, help="processes (CPU count)")
    ap.add_argument(
        "--stop-at",
        choices=STOP_AT,
        default="arrangement",
        help="end an episode once arranged and at rest (default), once the topology is reached, "
        "or only at the cap",
    )
    ap.add_argument(
        "--initial-tree",
        choices=INITIAL_TREES,
        default="random",
        help="start every episode from the env's seeded random tree (default), a uniformly "
        "random labelled tree per seed (uniform) or a named structured shape on 0..N-1 "
        "(swarm_env.topology.shapes), placed from the seed",
    )
    add_env_option(ap)
    ap.add_argument(
        "--quick",
        action="store_true",
        help=f"small run for a first look: {QUICK} where not given explicitly",
    )
    ap.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="run the episodes as Ray tasks: on a private local Ray (no ADDRESS) or on the "
        "cluster at ADDRESS (host:port, auto); needs .venv-ray (scripts/setup_ray.sh)",
    )
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


#: Exit status of a sweep stopped by Ctrl-C or SIGTERM (the shell's 128 + SIGINT).
EXIT_INTERRUPTED = 130


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; returns the exit status: 0, 1 if an episode failed, 2 on a bad
    argument (before any episode runs), :data:`EXIT_INTERRUPTED` if stopped by a signal."""
    args = _parser().parse_args(argv)
    if args.quick:
        for key, value in QUICK.items():
            if getattr(args, key) is None:
                setattr(args, key, value)
    sizes = args.sizes if args.sizes is not None else list(DEFAULT_SIZES)
    seeds = args.seeds if args.seeds is not None else 5
    try:
        with _stop_on_signals():
            res = run_benchmark(
                args.policies,
                sizes,
                seeds,
                args.out,
                distances=args.distances,
                planner_target=args.planner_target,
                max_steps=args.max_steps,
                workers=args.workers,
                seed_base=args.seed_base,
                plots=not args.no_plots,
                progress=not args.no_progress,
                stop_at=args.stop_at,
                initial_tree=args.initial_tree,
                env_options=dict(args.env_options),
                ray_address=args.ray,
            )
    except (ValueError, KeyError) as e:
        # KeyError's str() is the repr of its message; print the message itself.
        print(f"error: {e.args[0] if isinstance(e, KeyError) and e.args else e}", file=sys.stderr)
        return 2
    print(res.table)
    print(f"\n{len(res.rows)} of {res.episodes} episodes in {res.wall_time:.1f} s")
    print(f"results: {res.csv_path}\nsummary: {res.summary_path}")
    if res.plot_paths:
        print("plots:")
        for p in res.plot_paths:
            print(f"  {p}")
    if res.errors:
        print(f"{len(res.errors)} episode(s) failed (see stderr)", file=sys.stderr)
    if res.interrupted:
        print(
            f"interrupted: {len(res.rows)} of {res.episodes} episodes finished; "
            f"{res.csv_path} holds their rows (no plots)",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    return 1 if res.errors else 0


if __name__ == "__main__":
    sys.exit(main())
