"""Train one masked DQN shared by every robot with Tianshou (turn-based AEC form), then report.

    .venv/bin/python examples/train_tianshou.py [--robots 6] [--iterations 10]

Needs the tianshou extra (``bash scripts/setup_integrations.sh tianshou``). The script's name
is not ``tianshou.py`` on purpose: a script's folder comes first on ``sys.path`` and would shadow
the library.
"""

import argparse

import numpy as np

from integrations import tianshou as adapter


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=6)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--turns", type=int, default=300, help="robot decisions per iteration")
    args = parser.parse_args()

    options = {"n_robots": args.robots, "max_steps": 50}
    obs, _ = adapter.make_env(**options).reset(seed=0)
    print(f"turn of {obs['agent_id']}: obs {obs['obs'].shape}, mask of {len(obs['mask'])} actions")
    _, collector, stats = adapter.train_dqn(
        iterations=args.iterations, turns_per_iteration=args.turns, **options
    )
    for i, s in enumerate(stats):
        print(f"iter {i}: turns {s.turns} (env steps {s.env_steps})  loss {s.loss:.4f}  "
              f"illegal {s.illegal}")
    batch, _ = collector.buffer.sample(0)
    print(f"buffer: {len(collector.buffer)} turns, mean team reward per env step "
          f"{np.asarray(batch.rew)[:, 0].sum() * args.robots / len(collector.buffer):+.4f}")


if __name__ == "__main__":
    main()
