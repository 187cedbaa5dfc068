"""The task benchmark (:mod:`evaluation.tasks`): its CLI refuses bad input before any episode,
rows pair by seed, and the success column means what the docstring says."""

from __future__ import annotations

import csv
import math

import pytest

from evaluation import tasks
from evaluation.tasks import run_task_episode, summarise


@pytest.mark.parametrize(
    "argv, fault",
    [
        (["coverage_floor", "--policies", "star"], "needs --params"),
        (["switch", "--policies", "switch", "--params", "0.1"], "takes no --params"),
        (["switch", "--policies", "switch", "--seeds", "0"], "--seeds"),
        (["switch", "--policies", "planner"], "lambda2_goal only"),
        (["lambda2_goal", "--policies", "floor"], "coverage_floor only"),
        (["switch", "--policies", "nosuchpolicy"], "nosuchpolicy"),
    ],
)
def test_cli_refuses_bad_input(argv, fault, capsys, tmp_path) -> None:
    assert tasks.main([*argv, "--out", str(tmp_path)]) == 2
    assert fault in capsys.readouterr().err
    assert not (tmp_path / "tasks.csv").exists()


def test_rows_pair_by_seed_and_floor_success_is_the_floor() -> None:
    a = run_task_episode("coverage_floor", "star", 10, 3, param=0.2, max_steps=60)
    b = run_task_episode("coverage_floor", "noop", 10, 3, param=0.2, max_steps=60)
    again = run_task_episode("coverage_floor", "star", 10, 3, param=0.2, max_steps=60)
    assert a == again  # same seed, same episode
    # Every policy runs to the cap (the floor task never terminates).
    assert a["steps"] == b["steps"] == 60 and a["terminated"] == b["terminated"] == 0.0
    for r in (a, b):
        assert r["success"] == float(r["final_lambda2"] >= 0.2 and r["link_losses"] == 0)
    assert a["success"] == 1.0  # the star rule ends at λ2 = 1 within 60 steps at N = 10
    assert math.isclose(a["final_lambda2"], 1.0, abs_tol=1e-9)


def test_switch_rows_record_the_flip(tmp_path, capsys) -> None:
    assert tasks.main(
        ["switch", "--policies", "switch", "noop", "--sizes", "8", "--seeds", "2",
         "--max-steps", "200", "--out", str(tmp_path)]
    ) == 0
    with open(tmp_path / "tasks.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4
    by = {(r["policy"], r["seed"]): r for r in rows}
    for seed in ("10000", "10001"):
        assert by["switch", seed]["flip_step"] == by["noop", seed]["flip_step"]  # paired
        assert by["switch", seed]["success"] == "1.0"
        after = float(by["switch", seed]["steps_after_flip"])
        assert 1 <= after <= 200 - float(by["switch", seed]["flip_step"]) + 1
    assert "| switch | switch | 8 |" in capsys.readouterr().out


def test_planner_meets_the_goal_and_summary_counts_it() -> None:
    rows = [run_task_episode("lambda2_goal", "planner", 10, s, max_steps=200) for s in (0, 1)]
    for r in rows:
        assert r["success"] == 1.0 and r["target_lambda2"] > 0
        assert abs(r["final_lambda2"] - r["target_lambda2"]) <= 0.05 * r["target_lambda2"] + 1e-9
    table = summarise(rows)
    assert "| lambda2_goal | planner | 10 | - | 2 | 1.000" in table


def test_unknown_task_is_named() -> None:
    with pytest.raises(ValueError, match="task = 'nope' is invalid"):
        run_task_episode("nope", "star", 10, 0)
