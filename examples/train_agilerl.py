"""Train AgileRL's IPPO (one actor and critic shared by every robot, masks from the infos).

    .venv-agilerl/bin/python examples/train_agilerl.py [--robots 6] [--iterations 10]

Needs the agilerl venv (``bash scripts/setup_integrations.sh agilerl``). The script's name is
not ``agilerl.py`` on purpose: a script's folder comes first on ``sys.path``.
"""

import argparse

from integrations import agilerl as adapter


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=6)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--learn-step", type=int, default=128, help="env steps per iteration")
    args = parser.parse_args()

    env = adapter.AgileRLSwarmEnv(n_robots=args.robots, max_steps=50)
    obs, infos = env.reset(seed=0)
    print(f"obs['robot_0'] {obs['robot_0'].shape}, "
          f"infos['robot_0']['action_mask']: list of {len(infos['robot_0']['action_mask'])}")
    vec = adapter.SwarmDummyVecEnv(env)
    agent = adapter.make_ippo(vec, learn_step=args.learn_step)
    for i, s in enumerate(adapter.train_ippo(agent, vec, iterations=args.iterations)):
        print(f"iter {i}: steps {s.steps}  loss {s.loss:.4f}  team reward {s.team_reward:+.3f}  "
              f"illegal {s.illegal_env}")


if __name__ == "__main__":
    main()
