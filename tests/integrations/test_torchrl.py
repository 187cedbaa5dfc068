"""TorchRL adapter: the env through PettingZooWrapper, a masked rollout, MAPPO / IPPO iterations.

Runs in ``.venv`` (``scripts/test_integrations.sh torchrl``); the import below fails loudly
there if torchrl is missing.
"""

import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from integrations import torchrl as adapter

N = 5


@pytest.fixture
def env():
    return adapter.make_env(seed=0, n_robots=N, max_steps=20)


def test_specs_and_keys(env):
    check_env_specs(env)
    td = env.reset()
    obs, mask = td.get(adapter.OBS_KEY), td.get(adapter.MASK_KEY)
    probe = swarm_probe()
    assert obs.shape == (N, probe["D"]) and obs.dtype == torch.float32
    assert mask.shape == (N, probe["A"]) and mask.dtype == torch.bool
    assert td.get(adapter.STATE_KEY).ndim == 1
    assert env.full_action_spec[adapter.ACTION_KEY].space.n == probe["A"]


def swarm_probe():
    import swarm_env

    e = swarm_env.topology_v2.parallel_env(n_robots=N)
    space = e.observation_space("robot_0")
    return {"D": space["observation"].shape[0], "A": e.action_space("robot_0").n}


def test_masked_rollout_is_legal_and_random_one_is_not(env):
    actor = adapter.make_actor(env)
    with torch.no_grad():
        roll = env.rollout(40, actor, break_when_any_done=False)
    actions, masks = roll.get(adapter.ACTION_KEY), roll.get(adapter.MASK_KEY)
    assert masks.gather(-1, actions.unsqueeze(-1)).all()
    assert adapter.illegal_actions(roll) == 0
    # the counter this relies on does count: unmasked uniform actions are mostly illegal
    gen = torch.Generator().manual_seed(0)

    def unmasked(td):
        return td.set(adapter.ACTION_KEY, torch.randint(0, masks.shape[-1], (N,), generator=gen))

    illegal = adapter.illegal_actions(env.rollout(10, unmasked, break_when_any_done=False))
    assert illegal > 0


@pytest.mark.parametrize("centralised", [True, False], ids=["mappo", "ippo"])
def test_ppo_iterations_train(env, centralised):
    torch.manual_seed(0)  # train_ppo seeds 0 too: its actor starts from these weights
    before = [p.detach().clone() for p in adapter.make_actor(env).parameters()]
    actor, stats = adapter.train_ppo(
        env, iterations=2, frames_per_batch=100, centralised=centralised, epochs=1
    )
    after = list(actor.parameters())
    assert [s.frames for s in stats] == [100, 200]
    assert all(s.illegal == 0 for s in stats)
    for s in stats:
        assert all(math.isfinite(v) for v in (s.loss_objective, s.loss_critic, s.loss_entropy))
    assert len(before) == len(after)
    assert any(not torch.equal(b, a) for b, a in zip(before, after, strict=True))
