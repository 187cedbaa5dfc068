"""benchmarks/pair_tree_planner.py: rows paired by seed, medians over the successful ones."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "pair_tree_planner.py"
FIELDS = ["policy", "initial_tree", "n", "seed", "success", "link_losses", "ops_committed",
          "topology_rounds", "topology_time"]  # fmt: skip


@pytest.fixture(scope="module")
def pair():
    spec = importlib.util.spec_from_file_location("pair_tree_planner", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def write(path: Path, rows: list[tuple]) -> str:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(FIELDS)
        w.writerows(rows)
    return str(path)


def test_rows_pair_by_seed_and_failures_leave_the_ratio(tmp_path, pair, capsys):
    tree = write(tmp_path / "t.csv", [
        ("tree", "uniform", 30, 1, "1.0", 0, 10, 5, 20.0),
        ("tree", "uniform", 30, 2, "1.0", 0, 12, 6, 30.0),
        ("tree", "uniform", 30, 3, "0.0", 0, 99, "nan", "nan"),
    ])  # fmt: skip
    planner = write(tmp_path / "p.csv", [
        ("planner", "uniform", 30, 1, "1.0", 0, 8, 9, 40.0),
        ("planner", "uniform", 30, 2, "0.0", 0, 50, "nan", "nan"),
        ("planner", "uniform", 30, 3, "1.0", 0, 9, 7, 10.0),
        ("random", "uniform", 30, 1, "1.0", 0, 1, 1, 1.0),  # other policies are ignored
    ])  # fmt: skip
    assert pair.main([tree, planner]) == 0
    (row,) = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| uni")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[:4] == ["uniform", "30", "2/3 / 2/3", "0"]
    assert cells[4:7] == ["11.0 / 8.5", "5.5 / 8.0", "25.0 / 25.0"]  # successful ones only
    assert cells[7] == "0.50 (1)"  # seed 1 is the only pair both reached: 20 / 40


def test_a_seed_twice_is_refused(tmp_path, pair):
    rows = [("tree", "uniform", 15, 4, "1.0", 0, 1, 1, 1.0)] * 2
    with pytest.raises(ValueError, match="tree seed 4 appears twice"):
        pair.read([write(tmp_path / "d.csv", rows)])
