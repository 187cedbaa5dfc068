"""``python -m evaluation.benchmark --ray``: episodes as Ray tasks give the pool's rows.

Every CSV cell but ``wall_time`` (the only wall-clock column) must be the same, in the same
order; journaling, SIGTERM and the exit statuses behave as on the pool path.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from evaluation import ray_backend
from evaluation.benchmark import PARTIAL_CSV, run_benchmark

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
TIMING = ("wall_time",)


def rows_of(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def test_ray_sweep_rows_equal_the_pool_rows(tmp_path):
    pool = run_benchmark(
        ["star", "line"], [5, 8], 2, tmp_path / "pool", workers=2, plots=False, progress=False
    )
    # The CLI path, as a user runs it: --ray alone starts (and stops) a local Ray.
    cmd = [sys.executable, "-m", "evaluation.benchmark", "--policies", "star", "line",
           "--sizes", "5", "8", "--seeds", "2", "--no-plots", "--no-progress", "--ray",
           "--out", str(tmp_path / "ray")]  # fmt: skip
    proc = subprocess.run(cmd, cwd=REPO, env=ENV, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "on Ray (local)" in (tmp_path / "ray" / "summary.md").read_text()
    head_p, rows_p = rows_of(pool.csv_path)
    head_r, rows_r = rows_of(tmp_path / "ray" / "results.csv")
    assert head_r == head_p and set(TIMING) <= set(head_p)
    assert len(rows_p) == 8 and all(r["error"] == "" for r in rows_p)
    strip = [{k: v for k, v in r.items() if k not in TIMING} for r in rows_p]
    assert [{k: v for k, v in r.items() if k not in TIMING} for r in rows_r] == strip
    # The rows differ between episodes (the comparison could fail), and the runs really ran.
    assert len({tuple(r.values()) for r in strip}) == 8
    assert not (tmp_path / "ray" / PARTIAL_CSV).exists()


def test_a_sigterm_stops_a_ray_sweep_and_keeps_its_rows(tmp_path):
    out = tmp_path / "res"
    cmd = [sys.executable, "-m", "evaluation.benchmark", "--policies", "noop", "--sizes", "5",
           "--seeds", "500", "--max-steps", "100", "--no-plots", "--no-progress",
           "--workers", "2", "--ray", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    partial = out / PARTIAL_CSV
    t_end = time.monotonic() + 120
    while not (partial.is_file() and partial.read_text().count("\n") >= 3):
        assert proc.poll() is None, proc.communicate()[1].decode()[-3000:]
        if time.monotonic() > t_end:
            proc.kill()
            pytest.fail("no 2 rows within 120 s")
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    # 500 episodes of 100 steps take minutes: only a stop ends it in time.
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()[-3000:]
    _, rows = rows_of(out / "results.csv")
    assert 2 <= len(rows) < 500 and all(r["error"] == "" for r in rows)
    assert [int(r["seed"]) for r in rows] == sorted(int(r["seed"]) for r in rows)
    assert f"interrupted: {len(rows)} of 500 episodes finished" in err.decode()
    assert not partial.exists()


def test_ray_missing_is_a_clear_error_before_anything_is_written(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    with pytest.raises(ValueError, match=r"--ray needs Ray.*scripts/setup_ray\.sh"):
        run_benchmark(["star"], [5], 1, tmp_path / "out", ray_address="", progress=False)
    assert not (tmp_path / "out").exists()


def test_max_in_flight_must_be_positive():
    with pytest.raises(ValueError, match="max_in_flight must be >= 1, got 0"):
        ray_backend.run_on_ray([], lambda s: (s, None, ""), print, max_in_flight=0)
