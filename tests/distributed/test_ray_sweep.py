"""``python -m training.sweep``: a seed sweep runs as Ray Tune trials and writes its summary."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from training.config import ConfigError
from training.sweep import plan_trials

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
# As tests/evaluation/test_hardening_cli.py's tiny runs: 2000 frames of N = 5, 2 copies.
TINY = """
seed = 0
timesteps = 2000
[env]
n_robots = 5
max_steps = 20
objective = "coverage"
[vec_env]
n_copies = 2
[ppo]
n_steps = 20
batch_size = 100
n_epochs = 1
net_arch = [16]
[run]
checkpoint_freq = 1000
"""


@pytest.fixture
def tiny(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def test_a_three_seed_sweep_runs_as_tune_trials(tmp_path, tiny):
    cmd = [sys.executable, "-m", "training.sweep", "--config", str(tiny), "--seeds", "0", "1",
           "2", "--out", str(tmp_path / "sweeps"), "--max-concurrent", "2"]  # fmt: skip
    proc = subprocess.run(cmd, cwd=REPO, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (sweep,) = (tmp_path / "sweeps").iterdir()
    with (sweep / "summary.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["trial"] for r in rows] == ["seed0", "seed1", "seed2"]
    assert all(r["error"] == "" for r in rows)
    assert all(int(r["frames"]) == 2000 and int(r["episodes"]) > 0 for r in rows)
    # Each trial is a training.train run folder with its model and periodic checkpoints ...
    for r in rows:
        run = Path(r["run_dir"])
        assert run.parent == sweep / "runs" and run.name.startswith(r["trial"])
        assert json.loads((run / "config.json").read_text())["seed"] == int(r["seed"])
        assert (run / "model.zip").is_file() and any((run / "checkpoints").glob("*.zip"))
        # ... and Tune kept the checkpoint it reported, under the sweep's tune/ folder.
        ckpt = Path(r["checkpoint"])
        assert sweep / "tune" in ckpt.parents and (ckpt / "model.zip").is_file()
    # Different seeds train differently (the trials really got their own seeds).
    assert len({r["return_last"] for r in rows}) == 3
    md = (sweep / "summary.md").read_text()
    assert sum(line.startswith("| seed") for line in md.splitlines()) == 3
    assert "| seed2 | 2 | 2000 |" in proc.stdout  # the table is printed too


def test_trials_are_the_grid_times_the_seeds(tmp_path, tiny):
    trials = plan_trials(tiny, [3, 4], ["ppo.learning_rate=1e-3,3e-4", "ppo.n_epochs=1,2"],
                         runs_dir=tmp_path)  # fmt: skip
    assert [t.name for t in trials][:3] == [
        "learning_rate=0.001-n_epochs=1-seed3",
        "learning_rate=0.001-n_epochs=1-seed4",
        "learning_rate=0.001-n_epochs=2-seed3",
    ]
    assert len(trials) == 8 and len({t.name for t in trials}) == 8
    assert ("ppo.learning_rate", 3e-4) in trials[-1].grid and trials[-1].seed == 4


@pytest.mark.parametrize(
    ("seeds", "grid", "message"),
    [
        ([0, 0], [], "duplicate seed"),
        ([], [], "at least one seed"),
        ([0], ["ppo.n_epochs"], "must look like section.key=V1,V2"),
        ([0], ["ppo.n_epochs=1,1"], "repeats a value"),
        ([0], ["ppo.n_epochs=1", "ppo.n_epochs=2"], "names a key twice"),
        ([0], ["ppo.n_epochs=0"], "trial n_epochs=0-seed0: ppo.n_epochs"),
    ],
)
def test_bad_sweeps_are_refused_naming_the_fault(tmp_path, tiny, seeds, grid, message):
    with pytest.raises(ConfigError, match=message):
        plan_trials(tiny, seeds, grid, runs_dir=tmp_path)
    assert not any(tmp_path.glob("*-seed*"))


def test_the_cli_exits_2_on_a_bad_sweep_before_writing(tmp_path, tiny, capsys):
    from training.sweep import main

    assert main(["--config", str(tiny), "--seeds", "1", "1", "--out", str(tmp_path / "s")]) == 2
    assert "config error: duplicate seed" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()
