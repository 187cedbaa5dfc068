"""Deterministic waits: :class:`training.policy.UnwaitPPOPolicy` on a tree where ``star.zip``'s
argmax policy waits forever (N = 60, development seed 20040: every robot plays the no-op with
operations legal, nothing pending).

* ``PPOPolicy`` never reaches the star there, and it stalls in a team-wide wait;
* ``ppo-unwait`` reaches it, acting exactly as ``PPOPolicy`` until its first wait is broken;
* an episode is reproducible from its seed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from evaluation import runner
from swarm_env.topology_v2 import parallel_env
from training.policy import PPOPolicy, UnwaitPPOPolicy

STAR = Path(__file__).resolve().parents[2] / "models" / "star.zip"
N, SEED, CAP = 60, 20040, 300


@pytest.fixture(scope="module")
def base() -> PPOPolicy:
    return PPOPolicy.load(STAR)  # the safe path: nothing is unpickled


def _env():
    # The benchmark's star env for this model (runner.env_options_for("star") + its record).
    return parallel_env(n_robots=N, max_steps=CAP, objective="lambda2", target="max",
                        degree_encoding="relative")  # fmt: skip


def _run(policy, *, shadow: PPOPolicy | None = None):
    """Run to termination or the cap. Returns (terminated step or None, actions per step,
    shadow agreement per step: whether ``shadow`` would have acted the same, idle count per
    step)."""
    env = _env()
    obs, _ = env.reset(seed=SEED)
    policy.reset(SEED)
    trace, agree, idle = [], [], []
    for step in range(1, CAP + 1):
        actions = policy.act(obs)
        trace.append(actions)
        idle.append(policy.idle_steps)
        if shadow is not None:
            agree.append(shadow.act(obs) == actions)
        obs, _, terms, _, _ = env.step(actions)
        if any(terms.values()):  # the target is met and nothing is pending
            return step, trace, agree, idle
    return None, trace, agree, idle


def test_the_argmax_policy_stalls_in_a_team_wide_wait(base: PPOPolicy) -> None:
    never = UnwaitPPOPolicy(base, wait=10**9)  # counts idle steps, never acts on them
    done, _, agree, _ = _run(never, shadow=base)
    assert done is None
    assert all(agree)  # it is PPOPolicy
    # The last ~100+ steps: nobody locked, every argmax the no-op, some operation legal.
    assert never.idle_steps >= 100
    assert never.unwaits == 0


def test_unwait_reaches_the_star_and_matches_the_argmax_until_its_first_wait(
    base: PPOPolicy,
) -> None:
    policy = UnwaitPPOPolicy(base, wait=3)
    done, trace, agree, idle = _run(policy, shadow=base)
    assert done is not None and done < CAP
    assert policy.unwaits >= 1
    first = agree.index(False)  # the first step whose actions differ from PPOPolicy's
    # Only a wait of 3 idle steps lets it differ: before, it is PPOPolicy.
    assert idle[first] >= 3 and idle[first - 1] == idle[first] - 1
    # It differs by robots taking an operation instead of the argmax no-op.
    assert any(a != 0 for a in trace[first].values())


def test_an_unwait_episode_is_reproducible_from_its_seed(base: PPOPolicy) -> None:
    a = _run(UnwaitPPOPolicy(base))
    b = _run(UnwaitPPOPolicy(base))
    assert a[0] is not None
    assert a[0] == b[0] and a[1] == b[1]


def test_the_benchmark_spec_builds_it(base: PPOPolicy) -> None:
    entry, arg = runner.resolve_policy(f"ppo-unwait:{STAR}")
    assert entry.target_kind({}) == "star"
    policy = entry.make(None)
    assert isinstance(policy, UnwaitPPOPolicy)
    assert policy.name == f"ppo-unwait:{STAR}"
    assert (policy.wait, policy.p) == (3, 0.5)


@pytest.mark.parametrize(("kw", "word"), [({"wait": 0}, "wait"), ({"wait": 1.5}, "wait"),
                                          ({"p": 0.0}, "p"), ({"p": 1.5}, "p")])  # fmt: skip
def test_bad_parameters_raise_naming_them(base: PPOPolicy, kw, word) -> None:
    with pytest.raises(ValueError, match=rf"^{word} must"):
        UnwaitPPOPolicy(base, **kw)


def test_no_wait_no_change_on_a_tree_it_solves(base: PPOPolicy) -> None:
    # A tree without a wait (N = 60, seed 20000): the same steps as PPOPolicy.
    env_a, env_b = _env(), _env()
    oa, _ = env_a.reset(seed=20000)
    ob, _ = env_b.reset(seed=20000)
    u = UnwaitPPOPolicy(base)
    u.reset(20000)
    for _ in range(CAP):
        xa, xb = base.act(oa), u.act(ob)
        assert xa == xb
        oa, _, ta, _, _ = env_a.step(xa)
        ob, _, tb, _, _ = env_b.step(xb)
        assert np.array_equal(env_a.positions, env_b.positions)
        if any(ta.values()):
            break
    assert any(ta.values()) and any(tb.values())
    assert u.unwaits == 0


# ---------------------------------------------------------------------- back-off after aborts
class _Scripted:
    """A stand-in for PPOPolicy: every robot's most probable action is ``want``; the
    observation rows are whatever the test passes (only the own scalars are read)."""

    name = "ppo:scripted"

    def __init__(self, want: int, n_actions: int = 8) -> None:
        self.want, self.n_actions = want, n_actions

    def probabilities(self, observations):
        import torch

        agents = list(observations)
        obs = np.stack([observations[a]["observation"] for a in agents])
        masks = np.stack([observations[a]["action_mask"] for a in agents]).astype(bool)
        probs = np.full((len(agents), self.n_actions), 0.01)
        probs[:, self.want] = 1.0
        return agents, obs, masks, torch.as_tensor(probs / probs.sum(1, keepdims=True))


def _own(degree: float, locked: bool) -> dict:
    from swarm_env.env.observations import ObservationLayout

    own = ObservationLayout(2, 0)
    vec = np.zeros(16, np.float32)
    vec[own.slice("self_degree").start] = degree
    vec[own.slice("self_locked").start] = float(locked)
    return {"robot_0": {"observation": vec, "action_mask": np.ones(8, np.int8)}}


def test_backoff_waits_after_an_abort_and_only_then():
    # free -> request; locked (accepted); free with the same degree = an abort: the robot plays
    # the no-op for 1..B steps, then requests again. A commit (another degree) costs no wait.
    B = 4
    for seed in range(20):
        u = UnwaitPPOPolicy(_Scripted(want=5), backoff=B)
        u.reset(seed)
        assert u.act(_own(0.5, False)) == {"robot_0": 5}
        u.act(_own(0.5, True))  # accepted: locked while pending
        waits = 0
        while u.act(_own(0.5, False)) == {"robot_0": 0}:
            waits += 1
        assert 1 <= waits <= B and u.backoffs == 1
        u.act(_own(0.5, True))
        assert u.act(_own(0.25, False)) == {"robot_0": 5}  # committed: no back-off
        assert u.backoffs == 1
    # A refused request (never locked) is forgotten, and backoff = 0 never waits.
    u = UnwaitPPOPolicy(_Scripted(want=5), backoff=B)
    u.reset(0)
    assert [u.act(_own(0.5, False))["robot_0"] for _ in range(5)] == [5] * 5
    plain = UnwaitPPOPolicy(_Scripted(want=5))
    plain.reset(0)
    seq = [(0.5, False), (0.5, True), (0.5, False), (0.5, False)]
    assert [plain.act(_own(d, lk))["robot_0"] for d, lk in seq] == [5, 5, 5, 5]
    with pytest.raises(ValueError, match="^backoff must"):
        UnwaitPPOPolicy(_Scripted(want=5), backoff=-1)


def test_the_backoff_spec_builds_it(base: PPOPolicy) -> None:
    entry, _ = runner.resolve_policy(f"ppo-unwait-backoff:{STAR}")
    policy = entry.make(None)
    assert isinstance(policy, UnwaitPPOPolicy) and policy.backoff == 10
    assert policy.name == f"ppo-unwait-backoff:{STAR}"
