"""Tests of ``training.imitation`` (behaviour-cloning warm start) and its ``[imitation]`` config.

Demonstrations are checked against an independent replay of the same seeded episodes with the
same teacher; cloning is checked by its agreement with the teacher, which an untrained policy
does not have.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from sb3_contrib import MaskablePPO

from baselines.line import LinePolicy
from baselines.simple import NoOpPolicy
from swarm_env.topology_v2 import parallel_env
from training import train as train_mod
from training.config import ConfigError, TrainConfig, load_config
from training.imitation import agreement, collect_demonstrations, load_teacher, pretrain
from training.vec_env import SwarmVecEnv

torch.set_num_threads(1)

# The path objective terminates, so episodes have different lengths: whole-episode bookkeeping
# is exercised.
ENV = {"n_robots": 7, "objective": "lambda2", "target": "min", "max_steps": 40}


def replay_rewards(env_kwargs, seed):
    """(rewards, agents per step, actions) of one LinePolicy episode, recorded independently."""
    env = parallel_env(**env_kwargs)
    obs, _ = env.reset(seed=seed)
    pol = LinePolicy.for_env(env)
    pol.reset(seed)
    rewards, sizes, actions = [], [], []
    while env.agents:
        agents = list(env.agents)
        a = pol.act(obs)
        actions.extend(a[x] for x in agents)
        obs, r, _, _, _ = env.step(a)
        rewards.append(r[agents[0]])
        sizes.append(len(agents))
    env.close()
    return rewards, sizes, actions


def test_load_teacher_resolves_and_names_faults():
    assert load_teacher("baselines.line:LinePolicy") is LinePolicy
    for bad, match in [
        ("baselines.line.LinePolicy", "module:Class"),
        (":LinePolicy", "module:Class"),
        ("no_such_module_xyz:Policy", "cannot import 'no_such_module_xyz'"),
        ("baselines.line:Nope", "has no 'Nope'"),
        ("builtins:int", "no for_env"),
    ]:
        with pytest.raises(ValueError, match=match):
            load_teacher(bad)


def test_demonstrations_match_an_independent_replay():
    gamma = 0.9
    d = collect_demonstrations(LinePolicy, ENV, 60, gamma=gamma, seed_base=500)
    assert d.frames >= 60 and d.episodes >= 1
    space = parallel_env(**ENV).observation_space("robot_0")["observation"]
    assert d.obs.shape == (d.frames, *space.shape) and d.obs.dtype == np.float32
    assert d.masks.dtype == bool and d.masks.shape[0] == d.frames
    assert d.masks[np.arange(d.frames), d.actions].all()  # every recorded action was legal
    row = 0
    for e in range(d.episodes):
        rewards, sizes, actions = replay_rewards(ENV, 500 + e)
        n = sum(sizes)
        np.testing.assert_array_equal(d.actions[row : row + n], actions)
        # G_t = sum_k gamma^k r_{t+k}, repeated for each robot of step t.
        g = [sum(gamma**k * r for k, r in enumerate(rewards[t:])) for t in range(len(rewards))]
        np.testing.assert_allclose(d.returns[row : row + n], np.repeat(g, sizes), rtol=1e-5)
        assert d.episode_returns[e] == pytest.approx(sum(rewards))
        row += n
    assert row == d.frames  # whole episodes, nothing else
    # Reproducible; and fewer frames than one episode still give that whole episode.
    again = collect_demonstrations(LinePolicy, ENV, 60, gamma=gamma, seed_base=500)
    np.testing.assert_array_equal(again.obs, d.obs)
    one = collect_demonstrations(LinePolicy, ENV, 1, gamma=gamma, seed_base=500)
    assert one.episodes == 1 and one.frames == sum(replay_rewards(ENV, 500)[1])


class _Illegal(NoOpPolicy):
    """Plays the first action its mask forbids (a broken teacher)."""

    def act_one(self, observation, memory):
        return int(np.flatnonzero(~observation["action_mask"].astype(bool))[0])


def test_an_illegal_teacher_action_is_refused():
    with pytest.raises(ValueError, match="_Illegal chose action .* forbids"):
        collect_demonstrations(_Illegal, ENV, 10, gamma=0.99, seed_base=0)
    with pytest.raises(ValueError, match="frames"):
        collect_demonstrations(LinePolicy, ENV, 0, gamma=0.99, seed_base=0)
    with pytest.raises(ValueError, match="gamma"):
        collect_demonstrations(LinePolicy, ENV, 10, gamma=0.0, seed_base=0)


def _model(seed=0):
    venv = SwarmVecEnv(1, ENV)
    return MaskablePPO(
        "MlpPolicy", venv, n_steps=16, batch_size=16, seed=seed, device="cpu",
        policy_kwargs={"net_arch": [64, 64]},
    )  # fmt: skip


def test_pretraining_clones_the_teacher_reproducibly():
    d = collect_demonstrations(LinePolicy, ENV, 3000, gamma=0.99, seed_base=0)
    assert (d.actions != 0).sum() >= 50  # the teacher operates, not only waits
    m1, m2 = _model(), _model()
    kw = {"epochs": 40, "batch_size": 256, "learning_rate": 1e-3, "vf_coef": 0.5, "seed": 3}
    r1 = pretrain(m1, d, **kw)
    r2 = pretrain(m2, d, **kw)
    assert dataclasses.replace(r2, wall_s=r1.wall_s) == r1  # equal but for the time taken
    assert r1.agreement_before < 0.6 and r1.operations_agreement_before < 0.3
    # Measured: 0.96 overall, 0.75 on the operations (the rule's memory is not in the input).
    assert r1.agreement_after > 0.9 and r1.operations_agreement_after > 0.6
    assert agreement(m1, d) == (r1.agreement_after, r1.operations_agreement_after)
    assert r1.policy_loss[-1] < r1.policy_loss[0] and r1.value_loss[-1] < r1.value_loss[0]
    for a, b in zip(m1.policy.parameters(), m2.policy.parameters(), strict=True):
        assert torch.equal(a, b)
    with pytest.raises(ValueError, match="epochs"):
        pretrain(m1, d, **{**kw, "epochs": 0})


# ---------------------------------------------------------------------- config and CLI
@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (["imitation.teacher=LinePolicy"], r"imitation\.teacher must be 'module:Class'"),
        (["imitation.frames=0"], r"imitation\.frames = 0"),
        (["imitation.learning_rate=0"], r"imitation\.learning_rate"),
        (["imitation.epoch=3"], r"imitation\.epoch.*did you mean 'epochs'"),
    ],
)
def test_imitation_config_errors_name_the_fault(overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_config(data={}, overrides=overrides)


@pytest.mark.parametrize(
    ("name", "teacher", "objective"),
    [
        ("coverage_bc", "baselines.line:LinePolicy", "coverage"),
        ("star_bc", "baselines.star:StarPolicy", "lambda2"),
    ],
)
def test_warm_start_configs_round_trip(name, teacher, objective):
    configs = Path(__file__).resolve().parents[2] / "training" / "configs"
    cfg = load_config(configs / f"{name}.toml")
    assert cfg.imitation.teacher == teacher and cfg.run.name == name
    assert load_teacher(cfg.imitation.teacher).__name__ == teacher.split(":")[1]
    assert cfg.swarm_config.objective == objective and cfg.env["n_robots"] == 15
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    assert load_config(data={}).imitation.teacher is None  # off by default


def test_mixed_n_warm_start_config_clones_at_its_first_size():
    configs = Path(__file__).resolve().parents[2] / "training" / "configs"
    cfg = load_config(configs / "star_mixed_bc.toml")
    assert cfg.imitation.teacher == "baselines.star:StarPolicy"
    assert cfg.run.name == "star_mixed_bc" and "n_robots" not in cfg.env
    # The demonstrations are recorded at the first copy's size (train._warm_start).
    assert cfg.stages[0].sizes[0] == 30
    mixed = load_config(configs / "star_mixed.toml")
    assert sorted(cfg.stages[0].sizes) == sorted(mixed.stages[0].sizes)
    assert cfg.rollout_size % cfg.ppo.batch_size == 0 and cfg.timesteps % cfg.rollout_size == 0
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def _tiny(out, **imitation):
    return {
        "seed": 0,
        "timesteps": 400,
        "env": {"n_robots": 5, "max_steps": 20, "objective": "coverage"},
        "vec_env": {"n_copies": 2},
        "ppo": {"n_steps": 40, "batch_size": 200, "n_epochs": 1, "net_arch": [16]},
        "run": {"out": str(out), "name": "bc", "progress_bar": False, "checkpoint_freq": 0},
        "imitation": imitation,
    }


def test_training_with_a_warm_start(tmp_path):
    data = _tiny(tmp_path, teacher="baselines.line:LinePolicy", frames=150, epochs=2)
    res = train_mod.train(load_config(data=data))
    d = res.run_dir
    im = json.loads((d / "imitation.json").read_text())
    assert im["teacher"] == "baselines.line:LinePolicy"
    # Coverage episodes are 20 steps of 5 robots: 150 frames take two whole episodes.
    assert (im["frames"], im["episodes"]) == (200, 2)
    assert len(im["policy_loss"]) == 2
    assert json.loads((d / "summary.json").read_text())["imitation"] == im
    bc = MaskablePPO.load(d / "bc_model.zip", device="cpu")
    assert bc.swarmtopo_task["env"]["objective"] == "coverage"
    # A resumed run does not clone again.
    code = train_mod.main(["--resume", str(d / "model.zip"), "--config", str(d / "config.json"),
                           "--timesteps", "800"])  # fmt: skip
    assert code == 0
    (resumed,) = tmp_path.glob("bc-resume-*")
    assert not (resumed / "imitation.json").exists()
    assert json.loads((resumed / "summary.json").read_text())["imitation"] is None


def test_unknown_teacher_fails_before_a_run_folder_exists(tmp_path):
    cfg = load_config(data=_tiny(tmp_path, teacher="no_such_module_xyz:P"))
    with pytest.raises(ConfigError, match=r"imitation\.teacher .*cannot import"):
        train_mod.train(cfg)
    assert not list(tmp_path.iterdir())
