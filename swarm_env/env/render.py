"""Drawing the swarm: RGB frames (matplotlib Agg) and a non-blocking human viewer.

Contract
--------
* :func:`render_frame` ``(env)`` returns a ``uint8`` ``(size, size, 3)`` array (``FRAME_SIZE =
  600`` by default, whatever the swarm). It only reads ``env``: ``positions`` ((N, 2) m),
  ``tree``, ``locked`` ((N,) bool), ``pending`` (operations with ``.initiator`` and
  ``.added_edges(tree)``), ``config`` (``R_range``, ``R_mission``, ``r_sense``) and ``task``
  (``metrics``: a task that reads the ``"coverage"`` metric gets its sensing disks drawn).
* :class:`HumanViewer` shows frames in a matplotlib window without blocking; with no
  interactive backend it warns once and shows nothing.
* Matplotlib is imported inside the functions (importing this module never imports it); frames
  are drawn on a private Agg ``Figure``, never through ``pyplot``, so rendering neither depends
  on nor disturbs the user's backend or open figures.

A frame shows disk-graph links (robot pairs within ``R_range``, faint grey), tree links (dark),
links that pending operations will create (dashed orange), free / locked robots (blue / orange
dots), initiators (red rings) and, for coverage, the sensing disks (pale green). The square
view is centred on the swarm's bounding box and spans its longer side plus ``R_range`` (at
least ``2 R_range``). The title gives ``N``, the tree's λ2, the number of pending operations
and, for coverage, the covered area.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from swarm_env.tasks.coverage import coverage_area
from swarm_env.topology.spectral import algebraic_connectivity

__all__ = ["FRAME_SIZE", "HumanViewer", "render_frame"]

#: Default frame side (pixels).
FRAME_SIZE: int = 600
_DPI = 100

_C_DISK_LINK = "#c8c8c8"
_C_TREE = "#2b2b2b"
_C_PENDING = "#ff8c00"
_C_FREE = "#1f77b4"
_C_LOCKED = "#ff8c00"
_C_INITIATOR = "#d62728"
_C_SENSE = "#dcefd8"


def _view(pos: np.ndarray, R_range: float) -> tuple[float, float, float]:
    """Centre ``(cx, cy)`` and half side of the square view."""
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    cx, cy = (lo + hi) / 2.0
    half = max(float((hi - lo).max()) / 2.0 + R_range / 2.0, R_range)
    return float(cx), float(cy), half


def render_frame(env: Any, *, size: int = FRAME_SIZE) -> np.ndarray:
    """The current state of ``env`` as a ``(size, size, 3)`` uint8 image; ``ValueError``
    unless ``size`` is an integer ``>= 100`` (pixels)."""
    if isinstance(size, bool) or not isinstance(size, int | np.integer) or size < 100:
        raise ValueError(f"size must be an integer >= 100 (pixels), got {size!r}")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import EllipseCollection, LineCollection
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    cfg = env.config
    pos = np.asarray(env.positions, dtype=np.float64)
    tree = env.tree
    locked = np.asarray(env.locked, dtype=bool)
    pending = tuple(env.pending)
    n = len(pos)
    R_range = float(cfg.R_range)

    fig = Figure(figsize=(size / _DPI, size / _DPI), dpi=_DPI)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.08, 0.96, 0.86))
    cx, cy, half = _view(pos, R_range)
    ax.set(xlim=(cx - half, cx + half), ylim=(cy - half, cy + half), xticks=[], yticks=[])
    ax.set_aspect("equal", adjustable="box")

    coverage = "coverage" in env.task.metrics
    if coverage:
        d = np.full(n, 2.0 * cfg.r_sense)
        # Opaque, so overlaps do not darken: the union reads as one region.
        style = {"facecolors": _C_SENSE, "linewidths": 0, "zorder": 0, "units": "xy"}
        ax.add_collection(
            EllipseCollection(
                d, d, np.zeros(n), offsets=pos, offset_transform=ax.transData, **style
            )
        )

    new_links = sorted({e for op in pending for e in op.added_edges(tree)})
    links = (
        (cKDTree(pos).query_pairs(R_range, output_type="ndarray"), _C_DISK_LINK, 0.6, "-"),
        (np.asarray(tree.edge_array()), _C_TREE, 1.8, "-"),
        (np.asarray(new_links, dtype=np.intp).reshape(-1, 2), _C_PENDING, 1.6, "--"),
    )
    for z, (pairs, colour, width, dash) in enumerate(links, start=1):
        if len(pairs):
            segments = np.stack([pos[pairs[:, 0]], pos[pairs[:, 1]]], axis=1)
            style = {"colors": colour, "linewidths": width, "linestyles": dash, "zorder": z}
            ax.add_collection(LineCollection(segments, **style))

    # Marker diameter ~ a fifth of R_mission on screen, kept between 3 and 14 pixels.
    px_per_m = 0.86 * size / (2.0 * half)
    diam_px = min(max(0.2 * float(cfg.R_mission) * px_per_m, 3.0), 14.0)
    s = (diam_px * 72.0 / _DPI) ** 2
    colors = np.where(locked, _C_LOCKED, _C_FREE)
    ax.scatter(pos[:, 0], pos[:, 1], s=s, c=list(colors), linewidths=0, zorder=4)
    initiators = sorted({int(op.initiator) for op in pending})
    if initiators:
        ring = {"facecolors": "none", "edgecolors": _C_INITIATOR, "linewidths": 1.4, "zorder": 5}
        ax.scatter(pos[initiators, 0], pos[initiators, 1], s=s * 3.2, **ring)

    title = f"N = {n}    λ2(tree) = {algebraic_connectivity(tree):.4g}    pending = {len(pending)}"
    if coverage:
        title += f"    coverage = {coverage_area(pos, cfg.r_sense):.4g} m²"
    ax.set_title(title, fontsize=10, pad=4)
    handles = [
        Line2D([], [], color=_C_TREE, lw=1.8, label="tree link"),
        Line2D([], [], color=_C_DISK_LINK, lw=1.2, label=f"within R_range = {R_range:g}"),
        Line2D([], [], color=_C_PENDING, lw=1.6, ls="--", label="pending link"),
        Line2D([], [], color=_C_LOCKED, marker="o", ls="", label="locked"),
        Line2D([], [], color=_C_INITIATOR, marker="o", mfc="none", ls="", label="initiator"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=7, frameon=False)

    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return np.ascontiguousarray(rgba[:, :, :3])


class HumanViewer:
    """A matplotlib window titled ``title`` that shows frames without blocking the caller.

    ``pyplot`` is imported on the first :meth:`show`. With a non-interactive backend (e.g. Agg
    on a headless machine) the first :meth:`show` warns and closes its figure, and later calls
    do nothing; :meth:`close` is always safe.
    """

    def __init__(self, title: str = "swarmtopo") -> None:
        self.title = title
        self._fig: Any = None
        self._image: Any = None
        self._headless = False

    def show(self, frame: np.ndarray) -> None:
        """Display ``frame``, replacing the previous one; ``ValueError`` unless it is an
        ``(H, W, 3)`` uint8 array."""
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(
                f"frame must be an (H, W, 3) uint8 array, got shape {frame.shape} "
                f"dtype {frame.dtype}"
            )
        if self._headless:
            return
        import matplotlib.pyplot as plt

        if self._fig is None or not plt.fignum_exists(self._fig.number):
            h, w = frame.shape[:2]
            fig = plt.figure(self.title, figsize=(w / _DPI, h / _DPI), dpi=_DPI)
            if type(fig.canvas).required_interactive_framework is None:
                plt.close(fig)
                self._headless = True
                warnings.warn(
                    f"matplotlib backend {plt.get_backend()!r} is not interactive: "
                    "render_mode='human' shows nothing here; use 'rgb_array' instead",
                    UserWarning,
                    stacklevel=2,
                )
                return
            ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
            self._fig = fig
            plt.show(block=False)
        else:
            self._image.set_data(frame)
        self._fig.canvas.draw_idle()
        # A short event loop lets the GUI paint without blocking the caller.
        self._fig.canvas.start_event_loop(0.001)

    def close(self) -> None:
        """Close the window, if one is open."""
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = self._image = None
