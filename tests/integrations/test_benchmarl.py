"""BenchMARL adapter: SwarmTask through BenchMARL's Experiment, masked MAPPO and IPPO iterations.

Runs in ``.venv-benchmarl`` (``scripts/test_integrations.sh benchmarl``); the import below fails
loudly there if benchmarl is missing.
"""

import pytest
import torch
from torchrl.envs.utils import check_env_specs

import swarm_env
from integrations import benchmarl as adapter

N = 5


def test_task_builds_the_env_with_masks():
    task = adapter.SwarmTask.TOPOLOGY.get_task({"n_robots": N, "max_steps": 20})
    env = task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")()
    check_env_specs(env)
    native = swarm_env.topology_v2.parallel_env(n_robots=N)
    D = native.observation_space("robot_0")["observation"].shape[0]
    A = native.action_space("robot_0").n
    assert task.group_map(env) == {"robot": [f"robot_{i}" for i in range(N)]}
    assert task.observation_spec(env)["robot", "observation", "observation"].shape == (N, D)
    assert task.action_mask_spec(env)["robot", "action_mask"].shape == (N, A)
    assert list(task.observation_spec(env)["robot"].keys()) == ["observation"]
    assert task.state_spec(env)["state"].ndim == 1
    assert task.max_steps(env) == 20
    with pytest.raises(ValueError, match="discrete actions only"):
        task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")
    with pytest.raises(ValueError, match="max_steps"):
        adapter.SwarmTask.TOPOLOGY.get_task({"n_robots": N}).get_env_fun(1, False, 0, "cpu")


@pytest.mark.parametrize("algorithm", ["mappo", "ippo"])
def test_experiment_trains_with_legal_actions(algorithm, tmp_path):
    experiment, recorder = adapter.make_experiment(
        algorithm,
        n_robots=N,
        max_steps=20,
        iterations=2,
        frames_per_batch=100,
        minibatch_size=50,
        minibatch_iters=2,
        save_folder=tmp_path,
    )
    before = [p.detach().clone() for p in experiment.policy.parameters()]
    experiment.run()
    assert recorder.frames == [100, 200]
    assert experiment.total_frames == 200 and experiment.n_iters_performed == 2
    assert recorder.illegal_env == [0, 0]
    assert recorder.illegal_vs_mask == [0, 0]
    assert len(recorder.losses) == 2 and recorder.losses_finite()
    assert {"loss_objective", "loss_critic"} <= set(recorder.losses[0])
    after = list(experiment.policy.parameters())
    assert any(not torch.equal(b, a) for b, a in zip(before, after, strict=True))


def test_unknown_algorithm_is_refused():
    with pytest.raises(ValueError, match="mappo"):
        adapter.make_experiment("qmix")
