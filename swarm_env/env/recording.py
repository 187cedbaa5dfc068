"""Recording episodes to GIF (Pillow) or MP4 (imageio with an FFmpeg or PyAV plugin).

Contract
--------
* :func:`record_episode` plays one episode of a parallel swarm env with a policy, draws a
  frame after ``reset`` and after every step (:func:`~swarm_env.env.render.render_frame`,
  whatever the env's ``render_mode``), writes them to ``path`` and returns the path. The file
  type follows the suffix: ``.gif`` or ``.mp4``.
* :func:`save_frames_gif` writes any sequence of ``uint8`` RGB frames as a looping GIF.
* GIF needs only Pillow (a dependency of matplotlib). MP4 needs ``imageio`` plus its FFmpeg
  (``imageio-ffmpeg``) or PyAV (``av``) plugin; without them :func:`record_episode` raises
  :class:`RuntimeError` saying what to install, before playing the episode.
* Frames are converted to palette images as they are drawn (GIF) or streamed to the encoder
  (MP4), so a long episode does not hold every RGB frame in memory.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.env.render import render_frame

__all__ = ["record_episode", "save_frames_gif"]

Policy = Callable[[Mapping[str, Any]], Mapping[str, Any]]


def _check_fps(fps: Any) -> float:
    if isinstance(fps, bool) or not isinstance(fps, int | float | np.number):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    f = float(fps)
    if not math.isfinite(f) or f <= 0:
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    return f


def save_frames_gif(frames: Iterable[np.ndarray], path: str | Path, fps: float = 10) -> Path:
    """Write ``uint8`` ``(H, W, 3)`` frames, all one size (at least one), as a looping GIF at
    ``path`` (parent directories must exist); return ``path``.

    The delay is ``1/fps`` rounded to 10 ms, at least 10 ms (GIF stores hundredths of a
    second); Pillow merges consecutive identical frames, adding their delays. ``ValueError``
    for no frames, a bad frame, frames of different sizes or ``fps`` not positive.
    """
    from PIL import Image

    rate = _check_fps(fps)
    out = Path(path)
    images = []
    shape = None
    for idx, frame in enumerate(frames):
        arr = np.asarray(frame)
        if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
            raise ValueError(
                f"frame {idx} must be an (H, W, 3) uint8 array, got shape {arr.shape} "
                f"dtype {arr.dtype}"
            )
        if shape is None:
            shape = arr.shape
        elif arr.shape != shape:
            raise ValueError(f"frame {idx} has shape {arr.shape}, frame 0 has {shape}")
        # Flat colours plus anti-aliasing: an adaptive 256-colour palette per frame keeps them
        # faithful (frames are converted as they come, not all held as RGB).
        images.append(Image.fromarray(arr, mode="RGB").quantize(colors=256))
    if not images:
        raise ValueError("no frames to write")
    # GIF stores delays in hundredths of a second; Pillow takes milliseconds.
    duration = max(10, round(1000.0 / rate / 10.0) * 10)
    images[0].save(out, format="GIF", save_all=True, append_images=images[1:],
                   duration=duration, loop=0, optimize=False, disposal=1)  # fmt: skip
    return out


def _mp4_writer(path: Path, fps: float) -> Any:
    """An imageio MP4 writer, or ``RuntimeError`` naming what to install."""
    if importlib.util.find_spec("imageio") is None:
        raise RuntimeError(
            "writing MP4 needs imageio with an FFmpeg or PyAV plugin "
            "(pip install imageio imageio-ffmpeg); write a .gif instead"
        )
    if importlib.util.find_spec("imageio_ffmpeg") is not None:
        import imageio.v2 as iio

        # macro_block_size=1: frames keep their exact size (the default pads to 16 px).
        return iio.get_writer(path, format="FFMPEG", fps=fps, macro_block_size=1)
    if importlib.util.find_spec("av") is not None:
        import imageio.v3 as iio3

        return _PyAVWriter(iio3.imopen(path, "w", plugin="pyav"), fps)
    raise RuntimeError(
        "writing MP4 needs an imageio video plugin: install imageio-ffmpeg "
        "(pip install imageio-ffmpeg) or PyAV (pip install av); write a .gif instead"
    )


class _PyAVWriter:
    """Adapter giving imageio's PyAV plugin the ``append_data`` / ``close`` interface."""

    def __init__(self, file: Any, fps: float) -> None:
        self._file = file
        self._fps = fps
        self._started = False

    def append_data(self, frame: np.ndarray) -> None:
        if not self._started:
            self._file.init_video_stream("libx264", fps=self._fps)
            self._started = True
        self._file.write_frame(frame)

    def close(self) -> None:
        self._file.close()


def _random_policy(seed: int | None) -> Policy:
    rng = np.random.default_rng(seed)

    def act(observations: Mapping[str, Any]) -> dict[str, int]:
        actions = {}
        for agent, obs in observations.items():
            legal = np.flatnonzero(np.asarray(obs["action_mask"]))
            actions[agent] = int(rng.choice(legal)) if len(legal) else 0
        return actions

    return act


def _as_policy(policy: Any, seed: int | None) -> Policy:
    if policy is None:
        return _random_policy(seed)
    if callable(policy):
        return policy
    act = getattr(policy, "act", None)
    if callable(act):
        return act
    raise TypeError(
        "policy must be None (random legal actions), a callable observations -> actions, "
        f"or an object with an act(observations) method; got {type(policy).__name__}"
    )


def record_episode(
    env: Any,
    policy: Any,
    path: str | Path,
    *,
    seed: int | None = None,
    max_steps: int | None = None,
    fps: float | None = None,
    size: int | None = None,
) -> Path:
    """Play one episode of ``env`` (reset with ``seed``) and write it to ``path``; return it.

    ``policy``: ``policy(observations) -> actions`` (dicts keyed by agent), an object with
    such an ``act`` method, or ``None`` for uniformly random legal actions seeded by ``seed``.
    Frames are :func:`~swarm_env.env.render.render_frame` of ``env.unwrapped`` (any
    ``render_mode``), ``size`` pixels square (default ``FRAME_SIZE``), at ``fps`` (default
    ``metadata["render_fps"]``, else 10). ``max_steps`` stops early (``None``: until the episode
    ends). ``ValueError`` for a suffix other than ``.gif`` / ``.mp4``, a bad ``fps`` or
    ``max_steps``; ``TypeError`` for another kind of policy; ``RuntimeError`` for ``.mp4``
    without an imageio video plugin (before playing).
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"path must end in .gif or .mp4, got {str(path)!r}")
    if max_steps is not None and (
        isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 0
    ):
        raise ValueError(f"max_steps must be None or an integer >= 0, got {max_steps!r}")
    if fps is None:
        fps = getattr(env, "metadata", {}).get("render_fps", 10)
    rate = _check_fps(fps)
    act = _as_policy(policy, seed)
    frame_kw = {} if size is None else {"size": size}
    base = getattr(env, "unwrapped", env)

    writer = _mp4_writer(out, rate) if suffix == ".mp4" else None

    def frames() -> Iterator[np.ndarray]:
        observations, _ = env.reset(seed=seed)
        yield render_frame(base, **frame_kw)
        steps = 0
        while env.agents and (max_steps is None or steps < max_steps):
            observations, _, _, _, _ = env.step(act(observations))
            steps += 1
            yield render_frame(base, **frame_kw)

    if writer is None:
        return save_frames_gif(frames(), out, rate)
    try:
        for frame in frames():
            writer.append_data(frame)
    finally:
        writer.close()
    return out
