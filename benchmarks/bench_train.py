"""MaskablePPO training throughput and the env's share of it (a script; issue 5's figure).

Each run is a fresh ``python -m training.train`` process training ``--frames`` frames (default
153,600: ten rollouts of the shipped configs) into a temporary folder; its ``summary.json`` gives
``frames_per_s`` (wall) and ``env_share`` (wall time spent stepping and resetting the env copies
/ wall time). Two starting points:

* ``scratch``: a new policy from ``--config`` (default the star config). Early training plays
  near-uniformly among the legal actions, so the env does many operations.
* ``trained``: resumed from ``--model`` (default ``models/star.zip`` with its recorded config),
  the state most of a training run is in: mostly no-ops and, for the star, 8-step episodes, so
  resets weigh more.

Prints every run and the medians. Run it alone on the machine, with one thread::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_train.py --runs 3
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _trained_frames(model: Path) -> int:
    """Frames a saved model was trained for (SB3's ``num_timesteps`` in the zip's ``data``)."""
    with zipfile.ZipFile(model) as z:
        return int(json.loads(z.read("data"))["num_timesteps"])


def run_once(
    start: str, frames: int, config: Path, model: Path, out: Path, sets: list[str]
) -> dict:
    cmd = [sys.executable, "-m", "training.train", "--out", str(out)]
    cmd += ["--set", "run.progress_bar=false"]
    for item in sets:
        cmd += ["--set", item]
    if start == "scratch":
        cmd += ["--config", str(config), "--timesteps", str(frames)]
    else:
        # The config its run resolved, from its model card (training.train reads a card's).
        cmd += ["--config", str(model.with_name(model.stem + ".md"))]
        cmd += ["--resume", str(model), "--timesteps", str(_trained_frames(model) + frames)]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True)
    (summary,) = out.glob("*/summary.json")
    return json.loads(summary.read_text())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=3, help="runs per starting point (default 3)")
    p.add_argument("--frames", type=int, default=153_600, help="frames per run")
    p.add_argument("--start", nargs="+", choices=("scratch", "trained"),
                   default=["scratch", "trained"])  # fmt: skip
    p.add_argument("--config", type=Path, default=ROOT / "training/configs/star.toml")
    p.add_argument("--model", type=Path, default=ROOT / "models/star.zip")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="config override passed to training.train (repeatable), e.g. "
                        "'env.n_robots=30'")  # fmt: skip
    args = p.parse_args(argv)
    if args.runs < 1 or args.frames < 1:
        p.error("--runs and --frames must be >= 1")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"# {args.frames} frames per run, one thread; load average {load:.2f} at start")
    if args.sets:
        print(f"# overrides: {' '.join(args.sets)}")
    print(f"{'start':8s} {'run':>3s} {'frames/s':>9s} {'env share':>9s}")
    for start in args.start:
        fps, share = [], []
        for i in range(args.runs):
            with tempfile.TemporaryDirectory() as tmp:
                s = run_once(start, args.frames, args.config, args.model, Path(tmp), args.sets)
            fps.append(s["frames_per_s"])
            share.append(s["env_share"])
            print(f"{start:8s} {i + 1:3d} {fps[-1]:9,.0f} {share[-1]:9.1%}")
        print(
            f"{start:8s} med {statistics.median(fps):9,.0f} {statistics.median(share):9.1%}"
            "   (target: env share <= 20 %)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
