"""The task benchmark (:mod:`evaluation.tasks`): its CLI refuses bad input before any episode,
rows pair by seed, and the success column means what the docstring says."""

from __future__ import annotations

import csv
import math

import numpy as np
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
        (["switch", "--policies", "switch", "--env", "nosuch=1"], "not a SwarmConfig field"),
        (["switch", "--policies", "switch", "--env", "target=1"], "set by the benchmark"),
        (["lambda2_goal", "--policies", "signal", "--env", "lambda2_tol=0.1"], "--lambda2-tol"),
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
    assert (
        tasks.main(
            [
                "switch",
                "--policies",
                "switch",
                "noop",
                "--sizes",
                "8",
                "--seeds",
                "2",
                "--max-steps",
                "200",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    with open(tmp_path / "tasks.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4
    by = {(r["policy"], r["seed"]): r for r in rows}
    for seed in ("10000", "10001"):
        assert by["switch", seed]["flip_step"] == by["noop", seed]["flip_step"]  # paired
        assert by["switch", seed]["success"] == "1.0"
        after = float(by["switch", seed]["steps_after_flip"])
        assert 1 <= after <= 200 - float(by["switch", seed]["flip_step"]) + 1
    assert "| switch | switch | 8 | - | 2 |" in capsys.readouterr().out
    # Read back, the rows of a task without a parameter (param nan) still group together.
    assert tasks.main(["switch", "--from-csv", str(tmp_path / "tasks.csv")]) == 0
    assert "| switch | switch | 8 | - | 2 |" in capsys.readouterr().out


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


def test_paired_table_and_saved_rows(tmp_path, capsys) -> None:
    argv = [
        "coverage_floor",
        "--policies",
        "floor",
        "star",
        "--sizes",
        "10",
        "--params",
        "0.2",
        "--seeds",
        "3",
        "--max-steps",
        "80",
        "--out",
        str(tmp_path),
    ]
    assert tasks.main(argv) == 0
    first = capsys.readouterr().out
    assert (tmp_path / "pareto.png").stat().st_size > 0
    rows = tasks.read_rows([tmp_path / "tasks.csv"])
    assert (
        len(rows) == 6 and isinstance(rows[0]["n"], int) and rows[0]["policy"] in ("floor", "star")
    )
    # Re-reading the saved rows gives the same summary, and the pairs' differences are exact.
    assert (
        tasks.main(
            ["coverage_floor", "--from-csv", str(tmp_path / "tasks.csv"), "--reference", "floor"]
        )
        == 0
    )
    again = capsys.readouterr().out
    assert again.startswith(first.strip())
    by = {(r["policy"], r["seed"]): r for r in rows}
    diffs = [
        by["star", s]["final_coverage"] - by["floor", s]["final_coverage"]
        for s in (10000, 10001, 10002)
    ]
    assert (
        f"| coverage_floor | star | 10 | 0.2 | 3 | 1.000 / 1.000 | 3 | {np.mean(diffs):+.2f}"
        in again
    )


def test_paired_refuses_rows_from_different_trees() -> None:
    a = run_task_episode("coverage_floor", "star", 10, 1, param=0.2, max_steps=20)
    b = run_task_episode("coverage_floor", "noop", 10, 2, param=0.2, max_steps=20) | {"seed": 1}
    with pytest.raises(ValueError, match="seed 1 .* not start from the same tree"):
        tasks.paired([a, b], "star")


def test_reference_must_have_run(capsys) -> None:
    argv = [
        "switch",
        "--policies",
        "noop",
        "--sizes",
        "6",
        "--seeds",
        "1",
        "--max-steps",
        "20",
        "--reference",
        "switch",
    ]
    assert tasks.main(argv) == 2
    assert "--reference 'switch' ran in none" in capsys.readouterr().err
