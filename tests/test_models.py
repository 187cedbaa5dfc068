"""The shipped learned policies (models/*.zip) load through the benchmark's ``ppo:`` names and
still do their task in the current environment (a guard against env changes that would
silently invalidate them)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from evaluation import runner

MODELS = Path(__file__).resolve().parent.parent / "models"


def _episode(name: str, **kw):
    return runner.run_episode(runner.EpisodeSpec(policy=f"ppo:{MODELS / name}", n=15, **kw))


@pytest.mark.parametrize(("name", "kind"), [("star.zip", "star"), ("line.zip", "path")])
def test_shipped_topology_policies_reach_their_target(name: str, kind: str) -> None:
    entry, _ = runner.resolve_policy(f"ppo:{MODELS / name}")
    assert entry.target_kind({}) == kind
    for seed in (10_000, 10_001):
        rec = _episode(name, seed=seed, max_steps=300, stop_at="topology")
        assert rec.measures["success"] == 1.0, (name, seed)
        assert rec.measures["link_losses"] == 0


def test_shipped_coverage_policy_nears_the_disjoint_disk_bound() -> None:
    # Upper bound: N disjoint sensing disks (r_sense = R_mission / 2 = 0.75 m by default).
    # The idle controller alone approaches it too (tree edges held at R_mission = 2 r_sense),
    # so this checks that the policy keeps the swarm spread, not that it beats no-op.
    entry, _ = runner.resolve_policy(f"ppo:{MODELS / 'coverage.zip'}")
    assert entry.target_kind({}) is None
    rec = _episode("coverage.zip", seed=10_000, max_steps=100, stop_at="cap")
    bound = 15 * math.pi * 0.75**2
    assert rec.measures["final_coverage"] >= 0.95 * bound
    assert rec.measures["final_coverage"] > 1.2 * rec.measures["initial_coverage"]
    assert rec.measures["link_losses"] == 0
