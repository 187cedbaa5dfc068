"""The shipped learned policies (models/*.zip) load through the benchmark's ``ppo:`` names and
still do their task in the current environment (a guard against env changes that would
silently invalidate them)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from evaluation import runner

MODELS = Path(__file__).resolve().parents[2] / "models"


def _episode(name: str, **kw):
    return runner.run_episode(runner.EpisodeSpec(policy=f"ppo:{MODELS / name}", n=15, **kw))


@pytest.mark.parametrize(
    ("name", "kind", "requires"),
    [
        ("star.zip", "star", {"degree_encoding": "relative"}),
        ("star_saturating.zip", "star", {"degree_encoding": "saturating"}),
        ("star_n30.zip", "star", {}),
        ("line.zip", "path", {}),
    ],
)
def test_shipped_topology_policies_reach_their_target(name: str, kind: str, requires) -> None:
    from swarm_env.env.config import SwarmConfig
    from training.policy import MATCH_OPTIONS

    entry, _ = runner.resolve_policy(f"ppo:{MODELS / name}")
    assert entry.target_kind({}) == kind
    # Every option that shapes observations, actions or dynamics, defaults included (r_sense
    # only for coverage); n_robots never. Those its config set are the ones that differ.
    assert set(entry.requires) == set(MATCH_OPTIONS) - {"r_sense"}
    default = SwarmConfig(**runner.env_options_for(kind))
    differs = {k: v for k, v in entry.requires.items() if getattr(default, k) != v}
    assert differs == requires
    for seed in (10_000, 10_001):
        rec = _episode(name, seed=seed, max_steps=300, stop_at="topology",
                       env_options=tuple(requires.items()))  # fmt: skip
        assert rec.measures["success"] == 1.0, (name, seed)
        assert rec.measures["link_losses"] == 0


def test_the_star_policy_runs_zero_shot_on_a_larger_swarm() -> None:
    # The point of the relative degree encoding: the N = 15 policy also forms the star at N = 60
    # (50/50 held-out trees when shipped, docs/results.md); one tree guards it against env changes.
    rec = runner.run_episode(runner.EpisodeSpec(
        policy=f"ppo:{MODELS / 'star.zip'}", n=60, seed=10_000, max_steps=400,
        stop_at="topology", env_options=(("degree_encoding", "relative"),)))  # fmt: skip
    assert rec.measures["success"] == 1.0
    assert rec.measures["link_losses"] == 0


@pytest.mark.parametrize(
    "name", ["coverage.zip", "coverage_scaled.zip", "coverage_cost.zip", "coverage_bc.zip"]
)
def test_shipped_coverage_policy_spreads_the_swarm_with_its_sensing_radius(name: str) -> None:
    # Trained with r_sense = 1.5 m (= R_mission, so neighbours' disks overlap and the shape of
    # the tree matters); run where it was trained, each more than doubles the initial coverage
    # (coverage.zip: 28.9 -> 64.3 m2 on this seed when shipped) without losing a link. This
    # guards the models against env changes, not their quality against the rules
    # (docs/results.md).
    from training.policy import MATCH_OPTIONS

    entry, _ = runner.resolve_policy(f"ppo:{MODELS / name}")
    assert entry.target_kind({}) is None
    assert set(entry.requires) == set(MATCH_OPTIONS) and entry.requires["r_sense"] == 1.5
    rec = _episode(name, seed=10_000, max_steps=100, stop_at="cap",
                   env_options=(("r_sense", 1.5),))  # fmt: skip
    m = rec.measures
    assert m["final_coverage"] > 2.0 * m["initial_coverage"]
    assert m["final_coverage"] <= 15 * math.pi * 1.5**2  # the disjoint-disk bound
    assert m["link_losses"] == 0


def test_a_learned_policy_refuses_an_env_it_was_not_trained_for() -> None:
    expected = r"r_sense = 1\.5 \(episode: 0\.75\).*--env 'r_sense=1\.5'"
    with pytest.raises(ValueError, match=expected):
        _episode("coverage.zip", seed=0, max_steps=2, stop_at="cap")


def test_the_refusal_names_flags_a_shell_passes_through(tmp_path) -> None:
    # The hint is pasted into a shell: a string option must keep its TOML quotes inside the
    # shell's, and parse back to the model's value.
    import shlex

    from evaluation.benchmark import _parse_env_option

    with pytest.raises(ValueError) as err:
        runner.run_episode(runner.EpisodeSpec(policy=f"ppo:{MODELS / 'star.zip'}", n=15, seed=0,
                                              max_steps=2, stop_at="topology"))  # fmt: skip
    hint = str(err.value).split("(benchmark: ")[1].rstrip(")")
    words = shlex.split(hint)
    assert words == ["--env", 'degree_encoding="relative"']
    assert _parse_env_option(words[1]) == ("degree_encoding", "relative")


def test_the_floor_model_keeps_any_floor_it_is_given() -> None:
    # Goal-conditioned: trained on per-episode floors, accepted at each fixed one; it ended above
    # the floor on 199, 198 and 199 of 200 held-out trees at N = 15 when shipped (its card).
    from evaluation.tasks import run_task_episode

    for c in (0.1, 0.3):
        for seed in (10_000, 10_001):
            row = run_task_episode(
                "coverage_floor", f"ppo:{MODELS / 'coverage_floor_bc.zip'}", 15, seed,
                param=c, max_steps=200, env_options={"degree_encoding": "relative"},
            )  # fmt: skip
            assert row["success"] == 1.0 and row["final_lambda2"] >= c, (c, seed)
            assert row["link_losses"] == 0
