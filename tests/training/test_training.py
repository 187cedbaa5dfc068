"""Tests of ``training``: SwarmVecEnv semantics, configs, the training CLI, the learned policy.

The VecEnv is checked against independent reference envs (one ``parallel_env`` per copy,
seeded ``seed + i`` and stepped with the same actions), so row order, masks, auto-reset,
truncation flags and seeding are observed from outside rather than assumed.
"""

from __future__ import annotations

import csv
import gc
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported

from swarm_env.topology_v2 import parallel_env
from training import train as train_mod
from training.config import ConfigError, TrainConfig, load_config, parse_override
from training.policy import (
    PPOPolicy,
    from_spec,
    load_cached,
    target_kind,
    target_kind_of_env,
)
from training.vec_env import SwarmVecEnv

torch.set_num_threads(1)

N = 5
ENV = {"n_robots": N, "max_steps": 7}
CONFIGS = Path(__file__).resolve().parents[2] / "training" / "configs"


def random_legal(masks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniformly random legal action per row."""
    g = rng.random(masks.shape) * masks
    return g.argmax(axis=1)


def stack(obs: dict, key: str) -> np.ndarray:
    return np.stack([obs[f"robot_{i}"][key] for i in range(len(obs))])


# ---------------------------------------------------------------------- VecEnv semantics
def test_rows_masks_autoreset_match_reference_envs():
    """Every row is robot r % N of copy r // N, through steps and an automatic reset."""
    k, seed = 3, 11
    venv = SwarmVecEnv(k, ENV, seed=seed)
    refs = [parallel_env(**ENV) for _ in range(k)]
    ref_obs = [r.reset(seed=seed + i)[0] for i, r in enumerate(refs)]
    obs = venv.reset()
    assert obs.shape == (k * N, venv.observation_space.shape[0])
    assert venv.observation_space == refs[0].observation_space("robot_0")["observation"]
    assert is_masking_supported(venv)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(2 * ENV["max_steps"] + 3):
        masks = venv.action_masks()
        assert masks.dtype == bool and masks.shape == (k * N, venv.action_space.n)
        np.testing.assert_array_equal(get_action_masks(venv), masks)
        for c in range(k):
            rows = slice(c * N, (c + 1) * N)
            np.testing.assert_array_equal(obs[rows], stack(ref_obs[c], "observation"))
            np.testing.assert_array_equal(masks[rows], stack(ref_obs[c], "action_mask") == 1)
        actions = random_legal(masks, rng)
        obs, rewards, dones, infos = venv.step(actions)
        for c, ref in enumerate(refs):
            rows = slice(c * N, (c + 1) * N)
            o, r, te, tr, _ = ref.step({f"robot_{i}": int(a) for i, a in enumerate(actions[rows])})
            np.testing.assert_allclose(rewards[rows], [r[f"robot_{i}"] for i in range(N)])
            ended = not ref.agents
            assert dones[rows].tolist() == [ended] * N
            if ended:
                ends += 1
                for i in range(N):
                    inf = infos[c * N + i]
                    np.testing.assert_array_equal(
                        inf["terminal_observation"], o[f"robot_{i}"]["observation"]
                    )
                    truncated = tr["robot_0"] and not te["robot_0"]
                    assert inf["TimeLimit.truncated"] is truncated
                    assert ("episode" in inf) is (i == 0)
                o, _ = ref.reset()  # the copy continues its own stream, unseeded
            else:
                assert not any("terminal_observation" in infos[c * N + i] for i in range(N))
            ref_obs[c] = o
    assert ends >= k * 2
    venv.close()


def test_truncation_is_flagged_and_counted_once_per_copy():
    k, steps = 2, 3
    venv = SwarmVecEnv(k, {"n_robots": N, "max_steps": steps}, seed=0)
    venv.reset()
    noop = np.zeros(k * N, np.int64)
    for t in range(1, steps + 1):
        obs, rewards, dones, infos = venv.step(noop)
        assert dones.all() == (t == steps)
    assert all(inf["TimeLimit.truncated"] is True for inf in infos)
    assert all(inf["terminal_observation"].shape == obs.shape[1:] for inf in infos)
    episodes = [inf["episode"] for inf in infos if "episode" in inf]
    assert len(episodes) == k  # one per copy, not one per robot
    assert all(ep["l"] == steps for ep in episodes)
    # The team return is the sum of the shared per-step reward (not N times it).
    assert [inf.get("is_success") for inf in infos[::N]] == [False] * k
    # After the automatic reset the episode starts afresh.
    _, _, dones, _ = venv.step(noop)
    assert not dones.any()
    venv.close()


def test_episode_return_is_the_team_return():
    venv = SwarmVecEnv(1, {"n_robots": N, "max_steps": 4}, seed=3)
    venv.reset()
    total = 0.0
    for _ in range(4):
        _, rewards, _, infos = venv.step(np.zeros(N, np.int64))
        assert np.all(rewards == rewards[0])
        total += float(rewards[0])
    assert infos[0]["episode"]["r"] == pytest.approx(total, rel=1e-6)
    venv.close()


def test_termination_is_not_truncation():
    venv = SwarmVecEnv(2, {"n_robots": N, "initial_tree": "star", "max_steps": 50}, seed=0)
    venv.reset()
    _, _, dones, infos = venv.step(np.zeros(2 * N, np.int64))
    assert dones.all()
    assert all(inf["TimeLimit.truncated"] is False for inf in infos)
    assert [inf["is_success"] for inf in infos[::N]] == [True, True]
    assert all("is_success" not in inf for r, inf in enumerate(infos) if r % N)
    venv.close()


def test_copies_are_seeded_apart_and_reproducibly():
    k = 4
    a = SwarmVecEnv(k, ENV, seed=5)
    b = SwarmVecEnv(k, ENV)
    assert b.seed(5) == [5 + r // N for r in range(k * N)]
    obs_a, obs_b = a.reset(), b.reset()
    np.testing.assert_array_equal(obs_a, obs_b)
    first = [obs_a[c * N : (c + 1) * N] for c in range(k)]
    for i in range(k):
        for j in range(i + 1, k):
            assert not np.array_equal(first[i], first[j])
    rng = np.random.default_rng(1)
    for _ in range(3 * ENV["max_steps"]):  # through several automatic resets
        act = random_legal(a.action_masks(), rng)
        oa, ra, da, _ = a.step(act)
        ob, rb, db, _ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(da, db)
        np.testing.assert_array_equal(a.action_masks(), b.action_masks())
    # After resets the copies still differ from each other (independent streams).
    blocks = [oa[c * N : (c + 1) * N] for c in range(k)]
    assert len({blk.tobytes() for blk in blocks}) == k
    # Another seed, another start; an unseeded VecEnv's copies differ too.
    c = SwarmVecEnv(k, ENV, seed=6)
    assert not np.array_equal(c.reset()[:N], first[0])
    d = SwarmVecEnv(k, ENV)
    od = d.reset()
    assert len({od[i * N : (i + 1) * N].tobytes() for i in range(k)}) == k
    for v in (a, b, c, d):
        v.close()


def test_reset_reseeds_only_when_asked():
    venv = SwarmVecEnv(2, ENV, seed=9)
    o1 = venv.reset()
    o2 = venv.reset()  # continues the streams: a new episode
    assert not np.array_equal(o1, o2)
    venv.seed(9)
    np.testing.assert_array_equal(venv.reset(), o1)
    venv.close()


def test_subprocess_workers_match_in_process():
    k, seed = 3, 21
    local = SwarmVecEnv(k, ENV, seed=seed)
    remote = SwarmVecEnv(k, ENV, seed=seed, n_workers=2)
    np.testing.assert_array_equal(local.reset(), remote.reset())
    rng = np.random.default_rng(2)
    for _ in range(ENV["max_steps"] + 2):
        np.testing.assert_array_equal(local.action_masks(), remote.action_masks())
        act = random_legal(local.action_masks(), rng)
        ol, rl, dl, il = local.step(act)
        orr, rr, dr, ir = remote.step(act)
        np.testing.assert_array_equal(ol, orr)
        np.testing.assert_array_equal(rl, rr)
        np.testing.assert_array_equal(dl, dr)
        for x, y in zip(il, ir, strict=True):
            assert x.keys() == y.keys()
            if "terminal_observation" in x:
                np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"])
    assert remote.get_attr("n") == [N] * (k * N)
    with pytest.raises(RuntimeError, match="worker 0 raised"):
        remote.env_method("no_such_method", indices=[0])
    # A step cut short between the workers' replies (as Ctrl-C can) must not hang close().
    remote.step_async(np.zeros(k * N, np.int64))
    remote._groups[0].recv()
    remote.close()
    remote.close()  # idempotent
    assert not any(g.process.is_alive() for g in remote._groups)
    local.close()


def test_attr_and_method_access_by_row():
    k = 2
    venv = SwarmVecEnv(k, ENV, seed=0)
    venv.reset()
    assert venv.get_attr("n") == [N] * (k * N)
    states = venv.env_method("state", indices=[0, 1, N])
    # Called once per distinct copy: rows of one copy share the very same result.
    assert states[0] is states[1] and states[0] is not states[2]
    venv.set_attr("tag", "x", indices=[N])
    assert venv.get_attr("tag", indices=[N, N + 1]) == ["x", "x"]
    with pytest.raises(AttributeError):
        venv.get_attr("tag", indices=[0])
    assert venv.has_attr("action_masks") and not venv.has_attr("no_such_attr")
    getters = venv.get_attr("action_masks", indices=[3])
    np.testing.assert_array_equal(getters[0](), venv.action_masks()[3])
    assert venv.env_is_wrapped(object) == [False] * (k * N)
    with pytest.raises(IndexError):
        venv.get_attr("n", indices=[k * N])
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros(k * N - 1, np.int64))
    with pytest.raises(ValueError, match="integers"):
        venv.step(np.full(k * N, 0.5))
    venv.close()
    with pytest.raises(RuntimeError, match="closed"):
        venv.reset()


def assert_infos_equal(got: dict, want: dict) -> None:
    """Same keys in the same order, equal values of the same types (NaN equal to NaN)."""
    assert list(got) == list(want)
    for key, value in want.items():
        assert type(got[key]) is type(value), key
        if key == "episode":
            assert got[key]["t"] >= 0.0  # wall time: not reproducible
            assert {**got[key], "t": None} == {**value, "t": None}
        else:
            np.testing.assert_array_equal(got[key], value, err_msg=key)


@pytest.mark.parametrize(
    "env_kwargs",
    [ENV, {**ENV, "initial_tree": "star"}, {**ENV, "info_metrics": "full", "target": "min"}],
)
def test_rollout_matches_the_dict_api(env_kwargs):
    """The rows, rewards, dones and infos of the array fast path, against copies stepped
    through the env's dict ``step`` here, with the VecEnv's documented bookkeeping."""
    k, seed = 3, 13
    venv = SwarmVecEnv(k, env_kwargs, seed=seed)
    refs = [parallel_env(**env_kwargs) for _ in range(k)]
    agents = refs[0].possible_agents
    ref_obs, ref_reset_infos = [], []
    for c, ref in enumerate(refs):
        o, inf = ref.reset(seed=seed + c)
        ref_obs.append(o)
        ref_reset_infos.extend(inf[a] for a in agents)
    obs = venv.reset()
    ep_return, ep_length = np.zeros(k), np.zeros(k, np.int64)
    rng = np.random.default_rng(5)
    seen = {"ends": 0, "successes": 0, "illegal": 0, "accepted": 0}
    for _ in range(3 * ENV["max_steps"] + 2):
        np.testing.assert_array_equal(
            obs, np.concatenate([stack(o, "observation") for o in ref_obs])
        )
        masks = venv.action_masks()
        np.testing.assert_array_equal(
            masks, np.concatenate([stack(o, "action_mask") for o in ref_obs]) == 1
        )
        assert len(venv.reset_infos) == k * N
        for got, want in zip(venv.reset_infos, ref_reset_infos, strict=True):
            assert_infos_equal(got, want)
        actions = random_legal(masks, rng)
        # Some masked-out requests, which the env refuses (illegal_action="noop").
        wild = rng.random(k * N) < 0.1
        actions[wild] = rng.integers(0, venv.action_space.n, int(wild.sum()))
        obs, rewards, dones, infos = venv.step(actions)
        assert len(infos) == k * N
        for c, ref in enumerate(refs):
            rows = slice(c * N, (c + 1) * N)
            o, r, te, tr, inf = ref.step(dict(zip(agents, actions[rows].tolist(), strict=True)))
            np.testing.assert_array_equal(rewards[rows], np.float32([r[a] for a in agents]))
            ep_return[c] += r[agents[0]]
            ep_length[c] += 1
            want = [dict(inf[a]) for a in agents]
            ended = not ref.agents
            assert dones[rows].tolist() == [ended] * N
            if ended:
                for i, w in enumerate(want):
                    w["terminal_observation"] = o[agents[i]]["observation"]
                    w["TimeLimit.truncated"] = tr[agents[0]] and not te[agents[0]]
                want[0]["episode"] = {"r": float(ep_return[c]), "l": int(ep_length[c]), "t": 0.0}
                want[0]["is_success"] = te[agents[0]]
                ep_return[c], ep_length[c] = 0.0, 0
                seen["ends"] += 1
                seen["successes"] += te[agents[0]]
                o, rinf = ref.reset()
                ref_reset_infos[rows] = [rinf[a] for a in agents]
            ref_obs[c] = o
            for got, w in zip(infos[rows], want, strict=True):
                assert_infos_equal(got, w)
            seen["illegal"] += inf[agents[0]]["ops_illegal"]
            seen["accepted"] += sum(inf[a]["accepted"] for a in agents)
    assert seen["ends"] >= k and seen["illegal"] > 0 and seen["accepted"] > 0
    assert seen["successes"] > 0 or "initial_tree" not in env_kwargs
    venv.close()


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"n_copies": 0}, ValueError, "n_copies"),
        ({"n_copies": 2, "n_workers": 3}, ValueError, "n_workers"),
        ({"n_copies": 1.5}, TypeError, "n_copies"),
        ({"n_copies": 1, "env_kwargs": {"n_robotz": 3}}, TypeError, "n_robotz"),
        ({"n_copies": 1, "env_kwargs": {"R_transfer": 1.3}}, ValueError, "R_transfer"),
        ({"n_copies": 2, "n_workers": 1, "start_method": "teleport"}, ValueError, "start_method"),
    ],
)
def test_vec_env_rejects_bad_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        SwarmVecEnv(**kwargs)


# ---------------------------------------------------------------------- configs
@pytest.mark.parametrize("name", ["star", "line", "coverage"])
def test_shipped_configs_validate(name):
    cfg = load_config(CONFIGS / f"{name}.toml")
    assert cfg.env["n_robots"] == 15
    assert cfg.run.name == name
    assert cfg.rollout_size >= 4096 and 1024 <= cfg.ppo.batch_size <= 4096
    assert cfg.rollout_size % cfg.ppo.batch_size == 0
    assert cfg.run.torch_threads == 1
    sw = cfg.swarm_config
    expected = {
        "star": ("lambda2", "max"),
        "line": ("lambda2", "min"),
        "coverage": ("coverage", "max"),
    }
    assert (sw.objective, sw.target) == expected[name]


def test_overrides_and_round_trip():
    cfg = load_config(
        CONFIGS / "star.toml",
        [
            "ppo.n_steps=256",
            "ppo.learning_rate=1e-4",
            "env.target=min",
            "ppo.net_arch=[64, 32]",
            "ppo.target_kl=0.05",
            "ppo.target_kl=none",
            "run.progress_bar=false",
            "vec_env.n_copies=4",
            "seed=7",
        ],
    )
    assert cfg.ppo.n_steps == 256 and cfg.ppo.learning_rate == 1e-4
    assert cfg.env["target"] == "min" and cfg.ppo.net_arch == (64, 32)
    assert cfg.ppo.target_kl is None and cfg.run.progress_bar is False
    assert cfg.vec_env.n_copies == 4 and cfg.seed == 7
    again = TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg
    assert parse_override("env.target=0.5") == (["env", "target"], 0.5)
    assert parse_override('run.name="a b"') == (["run", "name"], "a b")
    pk = load_config(data={"ppo": {"net_arch": {"pi": [8], "vf": [4, 4]}}}).ppo.policy_kwargs()
    assert pk["net_arch"] == {"pi": [8], "vf": [4, 4]}


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (["ppo.n_stepz=3"], r"ppo\.n_stepz.*did you mean 'n_steps'"),
        (["ppo.gamma=1.5"], r"ppo\.gamma = 1\.5.*<= 1"),
        (["ppo.batch_size=100000"], r"ppo\.batch_size.*rollout size"),
        (["ppo.n_steps=12.5"], r"ppo\.n_steps must be an integer"),
        (["ppo.activation=gelu"], r"ppo\.activation"),
        (["env.R_transfer=1.3"], r"env: R_transfer = 1\.3"),
        (["env.n_robotz=3"], r"env\.n_robotz.*did you mean 'n_robots'"),
        (["env.render_mode=human"], r"env\.render_mode"),
        (["vec_env.n_workers=99"], r"vec_env\.n_workers"),
        (["run.device=tpu"], r"run\.device"),
        (["timesteps=0"], r"timesteps = 0"),
        (["seed=-1"], r"seed = -1"),
        (["sed=1"], r"unknown config key 'sed'.*did you mean 'seed'"),
        (["ppo=3"], r"ppo must be a table"),
        (["ppo.n_steps"], r"section\.key=value"),
    ],
)
def test_config_errors_name_the_fault(overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_config(CONFIGS / "star.toml", overrides)


def test_config_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("seed = = 1\n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_config(bad)
    yml = tmp_path / "c.yaml"
    yml.write_text("seed: 1\n")
    with pytest.raises(ConfigError, match="unsupported format"):
        load_config(yml)
    js = tmp_path / "c.json"
    js.write_text(json.dumps({"seed": 3, "ppo": {"n_steps": 64}}))
    cfg = load_config(js)
    assert cfg.seed == 3 and cfg.ppo.n_steps == 64


def test_cli_config_error_exits_2(capsys):
    assert train_mod.main(["--config", str(CONFIGS / "star.toml"), "--set", "ppo.gamma=2"]) == 2
    assert "ppo.gamma" in capsys.readouterr().err
    assert train_mod.main([]) == 2


# ---------------------------------------------------------------------- training
def tiny_data(out: Path) -> dict:
    return {
        "seed": 0,
        "timesteps": 2000,
        # Coverage never terminates, so every episode lasts max_steps: countable.
        "env": {"n_robots": N, "max_steps": 20, "objective": "coverage"},
        "vec_env": {"n_copies": 2},
        "ppo": {"n_steps": 100, "batch_size": 250, "n_epochs": 2, "net_arch": [16]},
        "run": {"out": str(out), "name": "tiny", "progress_bar": False, "checkpoint_freq": 1000},
    }


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    cfg = load_config(data=tiny_data(out))
    return train_mod.train(cfg, config_source="tiny.toml")


def test_smoke_training_writes_a_run_folder(trained):
    d = trained.run_dir
    assert trained.timesteps >= 2000 and not trained.interrupted
    assert d.name.startswith("tiny-")
    for f in ("config.json", "meta.json", "model.zip", "progress.csv", "episodes.csv"):
        assert (d / f).is_file(), f
    assert (d / "learning_curve.png").stat().st_size > 1000
    assert list((d / "tb").glob("events.out.tfevents.*"))
    ckpts = sorted((d / "checkpoints").glob("model_*_steps.zip"))
    assert [p.name for p in ckpts] == ["model_1000_steps.zip", "model_2000_steps.zip"]
    meta = json.loads((d / "meta.json").read_text())
    assert "commit" in meta["git"] and meta["versions"]["sb3_contrib"]
    assert load_config(d / "config.json") == load_config(data=tiny_data(d.parent))
    summary = json.loads((d / "summary.json").read_text())
    assert summary["frames_per_s"] > 0 and 0 < summary["env_share"] < 1
    assert summary["frames_per_cpu_s"] > 0 and 0 < summary["env_cpu_share"] < 1
    with (d / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    # 2 copies x (2000 frames / 10 rows = 200 steps) / 20 steps per episode = 20 episodes,
    # counted once per copy episode, never once per robot.
    assert len(rows) == 20
    assert {int(r["copy"]) for r in rows} == {0, 1}
    assert all(int(r["length"]) == 20 and r["success"] == "0" for r in rows)
    assert all(float(r["coverage"]) > 0 for r in rows)
    with (d / "progress.csv").open() as f:
        progress = list(csv.DictReader(f))
    assert "time/env_share" in progress[-1] and float(progress[-1]["rollout/ep_len_mean"]) > 0


def test_saved_policy_round_trips_to_identical_actions(trained):
    from sb3_contrib import MaskablePPO

    p1 = PPOPolicy.load(trained.model_path)
    p2 = from_spec(f"ppo:{trained.model_path}")
    assert p1.name == f"ppo:{trained.model_path}" and p1.centralised is False
    model = MaskablePPO.load(trained.model_path, device="cpu")
    for n in (N, 12):  # the trained size and a zero-shot larger swarm
        env = parallel_env(n_robots=n, max_steps=30)
        obs, _ = env.reset(seed=123)
        p1.reset(123)
        for _ in range(10):
            a1, a2 = p1.act(obs), p2.act(obs)
            assert a1 == a2 and list(a1) == env.agents
            o = stack(obs, "observation")
            m = stack(obs, "action_mask").astype(bool)
            ref, _ = model.predict(o, action_masks=m, deterministic=True)
            assert [a1[f"robot_{i}"] for i in range(n)] == ref.tolist()
            assert all(m[i, a1[f"robot_{i}"]] for i in range(n))  # legal
            # Each robot acts on its own observation: alone or in a reordered batch, the same.
            solo = p1.act({"robot_1": obs["robot_1"]})
            assert solo == {"robot_1": a1["robot_1"]}
            rev = p1.act(dict(reversed(list(obs.items()))))
            assert rev == a1
            obs, *_ = env.step(a1)
            if not env.agents:
                break
    with pytest.raises(ValueError, match="observation size"):
        p1.act({"robot_0": {"observation": np.zeros(3, np.float32), "action_mask": np.ones(177)}})
    with pytest.raises(ValueError, match="ppo:PATH"):
        from_spec("star")
    with pytest.raises(FileNotFoundError):
        PPOPolicy.load(trained.run_dir / "nope.zip")


def test_sampled_policy_draws_legal_actions_reproducibly(trained):
    from evaluation import runner
    from training.policy import SampledPPOPolicy

    base = PPOPolicy.load(trained.model_path)
    sampled = SampledPPOPolicy(base)
    assert sampled.name == f"ppo-sampled:{trained.model_path}"
    env = parallel_env(n_robots=N, max_steps=30)
    obs, _ = env.reset(seed=4)
    m = stack(obs, "action_mask").astype(bool)
    draws = []
    for seed in range(30):
        sampled.reset(seed)
        first = sampled.act(obs)
        sampled.reset(seed)
        assert sampled.act(obs) == first  # reproducible from the seed
        assert all(m[i, first[f"robot_{i}"]] for i in range(N))  # legal
        draws.append(tuple(first.values()))
    # The barely trained model is far from deterministic: draws vary, unlike its argmax.
    assert len(set(draws)) > 1
    g = torch.get_rng_state()
    sampled.act(obs)
    assert torch.equal(torch.get_rng_state(), g)  # the global torch RNG is not used
    # Through the benchmark's names: same target and requirements as ppo:, seeded episodes.
    e_det, _ = runner.resolve_policy(f"ppo:{trained.model_path}")
    e_smp, _ = runner.resolve_policy(f"ppo-sampled:{trained.model_path}")
    assert e_smp.requires == e_det.requires and e_smp.target_kind({}) == e_det.target_kind({})
    spec = runner.EpisodeSpec(
        policy=f"ppo-sampled:{trained.model_path}", n=N, seed=7, max_steps=10, stop_at="cap"
    )
    r1, r2 = runner.run_episode(spec), runner.run_episode(spec)
    timeless = [{k: v for k, v in r.measures.items() if k != "wall_time"} for r in (r1, r2)]
    np.testing.assert_equal(*timeless)  # (NaN where a measure never applied)


def test_model_records_its_task(trained):
    from swarm_env.env.config import SwarmConfig
    from swarm_env.env.parallel_env import SwarmEnv
    from training.policy import RECORD_OPTIONS

    policy = PPOPolicy.load(trained.model_path)
    explicit = tiny_data(Path())["env"]
    # Every recorded option, defaults included, as the env resolved them; the version too.
    assert set(policy.env_kwargs) == set(RECORD_OPTIONS)
    assert policy.env_kwargs == {
        k: getattr(SwarmConfig(**explicit), k) for k in RECORD_OPTIONS if k != "world_options"
    } | {"world_options": {}}
    assert policy.record["env_version"] == SwarmEnv.metadata["name"] == "swarm_topology_v2"
    assert policy.record["config"]["env"] == explicit  # the config as it was given
    assert policy.record["policy"] == {"net_arch": [16], "activation": "tanh"}
    assert policy.target_kind is None and target_kind(trained.model_path) is None  # coverage
    ckpt = trained.run_dir / "checkpoints" / "model_1000_steps.zip"
    assert target_kind(ckpt) is None
    assert load_cached(trained.model_path) is load_cached(trained.model_path)
    assert target_kind_of_env({"objective": "lambda2", "target": "max"}) == "star"
    assert target_kind_of_env({"target": "min"}) == "path"
    assert target_kind_of_env({}) == "star"  # the env's defaults
    with pytest.raises(ValueError, match="no evaluation target"):
        target_kind_of_env({"objective": "lambda2", "target": 0.5})
    not_a_model = trained.run_dir / "config.json"
    with pytest.raises(ValueError, match="not an SB3 model zip"):
        target_kind(not_a_model)


def test_resume_at_another_swarm_size(trained, tmp_path):
    # A checkpoint trained at one size resumes at another (the safe resume loads weights into a
    # model built from the config, and the spaces do not depend on N); SB3's own load path once
    # died here with "Observation spaces do not match".
    ckpt = trained.run_dir / "checkpoints" / "model_1000_steps.zip"
    cfg = tmp_path / "bigger.json"
    data = tiny_data(tmp_path) | {"timesteps": 1500}
    data["env"] = data["env"] | {"n_robots": N + 3}
    data["run"] = data["run"] | {"name": "bigger"}
    cfg.write_text(json.dumps(data))
    assert train_mod.main(["--config", str(cfg), "--resume", str(ckpt)]) == 0
    (run,) = sorted(tmp_path.glob("bigger-*"))
    assert json.loads((run / "config.json").read_text())["env"]["n_robots"] == N + 3
    assert json.loads((run / "summary.json").read_text())["timesteps"] >= 1500


def test_resume_continues_from_a_checkpoint(trained):
    ckpt = trained.run_dir / "checkpoints" / "model_1000_steps.zip"
    code = train_mod.main(["--resume", str(ckpt), "--timesteps", "3000"])
    assert code == 0
    runs = sorted(trained.run_dir.parent.glob("tiny-resume-*"))
    assert len(runs) == 1
    d = runs[0]
    meta = json.loads((d / "meta.json").read_text())
    assert meta["resumed_from"] == str(ckpt)
    summary = json.loads((d / "summary.json").read_text())
    assert (
        summary["timesteps"] >= 3000 and summary["frames_this_run"] == summary["timesteps"] - 1000
    )
    with (d / "episodes.csv").open() as f:
        steps = [int(r["timesteps"]) for r in csv.DictReader(f)]
    assert steps == sorted(steps) and min(steps) <= 1000 < max(steps)


def test_ctrl_c_saves_a_checkpoint_and_exits_0(tmp_path, monkeypatch):
    calls = {"n": 0}
    original = train_mod.EpisodeLog._on_step

    def interrupting(self):
        calls["n"] += 1
        if calls["n"] == 30:
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(train_mod.EpisodeLog, "_on_step", interrupting)
    cfg_path = tmp_path / "tiny.json"
    cfg_path.write_text(json.dumps(tiny_data(tmp_path / "runs")))
    assert train_mod.main(["--config", str(cfg_path), "--set", "run.checkpoint_freq=0"]) == 0
    (d,) = (tmp_path / "runs").glob("tiny-*")
    (ck,) = (d / "checkpoints").glob("*.zip")
    assert ck.name == "model_300_steps_interrupted.zip"  # 30 vec steps x 10 rows
    assert (d / "model.zip").is_file() and (d / "learning_curve.png").is_file()
    assert json.loads((d / "summary.json").read_text())["interrupted"] is True


def test_training_freezes_the_heap_while_it_learns_and_thaws_it_after(tmp_path):
    """The objects alive before learning are frozen (full collections skip them) during
    ``learn`` only: a later run in the same process starts from an unfrozen heap."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Probe(BaseCallback):
        frozen: list[int] = []

        def _on_step(self) -> bool:
            self.frozen.append(gc.get_freeze_count())
            return True

    gc.unfreeze()
    data = tiny_data(tmp_path)
    data["timesteps"] = 200
    train_mod.train(load_config(data=data), callbacks=[Probe()])
    assert Probe.frozen and min(Probe.frozen) > 10_000  # torch and SB3 alone are far more
    assert gc.get_freeze_count() == 0
