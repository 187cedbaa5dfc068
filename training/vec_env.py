"""``SwarmVecEnv``: env copies of swarms (of one size or several) as one Stable-Baselines3 VecEnv.

Contract
--------
* Copies and rows. The VecEnv holds ``k`` env copies; copy ``c`` has ``N_c`` robots and owns the
  ``N_c`` consecutive rows ``row_starts[c] .. row_starts[c + 1] - 1`` of every batch, row
  ``row_starts[c] + i`` being its robot ``i`` (``robot_i``). SB3 sees ``sum(N_c)`` envs. One
  shared policy acts for every robot of every copy, each on its own observation.

  - ``SwarmVecEnv(k, env_kwargs)``: ``k`` copies of one env, all of ``N`` robots; then row ``r``
    is robot ``r % N`` of copy ``r // N`` (``row_starts = [0, N, 2N, ...]``).
  - ``SwarmVecEnv(env_kwargs=..., sizes=[8, 15, 30, 60])``: **mixed N**, one copy per entry,
    copy ``c`` built with ``{**env_kwargs, "n_robots": sizes[c]}`` (repeat a size for more
    copies of it).
  - ``SwarmVecEnv(env_kwargs=..., copy_kwargs=[{...}, ...])``: one copy per mapping, copy ``c``
    built with ``{**env_kwargs, **copy_kwargs[c]}`` (``sizes`` is the case
    ``copy_kwargs = [{"n_robots": s}, ...]``).

  ``n_copies`` may be left out with ``sizes`` / ``copy_kwargs``; if given it must equal their
  length. Every copy must have the same observation and action spaces (the env's spaces do not
  depend on N up to ``MAX_SUPPORTED_ROBOTS``, but ``max_neighbors``, ``degree_encoding`` or an
  ``objective`` with other task features change them): copies whose spaces differ are refused
  with a ``ValueError`` naming the two copies and the option(s) that make the difference.
  :attr:`sizes` is ``N_c`` per copy, :attr:`n_robots` the common ``N`` (``None`` for mixed
  sizes), :attr:`row_starts` the ``(k + 1,)`` row offsets, :attr:`copy_of_row` the copy of each
  row.
* ``observation_space`` is the env's ``"observation"`` Box only: the action mask is not part of
  the policy's input. :meth:`SwarmVecEnv.action_masks` returns the ``(rows, A)`` bool masks of
  the *current* observations, rows lined up with the observation rows. sb3-contrib's
  ``MaskablePPO`` finds them through ``has_attr("action_masks")`` and
  ``np.stack(env_method("action_masks"))`` (``sb3_contrib.common.maskable.utils``); both are
  answered here, by the VecEnv itself, not by the copies.
* Rewards: every row gets its robot's reward, i.e. the team reward of its copy.
* All robots of a copy act every step: each copy is stepped by ``SwarmEnv.step_arrays`` (the
  same step as its dict ``step``, without the per-agent dicts), whose robots end together.
  When a copy's episode ends (termination or truncation) it is reset at once, and for each of
  its rows ``dones`` is true, ``infos[r]["terminal_observation"]`` is that robot's last
  observation, ``infos[r]["TimeLimit.truncated"]`` is ``truncated and not terminated`` (SB3
  then bootstraps from the terminal value: a time limit is not a terminal state), and the
  returned observation and mask are the reset copy's first ones. Copies end independently
  (of different sizes or options, they end at different steps). The reset's infos go to
  ``reset_infos``.
* Episode statistics, VecMonitor-style but **once per copy, not once per robot**: when a copy
  ends, only its first row (robot 0, row ``row_starts[c]``) carries ``infos[r]["episode"] =
  {"r", "l", "t"}`` -- the episode's team return (the sum of the shared reward, what each
  robot received), its length in env steps (not frames) and the wall time since the VecEnv
  started -- and ``infos[r]["is_success"]`` (the episode terminated, i.e. met its target;
  always false for objectives that never terminate, such as coverage). SB3's
  ``ep_info_buffer`` and ``rollout/ep_rew_mean`` thus average episodes, not robots. The env's
  own per-robot infos (``lambda2_tree``, ``coverage``, ...) are passed through in every row.
* Seeding: ``seed(s)`` (which SB3 calls with the algorithm's seed) gives copy ``i`` the seed
  ``s + i`` for its next reset; ``seed(None)`` draws a random base. Later resets (automatic or
  by :meth:`reset` without a new ``seed``) continue each copy's own generator, so the copies
  follow independent seeded streams and are never clones. Without any seed the copies seed
  themselves from OS entropy. Equal seeds and equal actions give equal trajectories; copy
  ``i`` of a mixed VecEnv follows exactly the trajectory of a lone env of its options reset
  with ``seed = s + i`` and given the same actions.
* ``n_workers = 0`` (default) steps the copies in this process; ``n_workers = w >= 1`` spreads
  them over ``w`` subprocesses in contiguous blocks of copies, talking over pipes like SB3's
  ``SubprocVecEnv`` (workers ignore SIGINT, so Ctrl-C reaches the trainer only). A worker's
  exception is re-raised here as ``RuntimeError`` carrying the worker's traceback.
* ``get_attr`` / ``set_attr`` / ``env_method`` address rows; a row's attribute is its copy's,
  and a method is called **once per distinct copy** among the selected rows, its result
  repeated for each of that copy's rows (so ``env_method("reset")`` does not reset a copy N
  times). ``get_images`` returns one frame per copy.
* ``env_seconds`` accumulates the wall time spent in :meth:`step_async`, :meth:`step_wait` and
  :meth:`reset` (stepping, resetting, stacking, and waiting on workers): the env's share of a
  training run. ``env_cpu_seconds`` is the same in this process's CPU time (the whole env cost
  with ``n_workers = 0``; with workers, only the pipe traffic), which other jobs on a shared
  machine do not inflate.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import signal
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from swarm_env.env.parallel_env import SwarmEnv
from swarm_env.topology_v2 import parallel_env

__all__ = ["SwarmVecEnv"]

_MASK_METHOD = "action_masks"


class _Copies:
    """A block of env copies stepped in the current process (the engine of local and workers).

    Copy ``c`` is built with ``copy_kwargs[c]`` and owns rows ``starts[c] .. starts[c + 1] - 1``
    of this block's arrays.
    """

    def __init__(self, copy_kwargs: Sequence[Mapping[str, Any]], t0: float) -> None:
        self.envs: list[SwarmEnv] = [parallel_env(**kw) for kw in copy_kwargs]
        self.sizes = [env.n for env in self.envs]
        self.starts = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int).tolist()
        self.rows = self.starts[-1]
        agent = self.envs[0].possible_agents[0]
        self.obs_dim = int(self.envs[0].observation_space(agent)["observation"].shape[0])
        self.n_actions = int(self.envs[0].action_space(agent).n)
        self.t0 = t0
        n_copies = len(self.envs)
        self.ep_return = np.zeros(n_copies)
        self.ep_length = np.zeros(n_copies, np.int64)
        # A reset's accepted flags, per swarm size.
        self._none_accepted = {n: np.zeros(n, bool) for n in set(self.sizes)}

    def _slice(self, c: int) -> slice:
        return slice(self.starts[c], self.starts[c + 1])

    # The arrays are allocated afresh each call: SB3 keeps references to returned batches
    # (``_last_obs``) while the next step runs, so reusing a buffer would rewrite its history.
    def reset(
        self, seeds: Sequence[int | None], options: Sequence[Mapping[str, Any] | None]
    ) -> tuple[np.ndarray, np.ndarray, list[dict[str, Any]]]:
        o = np.empty((self.rows, self.obs_dim), np.float32)
        m = np.empty((self.rows, self.n_actions), bool)
        infos: list[dict[str, Any]] = []
        for c, env in enumerate(self.envs):
            res = env.reset_arrays(seed=seeds[c], options=dict(options[c]) if options[c] else None)
            sl = self._slice(c)
            o[sl] = res.observations
            m[sl] = res.action_masks
            infos.extend(env.robot_infos(res.info, self._none_accepted[env.n]))
        self.ep_return[:] = 0.0
        self.ep_length[:] = 0
        return o, m, infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[
        np.ndarray,
        np.ndarray,
        np.ndarray,
        np.ndarray,
        list[dict[str, Any]],
        dict[int, list[dict[str, Any]]],
    ]:
        rows = self.rows
        o = np.empty((rows, self.obs_dim), np.float32)
        m = np.empty((rows, self.n_actions), bool)
        rewards = np.empty(rows, np.float32)
        dones = np.zeros(rows, bool)
        infos: list[dict[str, Any]] = []
        reset_infos: dict[int, list[dict[str, Any]]] = {}
        for c, env in enumerate(self.envs):
            sl = self._slice(c)
            # The array fast path: the same step as env.step, without per-agent dicts.
            res = env.step_arrays(actions[sl])
            o[sl] = res.observations
            m[sl] = res.action_masks  # int8 0/1 -> bool
            rewards[sl] = res.reward
            # One dict per row, as env.step's infos: the per-robot keys below cannot leak.
            row_infos = env.robot_infos(res.info, res.accepted)
            self.ep_return[c] += res.reward
            self.ep_length[c] += 1
            if res.terminated or res.truncated:
                dones[sl] = True
                time_limit = res.truncated and not res.terminated
                for r, inf in enumerate(row_infos):
                    inf["terminal_observation"] = res.observations[r].copy()
                    inf["TimeLimit.truncated"] = time_limit
                row_infos[0]["episode"] = {
                    "r": float(self.ep_return[c]),
                    "l": int(self.ep_length[c]),
                    "t": round(time.perf_counter() - self.t0, 6),
                }
                row_infos[0]["is_success"] = res.terminated
                self.ep_return[c] = 0.0
                self.ep_length[c] = 0
                # No seed: the copy continues its own seeded generator.
                rres = env.reset_arrays()
                o[sl] = rres.observations
                m[sl] = rres.action_masks
                reset_infos[c] = env.robot_infos(rres.info, self._none_accepted[env.n])
            infos.extend(row_infos)
        return o, m, rewards, dones, infos, reset_infos

    def get_attr(self, name: str, copies: Sequence[int]) -> list[Any]:
        return [getattr(self.envs[c], name) for c in copies]

    def set_attr(self, name: str, value: Any, copies: Sequence[int]) -> None:
        for c in copies:
            setattr(self.envs[c], name, value)

    def env_method(
        self, name: str, args: tuple[Any, ...], kwargs: dict[str, Any], copies: Sequence[int]
    ) -> list[Any]:
        return [getattr(self.envs[c], name)(*args, **kwargs) for c in copies]

    def get_images(self) -> list[np.ndarray | None]:
        return [env.render() for env in self.envs]

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def call(self, cmd: str, data: Any) -> Any:
        if cmd == "step":
            return self.step(data)
        if cmd == "reset":
            return self.reset(*data)
        if cmd == "get_attr":
            return self.get_attr(*data)
        if cmd == "set_attr":
            return self.set_attr(*data)
        if cmd == "env_method":
            return self.env_method(*data)
        if cmd == "get_images":
            return self.get_images()
        if cmd == "close":
            return self.close()
        raise ValueError(f"unknown command {cmd!r}")


def _worker(remote: Any, parent_remote: Any, copy_kwargs: list[dict[str, Any]], t0: float) -> None:
    """Subprocess loop: build a block of copies, then answer ``(cmd, data)`` messages."""
    # Ctrl-C is for the trainer, which then closes the workers in order.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent_remote.close()
    try:
        block = _Copies(copy_kwargs, t0)
    except BaseException as e:  # noqa: BLE001 -- every failure must reach the parent
        remote.send(("error", (repr(e), traceback.format_exc())))
        remote.close()
        return
    remote.send(("ok", None))
    while True:
        try:
            cmd, data = remote.recv()
        except EOFError:
            break
        try:
            result = block.call(cmd, data)
        except BaseException as e:  # noqa: BLE001
            remote.send(("error", (repr(e), traceback.format_exc())))
            continue
        remote.send(("ok", result))
        if cmd == "close":
            break
    remote.close()


class _LocalGroup:
    """In-process block with the send/recv shape of a worker (the call happens in recv)."""

    def __init__(self, copy_kwargs: Sequence[Mapping[str, Any]], t0: float) -> None:
        self.block = _Copies(copy_kwargs, t0)
        self._pending: tuple[str, Any] | None = None

    def send(self, cmd: str, data: Any) -> None:
        self._pending = (cmd, data)

    def recv(self) -> Any:
        assert self._pending is not None, "recv() without send()"
        cmd, data = self._pending
        self._pending = None
        return self.block.call(cmd, data)

    def close(self) -> None:
        self.block.close()


class _RemoteGroup:
    """A block of copies in a subprocess, reached over a pipe."""

    def __init__(self, ctx: Any, copy_kwargs: list[dict[str, Any]], t0: float, index: int) -> None:
        self.index = index
        # Replies still owed by the worker: an interrupt (Ctrl-C) between send and recv must
        # not leave a reply in the pipe that close() would mistake for its own.
        self.pending = 0
        self.remote, work_remote = ctx.Pipe()
        # daemon: a crashed trainer must not leave workers behind.
        self.process = ctx.Process(
            target=_worker,
            args=(work_remote, self.remote, copy_kwargs, t0),
            daemon=True,
        )
        self.process.start()
        work_remote.close()
        self.pending = 1
        self.recv()  # construction result (raises if the worker could not build its envs)

    def send(self, cmd: str, data: Any) -> None:
        self.remote.send((cmd, data))
        self.pending += 1

    def recv(self) -> Any:
        try:
            status, payload = self.remote.recv()
            self.pending -= 1
        except EOFError:
            raise RuntimeError(
                f"SwarmVecEnv worker {self.index} died (exit code {self.process.exitcode})"
            ) from None
        if status == "error":
            what, tb = payload
            raise RuntimeError(f"SwarmVecEnv worker {self.index} raised {what}:\n{tb}")
        return payload

    def close(self, timeout: float = 10.0) -> None:
        if self.process.is_alive():
            try:
                while self.pending > 0 and self.remote.poll(timeout):
                    self.remote.recv()
                    self.pending -= 1
                if self.pending == 0:
                    self.send("close", None)
                    if self.remote.poll(timeout):
                        self.remote.recv()
            except (BrokenPipeError, EOFError, OSError):
                pass
        self.process.join(timeout=timeout)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join()
        self.remote.close()


class SwarmVecEnv(VecEnv):
    """Env copies of swarms (one size or several), seen by SB3 as one env per robot row.

    Parameters
    ----------
    n_copies : int, optional
        Number of independent env copies ``k >= 1``. Default: the length of ``sizes`` or
        ``copy_kwargs`` if given (it must equal it if both are given), else 1.
    env_kwargs : mapping, optional
        Fields of :class:`~swarm_env.env.config.SwarmConfig` for every copy (passed to
        :func:`swarm_env.topology_v2.parallel_env`); default: the env's defaults.
    sizes : sequence of int, optional
        Mixed N: one copy per entry, copy ``c`` with ``n_robots = sizes[c]`` (overriding
        ``env_kwargs``). Not with ``copy_kwargs``.
    copy_kwargs : sequence of mappings, optional
        One copy per entry, copy ``c`` built with ``{**env_kwargs, **copy_kwargs[c]}``. Not
        with ``sizes``.
    n_workers : int
        ``0`` (default): step every copy in this process. ``w >= 1``: ``w`` subprocesses,
        each owning a contiguous block of copies (``w <= n_copies``).
    start_method : str, optional
        ``multiprocessing`` start method for the workers (default ``"forkserver"`` where
        available, else ``"spawn"``, as SB3's ``SubprocVecEnv``).
    seed : int, optional
        Seed the first :meth:`reset` as ``seed(seed)`` would.

    Raises
    ------
    ValueError, TypeError
        For a bad ``n_copies``/``sizes``/``copy_kwargs``/``n_workers``/``start_method``,
        invalid env options (the env's own messages), or copies whose spaces differ (the
        message names the copies and the options that differ).

    Examples
    --------
    >>> venv = SwarmVecEnv(2, {"n_robots": 5, "max_steps": 10}, seed=0)
    >>> obs = venv.reset()
    >>> obs.shape, venv.action_masks().shape
    ((10, 336), (10, 177))
    >>> venv.close()
    >>> mixed = SwarmVecEnv(env_kwargs={"max_steps": 10}, sizes=[4, 6], seed=0)
    >>> mixed.reset().shape, mixed.row_starts.tolist(), mixed.n_robots
    ((10, 336), [0, 4, 10], None)
    >>> mixed.close()
    """

    def __init__(
        self,
        n_copies: int | None = None,
        env_kwargs: Mapping[str, Any] | None = None,
        *,
        sizes: Sequence[int] | None = None,
        copy_kwargs: Sequence[Mapping[str, Any]] | None = None,
        n_workers: int = 0,
        start_method: str | None = None,
        seed: int | None = None,
    ) -> None:
        kwargs = dict(env_kwargs or {})
        copies = _copy_options(n_copies, kwargs, sizes, copy_kwargs)
        n_copies = len(copies)
        if isinstance(n_workers, bool) or not isinstance(n_workers, int | np.integer):
            raise TypeError(f"n_workers must be an integer, got {n_workers!r}")
        if not 0 <= n_workers <= n_copies:
            raise ValueError(
                f"n_workers = {n_workers} is invalid: n_workers must be in 0 .. n_copies "
                f"({n_copies})"
            )
        # Probe envs validate every copy's options here (before any worker starts) and give
        # the spaces, which must be the same for every robot of every copy.
        obs_space, act_space, copy_sizes = _common_spaces(copies)
        self.sizes: tuple[int, ...] = tuple(copy_sizes)
        #: The common swarm size of the copies; ``None`` when they differ (mixed N).
        self.n_robots: int | None = self.sizes[0] if len(set(self.sizes)) == 1 else None
        self.n_copies = n_copies
        self.n_workers = int(n_workers)
        self.env_kwargs = kwargs
        #: The options each copy is built with (``env_kwargs`` and its own overrides).
        self.copy_kwargs: list[dict[str, Any]] = copies
        self.row_starts: np.ndarray = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self.row_starts.flags.writeable = False
        self._copy_of_row = np.repeat(np.arange(n_copies), self.sizes)
        self._copy_of_row.flags.writeable = False

        self._t0 = time.perf_counter()
        self.env_seconds = 0.0
        self.env_cpu_seconds = 0.0
        self._closed = False
        self._waiting = False
        # Copies per group, contiguous: group g holds copies starts[g] .. starts[g+1] - 1.
        if n_workers == 0:
            blocks = [n_copies]
            self._groups: list[_LocalGroup | _RemoteGroup] = [_LocalGroup(copies, self._t0)]
        else:
            blocks = [len(b) for b in np.array_split(np.arange(n_copies), n_workers)]
            if start_method is None:
                avail = mp.get_all_start_methods()
                start_method = "forkserver" if "forkserver" in avail else "spawn"
            if start_method not in mp.get_all_start_methods():
                raise ValueError(
                    f"start_method = {start_method!r} is invalid: must be one of "
                    f"{mp.get_all_start_methods()}"
                )
            ctx = mp.get_context(start_method)
            self._groups = []
            try:
                first = 0
                for g, size in enumerate(blocks):
                    block = copies[first : first + size]
                    self._groups.append(_RemoteGroup(ctx, block, self._t0, g))
                    first += size
            except BaseException:
                for grp in self._groups:
                    grp.close()
                raise
        self._starts = np.concatenate([[0], np.cumsum(blocks)]).astype(int)
        self._pending_seeds: list[int | None] = [None] * self.n_copies
        self._pending_options: list[dict[str, Any] | None] = [None] * self.n_copies
        rows = int(self.row_starts[-1])
        self._masks = np.ones((rows, act_space.n), bool)
        # The base constructor reads ``render_mode`` through get_attr, which needs num_envs.
        self.num_envs = rows
        super().__init__(rows, obs_space, act_space)
        if seed is not None:
            self.seed(seed)

    # ------------------------------------------------------------------ row/copy bookkeeping
    def _rows(self, indices: VecEnvIndices) -> list[int]:
        rows = list(self._get_indices(indices))
        for r in rows:
            if not 0 <= r < self.num_envs:
                raise IndexError(f"env index {r} out of range 0 .. {self.num_envs - 1}")
        return rows

    def _copies_of(self, rows: Sequence[int]) -> list[int]:
        """The distinct copies of ``rows``, in order of first appearance."""
        return list(dict.fromkeys(int(self._copy_of_row[r]) for r in rows))

    def _group_rows(self, g: int) -> slice:
        """The rows of group ``g``'s copies."""
        return slice(
            int(self.row_starts[self._starts[g]]), int(self.row_starts[self._starts[g + 1]])
        )

    def _by_group(self, copies: Iterable[int]) -> dict[int, list[int]]:
        """Global copy indices -> {group: [local copy indices]} (order kept)."""
        out: dict[int, list[int]] = {}
        for c in copies:
            g = int(np.searchsorted(self._starts, c, side="right") - 1)
            out.setdefault(g, []).append(c - int(self._starts[g]))
        return out

    def _per_copy(self, cmd: str, make: Callable[[list[int]], Any], copies: list[int]) -> dict:
        """Run ``cmd`` on each distinct copy once; return {copy: result}."""
        groups = self._by_group(copies)
        for g, local in groups.items():
            self._groups[g].send(cmd, make(local))
        out: dict[int, Any] = {}
        for g, local in groups.items():
            res = self._groups[g].recv()
            for lc, value in zip(
                local, res if res is not None else [None] * len(local), strict=True
            ):
                out[int(self._starts[g]) + lc] = value
        return out

    # ------------------------------------------------------------------ VecEnv API
    def seed(self, seed: int | None = None) -> list[int | None]:
        """Give copy ``i`` the seed ``seed + i`` at the next :meth:`reset`; return row seeds."""
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise TypeError(f"seed must be an integer or None, got {seed!r}")
        self._pending_seeds = [int(seed) + i for i in range(self.n_copies)]
        return [self._pending_seeds[c] for c in self._copy_of_row.tolist()]

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """Reset options (``initial_tree``, ``positions``) for the next :meth:`reset`.

        A dict applies to every copy; a list gives one entry per **copy** (length
        ``n_copies``), not per row.
        """
        if options is None:
            self._pending_options = [None] * self.n_copies
        elif isinstance(options, Mapping):
            self._pending_options = [dict(options) for _ in range(self.n_copies)]
        else:
            opts = list(options)
            if len(opts) != self.n_copies:
                raise ValueError(
                    f"set_options got {len(opts)} entries; give one per copy ({self.n_copies}) "
                    "or a single dict"
                )
            self._pending_options = [dict(o) if o else None for o in opts]

    def reset(self) -> VecEnvObs:
        """Reset every copy (with the pending seeds/options, else continuing their streams)."""
        self._check_open()
        t, cpu = time.perf_counter(), time.process_time()
        for g, grp in enumerate(self._groups):
            sl = slice(int(self._starts[g]), int(self._starts[g + 1]))
            grp.send("reset", (self._pending_seeds[sl], self._pending_options[sl]))
        obs, masks, infos = [], [], []
        for grp in self._groups:
            o, m, i = grp.recv()
            obs.append(o)
            masks.append(m)
            infos.extend(i)
        self._pending_seeds = [None] * self.n_copies
        self._pending_options = [None] * self.n_copies
        self.reset_infos = infos
        self._masks = masks[0] if len(masks) == 1 else np.concatenate(masks)
        self._waiting = False
        out = obs[0] if len(obs) == 1 else np.concatenate(obs)
        self.env_seconds += time.perf_counter() - t
        self.env_cpu_seconds += time.process_time() - cpu
        return out

    def step_async(self, actions: np.ndarray) -> None:
        self._check_open()
        a = np.asarray(actions)
        if a.shape == (self.num_envs, 1):
            a = a[:, 0]
        if a.shape != (self.num_envs,):
            raise ValueError(
                f"actions must have shape ({self.num_envs},) (one per robot row), got {a.shape}"
            )
        if a.dtype.kind not in "iu":
            if a.dtype.kind != "f" or not np.all(a == np.round(a)):
                raise ValueError(f"actions must be integers, got dtype {a.dtype}")
            a = a.astype(np.int64)
        t, cpu = time.perf_counter(), time.process_time()
        for g, grp in enumerate(self._groups):
            grp.send("step", a[self._group_rows(g)])
        self._waiting = True
        self.env_seconds += time.perf_counter() - t
        self.env_cpu_seconds += time.process_time() - cpu

    def step_wait(self) -> VecEnvStepReturn:
        if not self._waiting:
            raise RuntimeError("step_wait() called without step_async()")
        t, cpu = time.perf_counter(), time.process_time()
        results = [grp.recv() for grp in self._groups]
        self._waiting = False
        if len(results) == 1:
            obs, masks, rewards, dones, infos, resets = results[0]
            resets = dict(resets)
        else:
            obs = np.concatenate([r[0] for r in results])
            masks = np.concatenate([r[1] for r in results])
            rewards = np.concatenate([r[2] for r in results])
            dones = np.concatenate([r[3] for r in results])
            infos = [i for r in results for i in r[4]]
            resets = {
                int(self._starts[g]) + c: v for g, r in enumerate(results) for c, v in r[5].items()
            }
        for c, rinfos in resets.items():
            self.reset_infos[self.row_starts[c] : self.row_starts[c + 1]] = rinfos
        self._masks = masks
        self.env_seconds += time.perf_counter() - t
        self.env_cpu_seconds += time.process_time() - cpu
        return obs, rewards, dones, infos

    def action_masks(self) -> np.ndarray:
        """``(rows, A)`` bool masks of the current observations (a copy), row for row as the
        observations (row ``row_starts[c] + i`` = robot ``i`` of copy ``c``)."""
        return self._masks.copy()

    def has_attr(self, attr_name: str) -> bool:
        if attr_name == _MASK_METHOD:
            return True
        return super().has_attr(attr_name)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        rows = self._rows(indices)
        if attr_name == _MASK_METHOD:
            # Row-wise callables, consistent with env_method("action_masks").
            return [(lambda r=r: self._masks[r].copy()) for r in rows]
        self._check_open()
        vals = self._per_copy("get_attr", lambda local: (attr_name, local), self._copies_of(rows))
        return [vals[int(self._copy_of_row[r])] for r in rows]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._check_open()
        rows = self._rows(indices)
        self._per_copy("set_attr", lambda local: (attr_name, value, local), self._copies_of(rows))

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        rows = self._rows(indices)
        if method_name == _MASK_METHOD:
            masks = self._masks
            return [masks[r] for r in rows]
        self._check_open()
        vals = self._per_copy(
            "env_method",
            lambda local: (method_name, method_args, method_kwargs, local),
            self._copies_of(rows),
        )
        return [vals[int(self._copy_of_row[r])] for r in rows]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        # The copies are PettingZoo envs, never wrapped in gymnasium wrappers.
        return [False] * len(self._rows(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One rendered frame per copy (needs ``render_mode="rgb_array"``)."""
        self._check_open()
        for grp in self._groups:
            grp.send("get_images", None)
        return [img for grp in self._groups for img in grp.recv()]

    def close(self) -> None:
        if self._closed:
            return
        # A step in flight (e.g. cut short by Ctrl-C) is drained by each group's close.
        self._waiting = False
        for grp in self._groups:
            grp.close()
        self._closed = True

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("SwarmVecEnv is closed")

    @property
    def copy_of_row(self) -> np.ndarray:
        """``(rows,)`` int array: the copy each row belongs to."""
        return self._copy_of_row.copy()

    @property
    def first_rows(self) -> np.ndarray:
        """``(n_copies,)`` int array: each copy's first row (robot 0, where its episode
        statistics are reported)."""
        return self.row_starts[:-1].copy()


# ---------------------------------------------------------------------- construction helpers
def _copy_options(
    n_copies: int | None,
    env_kwargs: dict[str, Any],
    sizes: Sequence[int] | None,
    copy_kwargs: Sequence[Mapping[str, Any]] | None,
) -> list[dict[str, Any]]:
    """Each copy's env options (``env_kwargs`` with its overrides), after checking the shape
    of the arguments (the env checks the values)."""
    if n_copies is not None and (
        isinstance(n_copies, bool) or not isinstance(n_copies, int | np.integer)
    ):
        raise TypeError(f"n_copies must be an integer, got {n_copies!r}")
    if n_copies is not None and n_copies < 1:
        raise ValueError(f"n_copies = {n_copies} is invalid: n_copies must be >= 1")
    if sizes is not None and copy_kwargs is not None:
        raise ValueError(
            "give sizes or copy_kwargs, not both (sizes = [N, ...] is copy_kwargs = "
            "[{'n_robots': N}, ...])"
        )
    per: list[dict[str, Any]] | None = None
    if sizes is not None:
        if isinstance(sizes, str | Mapping) or not isinstance(sizes, Iterable):
            raise TypeError(f"sizes must be a sequence of swarm sizes, got {sizes!r}")
        per = []
        for i, s in enumerate(sizes):
            if isinstance(s, bool) or not isinstance(s, int | np.integer):
                raise TypeError(f"sizes[{i}] must be an integer, got {s!r}")
            per.append({"n_robots": int(s)})
        what = "sizes"
    elif copy_kwargs is not None:
        if isinstance(copy_kwargs, str | Mapping) or not isinstance(copy_kwargs, Iterable):
            raise TypeError(f"copy_kwargs must be a sequence of mappings, got {copy_kwargs!r}")
        per = []
        for i, kw in enumerate(copy_kwargs):
            if not isinstance(kw, Mapping):
                raise TypeError(f"copy_kwargs[{i}] must be a mapping, got {kw!r}")
            per.append(dict(kw))
        what = "copy_kwargs"
    if per is None:
        return [dict(env_kwargs) for _ in range(1 if n_copies is None else int(n_copies))]
    if not per:
        raise ValueError(f"{what} is empty: give at least one copy")
    if n_copies is not None and n_copies != len(per):
        raise ValueError(
            f"n_copies = {n_copies} contradicts {what}, which gives {len(per)} copies (leave "
            "n_copies out)"
        )
    return [{**env_kwargs, **p} for p in per]


def _common_spaces(copies: Sequence[Mapping[str, Any]]) -> tuple[spaces.Box, spaces.Discrete, list]:
    """The observation Box and action space every robot of every copy shares, and each copy's
    size; ``ValueError`` naming the copies and options if they differ."""
    probes: list[SwarmEnv] = []
    try:
        for kw in copies:
            probes.append(parallel_env(**kw))
        if sum(p.render_mode == "human" for p in probes) and len(probes) > 1:
            raise ValueError("render_mode='human' opens one window per copy; use n_copies = 1")
        first = probes[0]
        agent = first.possible_agents[0]
        obs_space = first.observation_space(agent)["observation"]
        act_space = first.action_space(agent)
        if not isinstance(act_space, spaces.Discrete):
            raise TypeError(f"SwarmVecEnv needs a Discrete action space, got {act_space}")
        for c, probe in enumerate(probes):
            for a in probe.possible_agents:
                o, s = probe.observation_space(a)["observation"], probe.action_space(a)
                if o == obs_space and s == act_space:
                    continue
                if c == 0:
                    raise ValueError(f"robot {a} has a different observation space from {agent}")
                raise ValueError(_space_message(copies, 0, c, (obs_space, act_space), (o, s)))
        return obs_space, act_space, [p.n for p in probes]
    finally:
        for p in probes:
            p.close()


def _space_message(
    copies: Sequence[Mapping[str, Any]], c0: int, c1: int, want: tuple, got: tuple
) -> str:
    """Why copies ``c0`` and ``c1`` have different spaces: the options that, changed alone in
    copy ``c0``, give copy ``c1``'s spaces (else every option they differ in)."""
    a, b = parallel_env(**copies[c0]), parallel_env(**copies[c1])
    ca, cb = a.config, b.config
    a.close()
    b.close()
    differ = [
        f.name
        for f in dataclasses.fields(ca)
        if not _same(getattr(ca, f.name), getattr(cb, f.name))
    ]
    causes = []
    for name in differ:
        env = parallel_env(config=dataclasses.replace(ca, **{name: getattr(cb, name)}))
        agent = env.possible_agents[0]
        spaces_of = (env.observation_space(agent)["observation"], env.action_space(agent))
        env.close()
        if spaces_of != want:
            causes.append(name)
    shown = causes or differ
    detail = ", ".join(f"{k} = {getattr(ca, k)!r} vs {getattr(cb, k)!r}" for k in shown)

    def describe(sp: tuple) -> str:
        return f"observation {sp[0].shape}, actions {sp[1]}"

    if want[0].shape == got[0].shape and want[1] == got[1]:
        what = f"observation bounds, observation {want[0].shape}"
    else:
        what = f"{describe(want)} vs {describe(got)}"
    return (
        f"copies {c0} and {c1} have different spaces ({what}): "
        f"they differ in {detail}; every copy of a SwarmVecEnv must have the same spaces"
    )


def _same(x: Any, y: Any) -> bool:
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return isinstance(x, np.ndarray) and isinstance(y, np.ndarray) and np.array_equal(x, y)
    return bool(x == y)
