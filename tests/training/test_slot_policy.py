"""The slot-equivariant policy (``[ppo] policy = "slots"``, training.slot_policy; issue 14).

* Permuting a real observation's occupied neighbour slots (with their 2-hop rows) permutes the
  logits of the actions addressing them the same way and leaves the value unchanged.
* Nothing in an empty slot reaches an output; its actions are masked.
* MaskablePPO with the slot policy takes no illegal action (and does without the masks, so the
  count can fail); a trained zip loads safely, never unpickling, with the probabilities of the
  pickle path, and the same weights act at N = 15 and N = 60.
* Bad config values and bad records raise errors naming the fault.
"""

from __future__ import annotations

import json
import pickle
import zipfile

import numpy as np
import pytest
import torch

from swarm_env.env.actions import ActionCodec
from swarm_env.topology_v2 import parallel_env
from training import train as train_mod
from training.config import ConfigError, load_config
from training.policy import TASK_ATTRIBUTE, PPOPolicy, model_record
from training.slot_policy import SlotActorCriticPolicy

STAR = {"n_robots": 15, "objective": "lambda2", "target": "max", "degree_encoding": "relative"}


def _observations(opts: dict, seed: int, steps: int):
    """``(env, obs (N, D), masks (N, A))`` after ``steps`` random legal steps of a real env."""
    env = parallel_env(**opts)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        acts = {a: int(rng.choice(np.flatnonzero(obs[a]["action_mask"]))) for a in obs}
        obs, *_ = env.step(acts)
    o = np.stack([obs[a]["observation"] for a in env.agents])
    m = np.stack([obs[a]["action_mask"] for a in env.agents]).astype(bool)
    return env, o, m


def _policy(env, seed: int = 0) -> SlotActorCriticPolicy:
    """A slot policy for ``env`` with PyTorch's default init (not SB3's 0.01-gain heads, whose
    near-zero logits would make any tolerance check vacuous)."""
    torch.manual_seed(seed)
    a = env.possible_agents[0]
    pol = SlotActorCriticPolicy(
        env.observation_space(a)["observation"],
        env.action_space(a),
        lambda _: 3e-4,
        max_neighbors=env.config.max_neighbors,
        task_dim=env.layout.task_dim,
        ortho_init=False,
    )
    return pol.eval()


def _outputs(pol: SlotActorCriticPolicy, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Raw logits ``(R, A)`` and values ``(R,)``."""
    with torch.no_grad():
        t = torch.as_tensor(obs)
        logits = pol.mlp_extractor.forward_actor(t)
        values = pol.predict_values(t)[:, 0]
    return logits.numpy(), values.numpy()


def _permute_slots(layout, obs: np.ndarray, perm: np.ndarray) -> np.ndarray:
    """``obs`` with neighbour slot ``k`` (and its 2-hop row) moved to slot ``perm[k]``."""
    out = obs.copy()
    for name in layout.fields:
        if name.startswith(("nbr_", "hop2_")):
            old = layout.get(obs, name)
            new = np.empty_like(old)
            new[perm] = old
            out[layout.slice(name)] = new.reshape(-1)
    return out


def _action_image(codec: ActionCodec, perm: np.ndarray) -> np.ndarray:
    """``img[a]``: the action that addresses ``perm`` of the slots action ``a`` addresses."""
    img = np.zeros(codec.n_actions, np.int64)
    for a in range(codec.n_actions):
        kind, f, s = codec.decode(a)
        if kind == "noop":
            img[a] = 0
        elif kind == "L":
            img[a] = codec.encode("L", int(perm[f]))
        else:
            img[a] = codec.encode(kind, int(perm[f]), int(perm[s]))
    return img


def _rows_with(layout, obs: np.ndarray, lo: int, hi: int) -> np.ndarray:
    occupied = layout.get(obs, "nbr_present").sum(axis=1)
    return np.flatnonzero((occupied >= lo) & (occupied <= hi))


def test_permuting_occupied_slots_permutes_the_logits_and_keeps_the_value():
    env, obs, _ = _observations(STAR, seed=3, steps=6)
    pol = _policy(env)
    layout, codec = env.layout, env.codec
    rows = _rows_with(layout, obs, 3, layout.K)
    assert len(rows), "no robot with >= 3 neighbours in this state"
    rng = np.random.default_rng(0)
    checked = 0
    for r in rows:
        x = obs[r]
        deg = int(layout.get(x, "nbr_present").sum())
        perm = np.arange(layout.K)
        perm[:deg] = rng.permutation(deg)  # occupied slots stay slots 0..deg-1
        if np.array_equal(perm, np.arange(layout.K)):
            perm[:2] = perm[1::-1]
        xp = _permute_slots(layout, x, perm)
        (lg, lgp), (v, vp) = _outputs(pol, np.stack([x, xp]))
        img = _action_image(codec, perm)
        assert lg.std() > 1e-2  # the logits are not (near) constant: the check is not vacuous
        np.testing.assert_allclose(lgp[img], lg, atol=1e-5, rtol=0)
        assert np.abs(lgp - lg).max() > 1e-3  # ... and they did move
        np.testing.assert_allclose(vp, v, atol=1e-5, rtol=0)
        checked += 1
    assert checked >= 1
    env.close()


def test_an_empty_slot_does_not_reach_any_output_and_its_actions_are_masked():
    env, obs, masks = _observations(STAR, seed=5, steps=4)
    pol = _policy(env, seed=1)
    layout, codec = env.layout, env.codec
    r = int(_rows_with(layout, obs, 1, layout.K - 1)[0])
    x = obs[r]
    empty = int(np.flatnonzero(layout.get(x, "nbr_present") == 0)[0])
    rng = np.random.default_rng(2)
    xe = x.copy()
    for name in layout.fields:
        if name.startswith(("nbr_", "hop2_")) and name != "nbr_present":
            arr = layout.get(xe, name).copy()
            arr[empty] = rng.uniform(-1, 1, arr[empty].shape)  # the empty slot's features
            xe[layout.slice(name)] = arr.reshape(-1)
    assert not np.array_equal(xe, x)
    (lg, lge), (v, ve) = _outputs(pol, np.stack([x, xe]))
    np.testing.assert_array_equal(lge, lg)
    np.testing.assert_array_equal(ve, v)
    # The env masks every action addressing the empty slot; the distribution gives them 0.
    addressing = (codec.first == empty) | (codec.second == empty)
    assert not masks[r, addressing].any()
    with torch.no_grad():
        dist = pol.get_distribution(torch.as_tensor(x[None]), action_masks=masks[r : r + 1])
    assert float(dist.distribution.probs[0, torch.as_tensor(addressing)].sum()) == 0.0
    env.close()


def test_maskable_ppo_with_slot_policy_takes_no_illegal_action():
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.callbacks import BaseCallback

    from training.vec_env import SwarmVecEnv

    class Count(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.illegal = self.started = 0

        def _on_step(self) -> bool:
            n = 6  # robots per copy: every row of a copy carries the copy's shared info
            for info in self.locals["infos"][::n]:
                self.illegal += info["ops_illegal"]
                self.started += info["ops_started"]
            return True

    def run(use_masking: bool) -> Count:
        venv = SwarmVecEnv(2, {**STAR, "n_robots": 6, "max_steps": 30})
        model = MaskablePPO(
            SlotActorCriticPolicy,
            venv,
            policy_kwargs={"max_neighbors": 8, "task_dim": 4, "slot_dim": 16, "layers": 1},
            n_steps=40,
            batch_size=120,
            n_epochs=1,
            seed=0,
            device="cpu",
        )
        cb = Count()
        model.learn(960, callback=cb, use_masking=use_masking)
        venv.close()
        return cb

    masked = run(True)
    assert masked.illegal == 0 and masked.started > 0  # it acted, and only legally
    assert run(False).illegal > 0  # without the masks the same policy does act illegally


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A slot model barely trained by ``training.train`` (its record and zip are the point)."""
    data = {
        "seed": 0,
        "timesteps": 1200,
        "env": {**STAR, "n_robots": 6, "max_steps": 20},
        "vec_env": {"n_copies": 2},
        "ppo": {"n_steps": 100, "batch_size": 300, "n_epochs": 1, "policy": "slots"}
        | {"slot_dim": 16, "heads": 2, "layers": 1},
        "run": {
            "out": str(tmp_path_factory.mktemp("runs")),
            "name": "slots",
            "progress_bar": False,
            "checkpoint_freq": 600,
        },
    }
    return train_mod.train(load_config(data=data), config_source="slots.toml")


def test_a_trained_slot_model_records_its_network_and_loads_without_unpickling(
    trained, monkeypatch
):
    import cloudpickle
    from sb3_contrib import MaskablePPO

    path = trained.model_path
    net = model_record(path)["policy"]
    assert net == {
        "kind": "slots",
        "max_neighbors": 8,
        "task_dim": 4,
        "slot_dim": 16,
        "heads": 2,
        "layers": 1,
        "activation": "tanh",
    }

    def refuse(*a, **k):
        raise AssertionError("the safe path unpickled something")

    with monkeypatch.context() as m:
        m.setattr(pickle, "loads", refuse)
        m.setattr(cloudpickle, "loads", refuse)
        safe = PPOPolicy.load(path)
    assert isinstance(safe.policy, SlotActorCriticPolicy)
    ref = MaskablePPO.load(path, device="cpu")  # the pickle path (trusted: our own file)
    assert isinstance(ref.policy, SlotActorCriticPolicy)
    env = parallel_env(**{**STAR, "n_robots": 6})
    obs, _ = env.reset(seed=11)
    agents, o, m, p_safe = safe.probabilities(obs)
    with torch.no_grad():
        d = ref.policy.get_distribution(torch.as_tensor(o), action_masks=m)
    torch.testing.assert_close(p_safe, d.distribution.probs, rtol=0, atol=0)
    assert (p_safe[torch.as_tensor(~m)] == 0).all()
    env.close()


def test_the_same_weights_act_at_15_and_60_robots(trained):
    pol = PPOPolicy.load(trained.model_path)
    params = [p.detach().clone() for p in pol.policy.parameters()]
    for n in (15, 60):
        env = parallel_env(**{**pol.env_kwargs, "n_robots": n})
        pol.check_env(env)  # n_robots is never compared
        obs, _ = env.reset(seed=n)
        for _ in range(3):
            actions = pol.act(obs)
            assert len(actions) == n
            assert all(obs[a]["action_mask"][actions[a]] for a in actions)  # legal, every robot
            obs, _, _, _, infos = env.step(actions)
        assert infos[env.possible_agents[0]]["ops_illegal_total"] == 0
        env.close()
    assert all(torch.equal(a, b) for a, b in zip(params, pol.policy.parameters(), strict=True))


def test_a_slot_checkpoint_resumes_safely(trained):
    ckpt = trained.run_dir / "checkpoints" / "model_600_steps.zip"
    assert train_mod.main(["--resume", str(ckpt), "--timesteps", "1800"]) == 0
    (run,) = sorted(trained.run_dir.parent.glob("slots-resume-*"))
    assert json.loads((run / "summary.json").read_text())["timesteps"] >= 1800
    assert model_record(run / "model.zip")["policy"] == model_record(ckpt)["policy"]


@pytest.mark.parametrize(
    ("ppo", "match"),
    [
        ({"policy": "transformer"}, r"ppo.policy = 'transformer' is invalid"),
        ({"policy": "slots", "slot_dim": 30, "heads": 4}, r"ppo.slot_dim = 30 .* ppo.heads = 4"),
        ({"slot_dim": 1}, r"ppo.slot_dim = 1 is invalid: must be >= 2"),
        ({"heads": 0}, r"ppo.heads = 0 is invalid: must be >= 1"),
        ({"layers": -1}, r"ppo.layers = -1 is invalid: must be >= 0"),
        ({"layers": 1.5}, r"ppo.layers must be an integer"),
    ],
)
def test_bad_slot_config_values_are_named(ppo, match):
    with pytest.raises(ConfigError, match=match):
        load_config(data={"ppo": ppo})


def test_the_mlp_default_is_unchanged():
    cfg = load_config(data={})
    assert cfg.ppo.policy == "mlp"
    assert set(cfg.ppo.algo_kwargs()) & {"policy", "slot_dim", "heads", "layers"} == set()


def _with_record(src, dst, net: dict):
    with zipfile.ZipFile(src) as z:
        members = {i: z.read(i) for i in z.namelist()}
    data = json.loads(members["data"])
    data[TASK_ATTRIBUTE]["policy"] = net
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(dst, "w") as z:
        for name, raw in members.items():
            z.writestr(name, raw)
    return dst


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"kind": "gnn"}, "kind must be 'slots'"),
        ({"heads": 3}, "slot_dim = 16 is not divisible by heads = 3"),
        ({"layers": "2"}, r"layers = '2' is not an integer >= 0"),
        ({"activation": "gelu"}, "activation = 'gelu' is not one of"),
        ({"extra": 1}, "needs exactly the keys"),
        ({"max_neighbors": 6}, "cannot build the network of .*observation space"),
    ],
)
def test_a_bad_slot_record_is_refused_naming_the_fault(trained, tmp_path, change, match):
    net = model_record(trained.model_path)["policy"] | change
    bad = _with_record(trained.model_path, tmp_path / "bad.zip", net)
    with pytest.raises(ValueError, match=match):
        PPOPolicy.load(bad)
