"""Rendering: frames are uint8 H x W x 3 of fixed size, mark what they claim; GIF recording."""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path
from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest
from pettingzoo.test import render_test
from PIL import Image

from swarm_env import topology_v2
from swarm_env.env import render as render_mod
from swarm_env.env.config import SwarmConfig
from swarm_env.env.recording import record_episode, save_frames_gif
from swarm_env.env.render import FRAME_SIZE, HumanViewer, render_frame
from swarm_env.tasks import make_task
from swarm_env.topology.operations import LeafTransfer
from swarm_env.topology.tree import Tree


@pytest.fixture(autouse=True)
def headless_backend():
    """Agg for every test: deterministic and headless, whatever the user's backend."""
    previous = matplotlib.get_backend()
    matplotlib.use("Agg", force=True)
    yield
    matplotlib.use(previous, force=True)


def open_figures() -> list[int]:
    import matplotlib.pyplot as plt

    return plt.get_fignums()


def hex_rgb(c: str) -> np.ndarray:
    return np.array([int(c[i : i + 2], 16) for i in (1, 3, 5)])


def count_colour(frame: np.ndarray, colour: str, tol: int = 12) -> int:
    # Only the axes area: the title is above and the legend (which shows every colour) below.
    rows = slice(int(0.07 * frame.shape[0]), int(0.91 * frame.shape[0]))
    region = frame[rows].astype(int)
    return int(np.count_nonzero(np.abs(region - hex_rgb(colour)).max(axis=2) <= tol))


def fake_env(pending: bool, objective: str = "lambda2") -> SimpleNamespace:
    n = 6
    pos = np.column_stack([np.arange(n) * 1.5, np.zeros(n)])
    tree = Tree.path(n)
    locked = np.zeros(n, dtype=bool)
    ops: tuple = ()
    if pending:
        ops = (LeafTransfer(0, 1, 2),)
        locked[[0, 1, 2]] = True
    config = SwarmConfig(n_robots=n, objective=objective)
    return SimpleNamespace(
        positions=pos, tree=tree, locked=locked, pending=ops, config=config, task=make_task(config)
    )


def played_env(n: int, steps: int, seed: int = 0, **kw):
    env = topology_v2.parallel_env(n_robots=n, render_mode="rgb_array", **kw)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        if not env.agents:
            break
        acts = {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}
        obs, *_ = env.step(acts)
    return env


@pytest.mark.parametrize(("n", "steps"), [(2, 0), (7, 3), (40, 2)])
def test_frames_have_fixed_shape_and_dtype(n: int, steps: int) -> None:
    env = played_env(n, steps)
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.shape == (FRAME_SIZE, FRAME_SIZE, 3)
    assert frame.flags.c_contiguous
    # Something is drawn: tree links (dark) and robots (blue or orange).
    assert count_colour(frame, render_mod._C_TREE) > 0
    assert count_colour(frame, render_mod._C_FREE) + count_colour(frame, render_mod._C_LOCKED) > 0
    env.close()


def test_render_is_deterministic_and_matches_render_frame() -> None:
    env = played_env(7, 2)
    a = env.render()
    b = render_frame(env)
    np.testing.assert_array_equal(a, b)


def test_size_argument_and_its_validation() -> None:
    env = fake_env(pending=False)
    assert render_frame(env, size=200).shape == (200, 200, 3)
    for bad in (50, 300.0, True):
        with pytest.raises(ValueError, match="size"):
            render_frame(env, size=bad)


def test_pending_operations_and_locks_are_marked() -> None:
    idle = render_frame(fake_env(pending=False))
    busy = render_frame(fake_env(pending=True))
    # Initiator ring (red) and locked robots (orange) appear only with a pending operation.
    assert count_colour(idle, render_mod._C_INITIATOR) == 0
    assert count_colour(busy, render_mod._C_INITIATOR) > 20
    assert count_colour(idle, render_mod._C_LOCKED) == 0
    assert count_colour(busy, render_mod._C_LOCKED) > 50


def test_coverage_disks_drawn_only_for_coverage() -> None:
    plain = render_frame(fake_env(pending=False))
    cov = render_frame(fake_env(pending=False, objective="coverage"))
    assert count_colour(plain, render_mod._C_SENSE, tol=4) == 0
    assert count_colour(cov, render_mod._C_SENSE, tol=4) > 1000
    # The env asks the task, not its name: any task that reads the coverage metric gets disks.
    other = fake_env(pending=False)
    other.task = SimpleNamespace(name="mine", metrics=("coverage",))
    np.testing.assert_array_equal(render_frame(other), cov)


def test_view_contains_the_swarm_and_follows_it() -> None:
    rng = np.random.default_rng(1)
    for shift in (np.zeros(2), np.array([500.0, -300.0])):
        pos = rng.normal(0, 4, (30, 2)) + shift
        cx, cy, half = render_mod._view(pos, 2.5)
        assert half >= 2.5
        assert np.all(np.abs(pos - [cx, cy]) <= half - 1.25 + 1e-9)  # R_range / 2 margin


def test_pettingzoo_render_test() -> None:
    # render_test opens "human" too: headless (Agg) the viewer warns and shows nothing.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*not interactive.*", category=UserWarning)
        render_test(lambda render_mode=None: topology_v2.env(n_robots=6, render_mode=render_mode))
    assert open_figures() == []


def test_human_viewer_headless_warns_once_and_leaves_no_figure() -> None:
    viewer = HumanViewer()
    frame = np.zeros((120, 160, 3), dtype=np.uint8)
    with pytest.warns(UserWarning, match="not interactive"):
        viewer.show(frame)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        viewer.show(frame)  # no second warning
    assert open_figures() == []
    viewer.close()
    viewer.close()
    with pytest.raises(ValueError, match="uint8"):
        HumanViewer().show(np.zeros((10, 10, 3), dtype=np.float32))


# ------------------------------------------------------------------ recording


def test_record_episode_writes_a_readable_gif(tmp_path: Path) -> None:
    env = topology_v2.parallel_env(n_robots=7)
    out = record_episode(env, None, tmp_path / "ep.gif", seed=3, max_steps=4, fps=5, size=200)
    assert out == tmp_path / "ep.gif"
    with Image.open(out) as im:
        assert im.format == "GIF" and im.size == (200, 200)
        assert im.n_frames > 1
        assert im.info["duration"] == 200


def test_record_episode_with_a_callable_policy_stops_at_episode_end(tmp_path: Path) -> None:
    env = topology_v2.parallel_env(n_robots=5, max_steps=3)
    calls = []

    def noop(observations):
        calls.append(sorted(observations))
        return {a: 0 for a in observations}

    record_episode(env, noop, tmp_path / "noop.gif", seed=0, size=150)
    assert len(calls) == 3  # truncated by the env's own max_steps
    assert calls[0] == sorted(env.possible_agents)


def test_record_episode_rejects_bad_arguments(tmp_path: Path) -> None:
    env = topology_v2.parallel_env(n_robots=4)
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        record_episode(env, None, tmp_path / "x.avi")
    with pytest.raises(ValueError, match="fps"):
        record_episode(env, None, tmp_path / "x.gif", fps=0)
    with pytest.raises(ValueError, match="max_steps"):
        record_episode(env, None, tmp_path / "x.gif", max_steps=-1)
    with pytest.raises(TypeError, match="policy"):
        record_episode(env, 42, tmp_path / "x.gif", max_steps=1)


def test_mp4_needs_a_video_plugin(tmp_path: Path) -> None:
    env = topology_v2.parallel_env(n_robots=4)
    have_plugin = any(importlib.util.find_spec(m) for m in ("imageio_ffmpeg", "av"))
    path = tmp_path / "ep.mp4"
    if have_plugin:
        record_episode(env, None, path, seed=0, max_steps=2, size=160)
        assert path.stat().st_size > 0
    else:
        with pytest.raises(RuntimeError, match="imageio-ffmpeg"):
            record_episode(env, None, path, seed=0, max_steps=2, size=160)
        assert not path.exists()


def test_save_frames_gif_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    palette = rng.integers(0, 256, (6, 3), dtype=np.uint8)
    frames = [palette[rng.integers(0, 6, (40, 50))] for _ in range(4)]
    out = save_frames_gif(frames, tmp_path / "f.gif", fps=10)
    with Image.open(out) as im:
        assert im.n_frames == 4 and im.info["duration"] == 100
        for k, expected in enumerate(frames):
            im.seek(k)
            np.testing.assert_array_equal(np.asarray(im.convert("RGB")), expected)


def test_save_frames_gif_validates(tmp_path: Path) -> None:
    good = np.zeros((8, 8, 3), dtype=np.uint8)
    with pytest.raises(ValueError, match="no frames"):
        save_frames_gif([], tmp_path / "a.gif")
    with pytest.raises(ValueError, match="frame 1"):
        save_frames_gif([good, np.zeros((8, 9, 3), dtype=np.uint8)], tmp_path / "a.gif")
    with pytest.raises(ValueError, match="uint8"):
        save_frames_gif([good.astype(float)], tmp_path / "a.gif")
    with pytest.raises(ValueError, match="fps"):
        save_frames_gif([good], tmp_path / "a.gif", fps=-1)
