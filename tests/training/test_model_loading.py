"""Safe loading of model zips and models that carry their env (issue 14).

* The default load path (``ppo:PATH``, ``PPOPolicy.load``, ``--resume``) never unpickles: every
  shipped model loads that way and acts exactly as ``MaskablePPO.load`` does; a zip carrying
  code in its pickles is refused (exit 2 in the CLI) without that code running; the opt-in
  ``ppo-unsafe:`` / ``trust_pickles=True`` unpickles, so it does run.
* A model records its env version and every option that changes what a robot sees, what its
  actions do or how the world moves, defaults included; an env that differs is refused naming
  each option and the ``--env`` flags that match.
"""

from __future__ import annotations

import base64
import json
import os
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evaluation import runner
from swarm_env.topology_v2 import parallel_env
from training.model_card import read_card
from training.policy import (
    MATCH_OPTIONS,
    RECORD_OPTIONS,
    TASK_ATTRIBUTE,
    PPOPolicy,
    env_mismatch,
    model_record,
    pickle_globals,
)

ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT / "models"
SHIPPED = sorted(p.name for p in MODELS.glob("*.zip"))


def _obs_batches(record: dict, n: int, steps: int, seed: int):
    """``(obs (R, D), masks (R, A))`` of a few episodes of the model's own env at ``n`` robots,
    stepped with random legal actions (so the states are not only the policy's own)."""
    opts = {**record["env"], "n_robots": n}
    env = parallel_env(**opts)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for t in range(steps):
        o = np.stack([obs[a]["observation"] for a in obs])
        m = np.stack([obs[a]["action_mask"] for a in obs]).astype(bool)
        yield o, m
        actions = {a: int(rng.choice(np.flatnonzero(m[i]))) for i, a in enumerate(obs)}
        obs, *_ = env.step(actions)
        if not env.agents:
            obs, _ = env.reset(seed=seed + t + 1)
    env.close()


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_model_loads_safely_and_acts_as_the_pickle_path(name, monkeypatch):
    from sb3_contrib import MaskablePPO

    path = MODELS / name
    import cloudpickle

    def refuse(*a, **k):
        raise AssertionError("the safe path unpickled something")

    with monkeypatch.context() as m:  # the safe path must not call the pickle loaders
        m.setattr(pickle, "loads", refuse)
        m.setattr(cloudpickle, "loads", refuse)
        safe = PPOPolicy.load(path)
    ref = MaskablePPO.load(path, device="cpu")
    record = model_record(path)
    rows = 0
    for n, seed in ((15, 1), (30, 2)):  # the training size and a zero-shot larger one
        for o, mask in _obs_batches(record, n, steps=10, seed=seed):
            a_safe, _ = safe.policy.predict(o, action_masks=mask, deterministic=True)
            a_ref, _ = ref.predict(o, action_masks=mask, deterministic=True)
            np.testing.assert_array_equal(a_safe, a_ref)
            rows += len(o)
    assert rows >= 400
    # Same weights, bit for bit.
    ref_state = ref.policy.state_dict()
    for k, v in safe.policy.state_dict().items():
        assert np.array_equal(v.numpy(), ref_state[k].numpy()), k


# ---------------------------------------------------------------------- crafted zips
class _Marker:
    """Unpickled, creates ``path`` (what a malicious pickle could do with any command)."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def _craft(src: Path, dst: Path, *, data_update=None, record=None) -> Path:
    """A copy of the model ``src`` whose ``data`` gets ``data_update`` and, if given, the
    format-2 ``record`` (so it is complete without a side file)."""
    with zipfile.ZipFile(src) as z:
        members = {n: z.read(n) for n in z.namelist()}
    data = json.loads(members["data"])
    if record is not None:
        data[TASK_ATTRIBUTE] = record
    data.update(data_update or {})
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as z:
        for n, b in members.items():
            z.writestr(n, b)
    return dst


def _evil_zip(tmp_path: Path) -> tuple[Path, Path]:
    marker = tmp_path / "marker"
    payload = base64.b64encode(pickle.dumps(_Marker(str(marker)))).decode()
    crafted = _craft(
        MODELS / "star.zip",
        tmp_path / "crafted.zip",
        data_update={"_evil": {":type:": "<class 'int'>", ":serialized:": payload}},
        record=model_record(MODELS / "star.zip"),
    )
    return crafted, marker


def _benchmark(*args: str, tmp_path: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "evaluation.benchmark", *args, "--sizes", "15", "--seeds", "1",
           "--max-steps", "5", "--stop-at", "cap", "--no-plots", "--no-progress",
           "--out", str(tmp_path / "out")]  # fmt: skip
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


def test_a_crafted_zip_is_refused_by_the_cli_and_its_code_never_runs(tmp_path):
    crafted, marker = _evil_zip(tmp_path)
    evil = json.loads(zipfile.ZipFile(crafted).read("data"))["_evil"][":serialized:"]
    assert pickle_globals(base64.b64decode(evil)) == ["io.open"]  # what pickle made of open()
    r = _benchmark("--policies", f"ppo:{crafted}", "--env", 'degree_encoding="relative"',
                   tmp_path=tmp_path)  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert f"policy 'ppo:{crafted}'" in r.stderr and "is refused" in r.stderr
    assert "'_evil'" in r.stderr and "io.open" in r.stderr and "ppo-unsafe:" in r.stderr
    assert "Traceback" not in r.stderr
    assert not marker.exists()
    with pytest.raises(ValueError, match="would import io.open"):
        PPOPolicy.load(crafted)
    assert not marker.exists()


def test_a_crafted_checkpoint_is_refused_by_resume_and_its_code_never_runs(tmp_path, capsys):
    from training import train as train_mod

    crafted, marker = _evil_zip(tmp_path)
    out = tmp_path / "runs"
    argv = ["--config", str(MODELS / "star.md"), "--resume", str(crafted), "--out",
            str(out), "--set", "vec_env.n_copies=1", "--set", "ppo.batch_size=120"]  # fmt: skip
    assert train_mod.main(argv) == 2
    err = capsys.readouterr().err
    assert "cannot be loaded for this config" in err and "would import io.open" in err
    assert not marker.exists() and not out.exists()


def test_the_opt_in_unpickles_so_the_crafted_code_does_run(tmp_path):
    # Documented as for trusted files only: it is the old path, and it runs what the zip holds.
    crafted, marker = _evil_zip(tmp_path)
    policy = PPOPolicy.load(crafted, trust_pickles=True)
    assert marker.exists()
    assert policy.name == f"ppo-unsafe:{crafted}"
    marker.unlink()
    r = _benchmark("--policies", f"ppo-unsafe:{crafted}", "--env", 'degree_encoding="relative"',
                   tmp_path=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert marker.exists()


def test_pickle_globals_reads_without_executing():
    import collections

    from gymnasium import spaces

    ok = pickle.dumps([np.arange(3.0), collections.deque([1]), spaces.Discrete(4)])
    assert {"numpy.dtype", "collections.deque", "gymnasium.spaces.discrete.Discrete"} <= set(
        pickle_globals(ok)
    )
    assert "posix.system" in pickle_globals(pickle.dumps(os.system)) or "nt.system" in (
        pickle_globals(pickle.dumps(os.system))
    )
    with pytest.raises(ValueError, match="not a well-formed pickle"):
        pickle_globals(b"\x80\x05garbage")


# ---------------------------------------------------------------------- env records
def test_line_model_under_the_relative_encoding_is_refused_naming_the_option_and_flag(tmp_path):
    spec = runner.EpisodeSpec(policy=f"ppo:{MODELS / 'line.zip'}", n=15, seed=10_000,
                              max_steps=10, stop_at="topology",
                              env_options=(("degree_encoding", "relative"),))  # fmt: skip
    expected = (
        r"degree_encoding = 'linear' \(episode: 'relative'\).*"
        r"--env 'degree_encoding=\"linear\"'"
    )
    with pytest.raises(ValueError, match=expected):
        runner.check_spec(spec)
    with pytest.raises(ValueError, match=expected):
        runner.run_episode(spec)
    with pytest.raises(ValueError, match=r"degree_encoding = 'linear' \(episode: 'relative'\)"):
        PPOPolicy.load(MODELS / "line.zip", env=parallel_env(degree_encoding="relative"))
    r = _benchmark("--policies", f"ppo:{MODELS / 'line.zip'}", "--env",
                   'degree_encoding="relative"', tmp_path=tmp_path)  # fmt: skip
    assert r.returncode == 2
    assert "degree_encoding" in r.stderr and "--env 'degree_encoding=\"linear\"'" in r.stderr


def test_each_differing_option_is_named_and_n_robots_never_is():
    spec = runner.EpisodeSpec(policy=f"ppo:{MODELS / 'star.zip'}", n=40, seed=0, max_steps=10,
                              env_options=(("degree_encoding", "linear"), ("max_neighbors", 6),
                                           ("v_max", 0.4)))  # fmt: skip
    with pytest.raises(ValueError) as err:
        runner.check_spec(spec)
    msg = str(err.value)
    for flag in ("--env 'degree_encoding=\"relative\"'", "--env 'max_neighbors=8'",
                 "--env 'v_max=0.5'"):  # fmt: skip
        assert flag in msg
    assert "n_robots" not in msg
    # At another N with the matching options it runs (n_robots is recorded, not compared).
    ok = runner.EpisodeSpec(policy=f"ppo:{MODELS / 'star.zip'}", n=40, seed=0, max_steps=10,
                            env_options=(("degree_encoding", "relative"),))  # fmt: skip
    runner.check_spec(ok)
    assert model_record(MODELS / "star.zip")["env"]["n_robots"] == 15


def test_reward_and_horizon_options_are_recorded_but_not_compared():
    from swarm_env.env.config import SwarmConfig

    env = model_record(MODELS / "coverage_cost.zip")["env"]
    assert env["op_cost"] == 0.05 and env["potential_scale"] == 20.0 and env["max_steps"] == 200
    assert set(env) == set(RECORD_OPTIONS)
    cfg = SwarmConfig(r_sense=1.5, objective="coverage", op_cost=0.01, max_steps=900)
    assert env_mismatch(env, cfg) == {}
    # r_sense is a coverage task feature: compared for coverage models only.
    star = model_record(MODELS / "star.zip")["env"]
    assert env_mismatch(star, SwarmConfig(degree_encoding="relative", r_sense=1.5)) == {}
    assert set(env_mismatch(env, SwarmConfig(objective="coverage"))) == {"r_sense"}
    assert "r_sense" in MATCH_OPTIONS


def test_a_model_of_another_env_version_is_refused(tmp_path):
    record = model_record(MODELS / "star.zip") | {"env_version": "swarm_topology_v0"}
    old = _craft(MODELS / "star.zip", tmp_path / "v0.zip", record=record)
    with pytest.raises(ValueError, match="trained in env 'swarm_topology_v0'"):
        runner.resolve_policy(f"ppo:{old}")
    with pytest.raises(ValueError, match="not 'swarm_topology_v2'.*commit eb71e65"):
        PPOPolicy.load(old, env=parallel_env(degree_encoding="relative"))
    r = _benchmark("--policies", f"ppo:{old}", tmp_path=tmp_path)
    assert r.returncode == 2 and "swarm_topology_v0" in r.stderr


def test_a_format_1_model_needs_its_side_record(tmp_path):
    # The shipped zips record only their config's options; the side file completes them.
    bare = shutil.copy(MODELS / "line.zip", tmp_path / "line.zip")
    with pytest.raises(ValueError, match='has no "model_record"'):
        model_record(bare)
    meta = {"model_record": read_card(MODELS / "line.md")["model_record"]}
    side = tmp_path / "line_meta.json"
    side.write_text(json.dumps(meta))
    assert model_record(bare)["env"] == model_record(MODELS / "line.zip")["env"]
    meta["model_record"]["env"]["lambda2_tol"] = 1e-3  # the zip records 1e-9
    side.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"contradicts.*\['lambda2_tol'\]"):
        model_record(bare)
    del meta["model_record"]["env"]["v_max"]
    meta["model_record"]["env"]["lambda2_tol"] = 1e-9
    side.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"lacks \['v_max'\]"):
        model_record(bare)


def test_safe_resume_state_equals_the_pickle_path(tmp_path):
    import torch
    from sb3_contrib import MaskablePPO

    from training.config import load_config
    from training.policy import load_checkpoint_state
    from training.vec_env import SwarmVecEnv

    cfg = load_config(MODELS / "star.md")
    venv = SwarmVecEnv(1, cfg.env)
    try:
        model = MaskablePPO("MlpPolicy", venv, policy_kwargs=cfg.ppo.policy_kwargs(), n_steps=8,
                            batch_size=40)  # fmt: skip
        load_checkpoint_state(model, MODELS / "star.zip")
    finally:
        venv.close()
    ref = MaskablePPO.load(MODELS / "star.zip", device="cpu")
    assert model.num_timesteps == ref.num_timesteps == 10_506_240
    assert model._n_updates == ref._n_updates
    for k, v in ref.policy.state_dict().items():
        assert torch.equal(model.policy.state_dict()[k], v), k
    got, want = model.policy.optimizer.state_dict(), ref.policy.optimizer.state_dict()
    assert got["state"].keys() == want["state"].keys()
    for i, s in want["state"].items():
        for k, v in s.items():
            assert torch.equal(got["state"][i][k], v), (i, k)


_SCALARS = st.one_of(
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12),
)


@settings(max_examples=200, deadline=None)
@given(
    value=st.one_of(
        _SCALARS,
        st.dictionaries(
            st.sampled_from(["r_collision", "r_repulsion", "k_repulsion"]),
            st.floats(allow_nan=False, allow_infinity=False),
        ),  # fmt: skip
    )
)
def test_the_hinted_flag_parses_back_to_the_recorded_value(value):
    # The refusal's hint is a --env flag; the benchmark must read it as the recorded value.
    import shlex

    from evaluation.benchmark import _parse_env_option
    from training.policy import mismatch_message

    msg = mismatch_message("ppo:m.zip", {"opt": (value, object())})
    words = shlex.split(msg.split("(benchmark: ")[1].rstrip(")"))
    assert words[0] == "--env"
    key, parsed = _parse_env_option(words[1])
    assert key == "opt" and parsed == value and type(parsed) is type(value)


def test_resume_refuses_a_checkpoint_of_another_env(tmp_path, capsys):
    from training import train as train_mod

    out = tmp_path / "runs"
    # star.zip (relative encoding, λ2 max) resumed under the line config (linear, λ2 min): the
    # network fits, the env does not.
    argv = ["--config", str(MODELS / "line.md"), "--resume", str(MODELS / "star.zip"),
            "--out", str(out), "--set", "vec_env.n_copies=1",
            "--set", "ppo.batch_size=120"]  # fmt: skip
    assert train_mod.main(argv) == 2
    err = capsys.readouterr().err
    assert "degree_encoding = 'relative' (episode: 'linear')" in err
    assert "--set 'env.degree_encoding=\"relative\"'" in err and "target" in err
    assert not out.exists()


def test_a_goal_conditioned_model_serves_every_target_of_its_task():
    from swarm_env.env.config import SwarmConfig
    from training.policy import env_record

    trained = env_record(SwarmConfig(objective="coverage_floor", target="random", n_robots=15))
    for c in (0.1, 0.2, 0.4):
        assert env_mismatch(trained, SwarmConfig(objective="coverage_floor", target=c)) == {}
    # Only of its own task, and only when trained on per-episode targets.
    other = env_mismatch(trained, SwarmConfig(objective="coverage", target="max"))
    assert other == {"objective": ("coverage_floor", "coverage")}
    fixed = env_record(SwarmConfig(objective="coverage_floor", target=0.1, n_robots=15))
    assert env_mismatch(fixed, SwarmConfig(objective="coverage_floor", target=0.2)) == {
        "target": (0.1, 0.2)
    }
    # The floor task reads coverage, so r_sense is compared for it as for coverage models.
    wrong_r = SwarmConfig(objective="coverage_floor", target=0.1, r_sense=1.5)
    assert set(env_mismatch(fixed, wrong_r)) == {"r_sense"}
