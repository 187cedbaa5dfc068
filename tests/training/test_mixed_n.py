"""Mixed-N training: a ``SwarmVecEnv`` of copies of different swarm sizes, ``vec_env.sizes``
and ``[[curriculum]]`` in the config, and training and resuming across sizes.

The mixed VecEnv is checked against lone reference envs (one ``parallel_env`` per copy, of its
own size and options, seeded ``seed + i`` and stepped with the same actions through the dict
API), so the row offsets, auto-resets, flags and episode statistics are observed, not assumed.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback

from swarm_env.topology_v2 import parallel_env
from training import train as train_mod
from training.config import ConfigError, TrainConfig, load_config
from training.policy import PPOPolicy, model_record
from training.vec_env import SwarmVecEnv

torch.set_num_threads(1)

CONFIGS = Path(__file__).resolve().parents[2] / "training" / "configs"
# Coverage never terminates: every episode of a copy lasts exactly its max_steps.
BASE = {"objective": "coverage"}
# Three sizes and three episode lengths: the copies end at different steps.
COPIES = [
    {"n_robots": 3, "max_steps": 4},
    {"n_robots": 6, "max_steps": 7},
    {"n_robots": 4, "max_steps": 5},
]


def random_legal(masks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return (rng.random(masks.shape) * masks).argmax(axis=1)


def stack(obs: dict, key: str) -> np.ndarray:
    return np.stack([obs[f"robot_{i}"][key] for i in range(len(obs))])


# ---------------------------------------------------------------------- the VecEnv
@pytest.mark.parametrize("n_workers", [0, 2])
def test_mixed_rows_match_lone_envs_through_auto_resets(n_workers):
    seed, k = 17, len(COPIES)
    venv = SwarmVecEnv(env_kwargs=BASE, copy_kwargs=COPIES, seed=seed, n_workers=n_workers)
    sizes = [c["n_robots"] for c in COPIES]
    starts = np.concatenate([[0], np.cumsum(sizes)])
    assert venv.sizes == tuple(sizes) and venv.n_robots is None and venv.n_copies == k
    assert venv.num_envs == sum(sizes) and venv.row_starts.tolist() == starts.tolist()
    assert venv.first_rows.tolist() == starts[:-1].tolist()
    assert venv.copy_of_row.tolist() == [c for c, n in enumerate(sizes) for _ in range(n)]
    refs = [parallel_env(**BASE, **kw) for kw in COPIES]
    ref_obs = [r.reset(seed=seed + i)[0] for i, r in enumerate(refs)]
    obs = venv.reset()
    rng = np.random.default_rng(3)
    ends = [0] * k
    episodes = [0] * k
    steps = 3 * max(c["max_steps"] for c in COPIES) + 2
    for t in range(1, steps + 1):
        masks = venv.action_masks()
        for c in range(k):
            rows = slice(starts[c], starts[c + 1])
            np.testing.assert_array_equal(obs[rows], stack(ref_obs[c], "observation"))
            np.testing.assert_array_equal(masks[rows], stack(ref_obs[c], "action_mask") == 1)
        actions = random_legal(masks, rng)
        obs, rewards, dones, infos = venv.step(actions)
        for c, ref in enumerate(refs):
            rows = slice(starts[c], starts[c + 1])
            n = sizes[c]
            o, r, te, tr, _ = ref.step({f"robot_{i}": int(a) for i, a in enumerate(actions[rows])})
            np.testing.assert_array_equal(
                rewards[rows], np.float32([r[f"robot_{i}"] for i in range(n)])
            )
            ended = not ref.agents
            assert ended == (t % COPIES[c]["max_steps"] == 0)  # each copy on its own clock
            assert dones[rows].tolist() == [ended] * n
            for i in range(n):
                inf = infos[starts[c] + i]
                if ended:
                    np.testing.assert_array_equal(
                        inf["terminal_observation"], o[f"robot_{i}"]["observation"]
                    )
                    assert inf["TimeLimit.truncated"] is True  # coverage: truncation only
                else:
                    assert "terminal_observation" not in inf
                # Episode statistics once per copy, on its first row only.
                assert ("episode" in inf) is (ended and i == 0)
            if ended:
                ends[c] += 1
                ep = infos[starts[c]]["episode"]
                assert ep["l"] == COPIES[c]["max_steps"] and infos[starts[c]]["is_success"] is False
                o, _ = ref.reset()  # the copy's own stream, unseeded
            episodes[c] += sum("episode" in inf for inf in infos[rows])
            ref_obs[c] = o
    assert ends == [steps // c["max_steps"] for c in COPIES] == episodes
    assert len(set(ends)) > 1  # the copies really ended at different times
    # get_attr / env_method: a row's copy, each copy called once.
    assert venv.get_attr("n") == [n for n in sizes for _ in range(n)]
    states = venv.env_method("state", indices=[0, 1, starts[1], starts[2] + 1])
    assert states[0] is states[1] and states[1] is not states[2]
    for row, c in ((0, 0), (starts[1], 1), (starts[2] + 1, 2)):  # the copy's own state
        np.testing.assert_array_equal(venv.env_method("state", indices=[row])[0], refs[c].state())
    np.testing.assert_array_equal(states[3], refs[2].state())
    venv.close()


def test_sizes_shorthand_seeds_each_copy_as_a_lone_env():
    seed, sizes = 5, [4, 9, 4]
    venv = SwarmVecEnv(env_kwargs={"max_steps": 6}, sizes=sizes)
    again = SwarmVecEnv(env_kwargs={"max_steps": 6}, sizes=sizes, seed=seed)
    assert venv.seed(seed) == [seed + c for c, n in enumerate(sizes) for _ in range(n)]
    o1, o2 = venv.reset(), again.reset()
    np.testing.assert_array_equal(o1, o2)
    for c, n in enumerate(sizes):
        ref, _ = parallel_env(n_robots=n, max_steps=6).reset(seed=seed + c)
        np.testing.assert_array_equal(o1[venv.row_starts[c] : venv.row_starts[c + 1]],
                                      stack(ref, "observation"))  # fmt: skip
    # The two copies of 4 robots are seeded apart (never clones).
    assert not np.array_equal(o1[:4], o1[13:17])
    rng = np.random.default_rng(0)
    for _ in range(15):  # through automatic resets
        a = random_legal(venv.action_masks(), rng)
        r1, r2 = venv.step(a), again.step(a)
        for x, y in zip(r1[:3], r2[:3], strict=True):
            np.testing.assert_array_equal(x, y)
    other = SwarmVecEnv(env_kwargs={"max_steps": 6}, sizes=sizes, seed=seed + 1)
    assert not np.array_equal(other.reset()[:4], o1[:4])
    for v in (venv, again, other):
        v.close()


def test_single_n_keeps_its_layout():
    venv = SwarmVecEnv(3, {"n_robots": 4})
    assert venv.n_robots == 4 and venv.sizes == (4, 4, 4)
    assert venv.row_starts.tolist() == [0, 4, 8, 12] and venv.copy_of_row.tolist() == [
        r // 4 for r in range(12)
    ]
    venv.close()
    assert SwarmVecEnv(env_kwargs={"n_robots": 4}).n_copies == 1


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (
            {"copy_kwargs": [{"n_robots": 4}, {"n_robots": 6, "max_neighbors": 6}]},
            ValueError,
            r"copies 0 and 1 have different spaces.*max_neighbors = 8 vs 6",
        ),
        # Above MAX_SUPPORTED_ROBOTS the observation bounds grow with N.
        (
            {"sizes": [4, 5, 1001]},
            ValueError,
            r"copies 0 and 2 have different spaces.*: they differ in n_robots = 4 vs 1001;",
        ),
        ({"sizes": [4, 5], "copy_kwargs": [{}, {}]}, ValueError, "sizes or copy_kwargs"),
        ({"n_copies": 3, "sizes": [4, 5]}, ValueError, r"n_copies = 3 contradicts sizes"),
        ({"sizes": []}, ValueError, "sizes is empty"),
        ({"sizes": [4, 5.5]}, TypeError, r"sizes\[1\]"),
        ({"sizes": 4}, TypeError, "sequence of swarm sizes"),
        ({"copy_kwargs": [4]}, TypeError, r"copy_kwargs\[0\] must be a mapping"),
        ({"sizes": [4, 1]}, ValueError, "n_robots"),  # the env's own message
        ({"sizes": [4, 5], "n_workers": 3}, ValueError, "n_workers"),
    ],
)
@pytest.mark.filterwarnings("ignore:n_robots = 1001 is outside the supported range")
def test_mixed_vec_env_refuses_bad_copies(kwargs, error, match):
    with pytest.raises(error, match=match):
        SwarmVecEnv(**kwargs)


# ---------------------------------------------------------------------- configs
def mixed_data(out: Path, **extra) -> dict:
    data = {
        "seed": 0,
        "timesteps": 2400,
        "env": {"max_steps": 20, "objective": "coverage"},
        "vec_env": {"sizes": [3, 5, 4]},
        "ppo": {"n_steps": 50, "batch_size": 200, "n_epochs": 1, "net_arch": [16]},
        "run": {"out": str(out), "name": "mixed", "progress_bar": False, "checkpoint_freq": 0},
    }
    return data | extra


def test_mixed_config_resolves_and_round_trips():
    cfg = load_config(data=mixed_data(Path("runs")))
    assert cfg.vec_env.n_copies == 3 and cfg.vec_env.sizes == (3, 5, 4)
    assert cfg.n_envs == 12 and cfg.rollout_size == 600 and cfg.trained_sizes == [3, 4, 5]
    assert len(cfg.stages) == 1 and cfg.stages[0].sizes == (3, 5, 4)
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_three_stage_curriculum_resolves():
    cur = load_config(
        data=mixed_data(
            Path("runs"),
            curriculum=[{"n_robots": 4, "until": 1000}, {"sizes": [6, 6], "until": 2000}, {}],
        )
    )
    assert [(s.index, s.start, s.end, s.sizes) for s in cur.stages] == [
        (0, 0, 1000, (4, 4, 4)),
        (1, 1000, 2000, (6, 6)),
        (2, 2000, 2400, (3, 5, 4)),  # no layout key: the [vec_env] layout
    ]
    assert cur.trained_sizes == [3, 4, 5, 6]
    assert cur.stage_at(0).index == 0 and cur.stage_at(1000).index == 1
    assert cur.stage_at(2399).index == 2 and cur.stage_at(10**9).index == 2
    assert TrainConfig.from_dict(json.loads(json.dumps(cur.to_dict()))) == cur


@pytest.mark.parametrize(
    ("extra", "overrides", "match"),
    [
        ({}, ["env.n_robots=15"], r"env\.n_robots = 15 and vec_env\.sizes = \[3, 5, 4\]"),
        ({}, ["vec_env.n_copies=4"], r"vec_env\.n_copies = 4 contradicts vec_env\.sizes"),
        ({}, ["vec_env.sizes=[]"], r"vec_env\.sizes must be a non-empty list"),
        ({}, ["vec_env.sizes=[3, 1]"], r"vec_env\.sizes\[1\] = 1 is invalid: must be >= 2"),
        ({}, ["vec_env.sizes=[3, 4.5]"], r"vec_env\.sizes\[1\] must be an integer"),
        ({}, ["vec_env.n_workers=4"], r"vec_env\.n_workers = 4 .*<= vec_env\.n_copies \(3\)"),
        ({}, ["ppo.batch_size=601"], r"ppo\.n_steps \* sum\(vec_env\.sizes\) = 50 \* 12 = 600"),
        (
            {"curriculum": [{"n_robots": 5, "until": 1000}, {}]},
            [],
            r"curriculum\[0\]\.n_robots = 5 does not divide the 12 rows .*sizes \[3, 5, 4\]",
        ),
        (
            {"curriculum": [{"sizes": [6, 7], "until": 1000}, {}]},
            [],
            r"curriculum\[0\]\.sizes = \[6, 7\] has 13 rows, the \[vec_env\] layout .* has 12",
        ),
        ({"curriculum": [{"n_robots": 4}, {}]}, [], r"curriculum\[0\]\.until is missing"),
        (
            {"curriculum": [{"n_robots": 4, "until": 100}, {"until": 2400}]},
            [],
            r"curriculum\[1\]\.until = 2400: the last stage runs to timesteps",
        ),
        (
            {"curriculum": [{"until": 500}, {"until": 500}, {}]},
            [],
            r"curriculum\[1\]\.until = 500 is invalid: must be > the previous stage's until",
        ),
        (
            {"curriculum": [{"until": 2400}, {}]},
            [],
            r"curriculum\[0\]\.until = 2400 is invalid: must be < timesteps \(2400\)",
        ),
        (
            {"curriculum": [{"n_robotz": 4, "until": 9}, {}]},
            [],
            r"curriculum\[0\]\.n_robotz.*did you mean 'n_robots'",
        ),
        (
            {"curriculum": [{"n_robots": 4, "sizes": [4, 4, 4], "until": 9}, {}]},
            [],
            r"curriculum\[0\]: give n_robots or sizes, not both",
        ),
        ({"curriculum": [3]}, [], r"curriculum\[0\] must be a table"),
        ({"curriculum": 3}, [], r"curriculum must be a list of tables"),
        (
            {
                "curriculum": [{"sizes": [6, 6], "until": 9}, {}],
                "vec_env": {"sizes": [3, 5, 4], "n_workers": 3},
            },  # fmt: skip
            [],
            r"vec_env\.n_workers = 3 is invalid: curriculum\[0\] has only 2 copies",
        ),
    ],
)
def test_mixed_config_errors_name_the_fault(extra, overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_config(data=mixed_data(Path("runs"), **extra), overrides=overrides)


def test_shipped_mixed_config_validates():
    cfg = load_config(CONFIGS / "star_mixed.toml")
    star = load_config(CONFIGS / "star.toml")
    assert cfg.run.name == "star_mixed" and "n_robots" not in cfg.env
    assert set(cfg.vec_env.sizes) == {8, 15, 30}
    assert cfg.rollout_size % cfg.ppo.batch_size == 0 and cfg.timesteps % cfg.rollout_size == 0
    # The star task as star.toml, at several sizes.
    assert {k: v for k, v in star.env.items() if k != "n_robots"} == cfg.env
    assert abs(cfg.timesteps - star.timesteps) <= cfg.rollout_size  # the same budget


# ---------------------------------------------------------------------- training
class Watch(BaseCallback):
    """Records, at every vec step, the frame count, the VecEnv's sizes and the illegal
    operations of every copy (team counter ``ops_illegal``, on each copy's first row)."""

    def __init__(self) -> None:
        super().__init__()
        self.sizes: list[tuple[int, tuple[int, ...]]] = []
        self.illegal = 0
        self.buffers: set[tuple[int, ...]] = set()

    def _on_step(self) -> bool:
        venv = self.training_env
        infos = self.locals["infos"]
        self.sizes.append((self.num_timesteps, venv.sizes))
        self.illegal += sum(int(infos[r]["ops_illegal"]) for r in venv.first_rows)
        self.buffers.add(self.model.rollout_buffer.observations.shape)
        return True


def read_episodes(run_dir: Path) -> list[dict]:
    with (run_dir / "episodes.csv").open() as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def mixed_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mixed")
    watch = Watch()
    res = train_mod.train(load_config(data=mixed_data(out)), callbacks=[watch])
    return res, watch


def test_maskable_ppo_trains_on_mixed_n_without_illegal_actions(mixed_run):
    res, watch = mixed_run
    assert res.timesteps == 2400 and res.frames == 2400 and not res.interrupted
    assert len(watch.sizes) == 2400 // 12 and {s for _, s in watch.sizes} == {(3, 5, 4)}
    assert watch.illegal == 0  # the masks reach the policy for every row of every size
    assert watch.buffers == {(50, 12, 336)}  # n_steps x rows x obs
    rows = read_episodes(res.run_dir)
    # 200 vec steps / 20 steps per episode = 10 episodes per copy, once per copy.
    assert len(rows) == 30
    assert {(int(r["copy"]), int(r["n_robots"])) for r in rows} == {(0, 3), (1, 5), (2, 4)}
    summary = json.loads((res.run_dir / "summary.json").read_text())
    assert summary["sizes"] == [3, 4, 5]
    assert summary["stages"] == [
        {"stage": 0, "sizes": [3, 5, 4], "start_timesteps": 0, "end_timesteps": 2400,
         "wall_s": summary["stages"][0]["wall_s"]}
    ]  # fmt: skip


def test_mixed_model_records_its_sizes_and_runs_at_any_n(mixed_run):
    res, _ = mixed_run
    record = model_record(res.model_path)
    assert record["sizes"] == [3, 4, 5] and record["env"]["n_robots"] == 5  # the largest
    assert "stage" not in record  # no curriculum
    policy = PPOPolicy.load(res.model_path)
    for n in (3, 7, 40):  # trained sizes and others: n_robots is never compared
        env = parallel_env(n_robots=n, max_steps=20, objective="coverage")
        policy.check_env(env)
        obs, _ = env.reset(seed=1)
        actions = policy.act(obs)
        assert all(obs[a]["action_mask"][actions[a]] == 1 for a in env.agents)


def curriculum_data(out: Path) -> dict:
    return mixed_data(
        out,
        timesteps=3000,
        # 12 rows in each stage: 3 copies of 4, then 6 and 6.
        curriculum=[{"n_robots": 4, "until": 1000}, {"sizes": [6, 6]}],
        run={"out": str(out), "name": "cur", "progress_bar": False, "checkpoint_freq": 600},
    )


@pytest.fixture(scope="module")
def curriculum_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("curriculum")
    watch = Watch()
    res = train_mod.train(load_config(data=curriculum_data(out)), callbacks=[watch])
    return res, watch


def test_curriculum_runs_each_stage_and_the_frames_add_up(curriculum_run):
    res, watch = curriculum_run
    assert res.timesteps == 3000 and res.frames == 3000
    # Stage 0 trains whole rollouts (600 frames) until it has >= 1000 frames: 1200.
    seen = [(t, s) for t, s in watch.sizes]
    assert [t for t, _ in seen] == list(range(12, 3001, 12))  # no frame lost or repeated
    assert {s for t, s in seen if t <= 1200} == {(4, 4, 4)}
    assert {s for t, s in seen if t > 1200} == {(6, 6)}
    assert watch.illegal == 0 and watch.buffers == {(50, 12, 336)}
    summary = json.loads((res.run_dir / "summary.json").read_text())
    stages = [(s["stage"], s["sizes"], s["start_timesteps"], s["end_timesteps"])
              for s in summary["stages"]]  # fmt: skip
    assert stages == [(0, [4, 4, 4], 0, 1200), (1, [6, 6], 1200, 3000)]
    assert summary["sizes"] == [4, 6] and summary["timesteps"] == 3000
    # Episodes of both stages, with the size of the copy that played them.
    sizes_by_stage = {
        (int(r["timesteps"]) > 1200, int(r["n_robots"])) for r in read_episodes(res.run_dir)
    }
    assert sizes_by_stage == {(False, 4), (True, 6)}
    with (res.run_dir / "progress.csv").open() as f:
        logged = [int(float(r["curriculum/stage"])) for r in csv.DictReader(f)]
    assert logged == [0, 0, 1, 1, 1]  # one row per rollout
    # Each checkpoint says the stage it was saved in.
    ckpts = res.run_dir / "checkpoints"
    for frames, stage in ((600, 0), (1200, 0), (1800, 1), (3000, 1)):
        rec = model_record(ckpts / f"model_{frames}_steps.zip")
        assert rec["stage"]["index"] == stage and rec["stage"]["of"] == 2, frames
        assert rec["sizes"] == [4, 6]
    assert model_record(res.model_path)["stage"] == {
        "index": 1, "of": 2, "sizes": [6, 6], "until": 3000,
    }  # fmt: skip


@pytest.mark.parametrize(("frames", "first_stage"), [(600, 0), (1800, 1)])
def test_resume_mid_curriculum_continues_in_the_checkpoints_stage(
    curriculum_run, frames, first_stage
):
    res, _ = curriculum_run
    ckpt = res.run_dir / "checkpoints" / f"model_{frames}_steps.zip"
    assert train_mod.main(["--resume", str(ckpt), "--name", f"cur-from-{frames}"]) == 0
    (run,) = res.run_dir.parent.glob(f"cur-from-{frames}-resume-*")
    summary = json.loads((run / "summary.json").read_text())
    assert summary["timesteps"] == 3000 and summary["frames_this_run"] == 3000 - frames
    got = [(s["stage"], s["start_timesteps"], s["end_timesteps"]) for s in summary["stages"]]
    want = [(0, 600, 1200), (1, 1200, 3000)] if first_stage == 0 else [(1, 1800, 3000)]
    assert got == want


def test_resume_a_model_of_15_robots_at_30(tmp_path):
    data = {
        "seed": 0,
        "timesteps": 1500,
        "env": {"n_robots": 15, "max_steps": 20, "objective": "coverage"},
        "vec_env": {"n_copies": 1},
        "ppo": {"n_steps": 50, "batch_size": 250, "n_epochs": 1, "net_arch": [16]},
        "run": {"out": str(tmp_path), "name": "n15", "progress_bar": False, "checkpoint_freq": 750},
    }
    src = tmp_path / "n15.json"
    src.write_text(json.dumps(data))
    assert train_mod.main(["--config", str(src)]) == 0
    (run15,) = tmp_path.glob("n15-*")
    ckpt = run15 / "checkpoints" / "model_750_steps.zip"
    # 30 rows: one rollout of 1500 frames after the checkpoint's 750.
    argv = ["--resume", str(ckpt), "--set", "env.n_robots=30", "--timesteps", "2250"]
    assert train_mod.main(argv) == 0
    (run30,) = tmp_path.glob("n15-resume-*")
    assert json.loads((run30 / "config.json").read_text())["env"]["n_robots"] == 30
    summary = json.loads((run30 / "summary.json").read_text())
    assert summary["timesteps"] == 2250 and summary["frames_this_run"] == 1500
    assert summary["sizes"] == [30]
    episodes = read_episodes(run30)
    assert {r["n_robots"] for r in episodes if int(r["timesteps"]) > 750} == {"30"}
    assert {r["n_robots"] for r in episodes if int(r["timesteps"]) <= 750} == {"15"}
    assert model_record(run30 / "model.zip")["env"]["n_robots"] == 30


def test_evaluate_team_counts_each_copy_episode_once_at_mixed_n():
    from training.evaluate import evaluate_team

    class Idle:
        def predict(
            self, obs, state=None, episode_start=None, deterministic=True, action_masks=None
        ):
            return np.zeros(len(obs), dtype=np.int64), None

    # Coverage never terminates: every episode lasts its copy's max_steps.
    copies = [{"n_robots": 3, "max_steps": 3}, {"n_robots": 5, "max_steps": 5}]
    venv = SwarmVecEnv(env_kwargs=BASE, copy_kwargs=copies, seed=0)
    ev = evaluate_team(Idle(), venv, n_episodes=4)
    assert sorted(ev.lengths.tolist()) == [3, 3, 5, 5]  # two per copy, never once per robot
    venv.close()
