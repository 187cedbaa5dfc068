"""Registry ids, presets and overrides; idempotent registration; the versioned module's wrappers."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import pettingzoo
import pytest
from pettingzoo.env_registry.exceptions import NameNotFound, VersionNotFound
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import AssertOutOfBoundsWrapper, OrderEnforcingWrapper

import swarm_env
from swarm_env import registry, topology_v2
from swarm_env.env.parallel_env import SwarmEnv
from swarm_env.registry import ENV_IDS, PRESETS, paper_distances, paper_preset

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_id_makes_a_parallel_env_with_its_preset(env_id: str) -> None:
    env = pettingzoo.make("parallel", env_id)
    assert isinstance(env, SwarmEnv)
    for key, value in PRESETS[env_id].items():
        assert getattr(env.config, key) == value
    obs, _ = env.reset(seed=0)
    assert set(obs) == set(env.possible_agents)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_id_makes_a_wrapped_aec_env(env_id: str) -> None:
    env = pettingzoo.make("aec", env_id, n_robots=4)
    assert isinstance(env, OrderEnforcingWrapper)
    env.reset(seed=1)
    assert env.agent_selection == "robot_0"
    assert env.unwrapped.config.n_robots == 4


def test_presets() -> None:
    star = pettingzoo.make("parallel", "SwarmTopo/Star-v2").config
    line = pettingzoo.make("parallel", "SwarmTopo/Line-v2").config
    cover = pettingzoo.make("parallel", "SwarmTopo/Coverage-v2").config
    topo = pettingzoo.make("parallel", "SwarmTopo/Topology-v2").config
    assert (star.objective, star.target) == ("lambda2", "max")
    assert (line.objective, line.target) == ("lambda2", "min")
    assert (cover.objective, cover.target) == ("coverage", "max")
    assert topo == swarm_env.SwarmConfig()


def test_kwargs_set_other_options_but_not_the_preset() -> None:
    env = pettingzoo.make("parallel", "SwarmTopo/Star-v2", n_robots=30, max_steps=7)
    assert len(env.possible_agents) == 30 and env.config.target == "max"
    assert env.config.max_steps == 7
    with pytest.raises(ValueError, match=r"^SwarmTopo/Star-v2 fixes target = 'max'; got target"):
        pettingzoo.make("parallel", "SwarmTopo/Star-v2", target="min")
    # A refused override leaves the registered preset as it was.
    assert pettingzoo.make("parallel", "SwarmTopo/Star-v2").config.target == "max"


def test_bad_override_names_the_field() -> None:
    with pytest.raises(ValueError, match="n_robots"):
        pettingzoo.make("parallel", "SwarmTopo/Star-v2", n_robots=1)


@pytest.mark.parametrize(
    ("n", "expected"),
    [
        (15, (2.5, 1.0, 1.5)),
        (30, (5.0, 2.0, 3.0)),
        (60, (10.0, 4.0, 6.0)),
        (45, (7.5, 3.0, 4.5)),
        (4, (2.5, 1.0, 1.5)),  # below 15 robots the 15-robot distances are kept
    ],
)
def test_paper_distances(n: int, expected: tuple[float, float, float]) -> None:
    d = paper_distances(n)
    assert (d["R_range"], d["R_transfer"], d["R_mission"]) == pytest.approx(expected)


@pytest.mark.parametrize("bad", [1, 0, 2.5, True, "15"])
def test_paper_distances_rejects_bad_n(bad: object) -> None:
    with pytest.raises(ValueError, match="n must be an integer"):
        paper_distances(bad)  # type: ignore[arg-type]


def test_star_scaled_scales_with_n_and_fixes_its_distances() -> None:
    cfg = pettingzoo.make("parallel", "SwarmTopo/StarScaled-v2", n_robots=30).config
    assert (cfg.R_range, cfg.R_transfer, cfg.R_mission) == (5.0, 2.0, 3.0)
    assert (cfg.objective, cfg.target) == ("lambda2", "max")
    cfg = pettingzoo.make("parallel", "SwarmTopo/StarScaled-v2").config
    assert (cfg.R_range, cfg.R_transfer, cfg.R_mission) == (2.5, 1.0, 1.5)
    with pytest.raises(ValueError, match=r"StarScaled-v2 fixes R_range = 10\.0 .*got R_range = 12"):
        pettingzoo.make("parallel", "SwarmTopo/StarScaled-v2", n_robots=60, R_range=12.0)
    aec = pettingzoo.make("aec", "SwarmTopo/StarScaled-v2", n_robots=30)
    assert aec.unwrapped.config.R_range == 5.0


@pytest.mark.parametrize("n", [2, 15, 30, 120])
def test_star_scaled_scales_op_timeout_but_not_the_robots(n: int) -> None:
    s = max(n, 15) / 15
    cfg = pettingzoo.make("parallel", "SwarmTopo/StarScaled-v2", n_robots=n).config
    assert cfg.op_timeout == pytest.approx(10.0 * s)
    w = cfg.world_params()
    assert (w.r_collision, w.r_repulsion, w.pair_skin) == (0.25, 0.4, 0.5)
    # The commit margin is a fraction of the range, so it scales.
    assert w.commit_margin == pytest.approx(0.05 * 2.5 * s)
    # At 15 robots the preset is the plain default configuration.
    if n <= 15:
        default = pettingzoo.make("parallel", "SwarmTopo/Star-v2", n_robots=n).config
        assert cfg.world_params() == default.world_params()
        assert cfg.op_timeout == default.op_timeout
    assert paper_preset(n)["R_range"] == paper_distances(n)["R_range"]


def test_registration_is_idempotent() -> None:
    before_par = dict(pettingzoo.parallel_registry)
    before_aec = dict(pettingzoo.aec_registry)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an override would warn
        registry.register_envs()
        importlib.reload(registry)
        importlib.reload(swarm_env)
    assert dict(pettingzoo.parallel_registry) == before_par
    assert dict(pettingzoo.aec_registry) == before_aec
    for env_id in ENV_IDS:
        assert env_id in pettingzoo.parallel_registry and env_id in pettingzoo.aec_registry


def test_unknown_ids_raise_registry_errors() -> None:
    with pytest.raises(NameNotFound):
        pettingzoo.make("parallel", "SwarmTopo/Nope-v2")
    with pytest.raises(VersionNotFound, match="v2"):
        pettingzoo.make("parallel", "SwarmTopo/Star-v9")


def test_v1_ids_are_refused_naming_v2() -> None:
    # v1 is reproducible from commit 66409c7 only (docs/CHANGELOG.md); this checkout says so.
    with pytest.raises(VersionNotFound, match="Available version: v2"):
        pettingzoo.make("parallel", "SwarmTopo/Star-v1")
    with (
        pytest.warns(DeprecationWarning, match="out of date"),
        pytest.raises(gymnasium.error.DeprecatedEnv, match="SwarmTopo/Star-v2"),
    ):
        gymnasium.make("SwarmTopo/Star-v1")


def test_unversioned_id_resolves_to_v2() -> None:
    assert isinstance(pettingzoo.make("parallel", "SwarmTopo/Line"), SwarmEnv)


def test_import_registers_and_stays_light() -> None:
    code = (
        "import sys, pettingzoo, swarm_env\n"
        "assert 'SwarmTopo/Star-v2' in pettingzoo.parallel_registry\n"
        "heavy = ('matplotlib', 'torch', 'stable_baselines3', 'numba', 'scipy')\n"
        "heavy = [m for m in heavy if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "assert 'swarm_env.env.parallel_env' not in sys.modules\n"
        "assert isinstance(swarm_env.__version__, str)\n"
        "swarm_env.topology_v2.parallel_env\n"
        "assert 'matplotlib' not in sys.modules\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO, env=env, timeout=120)


def test_package_exports() -> None:
    assert swarm_env.topology_v2 is topology_v2
    # The unversioned aliases still work but warn, naming the versioned constructor.
    aliases = [("parallel_env", "parallel_env"), ("aec_env", "env"), ("raw_env", "raw_env")]
    for alias, name in aliases:
        with pytest.warns(DeprecationWarning, match=rf"swarm_env\.topology_v2\.{name}\("):
            assert getattr(swarm_env, alias) is getattr(topology_v2, name)
    assert "parallel_env" not in swarm_env.__all__
    assert swarm_env.SwarmConfig().n_robots == 15
    assert swarm_env.env.__name__ == "swarm_env.env"  # the subpackage keeps its name
    with pytest.raises(AttributeError, match="no attribute"):
        swarm_env.does_not_exist  # noqa: B018


def test_versioned_module_wrappers() -> None:
    raw = topology_v2.raw_env(n_robots=4)
    assert isinstance(raw, parallel_to_aec_wrapper)
    wrapped = topology_v2.env(n_robots=4)
    assert isinstance(wrapped, OrderEnforcingWrapper)
    assert isinstance(wrapped.env, AssertOutOfBoundsWrapper)
    assert wrapped.metadata["name"] == "swarm_topology_v2"
    par = topology_v2.parallel_env(n_robots=4)
    assert isinstance(par, SwarmEnv) and par.metadata["is_parallelizable"]
    # The summary table's shapes hold for the default K = 8.
    par.reset(seed=0)
    space = par.observation_space("robot_0")
    assert space["observation"].shape == (336,) and space["action_mask"].shape == (177,)
    assert par.action_space("robot_0").n == 177


def test_aec_env_rejects_out_of_bounds_actions() -> None:
    env = topology_v2.env(n_robots=4)
    env.reset(seed=0)
    with pytest.raises(AssertionError, match="action space"):
        env.step(10_000)
