"""Train a masked MAPPO (or IPPO) policy on the star task with TorchRL, then roll it out.

    .venv/bin/python examples/train_torchrl.py [--robots 6] [--iterations 10] [--ippo]

Needs the torchrl extra (``bash scripts/setup_integrations.sh torchrl``). The script's name is
not ``torchrl.py`` on purpose: a script's folder comes first on ``sys.path`` and would shadow
the library.
"""

import argparse

import torch

from integrations import torchrl as adapter


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=6)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--frames", type=int, default=400, help="env steps per iteration")
    parser.add_argument("--ippo", action="store_true", help="independent critics (IPPO)")
    args = parser.parse_args()

    env = adapter.make_env(seed=0, n_robots=args.robots, max_steps=50)
    td = env.reset()
    print("observation", adapter.OBS_KEY, tuple(td.get(adapter.OBS_KEY).shape))
    print("action mask", adapter.MASK_KEY, tuple(td.get(adapter.MASK_KEY).shape))
    actor, stats = adapter.train_ppo(
        env, iterations=args.iterations, frames_per_batch=args.frames, centralised=not args.ippo
    )
    for i, s in enumerate(stats):
        print(
            f"iter {i}: frames {s.frames}  mean step reward {s.mean_reward:+.4f}  "
            f"policy loss {s.loss_objective:+.4f}  illegal {s.illegal}"
        )
    with torch.no_grad():
        roll = env.rollout(50, actor)
    ret = roll.get(("next", *adapter.REWARD_KEY))[:, 0].sum()
    illegal = adapter.illegal_actions(roll)
    print(f"rollout: {roll.shape[0]} steps, return {ret:+.3f}, illegal actions {illegal}")


if __name__ == "__main__":
    main()
