"""The rule baselines on structured initial trees (not random ones): caterpillar, broom,
binary tree. Each rule must reach its topology without losing a link; the star rule on these
small trees needs exactly the lower bound ``internal_nodes - 1``."""

from __future__ import annotations

import pytest

from evaluation import runner
from swarm_env.topology import binary, broom, caterpillar, excess_degree, internal_nodes


@pytest.mark.parametrize("shape", [caterpillar, broom, binary])
@pytest.mark.parametrize("policy", ["star", "line"])
def test_rules_transform_structured_trees(shape, policy: str) -> None:
    n = 15
    tree = shape(n)
    rec = runner.run_episode(
        runner.EpisodeSpec(
            policy=policy,
            n=n,
            seed=0,
            max_steps=400,
            stop_at="topology",
            env_options=(("initial_tree", tree),),
        )
    )
    m = rec.measures
    # The episode started from the given tree: its bound is that tree's.
    assert m["lower_bound"] == (
        internal_nodes(tree) - 1 if policy == "star" else excess_degree(tree)
    )
    assert m["success"] == 1.0 and m["link_losses"] == 0
    assert m["ops_committed_to_topology"] >= m["lower_bound"]
    if policy == "star":
        assert m["ops_committed_to_topology"] == m["lower_bound"]
